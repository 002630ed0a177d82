//! Seeded random rivers with prior-map errors, for batch runs.
//!
//! A river is a *sine-generated curve* (Langbein & Leopold, 1966), the
//! classic model of meanders: the centerline's direction θ (radians from east
//! toward north) follows `θ(s) = θ_m · a(s) · sin(φ(s))` along the arc length
//! s, where `θ_m` is the largest deflection from the valley axis (east),
//! `a(s) ∈ [0.75, 1]` varies it from meander to meander and φ advances by
//! 2π per meander wavelength (jittered ±15 %). Small `θ_m` gives gentle
//! bends, `θ_m` near 100° loops with narrow necks. The width varies smoothly
//! between the spec's bounds.
//!
//! On this river the generator places the prior-map errors of the paper:
//!
//! - **cutoffs** (missing shore): a chute across the neck of a bend, water in
//!   the flood-season picture, land in truth — the base of a peninsula;
//! - **flooded bars** (missing shore): point bars on the inner bank of
//!   bends, under water in the picture, dry now;
//! - **phantom shore**: land in the picture that is water now — an outer
//!   bank that has since eroded, or a sand bar that was dry when the picture
//!   was taken and is submerged now;
//! - **unseen obstacles**: small islands, rocks or snags in no picture;
//! - **islands** seen in both (not errors; they split the channel).
//!
//! Every feature leaves a passage of at least `min_passage` meters, features
//! do not overlap along the channel, and none comes within `keep_clear` of
//! the start or the goal, so by construction the truth is navigable; the
//! rare exception (two reaches of a loop touching, say) is what
//! [`GeneratedRiver::navigable`] reports.

use std::f64::consts::{PI, TAU};

use image::{GrayImage, RgbImage};

use super::layout::{render, Layer, Layout, Look, Shape, Stroke, Vertex, BANK_WOBBLE, RIM_WOBBLE};
use crate::grid::Grid;
use crate::map::near_land::NearLand;
use crate::rng::{below, range, seeded, unit, Rng};

/// Uniform integer in `lo..=hi`.
fn int(rng: &mut Rng, lo: usize, hi: usize) -> usize {
    lo + below(rng, hi - lo + 1)
}

/// Everything that decides a random river. [`RiverSpec::random`] draws it
/// from a seed; any field may be changed before [`random_river`].
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RiverSpec {
    /// Seed of the centerline, the features and the textures.
    pub seed: u64,
    /// Map size, cells north.
    pub rows: usize,
    /// Map size, cells east.
    pub cols: usize,
    /// Meters per cell.
    pub cell_size: f64,
    /// Bank-to-bank width of the channel, [min, max] meters.
    pub width: [f64; 2],
    /// Largest deflection of the centerline from east, degrees (meander
    /// amplitude; the north excursion is ≈ 0.2–0.39 × wavelength for
    /// 40°–100°, see [`RiverSpec::meander_amplitude`]). Reduced by the
    /// generator if the river would not fit in `rows`.
    pub meander_angle_deg: f64,
    /// Arc length of one meander (two bends), meters.
    pub meander_wavelength: f64,
    /// Flooded chutes across bend necks (missing shore).
    pub cutoffs: usize,
    /// Flooded point bars (missing shore).
    pub flooded_bars: usize,
    /// Length range of a flooded bar along the bank, meters.
    pub bar_length: [f64; 2],
    /// Eroded banks and submerged bars the picture shows as land.
    pub phantom_shore: usize,
    /// Length range of a phantom, meters.
    pub phantom_length: [f64; 2],
    /// Small islands absent from the picture.
    pub unseen_obstacles: usize,
    /// Radius range of an unseen obstacle, meters.
    pub obstacle_radius: [f64; 2],
    /// Islands in both the picture and the truth.
    pub islands: usize,
    /// Start and goal lie on the centerline where it is this far (east,
    /// meters) from the west and east edges.
    pub end_margin: f64,
    /// No feature comes within this distance of the start or the goal, m.
    pub keep_clear: f64,
    /// Every feature leaves a water passage at least this wide, m.
    pub min_passage: f64,
}

/// Land kept along the north and south edges, beyond the banks, meters.
const EDGE_MARGIN: f64 = 45.0;
/// Centerline sampling step, meters.
const DS: f64 = 2.0;
/// Largest centerline deflection the generator draws, radians (loops beyond
/// this touch themselves).
const MAX_ANGLE: f64 = 105.0 * PI / 180.0;

impl RiverSpec {
    /// Draws a spec from `seed`: width 60–130 m, 900–1600 m long, meanders
    /// from gentle (45°) to looping (100°) with a tightest bend radius of
    /// 1.4–2.2 channel widths, up to two cutoffs, 1–3 flooded bars, 1–3
    /// phantoms, 2–5 unseen obstacles, 0–2 islands; `rows` (400–700) is what
    /// the river needs.
    pub fn random(seed: u64) -> RiverSpec {
        let rng = &mut seeded(seed ^ 0x0005_EED0_FA11_5EED);
        let w = range(rng, 65.0, 105.0);
        let width = [(0.85 * w).max(60.0), 1.2 * w];
        let angle = range(rng, 45.0, 100.0);
        // Tightest bend radius 1.3–2.2 widths: λ = 2π θ_m R. Shorter if the
        // meanders would not fit in 700 rows (but no tighter than 1.2 widths).
        let th = angle.to_radians();
        let drawn = TAU * th * range(rng, 1.3, 2.2) * w;
        let room = 700.0 - 2.0 * EDGE_MARGIN - width[1];
        let wavelength = drawn
            .min(room / (1.15 * excursion_per_wavelength(th)))
            .max(TAU * th * 1.2 * w);
        let cols = int(rng, 900, 1600);
        let cutoffs = match unit(rng) {
            x if x < 0.25 => 0,
            x if x < 0.8 => 1,
            _ => 2,
        };
        let mut spec = RiverSpec {
            seed,
            rows: 700,
            cols,
            cell_size: 1.0,
            width,
            meander_angle_deg: angle,
            meander_wavelength: wavelength,
            cutoffs,
            flooded_bars: int(rng, 1, 3),
            bar_length: [80.0, 220.0],
            phantom_shore: int(rng, 1, 3),
            phantom_length: [60.0, 160.0],
            unseen_obstacles: int(rng, 2, 5),
            obstacle_radius: [3.0, 9.0],
            islands: int(rng, 0, 2),
            end_margin: 60.0,
            keep_clear: 80.0,
            min_passage: 50.0,
        };
        let (angle, needed) = spec.fitted_angle();
        spec.meander_angle_deg = angle.to_degrees();
        spec.rows = ((needed / spec.cell_size).ceil() as usize).clamp(400, 700);
        spec
    }

    /// Half the north excursion of the centerline (peak to peak / 2), meters.
    pub fn meander_amplitude(&self) -> f64 {
        let cl = Centerline::new(self, self.fitted_angle().0);
        let (lo, hi) = cl.north_range(false);
        (hi - lo) / 2.0
    }

    /// The largest deflection (≤ the spec's) for which the river fits in
    /// `rows`, and the north extent it then needs, meters.
    fn fitted_angle(&self) -> (f64, f64) {
        let room = self.rows as f64 * self.cell_size;
        let mut angle = self.meander_angle_deg.to_radians().clamp(0.0, MAX_ANGLE);
        loop {
            let (lo, hi) = Centerline::new(self, angle).north_range(true);
            let needed = hi - lo + 2.0 * EDGE_MARGIN;
            if needed <= room || angle < 0.05 {
                return (angle, needed);
            }
            angle *= 0.95;
        }
    }
}

/// Peak-to-peak north excursion of a sine-generated curve per wavelength,
/// for a deflection of `th` radians (numerically integrated, 0°–110°).
fn excursion_per_wavelength(th: f64) -> f64 {
    const TABLE: [(f64, f64); 7] = [
        (0.0, 0.0),
        (40.0, 0.210),
        (60.0, 0.294),
        (80.0, 0.355),
        (90.0, 0.376),
        (100.0, 0.389),
        (110.0, 0.395),
    ];
    let d = th.to_degrees().clamp(0.0, 110.0);
    let k = TABLE
        .iter()
        .rposition(|&(a, _)| a <= d)
        .unwrap_or(0)
        .min(TABLE.len() - 2);
    let ((a0, c0), (a1, c1)) = (TABLE[k], TABLE[k + 1]);
    c0 + (c1 - c0) * (d - a0) / (a1 - a0)
}

/// Kinds of placed features.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FeatureKind {
    /// A chute across a bend's neck: water in the picture, land in truth.
    Cutoff,
    /// A point bar: water in the picture, land in truth.
    FloodedBar,
    /// An eroded bank: land in the picture, water in truth.
    PhantomBank,
    /// A once-dry bar: land in the picture, water in truth.
    PhantomBar,
    /// A small island in no picture.
    UnseenObstacle,
    /// An island in both.
    Island,
}

/// One placed feature.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Feature {
    /// What it is.
    pub kind: FeatureKind,
    /// Its middle (north, east), meters.
    pub at: [f64; 2],
    /// Length along the channel (radius for obstacles), meters.
    pub size: f64,
    /// Arc length of its middle along the centerline from the start, meters.
    pub s: f64,
}

/// A random river.
#[derive(Clone, Debug)]
pub struct GeneratedRiver {
    /// Satellite-like picture, north up.
    pub imagery: RgbImage,
    /// True land mask, 255 = land, north up.
    pub truth: GrayImage,
    /// Meters per pixel.
    pub cell_size: f64,
    /// Start (north, east), meters, on the centerline.
    pub start: [f64; 2],
    /// Heading along the channel at the start, degrees from north toward east.
    pub start_heading_deg: f64,
    /// Goal (north, east), meters, on the centerline.
    pub goal: [f64; 2],
    /// Centerline length from start to goal, meters.
    pub channel_length: f64,
    /// What was placed (some of the spec's counts may not fit).
    pub features: Vec<Feature>,
    /// The spec (with the deflection actually used).
    pub spec: RiverSpec,
}

#[derive(Clone, Copy, Debug)]
struct Pt {
    n: f64,
    e: f64,
    theta: f64,
    h: f64,
    kappa: f64,
}

impl Pt {
    /// Unit normal to the left of the direction of flow, (north, east).
    fn left(&self) -> (f64, f64) {
        (self.theta.cos(), -self.theta.sin())
    }
}

/// The centerline sampled every [`DS`] meters from beyond the west edge to
/// beyond the east edge.
struct Centerline {
    pts: Vec<Pt>,
}

/// Smoothstep interpolation of `v` at fractional index `x` (clamped).
fn smooth1(v: &[f64], x: f64) -> f64 {
    let x = x.clamp(0.0, (v.len() - 1) as f64);
    let i = (x as usize).min(v.len().saturating_sub(2));
    let f = (x - i as f64).clamp(0.0, 1.0);
    let s = f * f * (3.0 - 2.0 * f);
    v[i] + (v[(i + 1).min(v.len() - 1)] - v[i]) * s
}

impl Centerline {
    fn new(spec: &RiverSpec, angle: f64) -> Self {
        let rng = &mut seeded(spec.seed ^ 0x243F_6A88_85A3_08D3);
        let east = spec.cols as f64 * spec.cell_size;
        let lambda = spec.meander_wavelength.max(50.0);
        let cap = 12.0 * (east + 400.0);
        let meanders = (cap / (0.85 * lambda)) as usize + 3;
        let phase0 = unit(rng) * TAU;
        let amp: Vec<f64> = (0..meanders).map(|_| range(rng, 0.75, 1.0)).collect();
        let stretch: Vec<f64> = (0..meanders).map(|_| range(rng, 0.9, 1.15)).collect();
        let widths: Vec<f64> = (0..(cap / 250.0) as usize + 3)
            .map(|_| range(rng, spec.width[0], spec.width[1].max(spec.width[0])))
            .collect();
        let (mut n, mut e, mut s, mut phase) = (0.0f64, -120.0f64, 0.0f64, phase0);
        let mut pts = Vec::new();
        while e < east + 120.0 && s < cap {
            let m = (phase - phase0) / TAU;
            let theta = angle * smooth1(&amp, m) * phase.sin();
            let h = smooth1(&widths, s / 250.0) / 2.0;
            pts.push(Pt {
                n,
                e,
                theta,
                h,
                kappa: 0.0,
            });
            phase += TAU / (lambda * smooth1(&stretch, m)) * DS;
            n += theta.sin() * DS;
            e += theta.cos() * DS;
            s += DS;
        }
        for k in 0..pts.len() {
            let (a, b) = (k.saturating_sub(1), (k + 1).min(pts.len() - 1));
            pts[k].kappa = (pts[b].theta - pts[a].theta) / (DS * (b - a).max(1) as f64);
        }
        Self { pts }
    }

    /// North range of the centerline (with the banks when `banks`).
    fn north_range(&self, banks: bool) -> (f64, f64) {
        self.pts.iter().fold((f64::MAX, f64::MIN), |(lo, hi), p| {
            let h = if banks { p.h } else { 0.0 };
            (lo.min(p.n - h), hi.max(p.n + h))
        })
    }

    fn at(&self, s: f64) -> Pt {
        self.pts[((s / DS).round().max(0.0) as usize).min(self.pts.len() - 1)]
    }

    /// Arc length of the first point at or east of `e`.
    fn s_at_east(&self, e: f64) -> f64 {
        let k = self
            .pts
            .iter()
            .position(|p| p.e >= e)
            .unwrap_or(self.pts.len() - 1);
        k as f64 * DS
    }

    /// Smallest half-width over [s0, s1].
    fn min_half(&self, s0: f64, s1: f64) -> f64 {
        let (a, b) = (self.index(s0), self.index(s1));
        self.pts[a..=b].iter().map(|p| p.h).fold(f64::MAX, f64::min)
    }

    fn index(&self, s: f64) -> usize {
        ((s / DS).round().max(0.0) as usize).min(self.pts.len() - 1)
    }

    /// A lens along the channel over [s − len/2, s + len/2]: vertices at
    /// lateral offset `offset(pt)` (to the left), half-width `half ·
    /// profile(t)` for t from −1 to 1.
    fn lens(
        &self,
        s: f64,
        len: f64,
        offset: impl Fn(&Pt) -> f64,
        half: impl Fn(f64) -> f64,
    ) -> Vec<Vertex> {
        let steps = (len / 5.0).ceil().max(2.0) as usize;
        (0..=steps)
            .map(|k| {
                let t = k as f64 / steps as f64 * 2.0 - 1.0;
                let p = self.at(s + t * len / 2.0);
                let (ln, le) = p.left();
                let o = offset(&p);
                (p.n + o * ln, p.e + o * le, half(t).max(0.5))
            })
            .collect()
    }
}

/// Arc-length intervals already used by features.
struct Occupied(Vec<(f64, f64)>);

impl Occupied {
    fn free(&self, a: f64, b: f64) -> bool {
        self.0.iter().all(|&(x, y)| b < x || a > y)
    }
}

fn dist(a: (f64, f64), b: (f64, f64)) -> f64 {
    ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt()
}

/// Generates the river the spec describes.
pub fn random_river(spec: &RiverSpec) -> GeneratedRiver {
    let (angle, _) = spec.fitted_angle();
    let mut spec = spec.clone();
    spec.meander_angle_deg = angle.to_degrees();
    let mut cl = Centerline::new(&spec, angle);
    let (lo, hi) = cl.north_range(true);
    let shift = spec.rows as f64 * spec.cell_size / 2.0 - (lo + hi) / 2.0;
    for p in &mut cl.pts {
        p.n += shift;
    }
    let east = spec.cols as f64 * spec.cell_size;
    let s_start = cl.s_at_east(spec.end_margin);
    let s_goal = cl.s_at_east(east - spec.end_margin).max(s_start + DS);
    let (ps, pg) = (cl.at(s_start), cl.at(s_goal));
    let (start, goal) = ((ps.n, ps.e), (pg.n, pg.e));

    let river: Vec<Vertex> = cl.pts.iter().step_by(5).map(|p| (p.n, p.e, p.h)).collect();
    let mut strokes = vec![Stroke::water(Shape::Channel(river), Layer::Both)];
    let mut features = Vec::new();
    let rng = &mut seeded(spec.seed ^ 0x1319_8A2E_0370_7344);
    let mut occ = Occupied(vec![
        (f64::MIN, s_start + spec.keep_clear),
        (s_goal - spec.keep_clear, f64::MAX),
    ]);
    let clear_of_ends = |p: (f64, f64), r: f64| {
        dist(p, start) >= spec.keep_clear + r && dist(p, goal) >= spec.keep_clear + r
    };
    let (s_lo, s_hi) = (s_start + spec.keep_clear, s_goal - spec.keep_clear);
    let kappa_max = cl.pts[cl.index(s_lo)..=cl.index(s_hi.max(s_lo))]
        .iter()
        .map(|p| p.kappa.abs())
        .fold(0.0, f64::max);

    // Cutoffs: for each bend apex (a local curvature peak), the shortest
    // chord across its neck that crosses only land, ≥ 30 m of it.
    let mut chutes: Vec<(usize, usize, f64)> = Vec::new();
    let coarse: Vec<Pt> = cl.pts.iter().step_by(5).copied().collect();
    let (k_lo, k_hi) = (cl.index(s_lo), cl.index(s_hi.max(s_lo)));
    for a in k_lo.max(1)..k_hi {
        let (p, q, r) = (cl.pts[a - 1].kappa, cl.pts[a].kappa, cl.pts[a + 1].kappa);
        if !(q.abs() >= p.abs() && q.abs() > r.abs() && q.abs() > 0.3 * kappa_max) {
            continue;
        }
        for d in (30..400).step_by(5) {
            let (i, j) = (a.saturating_sub(d), a + d);
            if i < k_lo || j > k_hi {
                break;
            }
            let (pi, pj) = (cl.pts[i], cl.pts[j]);
            let chord = dist((pi.n, pi.e), (pj.n, pj.e));
            let land = chord - pi.h - pj.h;
            let arc = (j - i) as f64 * DS;
            if land < 30.0 {
                continue;
            }
            if land > 400.0 {
                break;
            }
            if arc < 1.4 * chord {
                continue;
            }
            // Only the centerline near the chord can reach it.
            let pad = spec.width[1] + 20.0;
            let near: Vec<&Pt> = coarse
                .iter()
                .filter(|c| {
                    c.n > pi.n.min(pj.n) - pad
                        && c.n < pi.n.max(pj.n) + pad
                        && c.e > pi.e.min(pj.e) - pad
                        && c.e < pi.e.max(pj.e) + pad
                })
                .collect();
            // Along the chord: water of the first reach, then only land
            // (≥ 10 m from any bank, ≥ 30 m of it), then water of the last.
            let steps = (chord / 5.0).ceil() as usize;
            let margin: Vec<f64> = (0..=steps)
                .map(|k| {
                    let t = k as f64 / steps as f64;
                    let x = (pi.n + t * (pj.n - pi.n), pi.e + t * (pj.e - pi.e));
                    near.iter()
                        .map(|c| dist(x, (c.n, c.e)) - c.h)
                        .fold(f64::MAX, f64::min)
                })
                .collect();
            let step = chord / steps as f64;
            let on_land = match (
                margin.iter().position(|&m| m >= 10.0),
                margin.iter().rposition(|&m| m >= 10.0),
            ) {
                (Some(a), Some(b)) => {
                    margin[a..=b].iter().all(|&m| m >= 10.0)
                        && (b - a) as f64 * step >= 30.0
                        && a as f64 * step <= 3.0 * pi.h
                        && (steps - b) as f64 * step <= 3.0 * pj.h
                }
                _ => false,
            };
            if on_land {
                chutes.push((i, j, chord));
                break;
            }
        }
    }
    for _ in 0..spec.cutoffs {
        let free: Vec<_> = chutes
            .iter()
            .filter(|&&(i, j, _)| {
                let (si, sj) = (i as f64 * DS, j as f64 * DS);
                occ.free(si - 60.0, si + 60.0) && occ.free(sj - 60.0, sj + 60.0)
            })
            .copied()
            .collect();
        if free.is_empty() {
            break;
        }
        let (i, j, chord) = free[int(rng, 0, free.len() - 1)];
        let (pi, pj) = (cl.pts[i], cl.pts[j]);
        let half = 0.85 * pi.h.min(pj.h);
        let line = vec![(pi.n, pi.e, half), (pj.n, pj.e, half)];
        strokes.push(Stroke::water(Shape::Channel(line), Layer::Image));
        let (si, sj) = (i as f64 * DS, j as f64 * DS);
        occ.0.push((si - 60.0, si + 60.0));
        occ.0.push((sj - 60.0, sj + 60.0));
        features.push(Feature {
            kind: FeatureKind::Cutoff,
            at: [(pi.n + pj.n) / 2.0, (pi.e + pj.e) / 2.0],
            size: chord,
            s: (si + sj) / 2.0 - s_start,
        });
    }

    // Everything else: a lens or a disc at a random place along the channel.
    let mut jobs: Vec<FeatureKind> = Vec::new();
    jobs.extend(std::iter::repeat_n(FeatureKind::Island, spec.islands));
    jobs.extend(std::iter::repeat_n(
        FeatureKind::FloodedBar,
        spec.flooded_bars,
    ));
    jobs.extend(std::iter::repeat_n(
        FeatureKind::PhantomBank,
        spec.phantom_shore,
    ));
    jobs.extend(std::iter::repeat_n(
        FeatureKind::UnseenObstacle,
        spec.unseen_obstacles,
    ));
    let pass = spec.min_passage;
    for kind in jobs {
        for _attempt in 0..40 {
            if s_hi <= s_lo {
                break;
            }
            let s = range(rng, s_lo, s_hi);
            let p = cl.at(s);
            let sign = |x: f64| if x >= 0.0 { 1.0 } else { -1.0 };
            match kind {
                FeatureKind::FloodedBar | FeatureKind::PhantomBank | FeatureKind::PhantomBar => {
                    let l = if kind == FeatureKind::FloodedBar {
                        spec.bar_length
                    } else {
                        spec.phantom_length
                    };
                    let mut len = range(rng, l[0], l[1]);
                    let reach_frac = range(rng, 0.3, 0.5);
                    if !occ.free(s - len / 2.0 - 40.0, s + len / 2.0 + 40.0) {
                        continue;
                    }
                    // Flooded bars grow on the inner bank of bends.
                    if kind == FeatureKind::FloodedBar
                        && kappa_max > 1e-4
                        && p.kappa.abs() < range(rng, 0.2, 0.8) * kappa_max
                    {
                        continue;
                    }
                    let h = cl.min_half(s - len / 2.0, s + len / 2.0);
                    let reach = (reach_frac * 2.0 * h).min(2.0 * h - pass);
                    // Long and flat, like real bars: at least 4× longer than it reaches.
                    len = len.max(4.0 * reach);
                    let h = cl.min_half(s - len / 2.0, s + len / 2.0);
                    let reach = reach.min(2.0 * h - pass);
                    if reach < 15.0 || !occ.free(s - len / 2.0 - 40.0, s + len / 2.0 + 40.0) {
                        continue;
                    }
                    // A phantom is an eroded (outer) bank or a once-dry mid-channel bar.
                    let (kind, side) = match kind {
                        FeatureKind::FloodedBar => (kind, sign(p.kappa)),
                        _ if unit(rng) < 0.5 => (FeatureKind::PhantomBank, -sign(p.kappa)),
                        _ => (FeatureKind::PhantomBar, sign(unit(rng) - 0.5)),
                    };
                    let (line, layer, water, look) = match kind {
                        FeatureKind::PhantomBar => {
                            // Off the middle: the wider side stays `pass` wide
                            // (reach ≤ 2h − pass makes the range non-empty).
                            let half = reach / 2.0;
                            let lo = (pass + half - h).max(0.0);
                            let off = side * range(rng, lo, (h - half - 3.0).max(lo));
                            (
                                cl.lens(s, len, |_| off, |t| half * (1.0 - t * t)),
                                Layer::Image,
                                false,
                                Look::Sand,
                            )
                        }
                        _ => (
                            cl.lens(s, len, |q| side * q.h, |t| reach * (1.0 - t * t)),
                            if kind == FeatureKind::FloodedBar {
                                Layer::Truth
                            } else {
                                Layer::Image
                            },
                            false,
                            if kind == FeatureKind::FloodedBar {
                                Look::Sand
                            } else {
                                Look::Canopy
                            },
                        ),
                    };
                    let mid = line[line.len() / 2];
                    if !clear_of_ends((mid.0, mid.1), len / 2.0) {
                        continue;
                    }
                    let stroke = Stroke {
                        shape: Shape::Channel(line),
                        layer,
                        water,
                        look,
                    };
                    strokes.push(stroke);
                    occ.0.push((s - len / 2.0 - 40.0, s + len / 2.0 + 40.0));
                    features.push(Feature {
                        kind,
                        at: [mid.0, mid.1],
                        size: len,
                        s: s - s_start,
                    });
                    break;
                }
                FeatureKind::Island => {
                    // The channel widens around the island so that each arm
                    // is `pass` + 8 m wide, over the island and a taper.
                    let len = range(rng, 100.0, 250.0);
                    let half = range(rng, 10.0, 35.0);
                    let arm = half + pass + 8.0;
                    let (taper, total) = (80.0, len + 160.0);
                    let span = (s - total / 2.0 - 40.0, s + total / 2.0 + 40.0);
                    if !occ.free(span.0, span.1) {
                        continue;
                    }
                    let wide = cl.lens(
                        s,
                        total,
                        |_| 0.0,
                        |t| {
                            let x = (t.abs() * total / 2.0 - len / 2.0) / taper;
                            let bump = if x <= 0.0 {
                                1.0
                            } else {
                                0.5 + 0.5 * (PI * x.min(1.0)).cos()
                            };
                            arm * bump
                        },
                    );
                    let north = spec.rows as f64 * spec.cell_size;
                    if wide
                        .iter()
                        .any(|&(n, _, w)| n - w < 20.0 || n + w > north - 20.0)
                    {
                        continue;
                    }
                    let line = cl.lens(s, len, |_| 0.0, |t| half * (1.0 - t * t).sqrt());
                    let mid = line[line.len() / 2];
                    if !clear_of_ends((mid.0, mid.1), total / 2.0) {
                        continue;
                    }
                    strokes.push(Stroke::water(Shape::Channel(wide), Layer::Both));
                    strokes.push(Stroke::land(
                        Shape::Channel(line),
                        Layer::Both,
                        Look::Canopy,
                    ));
                    occ.0.push(span);
                    features.push(Feature {
                        kind,
                        at: [mid.0, mid.1],
                        size: len,
                        s: s - s_start,
                    });
                    break;
                }
                FeatureKind::UnseenObstacle => {
                    let r = range(rng, spec.obstacle_radius[0], spec.obstacle_radius[1]);
                    let h = cl.min_half(s - 3.0 * r, s + 3.0 * r);
                    // Lateral offset: the wider gap stays `pass` wide.
                    let off = range(rng, -1.0, 1.0) * (h - r - 8.0).max(0.0);
                    if h + off.abs() - r < pass || !occ.free(s - r - 40.0, s + r + 40.0) {
                        continue;
                    }
                    let (ln, le) = p.left();
                    let c = (p.n + off * ln, p.e + off * le);
                    if !clear_of_ends(c, r + 20.0) {
                        continue;
                    }
                    strokes.push(Stroke::land(
                        Shape::Ellipse {
                            n: c.0,
                            e: c.1,
                            along: r * range(rng, 1.0, 1.6),
                            across: r,
                            angle: p.theta,
                        },
                        Layer::Truth,
                        Look::Unseen,
                    ));
                    occ.0.push((s - r - 40.0, s + r + 40.0));
                    features.push(Feature {
                        kind,
                        at: [c.0, c.1],
                        size: r,
                        s: s - s_start,
                    });
                    break;
                }
                FeatureKind::Cutoff => unreachable!("cutoffs are placed above"),
            }
        }
    }
    features.sort_by(|a, b| a.s.total_cmp(&b.s));

    let pics = render(&Layout {
        rows: spec.rows,
        cols: spec.cols,
        cell: spec.cell_size,
        seed: spec.seed,
        bank_wobble: BANK_WOBBLE,
        rim_wobble: RIM_WOBBLE,
        strokes,
    });
    GeneratedRiver {
        imagery: pics.imagery,
        truth: pics.truth,
        cell_size: spec.cell_size,
        start: [start.0, start.1],
        start_heading_deg: 90.0 - ps.theta.to_degrees(),
        goal: [goal.0, goal.1],
        channel_length: s_goal - s_start,
        features,
        spec,
    }
}

impl GeneratedRiver {
    /// True when a path of water cells at least `clearance` meters from true
    /// land joins the start to the goal.
    pub fn navigable(&self, clearance: f64) -> bool {
        let truth = crate::map::mask_from_image(&self.truth, self.cell_size);
        connected(&truth, self.start, self.goal, clearance)
    }
}

/// True when water cells at least `clearance` meters from land join `a` to `b`.
pub fn connected(land: &Grid<bool>, a: [f64; 2], b: [f64; 2], clearance: f64) -> bool {
    let near = NearLand::new(land, clearance + 2.0 * land.cell());
    let ok = |r: usize, c: usize| near.distance(r, c) as f64 >= clearance;
    let cell = |p: [f64; 2]| land.cell_of(crate::grid::Pos::new(p[0], p[1]));
    let (Some(a), Some(b)) = (cell(a), cell(b)) else {
        return false;
    };
    if !ok(a.0, a.1) || !ok(b.0, b.1) {
        return false;
    }
    let mut seen = Grid::new(land.rows(), land.cols(), land.cell(), false);
    seen.set(a.0, a.1, true);
    let mut stack = vec![a];
    while let Some((r, c)) = stack.pop() {
        if (r, c) == b {
            return true;
        }
        for (nr, nc) in land.neighbours4(r, c) {
            if !*seen.get(nr, nc) && ok(nr, nc) {
                seen.set(nr, nc, true);
                stack.push((nr, nc));
            }
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::{unseen_land, Classifier};

    fn water_at(truth: &Grid<bool>, p: [f64; 2]) -> bool {
        let (r, c) = truth.cell_of(crate::grid::Pos::new(p[0], p[1])).unwrap();
        !*truth.get(r, c)
    }

    #[test]
    fn same_spec_same_pictures() {
        let spec = RiverSpec::random(7);
        assert_eq!(spec, RiverSpec::random(7));
        let (a, b) = (random_river(&spec), random_river(&spec));
        assert_eq!(a.imagery.as_raw(), b.imagery.as_raw());
        assert_eq!(a.truth.as_raw(), b.truth.as_raw());
        assert_eq!(a.features, b.features);
        assert_ne!(
            a.imagery.as_raw(),
            random_river(&RiverSpec::random(8)).imagery.as_raw()
        );
    }

    #[test]
    fn specs_are_in_range() {
        for seed in 0..200 {
            let s = RiverSpec::random(seed);
            assert!((400..=700).contains(&s.rows), "{seed}: {s:?}");
            assert!((900..=1600).contains(&s.cols), "{seed}: {s:?}");
            assert!(s.width[0] >= 60.0 && s.width[1] >= s.width[0], "{seed}");
            assert!(
                s.meander_angle_deg > 10.0 && s.meander_angle_deg <= 100.0,
                "{seed}"
            );
        }
    }

    #[test]
    fn start_and_goal_are_on_water_far_from_land_heading_along_the_channel() {
        for seed in 0..12 {
            let river = random_river(&RiverSpec::random(seed));
            let truth = crate::map::mask_from_image(&river.truth, river.cell_size);
            for p in [river.start, river.goal] {
                assert!(water_at(&truth, p), "seed {seed}: {p:?} on land");
                // ≥ 20 m from true land.
                let near = NearLand::new(&truth, 25.0);
                let (r, c) = truth.cell_of(crate::grid::Pos::new(p[0], p[1])).unwrap();
                assert!(near.distance(r, c) >= 20.0, "seed {seed}: {p:?} near land");
            }
            // 30 m ahead along the start heading is still water.
            let h = river.start_heading_deg.to_radians();
            let ahead = [
                river.start[0] + 30.0 * h.cos(),
                river.start[1] + 30.0 * h.sin(),
            ];
            assert!(water_at(&truth, ahead), "seed {seed}");
            assert!(river.goal[1] > river.start[1] + 500.0, "seed {seed}");
        }
    }

    #[test]
    fn prior_errors_are_real_differences_between_classified_prior_and_truth() {
        let mut missing_total = 0;
        for seed in 0..8 {
            let river = random_river(&RiverSpec::random(seed));
            let assets = crate::config::Assets::of_river(&river, &Classifier::default());
            // Missing shore: true land the prior calls water, ≥ 3 m from prior land.
            let missing = unseen_land(&assets.prior, &assets.truth, 3.0);
            let missing = missing.data().iter().filter(|&&v| v).count();
            // Phantom shore: prior land that is water in truth, ≥ 3 m from true land.
            let phantom = unseen_land(&assets.truth, &assets.prior, 3.0);
            let phantom = phantom.data().iter().filter(|&&v| v).count();
            let has = |k: FeatureKind| river.features.iter().any(|f| f.kind == k);
            let expect_missing = has(FeatureKind::Cutoff)
                || has(FeatureKind::FloodedBar)
                || has(FeatureKind::UnseenObstacle);
            let expect_phantom = has(FeatureKind::PhantomBank) || has(FeatureKind::PhantomBar);
            // 20 cells: below the smallest feature that adds land the prior
            // lacks (an unseen obstacle of radius 3 m covers at least
            // π·3² ≈ 28 cells; seed 6's only one, of radius 3.7 m, gives
            // 42), and above the noise: the 21 rivers of seeds 0–59 without
            // a phantom feature have 0 phantom cells.
            assert_eq!(
                missing > 20,
                expect_missing,
                "seed {seed}: {missing} missing cells"
            );
            assert_eq!(
                phantom > 50,
                expect_phantom,
                "seed {seed}: {phantom} phantom cells"
            );
            missing_total += missing;
            // Elsewhere the classifier agrees with the picture it was made from:
            // the river is where both say it is (≤ 2 % of cells differ).
            let differ = assets
                .prior
                .data()
                .iter()
                .zip(assets.truth.data())
                .filter(|(a, b)| a != b)
                .count();
            assert!(
                differ < assets.truth.len() / 50 + missing + phantom * 2,
                "seed {seed}"
            );
        }
        assert!(missing_total > 0);
    }

    #[test]
    fn generated_rivers_are_navigable_on_truth_and_on_the_prior() {
        for seed in 0..12 {
            let river = random_river(&RiverSpec::random(seed));
            assert!(river.navigable(15.0), "seed {seed}: truth blocked");
            let (scenario, assets) = crate::config::Scenario::of_river(&river).unwrap();
            assert!(
                connected(&assets.prior, river.start, river.goal, 15.0),
                "seed {seed}: prior blocked"
            );
            scenario.validate().unwrap();
        }
    }

    /// The planner on random rivers: `RHPLAN_SEEDS=a..b` (default 0..50)
    /// `cargo test --release --lib random_rivers_batch -- --ignored --nocapture`.
    /// Prints one line a seed and the tally.
    #[test]
    #[ignore]
    fn random_rivers_batch() {
        use crate::sim::{self, NoopObserver, Outcome, RunOptions};
        let range = std::env::var("RHPLAN_SEEDS").unwrap_or("0..50".into());
        let (a, b) = range.split_once("..").expect("RHPLAN_SEEDS=a..b");
        let (a, b): (u64, u64) = (a.parse().unwrap(), b.parse().unwrap());
        let (mut reached, mut blocked, mut other, mut collisions) = (0, 0, 0, 0);
        let mut steps = Vec::new();
        let t_all = std::time::Instant::now();
        for seed in a..b {
            let river = random_river(&RiverSpec::random(seed));
            let navigable = river.navigable(10.0);
            let (scenario, assets) = crate::config::Scenario::of_river(&river).unwrap();
            let mut sim = scenario.simulation(assets).unwrap();
            let opts = RunOptions {
                after_step: None,
                stop: None,
                max_steps: None,
                ..RunOptions::default()
            };
            let sum = sim::run(&mut sim, &mut NoopObserver, opts);
            collisions += sum.collisions;
            match (sum.result, navigable) {
                (Outcome::Reached, _) => {
                    reached += 1;
                    steps.push(sum.steps as f64);
                }
                (Outcome::Unreachable, false) => blocked += 1,
                _ => other += 1,
            }
            println!(
                "seed {seed}: {:?} navigable={navigable} steps {} updates {} failures {} \
                 collisions {} clearance {:.1} m, final dist {:.0} m, {:.1} s wall; route {:.0} m; {:?}",
                sum.result,
                sum.steps,
                sum.level_set_updates,
                sum.matching_failures,
                sum.collisions,
                sum.min_clearance_m,
                sum.final_distance_to_goal_m,
                sum.wall_time_s,
                river.channel_length,
                river.features.iter().map(|f| (f.kind, f.at.map(|x| x.round()))).collect::<Vec<_>>()
            );
        }
        let mean = steps.iter().sum::<f64>() / steps.len().max(1) as f64;
        println!(
            "seeds {range}: reached {reached}, unreachable-on-truth {blocked}, other (timeout/unreachable \
             on a navigable river) {other}, collisions {collisions}, mean steps (reached) {mean:.0}, \
             {:.0} s",
            t_all.elapsed().as_secs_f64()
        );
    }

    #[test]
    fn a_written_river_reloads_as_the_same_scenario_and_maps() {
        let river = random_river(&RiverSpec::random(3));
        let dir = std::env::temp_dir().join(format!("rhplan-random-{}", std::process::id()));
        let written = crate::config::Scenario::write_river(&river, &dir).unwrap();
        // Read back through the file, as `--scenario DIR/scenario.toml` does:
        // the pictures resolve next to it, whatever the working directory.
        let again = crate::config::Scenario::from_file(&dir.join("scenario.toml")).unwrap();
        let loaded = again.load_assets().unwrap();
        std::fs::remove_dir_all(&dir).ok();
        assert_eq!(again.map.imagery, "imagery.png");
        assert_eq!(again, written);
        let (generated, assets) = crate::config::Scenario::of_river(&river).unwrap();
        assert_eq!(loaded.prior, assets.prior);
        assert_eq!(loaded.truth, assets.truth);
        // The same seed as `--scenario random-3`, so the same track.
        assert_eq!(again.seed, 3);
        assert_eq!(
            crate::config::Scenario::random_river(3).unwrap().seed,
            again.seed
        );
        assert_eq!(generated.seed, 3);
    }

    /// Writes seeds' pictures to $RHPLAN_DUMP (default /tmp/rhplan-random)
    /// with the time each took: `cargo test --release --lib dump_random -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn dump_random_rivers() {
        let dir = std::env::var("RHPLAN_DUMP").unwrap_or("/tmp/rhplan-random".into());
        std::fs::create_dir_all(&dir).unwrap();
        let n: u64 = std::env::var("RHPLAN_SEEDS")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(10);
        for seed in 0..n {
            let spec = RiverSpec::random(seed);
            let mut ms = f64::MAX;
            for _ in 0..3 {
                let t0 = std::time::Instant::now();
                random_river(&spec);
                ms = ms.min(t0.elapsed().as_secs_f64() * 1e3);
            }
            let river = random_river(&spec);
            println!(
                "seed {seed}: {}x{} {:.0} ms, angle {:.0}°, λ {:.0} m, width {:.0}-{:.0}, route {:.0} m, {:?}",
                spec.rows,
                spec.cols,
                ms,
                river.spec.meander_angle_deg,
                spec.meander_wavelength,
                spec.width[0],
                spec.width[1],
                river.channel_length,
                river.features.iter().map(|f| f.kind).collect::<Vec<_>>()
            );
            river
                .imagery
                .save(format!("{dir}/{seed}-imagery.png"))
                .unwrap();
            river.truth.save(format!("{dir}/{seed}-truth.png")).unwrap();
        }
    }
}
