//! Distance from every cell to the nearest land cell, capped, with local updates.
//!
//! The distance is the exact Euclidean distance between cell centers, in
//! meters. Only distances up to a cap matter to the planner (the running cost
//! q is raised within 10 m of land), so the transform is computed separably in
//! integer cell units with a window of `R = ⌊cap / h⌋ + 1` cells:
//!
//! 1. per column, the vertical distance `v` (cells) to the nearest land cell of
//!    that column, saturated above `R` (two sweeps);
//! 2. per row, `d² = min_{|k| ≤ R} v(j + k)² + k²`, taken as the lower
//!    envelope of the parabolas `v(k)² + (j − k)²` (Felzenszwalb–Huttenlocher,
//!    exact integers), which gives the same least in `O(w)` instead of `O(w·R)`.
//!
//! Every land cell within the cap lies within `R` cells on both axes, so the
//! result is exact wherever it is below the cap, and anything found beyond the
//! cap is stored as the cap. The cost is `O(N)` integer operations, whatever
//! the cap (the windowed minimum was `O(N·R)`: ≈ 7·10⁹ for the 50 M-cell map
//! with its 73-cell cap), over bands of rows in parallel. A land edit can only
//! change values within the cap of it, which is what [`NearLand::update`]
//! exploits.

use rayon::prelude::*;

use crate::grid::{Grid, Land};

/// Meters from each cell center to the nearest land cell center (0 on land),
/// capped at [`NearLand::cap`].
#[derive(Clone, Debug, PartialEq)]
pub struct NearLand {
    cap: f64,
    dist: Store,
}

/// How [`NearLand`] keeps its distances.
#[derive(Clone, Debug, PartialEq)]
enum Store {
    /// Two bytes a cell: the squared distance in cells (below `(R + 1)²`,
    /// exact), or [`BEYOND`] past the cap; `meters[d²]` is the distance, the
    /// very f32 the transform computes for it.
    Squares { d2: Grid<u16>, meters: Box<[f32]> },
    /// Four bytes a cell, when the squares could pass 65534 (a cap of more
    /// than ~255 cells, or one past the grid).
    Meters(Grid<f32>),
}

/// The square code of a cell beyond the cap.
const BEYOND: u16 = u16::MAX;

/// Saturation value of the vertical distance: beyond any useful window.
const FAR: u32 = u32::MAX / 4;

/// A rectangular window `[r0, r1) × [c0, c1)` of a grid.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Window {
    r0: usize,
    r1: usize,
    c0: usize,
    c1: usize,
}

impl Window {
    /// The whole of a `rows × cols` grid.
    fn full(rows: usize, cols: usize) -> Window {
        Window {
            r0: 0,
            r1: rows,
            c0: 0,
            c1: cols,
        }
    }

    /// This window grown by `by` cells on every side, clipped to `rows × cols`.
    fn dilate(self, by: usize, rows: usize, cols: usize) -> Window {
        Window {
            r0: self.r0.saturating_sub(by),
            r1: self.r1.saturating_add(by).min(rows),
            c0: self.c0.saturating_sub(by),
            c1: self.c1.saturating_add(by).min(cols),
        }
    }

    fn height(&self) -> usize {
        self.r1 - self.r0
    }

    fn width(&self) -> usize {
        self.c1 - self.c0
    }
}

/// The search radius in cells for `cap` on cells of side `h`: every cell
/// whose center is within `cap` meters is within this many rows and columns.
/// One extra cell guards against the rounding of `cap / h`; it never matters for
/// correctness because anything beyond the cap is clamped to it.
fn radius_cells(cap: f64, h: f64, rows: usize, cols: usize) -> usize {
    let limit = rows.max(cols);
    let r = cap / h;
    if r.is_finite() && r >= 0.0 {
        (r.floor() as usize).saturating_add(1).min(limit)
    } else if r > 0.0 {
        limit
    } else {
        0
    }
}

/// Rows of the window one parallel task computes at least: each band also
/// sweeps the `saturate` rows on either side for its vertical distances, so
/// a band of at least twice that keeps the overlap below the band itself.
const MIN_BAND_ROWS: usize = 64;

/// Capped distances for the cells of `win`, computed from the land inside
/// `win` only; row-major over the window. `limit` is the radius
/// [`radius_cells`] clips to (the grid's longer side).
///
/// The window is cut into bands of rows computed in parallel. A band's
/// vertical distances need the land only `saturate` rows beyond it (the
/// sweeps saturate there), so each band sweeps its own rows and that margin;
/// then each row takes the lower envelope of the parabolas
/// `v(k)² + (j − k)²` (Felzenszwalb–Huttenlocher, in exact integers), which
/// is the least of them over the whole row in O(w) rather than O(w·R). That
/// least equals the windowed least `min_{|k| ≤ R}` of the definition
/// wherever it is below `(R + 1)²` — its column and row offsets are then at
/// most R — and beyond that both are past the cap. The result does not
/// depend on the bands: the same bits for any cut and any thread count.
fn capped_distances(
    land: &(impl Land + Sync),
    win: Window,
    radius: usize,
    limit: usize,
    cap: f64,
) -> Vec<f32> {
    capped_cells(land, win, radius, limit, cap, cap as f32, |_, d| d as f32)
}

/// [`capped_distances`], each cell written as `far` beyond the cap and as
/// `near(d², d)` within it (d² in cells², d in meters).
fn capped_cells<T: Copy + Send + Sync>(
    land: &(impl Land + Sync),
    win: Window,
    radius: usize,
    limit: usize,
    cap: f64,
    far: T,
    near: impl Fn(u64, f64) -> T + Sync,
) -> Vec<T> {
    let (h, w) = (win.height(), win.width());
    let mut out = vec![far; h * w];
    if h == 0 || w == 0 {
        return out;
    }
    let saturate = (radius as u32).saturating_add(1).min(FAR);
    let margin = saturate as usize;
    // Every land cell the window's values can see lies within `radius`;
    // when the radius was clipped to the grid the whole row is in it.
    let reach2 = if radius >= limit {
        u64::MAX
    } else {
        let r1 = radius as u64 + 1;
        r1 * r1
    };
    let band = (2 * margin).max(MIN_BAND_ROWS);
    let cell = land.cell();
    // Row `r` of the window's land (read a row at a time: the mask may be
    // packed).
    let land_row = |r: usize, buf: &mut Vec<bool>| {
        buf.resize(w, false);
        land.row_into(win.r0 + r, win.c0, buf);
    };
    out.par_chunks_mut(band * w)
        .enumerate()
        .for_each_init(Envelope::default, |env, (b, chunk)| {
            let mut buf = Vec::with_capacity(w);
            let (r0, r1) = (b * band, b * band + chunk.len() / w);
            // 1. Vertical distance to the nearest land cell in the same
            //    column, from the band's rows and `margin` rows either side.
            let mut vert = vec![saturate; chunk.len()];
            let mut run = vec![saturate; w];
            for r in r0.saturating_sub(margin)..r1 {
                land_row(r, &mut buf);
                for (v, &l) in run.iter_mut().zip(&buf) {
                    *v = if l { 0 } else { (*v + 1).min(saturate) };
                }
                if r >= r0 {
                    vert[(r - r0) * w..(r - r0 + 1) * w].copy_from_slice(&run);
                }
            }
            run.fill(saturate);
            for r in (r0..(r1 + margin).min(h)).rev() {
                land_row(r, &mut buf);
                for (v, &l) in run.iter_mut().zip(&buf) {
                    *v = if l { 0 } else { (*v + 1).min(saturate) };
                }
                if r < r1 {
                    let row = &mut vert[(r - r0) * w..(r - r0 + 1) * w];
                    for (v, &up) in row.iter_mut().zip(&run) {
                        *v = (*v).min(up);
                    }
                }
            }
            // 2. Horizontal envelope, then meters and the cap.
            for (row, out) in vert.chunks_exact(w).zip(chunk.chunks_exact_mut(w)) {
                env.build(row, saturate);
                env.query(row, |c, d2| {
                    if d2 < reach2 {
                        let d = (d2 as f64).sqrt() * cell;
                        if d <= cap {
                            out[c] = near(d2, d);
                        }
                    }
                });
            }
        });
    out
}

/// The lower envelope of one row's parabolas `v(k)² + (j − k)²`, over the
/// columns k whose vertical distance `v(k)` is below the saturation.
#[derive(Default)]
struct Envelope {
    /// The columns whose parabola is least somewhere, left to right.
    apex: Vec<usize>,
    /// The first column where each is least (at least as small as all others).
    from: Vec<i64>,
}

impl Envelope {
    fn build(&mut self, v: &[u32], saturate: u32) {
        self.apex.clear();
        self.from.clear();
        let f = |k: usize| {
            let (v, k) = (v[k] as i64, k as i64);
            v * v + k * k
        };
        for (q, &vq) in v.iter().enumerate() {
            if vq >= saturate {
                continue;
            }
            let fq = f(q);
            loop {
                let (Some(&p), Some(&start)) = (self.apex.last(), self.from.last()) else {
                    self.apex.push(q);
                    self.from.push(i64::MIN);
                    break;
                };
                // q is at least as near as p from column s on:
                // f(q) − 2jq ≤ f(p) − 2jp ⇔ j ≥ (f(q) − f(p)) / 2(q − p).
                let den = 2 * (q - p) as i64;
                let s = -(f(p) - fq).div_euclid(den);
                if s <= start {
                    self.apex.pop();
                    self.from.pop();
                } else {
                    self.apex.push(q);
                    self.from.push(s);
                    break;
                }
            }
        }
    }

    /// Calls `at(j, d²)` for every column j with a parabola, d² the least.
    fn query(&self, v: &[u32], mut at: impl FnMut(usize, u64)) {
        if self.apex.is_empty() {
            return;
        }
        let mut k = 0;
        for j in 0..v.len() {
            while k + 1 < self.apex.len() && self.from[k + 1] <= j as i64 {
                k += 1;
            }
            let p = self.apex[k];
            let (vp, dk) = (v[p] as u64, p.abs_diff(j) as u64);
            at(j, vp * vp + dk * dk);
        }
    }
}

impl NearLand {
    /// The capped distance field of `land` (`true` = land). A negative or NaN
    /// `cap` is taken as 0 (only land cells are near land).
    ///
    /// ```
    /// use rhplan::grid::Grid;
    /// use rhplan::map::near_land::NearLand;
    /// let mut land = Grid::new(5, 5, 2.0, false);
    /// land.set(0, 0, true);
    /// let d = NearLand::new(&land, 7.0);
    /// assert_eq!(d.distance(0, 0), 0.0);
    /// assert!((d.distance(2, 1) - (5.0f32).sqrt() * 2.0).abs() < 1e-6);
    /// assert_eq!(d.distance(4, 4), 7.0); // 11.3 m, beyond the cap
    /// ```
    pub fn new(land: &(impl Land + Sync), cap: f64) -> NearLand {
        let cap = cap.max(0.0);
        let (rows, cols) = (land.rows(), land.cols());
        let radius = radius_cells(cap, land.cell(), rows, cols);
        let h = land.cell();
        let full = Window::full(rows, cols);
        let limit = rows.max(cols);
        let r1 = radius as u64 + 1;
        let dist = if radius < limit && r1 * r1 <= u64::from(BEYOND) {
            let cap32 = cap as f32;
            let meters = (0..=u64::from(BEYOND))
                .map(|d2| {
                    if d2 == u64::from(BEYOND) {
                        cap32
                    } else {
                        ((d2 as f64).sqrt() * h) as f32
                    }
                })
                .collect();
            // Codes below (R + 1)² ≤ BEYOND (see `capped_cells`).
            let data = capped_cells(land, full, radius, limit, cap, BEYOND, |d2, _| d2 as u16);
            let d2 = Grid::from_vec(rows, cols, h, data).expect("one code a cell");
            Store::Squares { d2, meters }
        } else {
            let data = capped_distances(land, full, radius, limit, cap);
            Store::Meters(Grid::from_vec(rows, cols, h, data).expect("one distance a cell"))
        };
        NearLand { cap, dist }
    }

    /// The cap in meters.
    pub fn cap(&self) -> f64 {
        self.cap
    }

    /// Meters from the center of `(r, c)` to the nearest land cell center, at most the cap.
    #[inline]
    pub fn distance(&self, r: usize, c: usize) -> f32 {
        match &self.dist {
            Store::Squares { d2, meters } => meters[usize::from(*d2.get(r, c))],
            Store::Meters(g) => *g.get(r, c),
        }
    }

    /// Rows, columns and cell size of the field.
    fn shape(&self) -> (usize, usize, f64) {
        match &self.dist {
            Store::Squares { d2, .. } => (d2.rows(), d2.cols(), d2.cell()),
            Store::Meters(g) => (g.rows(), g.cols(), g.cell()),
        }
    }

    /// The whole field (newly allocated, four bytes a cell).
    pub fn grid(&self) -> Grid<f32> {
        let (rows, cols, h) = self.shape();
        let data = (0..rows * cols)
            .map(|k| self.distance(k / cols, k % cols))
            .collect();
        Grid::from_vec(rows, cols, h, data).expect("one distance a cell")
    }

    /// Brings the field up to date after the cells in `changed` switched class
    /// in `land`, recomputing only the window they can affect: their bounding
    /// box dilated by the cap (values there depend on land up to one more cap
    /// away, which is read but not written). The result equals
    /// `NearLand::new(land, cap)` exactly, provided `land` differs from the map
    /// this field was last computed on only at `changed` cells. Cells outside
    /// the grid are ignored; a `land` of a different shape triggers a full recompute.
    ///
    /// ```
    /// use rhplan::grid::Grid;
    /// use rhplan::map::near_land::NearLand;
    /// let mut land = Grid::new(40, 40, 1.0, false);
    /// let mut d = NearLand::new(&land, 5.0);
    /// land.set(20, 20, true);
    /// d.update(&land, &[(20, 20)]);
    /// assert_eq!(d, NearLand::new(&land, 5.0));
    /// assert_eq!(d.distance(20, 23), 3.0);
    /// ```
    pub fn update(&mut self, land: &(impl Land + Sync), changed: &[(usize, usize)]) {
        let (rows, cols) = (land.rows(), land.cols());
        if (rows, cols, land.cell()) != self.shape() {
            *self = NearLand::new(land, self.cap);
            return;
        }
        let inside = changed.iter().filter(|&&(r, c)| r < rows && c < cols);
        let Some(bbox) = inside.fold(None, |acc: Option<Window>, &(r, c)| {
            let w = acc.unwrap_or(Window {
                r0: r,
                r1: r + 1,
                c0: c,
                c1: c + 1,
            });
            Some(Window {
                r0: w.r0.min(r),
                r1: w.r1.max(r + 1),
                c0: w.c0.min(c),
                c1: w.c1.max(c + 1),
            })
        }) else {
            return;
        };
        let radius = radius_cells(self.cap, land.cell(), rows, cols);
        let affected = bbox.dilate(radius, rows, cols);
        let support = affected.dilate(radius, rows, cols);
        let (limit, cap) = (rows.max(cols), self.cap);
        match &mut self.dist {
            Store::Squares { d2, .. } => {
                let local =
                    capped_cells(land, support, radius, limit, cap, BEYOND, |d2, _| d2 as u16);
                paste(d2, &local, support, affected);
            }
            Store::Meters(g) => {
                let local = capped_distances(land, support, radius, limit, cap);
                paste(g, &local, support, affected);
            }
        }
    }
}

/// Copies the cells of `affected` from `local` (row-major over `support`,
/// which contains it) into `grid`.
fn paste<T: Copy>(grid: &mut Grid<T>, local: &[T], support: Window, affected: Window) {
    let (dr, dc, sw) = (
        affected.r0 - support.r0,
        affected.c0 - support.c0,
        support.width(),
    );
    for r in 0..affected.height() {
        let src = &local[(r + dr) * sw + dc..(r + dr) * sw + dc + affected.width()];
        let start = grid.idx(affected.r0 + r, affected.c0);
        grid.data_mut()[start..start + affected.width()].copy_from_slice(src);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::rng::{below, seeded, Rng};

    /// The windowed definition, cell by cell: `min_{|k| ≤ R} v(j + k)² + k²`
    /// (the transform before the envelope), the reference it must equal bit for bit.
    fn windowed_reference(land: &Grid<bool>, win: Window, radius: usize, cap: f64) -> Vec<f32> {
        let (h, w) = (win.height(), win.width());
        let saturate = (radius as u32).saturating_add(1).min(FAR);
        // 1. Vertical distance to the nearest land cell in the same column.
        let mut vert = vec![saturate; h * w];
        for c in 0..w {
            let mut run = saturate;
            for r in 0..h {
                run = if *land.get(win.r0 + r, win.c0 + c) {
                    0
                } else {
                    run.saturating_add(1).min(saturate)
                };
                vert[r * w + c] = run;
            }
            let mut run = saturate;
            for r in (0..h).rev() {
                let v = &mut vert[r * w + c];
                run = if *v == 0 {
                    0
                } else {
                    run.saturating_add(1).min(saturate)
                };
                *v = (*v).min(run);
            }
        }
        // 2. Horizontal envelope within the radius, then meters and the cap.
        let cell = land.cell();
        let cap32 = cap as f32;
        let mut out = vec![cap32; h * w];
        for r in 0..h {
            let row = &vert[r * w..(r + 1) * w];
            for c in 0..w {
                let lo = c.saturating_sub(radius);
                let hi = (c + radius + 1).min(w);
                let best = (lo..hi)
                    .filter(|&k| row[k] < saturate)
                    .map(|k| {
                        let (v, dk) = (row[k] as u64, k.abs_diff(c) as u64);
                        v * v + dk * dk
                    })
                    .min();
                if let Some(d2) = best {
                    let d = (d2 as f64).sqrt() * cell;
                    if d <= cap {
                        out[r * w + c] = d as f32;
                    }
                }
            }
        }
        out
    }

    fn random_land(
        rows: usize,
        cols: usize,
        cell: f64,
        per_mille: usize,
        rng: &mut Rng,
    ) -> Grid<bool> {
        let data = (0..rows * cols)
            .map(|_| below(rng, 1000) < per_mille)
            .collect();
        Grid::from_vec(rows, cols, cell, data).unwrap()
    }

    /// The definition, evaluated over every land cell in f64.
    fn brute_force(land: &Grid<bool>, cap: f64) -> Grid<f32> {
        let mut out = Grid::new(land.rows(), land.cols(), land.cell(), cap as f32);
        for r in 0..land.rows() {
            for c in 0..land.cols() {
                let p = land.center(r, c);
                let mut best = f64::INFINITY;
                for lr in 0..land.rows() {
                    for lc in 0..land.cols() {
                        if *land.get(lr, lc) {
                            best = best.min((land.center(lr, lc) - p).norm());
                        }
                    }
                }
                out.set(r, c, best.min(cap) as f32);
            }
        }
        out
    }

    /// The envelope equals the windowed minimum bit for bit: on random maps
    /// of several densities, caps (zero, between cells, clipped to the grid,
    /// infinite), cell sizes, and on windows of a map as `update` reads them;
    /// with tall maps so that several bands (and their margins) are cut.
    #[test]
    fn envelope_equals_the_windowed_minimum_bit_for_bit() {
        let rng = &mut seeded(2024);
        for &(rows, cols, cell, cap, per_mille) in &[
            (300, 41, 1.0, 6.0, 20),
            (257, 90, 0.5, 3.3, 5),
            (150, 150, 2.0, 12.5, 50),
            (97, 61, 1.0, 0.0, 100),
            (400, 33, 0.25, 2.999, 3),
            (70, 80, 1.0, 1e9, 2),
            (64, 64, 0.5, f64::INFINITY, 1),
            (333, 17, 1.0 / 7.0, 10.285714285714286, 8),
            (50, 50, 1.0, 5.0, 0),
            (50, 50, 1.0, 5.0, 1000),
        ] {
            let land = random_land(rows, cols, cell, per_mille, rng);
            let limit = rows.max(cols);
            let radius = radius_cells(cap, cell, rows, cols);
            let full = Window::full(rows, cols);
            let label = format!("{rows}×{cols} h {cell} cap {cap} ‰{per_mille}");
            let (got, want) = (
                capped_distances(&land, full, radius, limit, cap),
                windowed_reference(&land, full, radius, cap),
            );
            assert_eq!(bits(&got), bits(&want), "{label}");
            for _ in 0..5 {
                let (r0, c0) = (below(rng, rows), below(rng, cols));
                let win = Window {
                    r0,
                    r1: r0 + 1 + below(rng, rows - r0),
                    c0,
                    c1: c0 + 1 + below(rng, cols - c0),
                };
                let (got, want) = (
                    capped_distances(&land, win, radius, limit, cap),
                    windowed_reference(&land, win, radius, cap),
                );
                assert_eq!(bits(&got), bits(&want), "{label} {win:?}");
            }
        }
    }

    /// Both stores read back the transform's f32 distances bit for bit
    /// (through `new` and `update`), and a planner's cap takes the two-byte
    /// one.
    #[test]
    fn the_two_byte_squares_read_back_the_distances() {
        let rng = &mut seeded(7);
        for &(cell, cap, squares) in &[
            (1.0, 12.0, true),
            (1.0 / 7.0, 12.285714285714286, true),
            (0.05, 12.1, true),
            (0.04, 12.08, false),
            (1.0, 1e9, false),
        ] {
            let mut land = random_land(300, 260, cell, 1, rng);
            let mut d = NearLand::new(&land, cap);
            assert_eq!(
                matches!(d.dist, Store::Squares { .. }),
                squares,
                "{cell} {cap}"
            );
            let (rows, cols) = (land.rows(), land.cols());
            let radius = radius_cells(cap, cell, rows, cols);
            let want =
                capped_distances(&land, Window::full(rows, cols), radius, rows.max(cols), cap);
            assert_eq!(bits(d.grid().data()), bits(&want), "{cell} {cap}");
            land.set(150, 130, true);
            d.update(&land, &[(150, 130)]);
            let fresh =
                capped_distances(&land, Window::full(rows, cols), radius, rows.max(cols), cap);
            assert_eq!(bits(d.grid().data()), bits(&fresh), "{cell} {cap} updated");
            assert_eq!(d, NearLand::new(&land, cap));
        }
    }

    fn bits(v: &[f32]) -> Vec<u32> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn a_packed_mask_gives_the_very_distances_of_its_grid() {
        let rng = &mut seeded(11);
        for &(cell, cap, per_mille) in &[(1.0, 6.0, 20), (0.5, 3.3, 5), (2.0, 300.0, 50)] {
            let land = random_land(70, 131, cell, per_mille, rng);
            let packed = crate::grid::LandMask::from_grid(&land);
            let (mut a, mut b) = (NearLand::new(&land, cap), NearLand::new(&packed, cap));
            assert_eq!(a, b, "cell {cell} cap {cap}");
            let mut edited = land.clone();
            let changed = [(3usize, 4usize), (40, 100), (69, 130)];
            for &(r, c) in &changed {
                edited.set(r, c, !*edited.get(r, c));
            }
            a.update(&edited, &changed);
            b.update(&crate::grid::LandMask::from_grid(&edited), &changed);
            assert_eq!(a, b, "cell {cell} cap {cap}, updated");
        }
    }

    #[test]
    fn matches_brute_force_on_random_maps() {
        let rng = &mut seeded(7);
        for &(cell, cap, per_mille) in &[
            (1.0, 6.0, 20),
            (0.5, 3.3, 5),
            (2.0, 12.5, 50),
            (1.0, 0.0, 100),
        ] {
            let land = random_land(37, 29, cell, per_mille, rng);
            let got = NearLand::new(&land, cap);
            let want = brute_force(&land, cap);
            // Both take sqrt of the same integer-valued f64 (the brute force's
            // center differences are exact multiples of h), so the only gap is
            // the order of the multiply by h: ≤ 1 f32 ulp of ≤ 12.5 m ≈ 1e-6 m.
            let worst = got
                .grid()
                .data()
                .iter()
                .zip(want.data())
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            assert!(worst <= 2e-6, "cell {cell} cap {cap}: {worst}");
            assert!(got
                .grid()
                .data()
                .iter()
                .all(|&d| (0.0..=cap as f32).contains(&d)));
        }
    }

    #[test]
    fn single_land_cell_gives_exact_distances() {
        let (n, h, cap) = (41usize, 0.75, 12.0);
        let mut land = Grid::new(n, n, h, false);
        land.set(20, 20, true);
        let d = NearLand::new(&land, cap);
        for r in 0..n {
            for c in 0..n {
                let (di, dj) = (r as f64 - 20.0, c as f64 - 20.0);
                let exact = ((di * di + dj * dj).sqrt() * h).min(cap);
                // Same integer d², so this is the f32 rounding of the exact value.
                assert_eq!(d.distance(r, c), exact as f32, "({r}, {c})");
            }
        }
        // Exactly at the cap (16 cells · .75 = 12 m) and just beyond.
        assert_eq!(d.distance(20, 36), 12.0);
        assert_eq!(d.distance(21, 36), 12.0);
        assert_eq!(d.cap(), cap);
    }

    #[test]
    fn no_land_is_all_cap_and_empty_grid_is_fine() {
        let d = NearLand::new(&Grid::new(10, 7, 1.0, false), 4.5);
        assert!(d.grid().data().iter().all(|&x| x == 4.5));
        let e = NearLand::new(&Grid::new(0, 5, 1.0, false), 4.5);
        assert!(e.grid().is_empty());
        assert_eq!(NearLand::new(&Grid::new(3, 3, 1.0, true), -1.0).cap(), 0.0);
    }

    #[test]
    fn update_after_random_edits_equals_recompute() {
        let rng = &mut seeded(99);
        for &(cell, cap) in &[(1.0, 10.0), (0.5, 4.2), (1.5, 15.0)] {
            let mut land = random_land(120, 90, cell, 15, rng);
            let mut field = NearLand::new(&land, cap);
            for round in 0..60 {
                // A small cluster of edits (as one scan produces), sometimes two far apart.
                let mut changed = Vec::new();
                let clusters = 1 + below(rng, 2);
                for _ in 0..clusters {
                    let (r0, c0) = (below(rng, 120), below(rng, 90));
                    for _ in 0..below(rng, 12) {
                        let r = (r0 + below(rng, 8)).min(119);
                        let c = (c0 + below(rng, 8)).min(89);
                        let v = !*land.get(r, c);
                        land.set(r, c, v);
                        changed.push((r, c));
                    }
                }
                field.update(&land, &changed);
                assert_eq!(
                    field,
                    NearLand::new(&land, cap),
                    "cell {cell} round {round}"
                );
            }
        }
    }
}
