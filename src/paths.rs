//! The recording contract (ARCHITECTURE.md): entity paths and timelines.
//! The writer ([`crate::viz`]) and the reader ([`crate::rrd`]) both take
//! them from here; tools and tests read them. Keep them stable.

/// Sequence timeline: one tick per receding-horizon step.
pub const STEP: &str = "step";
/// Duration timeline: simulated seconds.
pub const SIM_TIME: &str = "sim_time";

/// The satellite-like picture (static).
pub const IMAGERY: &str = "world/imagery";
/// Prior map classified from the picture (static).
pub const MAP_PRIOR: &str = "world/map/prior";
/// The fused (belief) map and its risk band, when it changes.
pub const MAP_BELIEF: &str = "world/map/belief";
/// Ground truth (static; only in the "Truth" tab).
pub const MAP_TRUTH: &str = "world/map/truth";
/// True land absent from the prior map (static, gray; the Fig. 6 obstacles).
pub const MAP_UNSEEN: &str = "world/map/unseen";
/// Q, at the start and at each update.
pub const LEVEL_SET: &str = "world/level_set";
/// Sub-sampled −∇Q arrows, at each update.
pub const LEVEL_SET_GRADIENT: &str = "world/level_set/gradient";
/// The value layers, numbers the viewer shows on hover: each a grid of
/// single-channel `DepthImage` tiles (`meter` = 1) at `LAYER/tile_R_C`
/// (R from the north edge, C from the west edge, at most 256 px a side), each
/// placed by a static `Transform3D` in the map view's frame; a tile is
/// logged again only when one of its values changed. Drawn under the
/// imagery, so the pictures look as before.
pub const VALUES: &str = "world/values";
/// Q (f32), at the start and at each update: the cost-to-go the level set
/// holds, the goal cell 0.
pub const VALUES_Q: &str = "world/values/q_level_set";
/// The running cost q (f32: 0 on water, 1e3 in the near-land band, 1e6 on
/// land), with the belief masses.
pub const VALUES_RISK: &str = "world/values/risk";
/// The belief mass m({land}) (f32), logged with the belief's cadence.
pub const VALUES_LAND: &str = "world/values/belief/land";
/// The belief mass m({water}) (f32).
pub const VALUES_WATER: &str = "world/values/belief/water";
/// The belief mass m({land, water}) (f32, "unknown").
pub const VALUES_UNKNOWN: &str = "world/values/belief/unknown";
/// Gradient-descent path on Q from the vehicle (thin blue).
pub const PLAN_GLOBAL: &str = "world/plan/global";
/// The applied local trajectory (thick red).
pub const PLAN_LOCAL: &str = "world/plan/local";
/// A trajectory that failed the matching condition.
pub const PLAN_REJECTED: &str = "world/plan/rejected";
/// −∇Q at the applied trajectory's end.
pub const PLAN_TERMINAL_GRADIENT: &str = "world/plan/terminal_gradient";
/// Vehicle pose.
pub const VEHICLE: &str = "world/vehicle";
/// Executed path.
pub const VEHICLE_TRACK: &str = "world/vehicle/track";
/// Footprint of the current scan.
pub const SENSOR_SCAN: &str = "world/sensor/scan";
/// Laser returns of the current scan.
pub const SENSOR_HITS: &str = "world/sensor/hits";
/// Red squares where Q was recomputed.
pub const LEVEL_SET_UPDATES: &str = "world/events/level_set_updates";
/// Start triangle.
pub const START: &str = "world/start";
/// Goal circle.
pub const GOAL: &str = "world/goal";
/// One TextLog per matching check.
pub const EVENTS_MATCHING: &str = "events/matching";
/// The end of the run (outcome and counts).
pub const EVENTS_RUN: &str = "events/run";
/// Matching margin per step.
pub const MATCHING_MARGIN: &str = "plots/matching/margin";
/// Matching angle per step, degrees.
pub const MATCHING_ANGLE: &str = "plots/matching/angle_deg";
/// Replanning time per step, ms.
pub const TIMING_REPLAN: &str = "plots/timing/replan_ms";
/// Level-set computation time, ms.
pub const TIMING_LEVEL_SET: &str = "plots/timing/level_set_ms";
/// Scan time, ms.
pub const TIMING_SENSE: &str = "plots/timing/sense_ms";
/// Fusion time, ms.
pub const TIMING_FUSE: &str = "plots/timing/fuse_ms";
/// Whole step, ms.
pub const TIMING_STEP: &str = "plots/timing/step_ms";
/// ∫q dt of the applied plan.
pub const COST_RUNNING: &str = "plots/cost/running";
/// Q(Lx(T)) of the applied plan.
pub const COST_TERMINAL: &str = "plots/cost/terminal";
/// Total cost of the applied plan.
pub const COST_TOTAL: &str = "plots/cost/total";
/// Theorem 3.2 across steps: `J*ᵢ₊₁ − (J*ᵢ − ∫q dt)`, ≤ 0 when it holds.
pub const THEOREM_EXCESS: &str = "plots/theorem/excess";
/// Theorem 3.2 across steps: the bound `J*ᵢ − ∫q dt` the new optimum must meet.
pub const THEOREM_BOUND: &str = "plots/theorem/bound";
/// One TextLog per step where J* rose above Theorem 3.2's bound, with its cause.
pub const EVENTS_THEOREM: &str = "events/theorem";
/// Cost evaluations per step.
pub const PLAN_EVALS: &str = "plots/optimizer/evals";
/// The scenario as TOML, seed, version.
pub const META_SCENARIO: &str = "meta/scenario";

/// The run's summary as JSON, at the end.
pub const META_SUMMARY: &str = "meta/summary";
/// The executed track as full-precision CSV, at the end.
pub const META_TRACK: &str = "meta/track";

/// The paths every `rhplan run` recording must hold (CI checks these).
pub const REQUIRED: &[&str] = &[
    IMAGERY,
    MAP_PRIOR,
    MAP_BELIEF,
    MAP_TRUTH,
    LEVEL_SET,
    LEVEL_SET_GRADIENT,
    PLAN_GLOBAL,
    PLAN_LOCAL,
    PLAN_REJECTED,
    PLAN_TERMINAL_GRADIENT,
    VEHICLE,
    VEHICLE_TRACK,
    SENSOR_SCAN,
    LEVEL_SET_UPDATES,
    START,
    GOAL,
    EVENTS_MATCHING,
    MATCHING_MARGIN,
    MATCHING_ANGLE,
    TIMING_REPLAN,
    TIMING_LEVEL_SET,
    COST_TOTAL,
    META_SCENARIO,
    META_SUMMARY,
    META_TRACK,
];

/// The layers every `rhplan run` recording must hold tiles of (at
/// `LAYER/tile_R_C`).
pub const REQUIRED_TILED: &[&str] = &[
    VALUES_Q,
    VALUES_RISK,
    VALUES_LAND,
    VALUES_WATER,
    VALUES_UNKNOWN,
];
