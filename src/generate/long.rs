//! The built-in `long-river` scenario's pictures: a meandering river 20.1 km
//! long (east) on 2 km (north), 40.2 M cells of 1 m, drawn in memory when
//! the scenario is loaded (nothing is committed but this code), by the same
//! renderer as the random rivers.
//!
//! The centerline is a sum of three sines of the east coordinate
//! ([`center_north`]); the channel is 92–180 m wide ([`half_width`]). The
//! start is 250 m from the west edge, the goal 250 m from the east edge,
//! about 22.3 km apart along the centerline ([`channel_length`]). The
//! picture is old, and along the whole river the truth has changed since
//! ([`prior_errors`], one about every 2 km):
//!
//! - **unmapped sandbars**: bars off the middle of the channel, on the
//!   inner side of bends, that the picture shows as (murky) water;
//! - **shore further out than mapped**: a bank that has grown into the
//!   channel over half a kilometre, on the inner side of a bend (where the
//!   shortest route runs), leaving about half of the width;
//! - **closed-off side channels**: a straight chute across the neck of a
//!   bend, open in both maps, a few hundred meters shorter than the main
//!   channel, so the level set on the prior routes the vessel into it; in
//!   truth a gravel plug closes it, which the picture does not show;
//! - **a narrow pass**: both banks pinch the channel to a 48 m pass;
//! - **unseen rocks**: small rocks in no picture;
//! - **phantom shore**: a point bar the picture shows as land that has
//!   washed away (the prior routes around land that is not there).
//!
//! Where they are ((north, east) of the middle, meters; s = distance from
//! the start along the centerline, km), in the order the vessel meets them:
//!
//! | s | error | at |
//! |---|---|---|
//! | 2.1 | unmapped bar, 180 m long, on the inner side of a bend | (654, 2112) |
//! | 4.5 | inner bank further out, over 500 m | (1348, 4275) |
//! | 6.4 | closed side channel, east 5330–6630, 241 m shorter than the river; plug at | (934, 5850) |
//! | 9.0 | narrow pass, 48 m, both banks over 150 m | (1335, 8200) |
//! | 10.6 | closed side channel, east 9030–10530, 269 m shorter; plug at | (974, 9630) |
//! | 13.0–13.2 | three unseen rocks, 6–9 m, two on the inner route | (1383, 11686), (1374, 11783), (1337, 11924) |
//! | 14.3 | phantom shore: a washed-away bar, over 400 m | (808, 12808) |
//! | 16.7 | closed side channel, east 14220–16020, 203 m shorter; plug at | (1040, 14940) |
//! | 19.7 | inner bank further out, over 500 m | (865, 17627) |
//! | 21.0 | unmapped bar, 300 m long, on the inner side | (1308, 18739) |
//!
//! The geometry is in meters, so [`long_river`] draws the same river at any
//! cell size: the built-in scenario uses 1 m; the tests use a coarse cell,
//! and `rhplan run --scenario long-river --set map.cell_size=4` runs a
//! sixteenth of the cells. Nothing is random: the same cell size gives the
//! same pictures, bit for bit.
//!
//! Memory: the renderer holds 8 bytes a cell while it paints (four one-byte
//! masks and an f32 distance field), then two u16 distances and the two
//! pictures (4 + 4 bytes a cell); no f64 per cell.

use std::f64::consts::TAU;

use image::{GrayImage, RgbImage};

use super::layout::{render, Layer, Layout, Look, Shape, Stroke, Vertex, BANK_WOBBLE, RIM_WOBBLE};

/// North extent of the map, meters.
pub const NORTH: f64 = 2000.0;
/// East extent of the map, meters.
pub const EAST: f64 = 20_100.0;
/// The start and the goal lie on the centerline this far from the west and
/// east edges, meters.
pub const END_MARGIN: f64 = 250.0;
/// Seed of the textures and the bank wobble.
const SEED: u64 = 0x10C6_41FE;
/// Spacing of the channel's centerline vertices, meters east.
const VERTEX_STEP: f64 = 10.0;

/// The centerline's north coordinate at east `e`, meters: three sines, the
/// longest 3.6 km (±380 m), then 1.3 km (±90 m) and 700 m (±15 m), so the
/// channel stays between north 400 and 1600 m.
pub fn center_north(e: f64) -> f64 {
    NORTH / 2.0
        + 380.0 * (TAU * e / 3600.0 + 0.4).sin()
        + 90.0 * (TAU * e / 1300.0 + 1.1).sin()
        + 15.0 * (TAU * e / 700.0 + 2.3).sin()
}

/// Half the channel's width at east `e`, meters (46–90).
pub fn half_width(e: f64) -> f64 {
    68.0 + 14.0 * (TAU * e / 2700.0 + 1.0).sin() + 8.0 * (TAU * e / 900.0 + 0.3).sin()
}

/// The centerline's direction at east `e`, radians from east toward north.
fn direction(e: f64) -> f64 {
    let d = 0.5;
    (center_north(e + d) - center_north(e - d)).atan2(2.0 * d)
}

/// The unit normal to the left of the flow (north, east) at east `e`.
fn left(e: f64) -> (f64, f64) {
    let t = direction(e);
    (t.cos(), -t.sin())
}

/// The side of the bend's inner bank at east `e`: +1 left (north), −1
/// right. The shortest route, and so the level set's global path, hugs it.
fn inner(e: f64) -> f64 {
    let d = 20.0;
    (center_north(e + d) - 2.0 * center_north(e) + center_north(e - d)).signum()
}

/// Centerline arc length between east `e0` and `e1`, meters (1 m steps).
pub fn arc_length(e0: f64, e1: f64) -> f64 {
    let steps = ((e1 - e0).abs().ceil() as usize).max(1);
    let de = (e1 - e0) / steps as f64;
    (0..steps)
        .map(|k| {
            let e = e0 + k as f64 * de;
            de.hypot(center_north(e + de) - center_north(e))
        })
        .sum()
}

/// Start (north, east), meters.
pub fn start() -> [f64; 2] {
    [center_north(END_MARGIN), END_MARGIN]
}

/// Goal (north, east), meters.
pub fn goal() -> [f64; 2] {
    [center_north(EAST - END_MARGIN), EAST - END_MARGIN]
}

/// Heading along the channel at the start, degrees from north toward east.
pub fn start_heading_deg() -> f64 {
    90.0 - direction(END_MARGIN).to_degrees()
}

/// Centerline length from the start to the goal, meters.
pub fn channel_length() -> f64 {
    arc_length(END_MARGIN, EAST - END_MARGIN)
}

/// The grid for cell size `cell`: (rows north, cols east).
pub fn dimensions(cell: f64) -> (usize, usize) {
    (
        (NORTH / cell).round().max(1.0) as usize,
        (EAST / cell).round().max(1.0) as usize,
    )
}

/// Kinds of prior-map errors on the long river.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ErrorKind {
    /// A bar in the channel: land in truth, murky water in the picture.
    UnmappedBar,
    /// A bank grown into the channel: land in truth, water in the picture.
    ShoreFurtherOut,
    /// A chute open in the picture, closed by a plug in truth.
    ClosedSideChannel,
    /// Both banks pinch the channel: land in truth, water in the picture.
    NarrowPass,
    /// Small rocks in no picture.
    UnseenRocks,
    /// Land in the picture, water in truth.
    PhantomShore,
}

/// One prior-map error, as placed.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct PriorError {
    /// What it is.
    pub kind: ErrorKind,
    /// Its middle (north, east), meters: for a closed side channel, the plug.
    pub at: [f64; 2],
    /// The box the prior and the truth differ in, `[north_min, north_max,
    /// east_min, east_max]`, meters.
    pub region: [f64; 4],
    /// Distance along the centerline from the start to its east position, m.
    pub s: f64,
    /// The main channel's extra length over the chute it bypasses, m (side
    /// channels only, else 0).
    pub shortcut: f64,
}

/// The long river's pictures and layout.
pub struct LongRiver {
    /// Satellite-like picture, north up.
    pub imagery: RgbImage,
    /// True land mask, 255 = land, north up.
    pub truth: GrayImage,
    /// Meters per pixel.
    pub cell_size: f64,
    /// The prior errors drawn.
    pub errors: Vec<PriorError>,
}

/// A lens along the channel between east `e0` and `e1`: vertices at lateral
/// offset `offset(e)` (to the left of the flow, meters) and half-width
/// `half(t)`, t from −1 to 1.
fn lens(e0: f64, e1: f64, offset: impl Fn(f64) -> f64, half: impl Fn(f64) -> f64) -> Vec<Vertex> {
    let steps = ((e1 - e0) / 5.0).ceil().max(2.0) as usize;
    (0..=steps)
        .map(|k| {
            let t = k as f64 / steps as f64;
            let e = e0 + t * (e1 - e0);
            let (ln, le) = left(e);
            let o = offset(e);
            (
                center_north(e) + o * ln,
                e + o * le,
                half(2.0 * t - 1.0).max(0.5),
            )
        })
        .collect()
}

/// The bounding box of a stroke's vertices and half-widths.
fn bounds(line: &[Vertex]) -> [f64; 4] {
    line.iter()
        .fold([f64::MAX, f64::MIN, f64::MAX, f64::MIN], |b, &(n, e, h)| {
            [
                b[0].min(n - h),
                b[1].max(n + h),
                b[2].min(e - h),
                b[3].max(e + h),
            ]
        })
}

/// A straight chute across the neck of the bend nearest east `target`: the
/// chord between the centerline at `e_c − d` and `e_c + d` that stays at
/// least `clear` meters (from bank to chute edge) inside the bend over its
/// middle and saves the most length. Returns (e0, e1, saved meters).
fn chute(target: f64, chute_half: f64, clear: f64) -> (f64, f64, f64) {
    let mut best = (target - 500.0, target + 500.0, f64::MIN);
    let mut ec = target - 900.0;
    while ec <= target + 900.0 {
        for d in (450..=900).step_by(50) {
            let (e0, e1) = (ec - d as f64, ec + d as f64);
            let (n0, n1) = (center_north(e0), center_north(e1));
            let chord_n = |e: f64| n0 + (n1 - n0) * (e - e0) / (e1 - e0);
            // The side of the bend the chute runs on, from its middle.
            let side = (center_north(ec) - chord_n(ec)).signum();
            let mut ok = true;
            let mut e = e0 + 10.0;
            while e < e1 - 10.0 && ok {
                let sep = side * (center_north(e) - chord_n(e));
                let inner = e > e0 + 250.0 && e < e1 - 250.0;
                ok = sep > 0.0 && (!inner || sep >= half_width(e) + chute_half + clear);
                e += 10.0;
            }
            let saved = arc_length(e0, e1) - (e1 - e0).hypot(n1 - n0);
            if ok && saved > best.2 {
                best = (e0, e1, saved);
            }
        }
        ec += 20.0;
    }
    best
}

/// The strokes painted so far and the prior errors they make.
struct Drawing {
    strokes: Vec<Stroke>,
    errors: Vec<PriorError>,
}

impl Drawing {
    /// Paints `stroke`, a prior error of `kind` at `at`.
    fn error(&mut self, stroke: Stroke, kind: ErrorKind, at: [f64; 2], shortcut: f64) {
        let region = match &stroke.shape {
            Shape::Channel(line) => bounds(line),
            &Shape::Ellipse {
                n,
                e,
                along,
                across,
                ..
            }
            | &Shape::Rect {
                n,
                e,
                along,
                across,
                ..
            } => {
                let r = 1.15 * along.max(across);
                [n - r, n + r, e - r, e + r]
            }
        };
        self.strokes.push(stroke);
        self.errors.push(PriorError {
            kind,
            at,
            region,
            s: arc_length(END_MARGIN, at[1]),
            shortcut,
        });
    }

    /// A side channel across the neck of the bend nearest east `target`,
    /// open in both maps, closed in truth by a plug 40% of the way along
    /// (the vessel sees it only once it is well inside).
    fn closed_side_channel(&mut self, target: f64) {
        let chute_half = 36.0;
        let (e0, e1, saved) = chute(target, chute_half, 60.0);
        let (n0, n1) = (center_north(e0), center_north(e1));
        let line = vec![(n0, e0, chute_half), (n1, e1, chute_half)];
        self.strokes
            .push(Stroke::water(Shape::Channel(line), Layer::Both));
        let (pn, pe) = (n0 + 0.4 * (n1 - n0), e0 + 0.4 * (e1 - e0));
        let plug = Shape::Rect {
            n: pn,
            e: pe,
            along: 25.0,
            across: chute_half + 12.0,
            angle: (n1 - n0).atan2(e1 - e0),
        };
        let stroke = Stroke::land(plug, Layer::Truth, Look::Sand);
        self.error(stroke, ErrorKind::ClosedSideChannel, [pn, pe], saved);
    }
}

/// The smallest half-width between east `e0` and `e1`.
fn min_half(e0: f64, e1: f64) -> f64 {
    let steps = ((e1 - e0) / 5.0).ceil().max(1.0) as usize;
    (0..=steps)
        .map(|k| half_width(e0 + (e1 - e0) * k as f64 / steps as f64))
        .fold(f64::MAX, f64::min)
}

/// The middle vertex of a lens, (north, east).
fn mid(line: &[Vertex]) -> [f64; 2] {
    let m = line[line.len() / 2];
    [m.0, m.1]
}

/// The strokes and the prior errors of the long river.
fn layout() -> (Vec<Stroke>, Vec<PriorError>) {
    let centerline: Vec<Vertex> = {
        let n = ((EAST + 200.0) / VERTEX_STEP).ceil() as usize;
        (0..=n)
            .map(|k| {
                let e = -100.0 + k as f64 * VERTEX_STEP;
                (center_north(e), e, half_width(e))
            })
            .collect()
    };
    let mut d = Drawing {
        strokes: vec![Stroke::water(Shape::Channel(centerline), Layer::Both)],
        errors: Vec::new(),
    };

    // An unmapped bar in mid-channel, `len` long, `half` wide at its middle,
    // `off` to the left of the centerline.
    let bar = |e: f64, len: f64, half: f64, off: f64| {
        lens(
            e - len / 2.0,
            e + len / 2.0,
            |_| off,
            move |t| half * (1.0 - t * t).sqrt(),
        )
    };
    // A bank (side +1 left, −1 right) grown `frac` of the width into the
    // channel over `len`, leaving at least `pass` meters.
    let bank = |e: f64, len: f64, side: f64, frac: f64, pass: f64, flat: bool| {
        let (e0, e1) = (e - len / 2.0, e + len / 2.0);
        let h = min_half(e0, e1);
        let reach = (frac * 2.0 * h).min(2.0 * h - pass);
        lens(
            e0,
            e1,
            move |x| side * half_width(x),
            move |t| {
                if flat {
                    reach * (1.0 - t.powi(4))
                } else {
                    reach * (1.0 - t * t)
                }
            },
        )
    };

    // 1. An unmapped bar, 1.9 km in, on the inner side of a bend: the
    // route on the prior runs into it and passes it on the outer side.
    let line = bar(
        2100.0,
        180.0,
        20.0,
        inner(2100.0) * (half_width(2100.0) - 32.0),
    );
    let at = mid(&line);
    let stroke = Stroke::land(Shape::Channel(line), Layer::Truth, Look::Sand);
    d.error(stroke, ErrorKind::UnmappedBar, at, 0.0);

    // 2. The inner bank of a bend further out than mapped over 500 m.
    let line = bank(4300.0, 500.0, inner(4300.0), 0.45, 60.0, false);
    let at = mid(&line);
    let stroke = Stroke::land(Shape::Channel(line), Layer::Truth, Look::Canopy);
    d.error(stroke, ErrorKind::ShoreFurtherOut, at, 0.0);

    // 3. A closed side channel.
    d.closed_side_channel(6300.0);

    // 4. A narrow pass: both banks pinch the channel to 48 m over 150 m.
    for side in [1.0, -1.0] {
        let e = 8200.0;
        let h = min_half(e - 75.0, e + 75.0);
        let line = bank(e, 150.0, side, (h - 24.0) / (2.0 * h), 48.0, true);
        let at = [center_north(e), e];
        let stroke = Stroke::land(Shape::Channel(line), Layer::Truth, Look::Canopy);
        d.error(stroke, ErrorKind::NarrowPass, at, 0.0);
    }

    // 5. A second closed side channel.
    d.closed_side_channel(9800.0);

    // 6. Unseen rocks over 250 m: (east from 11.8 km, meters from the inner
    // bank, radius), two on the inner route, one mid-channel.
    for (de, from_bank, r) in [(-120.0, 18.0, 7.0), (0.0, 20.0, 9.0), (130.0, 60.0, 6.0)] {
        let e: f64 = 11_800.0 + de;
        let off = inner(e) * (half_width(e) - from_bank);
        let (ln, le) = left(e);
        let (n, ee) = (center_north(e) + off * ln, e + off * le);
        let rock = Shape::Ellipse {
            n,
            e: ee,
            along: 1.3 * r,
            across: r,
            angle: direction(e),
        };
        let stroke = Stroke::land(rock, Layer::Truth, Look::Unseen);
        d.error(stroke, ErrorKind::UnseenRocks, [n, ee], 0.0);
    }

    // 7. Phantom shore: a point bar in the picture that has washed away.
    let line = bank(12_800.0, 400.0, inner(12_800.0), 0.4, 60.0, false);
    let at = mid(&line);
    let stroke = Stroke::land(Shape::Channel(line), Layer::Image, Look::Sand);
    d.error(stroke, ErrorKind::PhantomShore, at, 0.0);

    // 8. A third closed side channel.
    d.closed_side_channel(15_400.0);

    // 9. An inner bank further out, then a long unmapped bar on the inner
    // side.
    let line = bank(17_650.0, 500.0, inner(17_650.0), 0.5, 60.0, false);
    let at = mid(&line);
    let stroke = Stroke::land(Shape::Channel(line), Layer::Truth, Look::Canopy);
    d.error(stroke, ErrorKind::ShoreFurtherOut, at, 0.0);
    let h = min_half(18_600.0, 18_900.0);
    let line = bar(18_750.0, 300.0, 22.0, inner(18_750.0) * (h - 22.0 - 12.0));
    let at = mid(&line);
    let stroke = Stroke::land(Shape::Channel(line), Layer::Truth, Look::Sand);
    d.error(stroke, ErrorKind::UnmappedBar, at, 0.0);

    let Drawing {
        strokes,
        mut errors,
    } = d;
    errors.sort_by(|a, b| a.s.total_cmp(&b.s));
    (strokes, errors)
}

/// The prior errors of the long river (no pictures drawn).
pub fn prior_errors() -> Vec<PriorError> {
    layout().1
}

/// Draws the long river at `cell` meters a cell.
pub fn long_river(cell: f64) -> LongRiver {
    let (rows, cols) = dimensions(cell);
    let (strokes, errors) = layout();
    let pics = render(&Layout {
        rows,
        cols,
        cell,
        seed: SEED,
        bank_wobble: BANK_WOBBLE,
        rim_wobble: RIM_WOBBLE,
        strokes,
    });
    LongRiver {
        imagery: pics.imagery,
        truth: pics.truth,
        cell_size: cell,
        errors,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Scenario;
    use crate::grid::{Grid, Pos};
    use crate::map::{classify, mask_from_image, Classifier};

    /// The coarse instance the tests draw: 4 m cells, 2.5 M cells.
    const CELL: f64 = 4.0;

    fn water(g: &Grid<bool>, p: [f64; 2]) -> bool {
        let (r, c) = g.cell_of(Pos::new(p[0], p[1])).unwrap();
        !*g.get(r, c)
    }

    #[test]
    fn the_map_has_over_40m_cells_and_the_route_is_over_20_km() {
        let (rows, cols) = dimensions(1.0);
        let cells = rows as u64 * cols as u64;
        assert!(cells >= 40_000_000, "{cells}");
        let len = channel_length();
        assert!(len >= 20_000.0, "{len}");
        // The built-in scenario: its size read without drawing anything,
        // its start, heading and goal those of the generator (to 0.1 m).
        let s = Scenario::builtin("long-river").unwrap();
        assert_eq!(
            s.map_dimensions().unwrap(),
            Some((cols as u32, rows as u32))
        );
        for (a, b) in [(s.mission.start, start()), (s.mission.goal, goal())] {
            assert!((a[0] - b[0]).abs() <= 0.1 && (a[1] - b[1]).abs() <= 0.1);
        }
        assert!((s.mission.start_heading_deg - start_heading_deg()).abs() <= 0.1);
        // Time for the route, and for the detours into the closed channels.
        assert!(s.mission.max_sim_time > 1.2 * len / s.vehicle.speed);
    }

    #[test]
    fn prior_errors_are_spread_along_the_whole_river() {
        let errors = prior_errors();
        let len = channel_length();
        let kinds = |k| errors.iter().filter(|e| e.kind == k).count();
        assert_eq!(kinds(ErrorKind::ClosedSideChannel), 3);
        assert_eq!(kinds(ErrorKind::UnmappedBar), 2);
        assert_eq!(kinds(ErrorKind::ShoreFurtherOut), 2);
        assert_eq!(kinds(ErrorKind::NarrowPass), 2, "one per bank");
        assert_eq!(kinds(ErrorKind::UnseenRocks), 3);
        assert_eq!(kinds(ErrorKind::PhantomShore), 1);
        // None within 1.5 km of the start or the goal, and no stretch of
        // more than 3 km without one.
        let s: Vec<f64> = errors.iter().map(|e| e.s).collect();
        assert!(s[0] >= 1500.0 && s[s.len() - 1] <= len - 1000.0, "{s:?}");
        assert!(s.windows(2).all(|w| w[1] - w[0] <= 3000.0), "{s:?}");
        // Each closed side channel is a shortcut: the level set on the
        // prior routes through it.
        for e in errors
            .iter()
            .filter(|e| e.kind == ErrorKind::ClosedSideChannel)
        {
            assert!(e.shortcut >= 150.0, "{e:?}");
        }
    }

    #[test]
    fn same_cell_size_same_pictures() {
        let (a, b) = (long_river(CELL), long_river(CELL));
        assert_eq!(a.imagery.as_raw(), b.imagery.as_raw());
        assert_eq!(a.truth.as_raw(), b.truth.as_raw());
        assert_eq!(a.errors, b.errors);
        let (rows, cols) = dimensions(CELL);
        assert_eq!(a.imagery.dimensions(), (cols as u32, rows as u32));
    }

    #[test]
    fn every_prior_error_differs_between_the_classified_prior_and_the_truth() {
        let river = long_river(CELL);
        let prior = classify(&river.imagery, CELL, &Classifier::default());
        let truth = mask_from_image(&river.truth, CELL);
        for p in [start(), goal()] {
            assert!(water(&truth, p) && water(&prior, p), "{p:?}");
        }
        let cell_area = CELL * CELL;
        let mut inside = vec![false; truth.len()];
        for e in &river.errors {
            let [n0, n1, e0, e1] = e.region;
            let (mut missing, mut phantom) = (0usize, 0usize);
            for r in (n0 / CELL).floor().max(0.0) as usize
                ..((n1 / CELL).ceil() as usize).min(truth.rows())
            {
                for c in (e0 / CELL).floor().max(0.0) as usize
                    ..((e1 / CELL).ceil() as usize).min(truth.cols())
                {
                    let k = truth.idx(r, c);
                    inside[k] = true;
                    match (*prior.get(r, c), *truth.get(r, c)) {
                        (false, true) => missing += 1,
                        (true, false) => phantom += 1,
                        _ => {}
                    }
                }
            }
            // Rocks are small (at least 6 m across: 28 m²); the rest at
            // least 2000 m² of land one map has and the other has not.
            let (want, got) = match e.kind {
                ErrorKind::PhantomShore => (2000.0, phantom),
                ErrorKind::UnseenRocks => (25.0, missing),
                _ => (2000.0, missing),
            };
            assert!(got as f64 * cell_area >= want, "{e:?}: {got} cells differ");
        }
        // Outside the error regions the prior is the truth, but for the
        // classifier's blur along the banks (under 1% of the cells).
        let differ = (0..truth.len())
            .filter(|&k| !inside[k] && prior.data()[k] != truth.data()[k])
            .count();
        assert!(differ * 100 < truth.len(), "{differ}");
    }

    #[test]
    fn truth_and_prior_are_navigable_from_start_to_goal() {
        let river = long_river(CELL);
        let prior = classify(&river.imagery, CELL, &Classifier::default());
        let truth = mask_from_image(&river.truth, CELL);
        // 12 m from land: the narrow pass leaves 48 m.
        assert!(super::super::random::connected(
            &truth,
            start(),
            goal(),
            12.0
        ));
        assert!(super::super::random::connected(
            &prior,
            start(),
            goal(),
            12.0
        ));
    }
}

/// Times drawing the full 1 m river, then loading the built-in scenario
/// (drawing, classifying the prior, the truth mask), with the peak memory
/// of each, and writes the 4 m pictures to $RHPLAN_DUMP (default
/// /tmp/rhplan-long): `cargo test --release --lib dump_long_river --
/// --ignored --nocapture`.
#[cfg(test)]
#[test]
#[ignore]
fn dump_long_river() {
    let peak_mb = || {
        let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
        let kb: f64 = status
            .lines()
            .find(|l| l.starts_with("VmHWM:"))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse().ok())
            .unwrap_or(0.0);
        kb / 1024.0
    };
    let dir = std::env::var("RHPLAN_DUMP").unwrap_or("/tmp/rhplan-long".into());
    std::fs::create_dir_all(&dir).unwrap();
    let t0 = std::time::Instant::now();
    let full = long_river(1.0);
    let cells = (full.imagery.width() * full.imagery.height()) as f64;
    println!(
        "draw 1 m: {}×{} in {:.2} s, peak {:.0} MB ({:.1} bytes a cell)",
        full.imagery.width(),
        full.imagery.height(),
        t0.elapsed().as_secs_f64(),
        peak_mb(),
        peak_mb() * 1048576.0 / cells
    );
    drop(full);
    let t0 = std::time::Instant::now();
    let assets = crate::config::Scenario::builtin("long-river")
        .unwrap()
        .load_assets()
        .unwrap();
    println!(
        "load_assets (draw, classify, truth mask): {:.2} s, peak {:.0} MB ({:.1} bytes a cell)",
        t0.elapsed().as_secs_f64(),
        peak_mb(),
        peak_mb() * 1048576.0 / cells
    );
    drop(assets);
    let river = long_river(4.0);
    river.imagery.save(format!("{dir}/imagery-4m.png")).unwrap();
    river.truth.save(format!("{dir}/truth-4m.png")).unwrap();
    for e in &river.errors {
        println!("{e:?}");
    }
}
