//! What a run needs, in the core's own types. The scenario layer
//! ([`crate::config`]) reads files and pictures into a [`Setup`] and
//! [`Maps`]; the core never sees a file, a picture or a TOML key.

use crate::grid::{Grid, Pos};
use crate::map::belief::FusionParams;
use crate::map::CostParams;
use crate::planner::hooke_jeeves::HookeJeeves;
use crate::sensor::LaserScanner;
use crate::vehicle::VehicleParams;

use super::policy::Replanning;

/// Optimization and implementation horizons.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Horizon {
    /// Optimization horizon T, seconds (paper: 60).
    pub t: f64,
    /// Implementation horizon δ = length of one control segment, seconds (paper: 6).
    pub delta: f64,
    /// T may be lengthened by δ up to this when matching fails on a fresh level set.
    pub t_max: f64,
    /// Integration sub-steps per segment (cost and matching are sampled there).
    pub substeps: usize,
}

impl Default for Horizon {
    fn default() -> Self {
        Self {
            t: 60.0,
            delta: 6.0,
            t_max: 120.0,
            substeps: 6,
        }
    }
}

/// Start, goal and how a run ends.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mission {
    /// Start (north, east), m.
    pub start: Pos,
    /// Initial heading ψ, radians from north toward east.
    pub heading: f64,
    /// Goal ξ (north, east), m.
    pub goal: Pos,
    /// The goal counts as reached within this distance, m.
    pub goal_radius: f64,
    /// The run ends with `timeout` after this much simulated time, s.
    pub max_sim_time: f64,
}

/// Every parameter of a run.
#[derive(Clone, Debug, PartialEq)]
pub struct Setup {
    /// Name, for the summary.
    pub name: String,
    /// Seed of the optimizer's random restarts.
    pub seed: u64,
    /// Start, goal, ending conditions.
    pub mission: Mission,
    /// The USV model.
    pub vehicle: VehicleParams,
    /// Horizons.
    pub horizon: Horizon,
    /// Running cost and level-set risk.
    pub cost: CostParams,
    /// The Hooke–Jeeves search of each start.
    pub search: HookeJeeves,
    /// Starts solved in parallel.
    pub starts: usize,
    /// The laser line scanner.
    pub scanner: LaserScanner,
    /// Dempster–Shafer masses.
    pub fusion: FusionParams,
    /// When and how Q is recomputed.
    pub replanning: Replanning,
}

/// The two maps of a run (true = land), on one grid.
#[derive(Clone)]
pub struct Maps {
    /// The prior map the level set starts from.
    pub prior: Grid<bool>,
    /// The ground truth the sensor sees and collisions are checked on.
    pub truth: Grid<bool>,
}
