//! The built-in `braided` scenario's pictures: a braided reach, 1.4 km long
//! (east) on 500 m (north), 1 m cells, drawn by the same renderer as the
//! random rivers.
//!
//! The river comes in from the west 130 m wide, splits around a long wooded
//! island into a straight northern arm and a longer southern arm (both about
//! 80 m wide), joins again and widens to 190 m toward the goal. The picture
//! is years old, and the river has changed since:
//!
//! - **missing shore**: a gravel bar has grown across the northern arm, half
//!   way along it. The picture shows open (if murky) water there, so the
//!   prior routes the vehicle into the shorter northern arm; the laser finds
//!   the arm closed, the matching condition fails on the stale level set,
//!   and the level set is recomputed: the route now turns back and takes the
//!   southern arm;
//! - **unseen obstacles**: a bridge built after the picture crosses the wide
//!   reach; its deck is above the laser's plane, but its two piers stand in
//!   the water, 64 m apart. Coming out of the southern arm, the straight
//!   line to the goal runs into the southern pier: the vehicle sees it and
//!   passes through the middle span;
//! - **phantom shore**: a sand bar that was dry in the picture has washed
//!   away; the prior routes around land that is not there.
//!
//! Two sand bars that are still there (in both maps) and the island make the
//! reach look braided.

use std::f64::consts::FRAC_PI_2;

use image::{GrayImage, RgbImage};

use super::layout::{
    render, smooth, Layer, Layout, Look, Shape, Stroke, Vertex, BANK_WOBBLE, RIM_WOBBLE,
};

/// Size of the braided map in cells (rows = north, cols = east), 1 m cells.
pub const BRAIDED_ROWS: usize = 500;
/// See [`BRAIDED_ROWS`].
pub const BRAIDED_COLS: usize = 1400;

/// The west reach, to the split.
const WEST: &[Vertex] = &[
    (252.0, -30.0, 65.0),
    (256.0, 150.0, 65.0),
    (250.0, 300.0, 62.0),
];

/// The northern arm: straight, shorter, closed in truth.
const NORTH_ARM: &[Vertex] = &[
    (250.0, 300.0, 42.0),
    (290.0, 420.0, 40.0),
    (315.0, 560.0, 40.0),
    (318.0, 700.0, 40.0),
    (305.0, 840.0, 40.0),
    (268.0, 960.0, 42.0),
    (255.0, 1000.0, 60.0),
];

/// The southern arm: the long way round.
const SOUTH_ARM: &[Vertex] = &[
    (250.0, 300.0, 42.0),
    (180.0, 420.0, 40.0),
    (110.0, 560.0, 40.0),
    (85.0, 700.0, 42.0),
    (105.0, 840.0, 40.0),
    (190.0, 950.0, 42.0),
    (250.0, 1010.0, 60.0),
];

/// The wide east reach past the bridge to the goal and the east edge (its
/// first vertex is where the arms end).
const EAST: &[Vertex] = &[
    (255.0, 980.0, 70.0),
    (250.0, 1100.0, 95.0),
    (245.0, 1250.0, 95.0),
    (240.0, 1430.0, 90.0),
];

/// East of the bridge (the piers' line), meters.
pub const BRIDGE_EAST: f64 = 1130.0;

/// The braided scenario's start (north, east), heading 90° (east).
pub const BRAIDED_START: [f64; 2] = [252.0, 40.0];
/// The braided scenario's goal (north, east).
pub const BRAIDED_GOAL: [f64; 2] = [245.0, 1330.0];

fn ellipse(n: f64, e: f64, along: f64, across: f64, angle: f64) -> Shape {
    Shape::Ellipse {
        n,
        e,
        along,
        across,
        angle,
    }
}

/// The braided reach as strokes.
pub(crate) fn layout() -> Layout {
    // Each arm is one smooth channel from the west edge to the east edge.
    let through = |arm: &[Vertex]| {
        let line: Vec<Vertex> = WEST
            .iter()
            .chain(&arm[1..])
            .chain(&EAST[1..])
            .copied()
            .collect();
        Stroke::water(Shape::Channel(smooth(&line, 10.0)), Layer::Both)
    };
    let mut strokes = vec![
        through(NORTH_ARM),
        through(SOUTH_ARM),
        // Sand bars that are still there: mid-channel in the west reach, and
        // on the south bank below the confluence.
        Stroke::land(
            ellipse(222.0, 215.0, 45.0, 9.0, 0.0),
            Layer::Both,
            Look::Sand,
        ),
        Stroke::land(
            ellipse(165.0, 1050.0, 60.0, 14.0, 0.05),
            Layer::Both,
            Look::Sand,
        ),
        // Missing shore: the gravel bar across the northern arm (its long
        // axis north–south, 120 m across an 80 m arm, 36 m thick).
        Stroke::land(
            ellipse(316.0, 620.0, 62.0, 18.0, FRAC_PI_2),
            Layer::Truth,
            Look::Sand,
        ),
        // Phantom shore: the washed-away bar, south of the line to the goal.
        Stroke::land(
            ellipse(215.0, 1232.0, 50.0, 14.0, 0.0),
            Layer::Image,
            Look::Sand,
        ),
    ];
    // The bridge's piers: 14 m along the flow, 5 m across, 64 m apart.
    for n in [217.0, 281.0] {
        strokes.push(Stroke::land(
            Shape::Rect {
                n,
                e: BRIDGE_EAST,
                along: 7.0,
                across: 2.5,
                angle: 0.0,
            },
            Layer::Truth,
            Look::Unseen,
        ));
    }
    Layout {
        rows: BRAIDED_ROWS,
        cols: BRAIDED_COLS,
        cell: 1.0,
        seed: 0x0B4A_1DED,
        bank_wobble: BANK_WOBBLE,
        rim_wobble: RIM_WOBBLE,
        strokes,
    }
}

/// Renders the braided scenario's pictures: (imagery, truth), north up,
/// truth 255 = land.
pub fn braided() -> (RgbImage, GrayImage) {
    let r = render(&layout());
    (r.imagery, r.truth)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Assets, Scenario};
    use crate::generate::random::connected;
    use crate::map::{classify, mask_from_image};
    use crate::sim::{self, NoopObserver, Outcome, RunOptions};

    const TOML: &str = include_str!("../../assets/braided/scenario.toml");

    fn assets() -> Assets {
        let s = Scenario::from_toml(TOML).unwrap();
        let (imagery, truth) = braided();
        Assets {
            prior: classify(&imagery, 1.0, &s.map.classifier),
            truth: mask_from_image(&truth, 1.0),
            imagery,
            geo: None,
        }
    }

    #[test]
    fn committed_braided_pictures_are_what_the_generator_makes() {
        let (imagery, truth) = braided();
        let (a, b) = braided();
        assert_eq!(imagery.as_raw(), a.as_raw());
        assert_eq!(truth.as_raw(), b.as_raw());
        crate::generate::assert_committed_pictures(
            "braided",
            include_bytes!("../../assets/braided/imagery.png"),
            include_bytes!("../../assets/braided/truth.png"),
        );
    }

    /// Rewrites assets/braided/*.png (until `rhplan generate` does):
    /// `cargo test --release --lib write_braided_assets -- --ignored`.
    #[test]
    #[ignore]
    fn write_braided_assets() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/braided");
        crate::generate::write_builtin("braided", &dir).unwrap();
    }

    #[test]
    fn the_story_is_in_the_maps() {
        let s = Scenario::from_toml(TOML).unwrap();
        assert_eq!(s.mission.start, BRAIDED_START);
        assert_eq!(s.mission.goal, BRAIDED_GOAL);
        let a = assets();
        let land = |g: &crate::grid::Grid<bool>, n: f64, e: f64| *g.get(n as usize, e as usize);
        // The northern arm: open in the prior, closed in truth.
        assert!(!land(&a.prior, 316.0, 620.0) && land(&a.truth, 316.0, 620.0));
        assert!(connected(&a.prior, [316.0, 520.0], [316.0, 720.0], 10.0));
        // In truth, the arm's whole cross-section there is land (bank to bank).
        assert!((250..=380).all(|n| land(&a.truth, n as f64, 620.0)));
        // The piers are in truth only; the washed-away bar in the prior only.
        assert!(!land(&a.prior, 217.0, BRIDGE_EAST) && land(&a.truth, 217.0, BRIDGE_EAST));
        assert!(land(&a.prior, 215.0, 1232.0) && !land(&a.truth, 215.0, 1232.0));
        // Still navigable with 15 m of clearance, through the southern arm.
        assert!(connected(&a.truth, BRAIDED_START, BRAIDED_GOAL, 15.0));
        assert!(connected(&a.prior, BRAIDED_START, BRAIDED_GOAL, 15.0));
    }

    #[test]
    fn the_planner_finds_the_closed_arm_and_reaches_the_goal() {
        let s = Scenario::from_toml(TOML).unwrap();
        let mut sim = s.simulation(assets()).unwrap();
        let opts = RunOptions {
            after_step: None,
            stop: None,
            max_steps: None,
            ..RunOptions::default()
        };
        let sum = sim::run(&mut sim, &mut NoopObserver, opts);
        println!("{}", serde_json::to_string(&sum).unwrap());
        assert_eq!(sum.result, Outcome::Reached, "{sum:?}");
        assert_eq!(sum.collisions, 0, "{sum:?}");
        assert!(
            sum.level_set_updates >= 1 && sum.matching_failures >= 1,
            "{sum:?}"
        );
        // The prior sent the vehicle to the northern arm: it reached the
        // arm's mouth (north ≈ 299 m measured), where the laser sees the bar,
        // before turning back.
        assert!(
            sim.track()
                .iter()
                .any(|x| x.x.s > 290.0 && x.x.e > 520.0 && x.x.e < 640.0),
            "never went to the northern arm"
        );
    }
}
