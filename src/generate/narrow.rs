//! The built-in `narrow` scenario's pictures, and two small test rivers
//! (`tests/data/island90`, `tests/data/channel18`), drawn by the same
//! renderer as `braided`.
//!
//! `narrow` is a 1250 m (east) × 180 m (north) map, 1 m cells, whose only
//! water route from the start to the goal runs through narrow water. The
//! banks are drawn almost straight ([`NARROW_BANK_WOBBLE`]) so that every
//! width below is what the truth mask measures, bank to bank across the
//! channel (water cells counted along a north–south column), within 1.5 m.
//! Features, west to east, as (north, east) in meters:
//!
//! | east | what | width |
//! |---|---|---|
//! | 0–100 | west basin, start at (125, 40), heading east | 70 m |
//! | 130–230 | straight channel on north 125 | **40 m** |
//! | 245–290 | straight channel on north 125 | **30 m** |
//! | 290–410 | gentle S-bend from north 125 down to north 85 (18° at its middle, (105, 350)) | **30 m** |
//! | 410–460 | straight channel on north 85 | **30 m** |
//! | 500–610 | wide reach, north 43–127, with the **hidden bar** at (85, 555) | 84 m |
//! | 660–760 | straight channel on north 85 | **18 m** |
//! | 830–930 | wide reach, north 25–145, with **two islands** | 120 m |
//! | 995–1075 | straight channel on north 85.5 | **25 m** |
//! | 1110– | east basin, goal at (85.5, 1180) | 70 m |
//!
//! - **The passage between the islands**: the southern island spans north
//!   35–72, the northern one north 97–135, both east 840–920 (centres
//!   (53.5, 880) and (116, 880)): the passage between them is **25 m** wide
//!   (north 72–97); the backwaters between the islands and the banks are
//!   10 m wide. Both islands are in the truth and in the picture, so the
//!   prior knows them.
//! - **The hidden bar**: a gravel bar, 40 m long (east) and 16 m across,
//!   centred on the reach's axis at (85, 555), is in the truth only: the
//!   picture shows open water there, so the prior's straight line runs into
//!   it. The water either side of it is 33 m wide.
//!
//! The prior is classified from the picture (`map.classifier`: threshold 0,
//! blur radius 1), and the 3 × 3 blur moves a straight bank one cell into
//! the water (an oblique one less). So the picture's water is drawn
//! [`PICTURE_GROWTH`] wider on every bank than the truth's (and the islands
//! that much smaller): the classified prior then has the truth's widths too
//! (within 1.5 m, the bend included), and `--set 'map.truth="prior"'` runs
//! the scenario on a map that is right.
//!
//! The test rivers:
//!
//! - [`island90()`] (`tests/data/island90`): a straight river 90 m wide
//!   (north 45–135) across a 600 m map, with an island 50 m across (north
//!   65–115) and 60 m along (east 270–330), centred at (90, 300), that the
//!   truth has and the picture lacks; the channels either side are 20 m wide.
//!   Start (90, 200), 100 m west of the island's centre; goal (90, 450),
//!   150 m east of it;
//! - [`channel18()`] (`tests/data/channel18`): a straight channel 18 m wide
//!   (north 31–49) across a 400 m map; its scenario uses `truth = "prior"`,
//!   so only the picture is written. Start (40, 30) and goal (40, 370), on
//!   the centerline 30 m from the ends.
//!
//! `rhplan generate --scenario narrow` rewrites `assets/narrow/*.png`;
//! `cargo test --release --lib write_narrow_test_data -- --ignored` rewrites
//! those and the test rivers' pictures. Tests check that the committed
//! pictures are what this module draws, and measure the widths above on the
//! truth and on the classified prior.

use std::path::Path;

use anyhow::Context;
use image::{GrayImage, RgbImage};

use super::layout::{render, smooth, Layer, Layout, Look, Shape, Stroke, Vertex};

/// Size of the narrow map in cells (rows = north, cols = east), 1 m cells.
pub const NARROW_ROWS: usize = 180;
/// See [`NARROW_ROWS`].
pub const NARROW_COLS: usize = 1250;

/// The narrow scenario's start (north, east), heading 90° (east).
pub const NARROW_START: [f64; 2] = [125.0, 40.0];
/// The narrow scenario's goal (north, east).
pub const NARROW_GOAL: [f64; 2] = [85.5, 1180.0];

/// How far the banks wander, ± meters: little, so that widths are exact.
pub const NARROW_BANK_WOBBLE: f64 = 0.25;
/// How much an island's radius wanders, ± fraction.
pub const NARROW_RIM_WOBBLE: f64 = 0.03;

/// How much wider, on every bank, the picture's water is drawn than the
/// truth's, meters: the classifier's 3 × 3 blur takes it back. On 1 m cells
/// any growth in (0.5, 1.5] m adds one cell to a straight bank, which the
/// blur removes; 1 m would leave the oblique banks of the bend 1.6 m wider
/// in the prior, 0.75 m leaves them within 0.6 m.
pub const PICTURE_GROWTH: f64 = 0.75;

/// The nominal channel stretches: (width, north of the axis, east range
/// where the width is constant), meters. The bend is not listed (its
/// axis is not east–west); it is [`NARROW_BEND`].
pub const NARROW_STRETCHES: &[(f64, f64, [f64; 2])] = &[
    (40.0, 125.0, [130.0, 230.0]),
    (30.0, 125.0, [245.0, 290.0]),
    (30.0, 85.0, [410.0, 460.0]),
    (18.0, 85.0, [660.0, 760.0]),
    (25.0, 85.5, [995.0, 1075.0]),
];

/// The middle of the bend (north, east) and the direction of its axis
/// there (north, east; not normalized).
pub const NARROW_BEND: ([f64; 2], [f64; 2]) = ([105.0, 350.0], [-40.0, 120.0]);

/// The hidden bar's centre (north, east): land in the truth, water in the
/// picture.
pub const NARROW_BAR: [f64; 2] = [85.0, 555.0];

/// The two islands, (north, east, half-length east, half-width north):
/// southern, northern. The passage between them is north 72–97.
pub const NARROW_ISLANDS: [(f64, f64, f64, f64); 2] =
    [(53.5, 880.0, 40.0, 18.5), (116.0, 880.0, 40.0, 19.0)];

/// The river's axis, west to east: (north, east, half-width).
const AXIS: &[Vertex] = &[
    (125.0, -30.0, 35.0),
    (125.0, 100.0, 35.0),
    (125.0, 130.0, 20.0),
    (125.0, 160.0, 20.0),
    (125.0, 200.0, 20.0),
    (125.0, 230.0, 20.0),
    (125.0, 245.0, 15.0),
    (125.0, 265.0, 15.0),
    (125.0, 290.0, 15.0),
    (105.0, 350.0, 15.0),
    (85.0, 410.0, 15.0),
    (85.0, 435.0, 15.0),
    (85.0, 460.0, 15.0),
    (85.0, 500.0, 42.0),
    (85.0, 530.0, 42.0),
    (85.0, 580.0, 42.0),
    (85.0, 610.0, 42.0),
    (85.0, 660.0, 9.0),
    (85.0, 690.0, 9.0),
    (85.0, 730.0, 9.0),
    (85.0, 760.0, 9.0),
    (85.0, 830.0, 60.0),
    (85.0, 930.0, 60.0),
    (85.5, 995.0, 12.5),
    (85.5, 1015.0, 12.5),
    (85.5, 1055.0, 12.5),
    (85.5, 1075.0, 12.5),
    (85.5, 1110.0, 35.0),
    (85.5, 1280.0, 35.0),
];

fn ellipse(n: f64, e: f64, along: f64, across: f64, angle: f64) -> Shape {
    Shape::Ellipse {
        n,
        e,
        along,
        across,
        angle,
    }
}

/// `shape` with `by` meters more water on every bank: a channel's
/// half-widths grow, an island's semi-axes shrink (`land`).
fn grown(shape: &Shape, by: f64, land: bool) -> Shape {
    let by = if land { -by } else { by };
    match shape {
        Shape::Channel(line) => {
            Shape::Channel(line.iter().map(|&(n, e, h)| (n, e, h + by)).collect())
        }
        &Shape::Ellipse {
            n,
            e,
            along,
            across,
            angle,
        } => ellipse(n, e, along + by, across + by, angle),
        &Shape::Rect {
            n,
            e,
            along,
            across,
            angle,
        } => Shape::Rect {
            n,
            e,
            along: along + by,
            across: across + by,
            angle,
        },
    }
}

/// Water and land that both maps have: the truth gets `shape` as it is,
/// the picture gets it with [`PICTURE_GROWTH`] more water on every bank.
/// The truth's strokes go first, then the picture's (the two layers are
/// painted independently, so only the order within each matters).
struct Both {
    truth: Vec<Stroke>,
    image: Vec<Stroke>,
}

impl Both {
    fn new() -> Self {
        Self {
            truth: Vec::new(),
            image: Vec::new(),
        }
    }

    fn water(&mut self, shape: Shape) {
        self.image.push(Stroke::water(
            grown(&shape, PICTURE_GROWTH, false),
            Layer::Image,
        ));
        self.truth.push(Stroke::water(shape, Layer::Truth));
    }

    fn land(&mut self, shape: Shape, look: Look) {
        self.image.push(Stroke::land(
            grown(&shape, PICTURE_GROWTH, true),
            Layer::Image,
            look,
        ));
        // No murky trace in the picture where the grown water covers it.
        self.truth
            .push(Stroke::land(shape, Layer::Truth, Look::Unseen));
    }

    /// Land in the truth only, not in the picture.
    fn hidden(&mut self, shape: Shape) {
        self.truth
            .push(Stroke::land(shape, Layer::Truth, Look::Unseen));
    }

    fn layout(self, rows: usize, cols: usize, seed: u64) -> Layout {
        Layout {
            rows,
            cols,
            cell: 1.0,
            seed,
            bank_wobble: NARROW_BANK_WOBBLE,
            rim_wobble: NARROW_RIM_WOBBLE,
            strokes: self.truth.into_iter().chain(self.image).collect(),
        }
    }
}

/// The narrow reach as strokes.
pub(crate) fn layout() -> Layout {
    // Straight stretches and tapers as they are; the bend smoothed.
    let (bend0, bend1) = (6, 13);
    let line: Vec<Vertex> = AXIS[..bend0]
        .iter()
        .copied()
        .chain(smooth(&AXIS[bend0..bend1], 5.0))
        .chain(AXIS[bend1..].iter().copied())
        .collect();
    let mut s = Both::new();
    s.water(Shape::Channel(line));
    for (n, e, along, across) in NARROW_ISLANDS {
        s.land(ellipse(n, e, along, across, 0.0), Look::Canopy);
    }
    s.hidden(ellipse(NARROW_BAR[0], NARROW_BAR[1], 20.0, 8.0, 0.0));
    s.layout(NARROW_ROWS, NARROW_COLS, 0x4A22_0E5D)
}

/// Renders the narrow scenario's pictures: (imagery, truth), north up,
/// truth 255 = land.
pub fn narrow() -> (RgbImage, GrayImage) {
    let r = render(&layout());
    (r.imagery, r.truth)
}

/// The island90 test river's map size (rows = north, cols = east), 1 m cells.
pub const ISLAND90_SIZE: (usize, usize) = (180, 600);
/// island90's island: (north, east, half-length east, half-width north).
pub const ISLAND90_ISLAND: (f64, f64, f64, f64) = (90.0, 300.0, 30.0, 25.0);

/// The `tests/data/island90` pictures: (imagery, truth). A straight river
/// 90 m wide with a 50 m island in the truth only.
pub fn island90() -> (RgbImage, GrayImage) {
    let mut s = Both::new();
    s.water(Shape::Channel(vec![
        (90.0, -30.0, 45.0),
        (90.0, 630.0, 45.0),
    ]));
    let (n, e, along, across) = ISLAND90_ISLAND;
    s.hidden(ellipse(n, e, along, across, 0.0));
    let (rows, cols) = ISLAND90_SIZE;
    let r = render(&s.layout(rows, cols, 0x15_1A2D_0090));
    (r.imagery, r.truth)
}

/// The channel18 test river's map size (rows = north, cols = east), 1 m cells.
pub const CHANNEL18_SIZE: (usize, usize) = (80, 400);

/// The `tests/data/channel18` pictures: (imagery, truth). A straight
/// channel 18 m wide; the scenario uses the prior as truth, so only the
/// imagery is written.
pub fn channel18() -> (RgbImage, GrayImage) {
    let mut s = Both::new();
    s.water(Shape::Channel(vec![(40.0, -30.0, 9.0), (40.0, 430.0, 9.0)]));
    let (rows, cols) = CHANNEL18_SIZE;
    let r = render(&s.layout(rows, cols, 0xC4A2_2E18));
    (r.imagery, r.truth)
}

/// The test rivers whose pictures this module makes (`tests/data/NAME`).
pub const TEST_PICTURES: &[&str] = &["island90", "channel18"];

/// Writes the test river `name`'s pictures into `dir`: `imagery.png`, and
/// `truth.png` unless the scenario takes the prior as truth.
pub fn write_test_data(name: &str, dir: &Path) -> anyhow::Result<()> {
    let (imagery, truth) = match name {
        "island90" => island90(),
        "channel18" => channel18(),
        _ => anyhow::bail!(
            "no generator for {name:?}; test pictures: {}",
            TEST_PICTURES.join(", ")
        ),
    };
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let path = dir.join("imagery.png");
    imagery
        .save(&path)
        .with_context(|| format!("writing {}", path.display()))?;
    if name != "channel18" {
        let path = dir.join("truth.png");
        truth
            .save(&path)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Scenario;
    use crate::generate::random::connected;
    use crate::grid::{Grid, Pos};
    use crate::map::{classify, mask_from_image, Classifier};

    const TOML: &str = include_str!("../../assets/narrow/scenario.toml");

    /// (prior classified from the picture, truth).
    fn maps(pics: (RgbImage, GrayImage)) -> (Grid<bool>, Grid<bool>) {
        let classifier = Classifier {
            threshold: 0.0,
            blur_radius: 1,
        };
        (
            classify(&pics.0, 1.0, &classifier),
            mask_from_image(&pics.1, 1.0),
        )
    }

    /// The length of water through (north, east) along the direction `dir`
    /// (north, east), bank to bank, sampled every 0.01 m. Along a column
    /// through cell centres this is the number of water cells.
    fn across(land: &Grid<bool>, at: [f64; 2], dir: [f64; 2]) -> f64 {
        let norm = dir[0].hypot(dir[1]);
        let (un, ue) = (dir[0] / norm, dir[1] / norm);
        let is_land = |t: f64| {
            land.cell_of(Pos::new(at[0] + t * un, at[1] + t * ue))
                .is_none_or(|(r, c)| *land.get(r, c))
        };
        assert!(!is_land(0.0), "{at:?} is land");
        let step = 0.01;
        let reach = |sign: f64| {
            let mut t = 0.0;
            while !is_land(sign * (t + step)) {
                t += step;
            }
            t + step / 2.0
        };
        reach(1.0) + reach(-1.0)
    }

    /// The number of water cells, bank to bank, in column `j` through the
    /// cell at north `n`: the width there, meters (1 m cells).
    fn column_width(land: &Grid<bool>, n: f64, j: usize) -> f64 {
        let i = n as usize;
        assert!(!*land.get(i, j), "({n}, {j}) is land");
        let north = (i..land.rows()).take_while(|&r| !*land.get(r, j)).count();
        let south = (0..i).rev().take_while(|&r| !*land.get(r, j)).count();
        (north + south) as f64
    }

    /// Every column through `[e0, e1]`: the width of the channel whose
    /// axis is at north `n`, (min, max).
    fn column_widths(land: &Grid<bool>, n: f64, [e0, e1]: [f64; 2]) -> (f64, f64) {
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        for j in e0 as usize..=e1 as usize {
            let w = column_width(land, n, j);
            lo = lo.min(w);
            hi = hi.max(w);
        }
        (lo, hi)
    }

    /// Where the widths are measured: each stretch's constant part, away
    /// from the tapers at its ends by the tapers' reach.
    fn measured(e: [f64; 2]) -> [f64; 2] {
        [e[0] + 10.0, e[1] - 5.0]
    }

    fn within(w: f64, nominal: f64) -> bool {
        (w - nominal).abs() <= 1.5
    }

    /// The islands' passage: the narrowest water between them over the
    /// columns they share, and the backwaters beside them.
    fn passage(land: &Grid<bool>) -> f64 {
        let (s, n) = (NARROW_ISLANDS[0], NARROW_ISLANDS[1]);
        let mid = (s.0 + s.3 + n.0 - n.3) / 2.0;
        let (e0, e1) = (s.1 - s.2 + 5.0, s.1 + s.2 - 5.0);
        (e0 as usize..=e1 as usize)
            .map(|j| column_width(land, mid, j))
            .fold(f64::INFINITY, f64::min)
    }

    fn check_widths(land: &Grid<bool>, what: &str) {
        for &(nominal, n, e) in NARROW_STRETCHES {
            let (lo, hi) = column_widths(land, n, measured(e));
            println!("{what}: {nominal} m stretch at east {e:?}: {lo}–{hi} m");
            assert!(
                within(lo, nominal) && within(hi, nominal),
                "{what}: the {nominal} m stretch at east {e:?} is {lo}–{hi} m"
            );
        }
        // Across the bend, perpendicular to its axis.
        let ([n, e], [dn, de]) = NARROW_BEND;
        for k in -10..=10 {
            let t = k as f64;
            let norm = dn.hypot(de);
            let at = [n + t * dn / norm, e + t * de / norm];
            let w = across(land, at, [de, -dn]);
            println!("{what}: bend at {at:?}: {w:.2} m");
            assert!(within(w, 30.0), "{what}: the bend at {at:?} is {w} m");
        }
        let gap = passage(land);
        println!("{what}: passage between the islands {gap} m");
        assert!(within(gap, 25.0), "{what}: the islands' passage is {gap} m");
    }

    #[test]
    fn narrow_truth_has_the_nominal_widths() {
        let (_, truth) = maps(narrow());
        check_widths(&truth, "truth");
    }

    #[test]
    fn narrow_prior_classified_from_the_picture_has_the_nominal_widths() {
        let (prior, _) = maps(narrow());
        check_widths(&prior, "prior");
    }

    #[test]
    fn narrow_route_goes_through_the_narrow_water_and_the_bar_is_hidden() {
        let s = Scenario::from_toml(TOML).unwrap();
        assert_eq!(s.mission.start, NARROW_START);
        assert_eq!(s.mission.goal, NARROW_GOAL);
        let (prior, truth) = maps(narrow());
        let land = |g: &Grid<bool>, [n, e]: [f64; 2]| *g.get(n as usize, e as usize);
        for g in [&prior, &truth] {
            // Start and goal are in water at least 15 m from any bank.
            assert!(connected(g, NARROW_START, NARROW_GOAL, 8.0));
            assert!(connected(g, NARROW_START, NARROW_START, 15.0));
            assert!(connected(g, NARROW_GOAL, NARROW_GOAL, 15.0));
            // The 18 m channel is the bottleneck: no route keeps 10 m clear.
            assert!(!connected(g, NARROW_START, NARROW_GOAL, 10.0));
            // The islands are in both maps.
            for (n, e, _, _) in NARROW_ISLANDS {
                assert!(land(g, [n, e]));
            }
        }
        // The bar: land in truth, open water in the prior; a prior route
        // runs straight over it, the truth's goes around it.
        assert!(land(&truth, NARROW_BAR) && !land(&prior, NARROW_BAR));
        let [n, e] = NARROW_BAR;
        assert!(connected(&prior, [n, e - 40.0], [n, e + 40.0], 12.0));
        let line_clear = |g: &Grid<bool>| (0..=80).all(|k| !land(g, [n, e - 40.0 + k as f64]));
        assert!(line_clear(&prior) && !line_clear(&truth));
        for side in [-1.0, 1.0] {
            assert!(!land(&truth, [n + side * 25.0, e]));
            let w = column_width(&truth, n + side * 25.0, e as usize);
            assert!(w >= 30.0, "the water beside the bar is {w} m wide");
        }
        // Around the bar the truth keeps 12 m of clearance.
        assert!(connected(&truth, [n, e - 50.0], [n, e + 50.0], 12.0));
    }

    #[test]
    fn narrow_with_the_prior_as_truth_loads() {
        let s = Scenario::resolve("narrow", &["map.truth=\"prior\"".into()]).unwrap();
        let a = s.load_assets().unwrap();
        assert_eq!(a.truth.data(), a.prior.data());
        let s = Scenario::resolve("narrow", &[]).unwrap();
        let a = s.load_assets().unwrap();
        assert!(a.truth.data() != a.prior.data());
    }

    #[test]
    fn committed_narrow_pictures_are_what_the_generator_makes() {
        let (imagery, truth) = narrow();
        let (a, b) = narrow();
        assert_eq!(imagery.as_raw(), a.as_raw());
        assert_eq!(truth.as_raw(), b.as_raw());
        crate::generate::assert_committed_pictures(
            "narrow",
            include_bytes!("../../assets/narrow/imagery.png"),
            include_bytes!("../../assets/narrow/truth.png"),
        );
    }

    #[test]
    fn committed_narrow_test_data_is_what_the_generator_makes() {
        let dir = std::env::temp_dir().join(format!("rhplan-narrow-tests-{}", std::process::id()));
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
        for name in TEST_PICTURES {
            let out = dir.join(name);
            write_test_data(name, &out).unwrap();
            for file in ["imagery.png", "truth.png"] {
                let written = std::fs::read(out.join(file)).ok();
                let committed = std::fs::read(root.join(name).join(file)).ok();
                assert!(
                    written == committed,
                    "tests/data/{name}/{file} differs: run \
                     `cargo test --release --lib write_narrow_test_data -- --ignored`"
                );
            }
        }
        std::fs::remove_dir_all(&dir).ok();
    }

    /// Rewrites assets/narrow/*.png and tests/data/{island90,channel18}/*.png:
    /// `cargo test --release --lib write_narrow_test_data -- --ignored`.
    #[test]
    #[ignore]
    fn write_narrow_test_data() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        crate::generate::write_builtin("narrow", &root.join("assets/narrow")).unwrap();
        for name in TEST_PICTURES {
            write_test_data(name, &root.join("tests/data").join(name)).unwrap();
        }
    }

    fn test_scenario(name: &str) -> Scenario {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/data")
            .join(name)
            .join("scenario.toml");
        Scenario::resolve(path.to_str().unwrap(), &[]).unwrap()
    }

    #[test]
    fn island90_has_an_island_the_prior_lacks_with_20_m_channels() {
        let s = test_scenario("island90");
        let a = s.load_assets().unwrap();
        let (n, e, along, across_) = ISLAND90_ISLAND;
        assert_eq!(s.mission.start, [n, e - 100.0]);
        assert_eq!(s.mission.goal, [n, e + 150.0]);
        let at = |g: &Grid<bool>, n: f64, e: f64| *g.get(n as usize, e as usize);
        assert!(at(&a.truth, n, e) && !at(&a.prior, n, e));
        // The island is 50 m across and 60 m along, give or take its rim.
        let span = |dn: f64, de: f64| {
            let mut t = 0.0;
            while at(&a.truth, n + t * dn, e + t * de) {
                t += 0.5;
            }
            t
        };
        let (ns, ew) = (
            span(1.0, 0.0) + span(-1.0, 0.0),
            span(0.0, 1.0) + span(0.0, -1.0),
        );
        assert!((ns - 2.0 * across_).abs() <= 3.0, "{ns} m across");
        assert!((ew - 2.0 * along).abs() <= 4.0, "{ew} m along");
        // The river is 90 m wide in both maps; the channels beside the
        // island are 20 m in the truth.
        for g in [&a.truth, &a.prior] {
            let (lo, hi) = column_widths(g, 90.0, [20.0, 200.0]);
            assert!(within(lo, 90.0) && within(hi, 90.0), "{lo}–{hi} m");
        }
        for side in [-1.0, 1.0] {
            let w = column_width(&a.truth, n + side * 35.0, e as usize);
            assert!(within(w, 20.0), "the channel beside the island is {w} m");
        }
        let (start, goal) = (s.mission.start, s.mission.goal);
        assert!(connected(&a.truth, start, goal, 7.0));
        assert!(connected(&a.prior, [n, e - 40.0], [n, e + 40.0], 40.0));
    }

    #[test]
    fn channel18_is_18_m_wide_with_the_prior_as_truth() {
        let s = test_scenario("channel18");
        assert_eq!(s.map.truth, "prior");
        assert_eq!(s.mission.start, [40.0, 30.0]);
        assert_eq!(s.mission.goal, [40.0, CHANNEL18_SIZE.1 as f64 - 30.0]);
        let a = s.load_assets().unwrap();
        let (lo, hi) = column_widths(&a.truth, 40.0, [0.0, CHANNEL18_SIZE.1 as f64 - 1.0]);
        assert!(within(lo, 18.0) && within(hi, 18.0), "{lo}–{hi} m");
        assert!(connected(&a.truth, s.mission.start, s.mission.goal, 8.0));
        // The drawn channel is 18 m too.
        let (_, truth) = maps(channel18());
        let (lo, hi) = column_widths(&truth, 40.0, [0.0, CHANNEL18_SIZE.1 as f64 - 1.0]);
        assert!(lo == 18.0 && hi == 18.0, "{lo}–{hi} m");
    }
}
