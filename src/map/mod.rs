//! Maps: the prior map classified from imagery, the Dempster–Shafer belief,
//! the distance-to-land band and the two cost layers derived from them.
//!
//! One risk map is derived from the fused map, and both the local planner and
//! the level set read it (kept in step with the map):
//! - the **running cost** q of the local planner (paper, Section V): 0 on water,
//!   `near_land` within `near_land_distance` of land, `land` on land;
//! - the **slowness** of the level set, F = 1 + κ·q/ν (κ = `risk_scale`,
//!   ν the vessel's speed), so that Q charges every meter what q charges
//!   every second. On water that lies within `inflate` meters of land F
//!   takes the land value 1 + κ·`land`/ν (the *inflation*): a laser line
//!   scanner leaves one-cell gaps in a newly found, thin shoreline, and any
//!   gap narrower than 2·`inflate` is then closed to the fast-marching front,
//!   which would otherwise leak through it at the near-land price.
//!
//! **What this guarantees for (6).** Everywhere, F ≥ 1 + κ·q/ν (equality off the
//! inflation ring). Q solves |∇Q| = F, so along −∇Q at speed ν the right-hand
//! side of (6) is ν·F ≥ ν + κ·q ≥ q + ν: the matching condition can hold, with
//! a margin of at least ν, wherever the vessel may legally be — on water, and in
//! the near-land band too. Travelling at an angle θ to −∇Q it holds while
//! cos θ ≥ q / (ν + κ·q): any θ < 90° on open water (q = 0), and in the band
//! (q = 10³, ν = 1.5) θ ≤ 3.1° for κ = 1, 60° for κ = 2 and 70.5° for κ = 3.
//! On the grid, the cells at the edge of the band realize only about half of
//! F in |∇W| (measured ≥ 0.478·F, `tests/it/properties.rs`), so κ ≥ 2.1 is
//! needed there for (6) to hold along −∇W; the default is κ = 3.

pub mod belief;
pub mod near_land;

use image::{GrayImage, RgbImage};

use crate::grid::ClassGrid;
use crate::grid::Grid;
use near_land::NearLand;

/// Parameters of the water classifier that turns imagery into a prior map.
///
/// The classifier is a *blue-minus-green* index: river water (open or
/// murky) reflects more blue than green, canopy and sand reflect more green.
/// Each channel is box-blurred over `(2·blur_radius + 1)²` pixels to suppress
/// texture, and a pixel is water when `B − G > threshold`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Classifier {
    /// Water when blurred `B − G` exceeds this (0–255 scale).
    pub threshold: f64,
    /// Box blur radius in pixels (0 = none).
    pub blur_radius: usize,
}

impl Default for Classifier {
    fn default() -> Self {
        Self {
            threshold: 0.0,
            blur_radius: 1,
        }
    }
}

/// Classifies a north-up picture into a land mask on the grid convention
/// (row 0 = south). `true` = land: the blue-minus-green difference, box
/// blurred, at or below `params.threshold`.
///
/// The separable blur is streamed: its first pass (along rows) is kept for
/// the `2r + 1` picture rows the second pass (along columns) reads, not for
/// the whole picture, so classifying takes the mask and a few rows of f64
/// (the whole-picture passes held 24 bytes a cell, the peak of a large
/// map's setup). The sums are taken in the same order as a whole-picture
/// blur would, so the mask is the same bit for bit.
pub fn classify(img: &RgbImage, cell: f64, params: &Classifier) -> Grid<bool> {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let mut land = Grid::new(h, w, cell, false);
    if w == 0 || h == 0 {
        return land;
    }
    let raw = img.as_raw();
    let diff = |y: usize, x: usize| {
        let p = &raw[3 * (y * w + x)..];
        p[2] as f64 - p[1] as f64
    };
    let r = params.blur_radius;
    let n = (2 * r + 1) as f64;
    let window = 2 * r + 1;
    // Slot y % window holds the first pass of picture row `held[slot]`.
    let mut rows_pass = vec![0.0f64; window * w];
    let mut held = vec![usize::MAX; window];
    let mut blurred = vec![0.0f64; w];
    for py in 0..h {
        if r == 0 {
            for (x, b) in blurred.iter_mut().enumerate() {
                *b = diff(py, x);
            }
        } else {
            for k in 0..=2 * r {
                let y = (py + k).saturating_sub(r).min(h - 1);
                let slot = y % window;
                if held[slot] != y {
                    held[slot] = y;
                    let out = &mut rows_pass[slot * w..(slot + 1) * w];
                    for (x, o) in out.iter_mut().enumerate() {
                        let s = (0..=2 * r).fold(0.0, |s, k| {
                            s + diff(y, (x + k).saturating_sub(r).min(w - 1))
                        });
                        *o = s / n;
                    }
                }
            }
            for (x, b) in blurred.iter_mut().enumerate() {
                let s = (0..=2 * r).fold(0.0, |s, k| {
                    let y = (py + k).saturating_sub(r).min(h - 1);
                    s + rows_pass[(y % window) * w + x]
                });
                *b = s / n;
            }
        }
        for (x, &b) in blurred.iter().enumerate() {
            land.set(h - 1 - py, x, b <= params.threshold);
        }
    }
    land
}

/// A north-up grayscale mask (non-zero = land) on the grid convention.
pub fn mask_from_image(img: &GrayImage, cell: f64) -> Grid<bool> {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let mut land = Grid::new(h, w, cell, false);
    for py in 0..h {
        for x in 0..w {
            land.set(h - 1 - py, x, img.get_pixel(x as u32, py as u32)[0] >= 128);
        }
    }
    land
}

/// Land in `truth` that the prior map lacks: true land cells farther than
/// `margin` meters from any prior land, so that one- or two-cell differences
/// along banks (classifier noise) do not count. These are the "obstacles
/// absent from the original map" of the paper's Fig. 6.
pub fn unseen_land(prior: &Grid<bool>, truth: &Grid<bool>, margin: f64) -> Grid<bool> {
    let near_prior = NearLand::new(prior, margin + prior.cell());
    let mut out = truth.clone();
    for (k, v) in out.data_mut().iter_mut().enumerate() {
        let (r, c) = prior.rc(k);
        *v = *v && near_prior.distance(r, c) as f64 > margin;
    }
    out
}

/// [`unseen_land`] as a packed mask, computed in windows of at most
/// `window` × `window` cells without a whole-map prior or distance field:
/// each window's distances come from the prior within it and a margin of
/// the distance's reach around it (`⌊(margin + h) / h⌋ + 1` cells, every
/// land cell within the cap of a window cell), which gives the very
/// distances of the whole-map transform wherever they are at most the
/// cap, so the same cells (a test compares them). `prior(r, c)` is the
/// prior's class of a cell of `truth`'s grid.
pub fn unseen_land_bits(
    prior: impl Fn(usize, usize) -> bool,
    truth: &impl crate::grid::Land,
    margin: f64,
    window: usize,
) -> crate::grid::BitGrid {
    let (rows, cols, h) = (truth.rows(), truth.cols(), truth.cell());
    let cap = margin + h;
    let reach = (cap / h).floor() as usize + 1;
    let mut out = crate::grid::BitGrid::new(rows, cols);
    let window = window.max(1);
    for r0 in (0..rows).step_by(window) {
        for c0 in (0..cols).step_by(window) {
            let (r1, c1) = ((r0 + window).min(rows), (c0 + window).min(cols));
            let (pr0, pc0) = (r0.saturating_sub(reach), c0.saturating_sub(reach));
            let (pr1, pc1) = ((r1 + reach).min(rows), (c1 + reach).min(cols));
            let (wr, wc) = (pr1 - pr0, pc1 - pc0);
            let data = (0..wr * wc)
                .map(|k| prior(pr0 + k / wc, pc0 + k % wc))
                .collect();
            let local = Grid::from_vec(wr, wc, h, data).expect("one class a cell");
            let near = NearLand::new(&local, cap);
            for r in r0..r1 {
                for c in c0..c1 {
                    if truth.is_land(r, c) && near.distance(r - pr0, c - pc0) as f64 > margin {
                        out.set(r, c, true);
                    }
                }
            }
        }
    }
    out
}

/// Separable box blur with clamped borders, over the whole picture (the
/// reference [`classify`]'s streamed blur is tested against).
#[cfg(test)]
fn box_blur(v: &[f64], rows: usize, cols: usize, r: usize) -> Vec<f64> {
    if r == 0 {
        return v.to_vec();
    }
    let along_rows = box_pass(v, rows, cols, r, |i, j, k| {
        i * cols + (j + k).saturating_sub(r).min(cols - 1)
    });
    box_pass(&along_rows, rows, cols, r, |i, j, k| {
        (i + k).saturating_sub(r).min(rows - 1) * cols + j
    })
}

/// One pass of the box blur: cell (i, j) becomes the mean of the
/// `2r + 1` values at `at(i, j, k)`, k = 0 … 2r.
#[cfg(test)]
fn box_pass(
    v: &[f64],
    rows: usize,
    cols: usize,
    r: usize,
    at: impl Fn(usize, usize, usize) -> usize,
) -> Vec<f64> {
    let n = (2 * r + 1) as f64;
    let mut out = vec![0.0; v.len()];
    for i in 0..rows {
        for j in 0..cols {
            let s = (0..=2 * r).fold(0.0, |s, k| s + v[at(i, j, k)]);
            out[i * cols + j] = s / n;
        }
    }
    out
}

/// The costs of the paper's Section V and the level-set risk.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CostParams {
    /// Running cost per second on land (paper: 1e6).
    pub land: f64,
    /// Running cost per second within `near_land_distance` of land (paper: 1e3).
    pub near_land: f64,
    /// Width of the near-land band, meters (paper: 10).
    pub near_land_distance: f64,
    /// κ in the level-set slowness F = 1 + κ·q/ν (≥ 1: see the module docs
    /// for the inequality it guarantees).
    pub risk_scale: f64,
    /// Water within this many meters of land is charged the land price by
    /// the level set (closes gaps narrower than twice this in sensed shore).
    pub inflate: f64,
}

impl Default for CostParams {
    fn default() -> Self {
        Self {
            land: 1e6,
            near_land: 1e3,
            near_land_distance: 10.0,
            risk_scale: 3.0,
            inflate: 3.0,
        }
    }
}

/// The risk map derived from a land mask and its distance band: the running
/// cost q and the level-set slowness made from it.
#[derive(Clone, Debug)]
pub struct Layers {
    /// Distance to the nearest land cell, capped a little beyond the band.
    pub near: NearLand,
    /// Running cost q per cell (per second): water, the near-land band or
    /// land, each an f32 of the parameters (as f64), as a palette of one
    /// byte a cell.
    pub q: ClassGrid,
    params: CostParams,
    /// Vessel speed ν, m/s: the level set charges q/ν per meter.
    speed: f64,
    /// Water within this disc (center, radius) is never inflated, so a goal
    /// close to a bank is not walled in by the inflation.
    keep_open: Option<(crate::grid::Pos, f64)>,
}

impl Layers {
    /// Builds every layer from `land`, for a vessel of speed `speed` (m/s).
    pub fn new(land: &(impl crate::grid::Land + Sync), params: CostParams, speed: f64) -> Self {
        let cap = params.near_land_distance.max(params.inflate) + 2.0 * land.cell();
        let near = NearLand::new(land, cap);
        let mut layers = Self {
            near,
            q: ClassGrid::new(0, 0, land.cell(), 0.0),
            params,
            speed,
            keep_open: None,
        };
        let (rows, cols) = (land.rows(), land.cols());
        layers.q = ClassGrid::from_fn(rows, cols, land.cell(), |k| {
            layers.q_of(land, k / cols, k % cols)
        })
        .expect("q takes three values");
        layers
    }

    /// Exempts water within `inflate + 2h` of `goal` from the inflation.
    pub fn with_goal(mut self, goal: crate::grid::Pos) -> Self {
        let r = self.params.inflate + 2.0 * self.q.cell();
        self.keep_open = Some((goal, r));
        self
    }

    /// The parameters the layers were built with.
    pub fn params(&self) -> &CostParams {
        &self.params
    }

    /// The vessel speed ν the slowness is scaled with, m/s.
    pub fn speed(&self) -> f64 {
        self.speed
    }

    /// q of cell `(r, c)`: the parameter as f32 (q's precision), as f64.
    fn q_of(&self, land: &impl crate::grid::Land, r: usize, c: usize) -> f64 {
        let v = if land.is_land(r, c) {
            self.params.land as f32
        } else if (self.near.distance(r, c) as f64) <= self.params.near_land_distance {
            self.params.near_land as f32
        } else {
            0.0
        };
        f64::from(v)
    }

    /// Brings the layers up to date after `changed` cells flipped class in
    /// `land`; only the window those cells can influence is recomputed.
    pub fn update(&mut self, land: &(impl crate::grid::Land + Sync), changed: &[(usize, usize)]) {
        if changed.is_empty() {
            return;
        }
        self.near.update(land, changed);
        let reach = (self.near.cap() / land.cell()).ceil() as usize + 1;
        let (mut r0, mut r1, mut c0, mut c1) = (usize::MAX, 0, usize::MAX, 0);
        for &(r, c) in changed {
            r0 = r0.min(r.saturating_sub(reach));
            r1 = r1.max((r + reach).min(land.rows() - 1));
            c0 = c0.min(c.saturating_sub(reach));
            c1 = c1.max((c + reach).min(land.cols() - 1));
        }
        for r in r0..=r1 {
            for c in c0..=c1 {
                let v = self.q_of(land, r, c);
                let set = self.q.set(r, c, v);
                debug_assert!(set, "q takes three values");
            }
        }
    }

    /// True when the level set treats `(r, c)` as water (not inflated land).
    pub fn is_level_set_water(&self, r: usize, c: usize) -> bool {
        let d = self.near.distance(r, c);
        d > self.params.inflate as f32
            || (d > 0.0
                && self
                    .keep_open
                    .is_some_and(|(g, rad)| (self.q.geometry().center(r, c) - g).norm() <= rad))
    }

    /// The level-set slowness F = 1 + κ·q/ν on the current map, with the
    /// land price on the inflation ring (see the module docs).
    pub fn slowness(&self) -> Grid<f64> {
        let f = self.slowness_fn();
        let data = (0..self.q.len()).map(f).collect();
        Grid::from_vec(self.q.rows(), self.q.cols(), self.q.cell(), data).expect("one value a cell")
    }

    /// [`Layers::slowness`] as a palette, one byte a cell (the same values
    /// bit for bit): what the level set is marched on. `None` only if q
    /// took more than 255 values.
    pub fn slowness_classes(&self) -> Option<ClassGrid> {
        let (rows, cols, cell) = (self.q.rows(), self.q.cols(), self.q.cell());
        ClassGrid::from_fn(rows, cols, cell, self.slowness_fn())
    }

    /// The slowness of cell `k` (row major).
    fn slowness_fn(&self) -> impl Fn(usize) -> f64 + '_ {
        let per_meter = self.params.risk_scale / self.speed;
        let inflated = 1.0 + self.params.land * per_meter;
        move |k| {
            let (r, c) = self.q.geometry().rc(k);
            if self.is_level_set_water(r, c) {
                1.0 + self.q.get(k) * per_meter
            } else {
                inflated
            }
        }
    }

    /// Cells connected to `from` through level-set water (4-neighbours).
    pub fn water_component(&self, from: (usize, usize)) -> Grid<bool> {
        let mut seen = Grid::new(self.q.rows(), self.q.cols(), self.q.cell(), false);
        if !self.is_level_set_water(from.0, from.1) {
            return seen;
        }
        let mut stack = vec![from];
        seen.set(from.0, from.1, true);
        while let Some((r, c)) = stack.pop() {
            for (nr, nc) in self.q.geometry().neighbours4(r, c) {
                if !*seen.get(nr, nc) && self.is_level_set_water(nr, nc) {
                    seen.set(nr, nc, true);
                    stack.push((nr, nc));
                }
            }
        }
        seen
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classifier_separates_blue_water_from_green_land() {
        // Left half canopy green, right half river blue; north-up picture.
        let img = RgbImage::from_fn(10, 4, |x, _| {
            if x < 5 {
                image::Rgb([40, 90, 35])
            } else {
                image::Rgb([35, 60, 85])
            }
        });
        let exact = Classifier {
            threshold: 0.0,
            blur_radius: 0,
        };
        let land = classify(&img, 1.0, &exact);
        for r in 0..4 {
            for c in 0..10 {
                assert_eq!(*land.get(r, c), c < 5, "cell {r},{c}");
            }
        }
        // With the default 3×3 blur the boundary column mixes
        // (−55 + 25 + 25)/3 < 0 → land; one column further is water.
        let land = classify(&img, 1.0, &Classifier::default());
        assert!(*land.get(0, 5) && !*land.get(0, 6));
    }

    /// The streamed blur against the whole-picture one, on a noisy picture
    /// at several radii and thresholds (including pictures narrower and
    /// shorter than the blur window): the same mask, cell for cell.
    #[test]
    fn streamed_classification_equals_the_whole_picture_blur() {
        let mut seed = 7u64;
        let mut next = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 33) as u8
        };
        for &(w, h) in &[(37usize, 23usize), (3, 40), (40, 2), (1, 1)] {
            let img = RgbImage::from_fn(w as u32, h as u32, |_, _| {
                image::Rgb([next(), next(), next()])
            });
            for r in [0usize, 1, 2, 5] {
                for t in [-3.0, 0.0, 0.5, 4.0 / 3.0] {
                    let params = Classifier {
                        threshold: t,
                        blur_radius: r,
                    };
                    let land = classify(&img, 1.0, &params);
                    let diff: Vec<f64> = img.pixels().map(|p| p[2] as f64 - p[1] as f64).collect();
                    let blurred = box_blur(&diff, h, w, r);
                    for py in 0..h {
                        for x in 0..w {
                            let want = blurred[py * w + x] <= t;
                            assert_eq!(*land.get(h - 1 - py, x), want, "{w}×{h} r {r} t {t}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn blur_removes_a_one_pixel_speck() {
        // A single blue pixel in canopy: B−G = +25 alone, but the 3×3 mean
        // is (25 − 8·55)/9 < 0, so it stays land.
        let img = RgbImage::from_fn(9, 9, |x, y| {
            if (x, y) == (4, 4) {
                image::Rgb([35, 60, 85])
            } else {
                image::Rgb([40, 90, 35])
            }
        });
        let land = classify(&img, 1.0, &Classifier::default());
        assert!(land.data().iter().all(|&l| l));
    }

    #[test]
    fn mask_rows_are_flipped_to_north_up() {
        // Top picture row is land: that is the northernmost grid row.
        let img = GrayImage::from_fn(3, 2, |_, y| image::Luma([if y == 0 { 255 } else { 0 }]));
        let land = mask_from_image(&img, 1.0);
        assert!(*land.get(1, 0) && !*land.get(0, 0));
    }

    #[test]
    fn unseen_land_ignores_bank_noise_but_keeps_islands() {
        let mut prior = Grid::new(40, 40, 1.0, false);
        for c in 0..40 {
            prior.set(0, c, true);
        }
        let mut truth = prior.clone();
        for c in 0..40 {
            truth.set(1, c, true); // the bank one cell wider: noise
        }
        truth.set(20, 20, true); // an island
        let u = unseen_land(&prior, &truth, 3.0);
        assert_eq!(u.data().iter().filter(|&&x| x).count(), 1);
        assert!(*u.get(20, 20));
    }

    /// `unseen_land_bits` (windowed, packed) gives the cells of
    /// `unseen_land` (whole map), whatever the window, on random shores.
    #[test]
    fn unseen_land_in_windows_equals_the_whole_map_transform() {
        let mut rng = crate::rng::seeded(7);
        for &(rows, cols, h) in &[(90usize, 130usize, 1.0), (77, 64, 0.25), (40, 200, 0.5)] {
            let mut prior = Grid::new(rows, cols, h, false);
            let mut truth = Grid::new(rows, cols, h, false);
            for r in 0..rows {
                for c in 0..cols {
                    let bank = r < rows / 5 || (c * 3 + r) % 97 < 4;
                    let p = bank && crate::rng::unit(&mut rng) > 0.05;
                    let t = bank || crate::rng::unit(&mut rng) < 0.01 || (r / 9 + c / 11) % 13 == 0;
                    prior.set(r, c, p);
                    truth.set(r, c, t);
                }
            }
            let whole = unseen_land(&prior, &truth, 3.0);
            assert!(whole.data().iter().any(|&u| u), "{rows}×{cols}");
            for window in [1, 7, 16, 33, 1000] {
                let bits = unseen_land_bits(|r, c| *prior.get(r, c), &truth, 3.0, window);
                for r in 0..rows {
                    for c in 0..cols {
                        assert_eq!(
                            bits.get(r, c),
                            *whole.get(r, c),
                            "{rows}×{cols} window {window} at {r},{c}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn layers_update_equals_rebuild() {
        let mut land = Grid::new(60, 80, 1.0, false);
        for c in 0..80 {
            land.set(0, c, true);
        }
        let mut layers = Layers::new(&land, CostParams::default(), 1.5);
        let changed = [(30usize, 40usize), (31, 40), (45, 10)];
        for &(r, c) in &changed {
            land.set(r, c, true);
        }
        layers.update(&land, &changed);
        let fresh = Layers::new(&land, CostParams::default(), 1.5);
        assert_eq!(layers.q, fresh.q);
        assert_eq!(layers.q.at(30, 40), 1e6);
        assert_eq!(layers.q.at(30, 49), 1e3);
        assert_eq!(layers.q.at(30, 52), 0.0);
        assert_eq!(layers.slowness(), fresh.slowness());
    }

    /// The inflation closes the gaps a laser leaves in a thin new shore:
    /// a one-cell hole in a wall costs the level set the land price, while a
    /// gap wider than 2·`inflate` (6 m) stays open at the near-land price.
    #[test]
    fn a_one_cell_gap_in_sensed_shore_is_closed_to_the_level_set() {
        let behind = |gap: std::ops::Range<usize>| {
            let mut land = Grid::new(40, 60, 1.0, false);
            for c in (0..60).filter(|c| !gap.contains(c)) {
                land.set(20, c, true);
            }
            let layers = Layers::new(&land, CostParams::default(), 1.5);
            let goal = crate::grid::Pos::new(5.5, 30.5);
            let ls = crate::levelset::LevelSet::compute(&layers.slowness(), goal);
            (ls.value(crate::grid::Pos::new(35.5, 30.5)), layers)
        };
        let (closed, layers) = behind(30..31);
        assert!(!layers.is_level_set_water(20, 30));
        assert!(closed > 1e6, "{closed}");
        let (open, layers) = behind(26..34);
        assert!(layers.is_level_set_water(20, 30));
        // 30 m, of which about 20 m in the near-land band at 1 + 3·10³/1.5.
        assert!(open > 2e4 && open < 1e5, "{open}");
    }

    #[test]
    fn a_goal_next_to_a_bank_is_not_walled_in_by_the_inflation() {
        // Land in rows 0..10; the goal 1.5 m off the bank, inside the 3 m
        // inflation.
        let mut land = Grid::new(40, 40, 1.0, false);
        for r in 0..10 {
            for c in 0..40 {
                land.set(r, c, true);
            }
        }
        let goal = crate::grid::Pos::new(11.5, 20.5);
        let plain = Layers::new(&land, CostParams::default(), 1.5);
        assert!(!plain.is_level_set_water(11, 20));
        let kept = Layers::new(&land, CostParams::default(), 1.5).with_goal(goal);
        assert!(kept.is_level_set_water(11, 20));
        assert!(!kept.is_level_set_water(9, 20), "land stays land");
        assert!(!kept.is_level_set_water(11, 5), "inflation elsewhere stays");
        let reach = kept.water_component((11, 20));
        assert!(*reach.get(30, 20) && !*reach.get(5, 20));
    }
}
