//! The recording contract (ARCHITECTURE.md): entity paths and timelines.
//! The writer ([`crate::viz`]) and the reader ([`crate::rrd`]) both take
//! them from here; tools and tests read them. Keep them stable.

/// Sequence timeline: one tick per receding-horizon step.
pub const STEP: &str = "step";
/// Duration timeline: simulated seconds.
pub const SIM_TIME: &str = "sim_time";

/// The satellite-like picture (static). Like every picture layer
/// ([`PICTURES`]) it is logged as PNG tiles of at most 2048 px a side at
/// `LAYER/tile_R_C` (R from the north edge, C from the west edge), each
/// placed by a static `Transform3D` (none for `tile_0_0` on a 1 m map), and,
/// when the picture needs more than one tile, a downsampled `LAYER/overview`
/// (≤ 2048 px, scaled to the map's extent) drawn under all the tiles; an
/// update re-logs only the tiles that changed (`viz::pictures`). The
/// imagery and truth tiles are what `rhplan replay` rebuilds the run's
/// pictures from.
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
/// The picture layers: tiles (and an overview) below each of these paths.
pub const PICTURES: &[&str] = &[
    IMAGERY, MAP_PRIOR, MAP_BELIEF, MAP_TRUTH, MAP_UNSEEN, LEVEL_SET,
];
/// The value layers, numbers the viewer shows on hover: each a grid of
/// single-channel `DepthImage` tiles (`meter`: hovering shows the value) at
/// `LAYER/tile_R_C` (R from the north edge, C from the west edge, at most
/// 512 px a side), each placed by a static `Transform3D` in the map's
/// frame; a tile is logged again only when one of its values changed.
/// Shown in their own view, "Values", not in the map view.
pub const VALUES: &str = "world/values";
/// Q (f32, f64 beyond f32's range; 10 fraction bits kept below the price
/// of one land cell, 4 above: `viz::grids::QCell`), at the start and at
/// each update: the cost-to-go the level set holds, the goal cell 0, +∞
/// where unreachable.
pub const VALUES_Q: &str = "world/values/q_level_set";
/// The running cost q (f32: 0 on water, 1e3 in the near-land band, 1e6 on
/// land), with the belief masses.
pub const VALUES_RISK: &str = "world/values/risk";
/// The belief mass m({land}) (bytes of 1/250 shown as the mass: `meter` =
/// 250), logged at most every 30 steps and at updates, failures, the end.
pub const VALUES_LAND: &str = "world/values/belief/land";
/// The belief mass m({water}) (as m({land})).
pub const VALUES_WATER: &str = "world/values/belief/water";
/// The belief mass m({land, water}) ("unknown", as m({land})).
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
/// A georeferenced run on the Earth (latitude/longitude, the Map view);
/// only for maps with a georeference (a GeoTIFF).
pub const GEO: &str = "geo";
/// Start and goal (static `GeoPoints`).
pub const GEO_START_GOAL: &str = "geo/start_goal";
/// Vehicle position (`GeoPoints`).
pub const GEO_VEHICLE: &str = "geo/vehicle";
/// Executed path (`GeoLineStrings`).
pub const GEO_TRACK: &str = "geo/track";
/// The applied local trajectory (`GeoLineStrings`).
pub const GEO_PLAN_LOCAL: &str = "geo/plan/local";
/// A trajectory that failed the matching condition (`GeoLineStrings`).
pub const GEO_PLAN_REJECTED: &str = "geo/plan/rejected";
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

/// The recording property (Rerun's `__properties/rhplan`, static) that
/// names the run, so a directory of recordings served by `rerun server -d`
/// can be filtered: `scenario`, `seed` and `policy` from the start,
/// `result`, `steps`, `level_set_updates`, `matching_failures` and
/// `collisions` at the end.
pub const PROPERTIES: &str = "rhplan";
/// The entity Rerun stores [`PROPERTIES`] at.
pub const PROPERTIES_ENTITY: &str = "__properties/rhplan";
/// Property fields: the scenario's name (text) …
pub const PROPERTY_SCENARIO: &str = "scenario";
/// … the seed (count) …
pub const PROPERTY_SEED: &str = "seed";
/// … the replanning policy (text) …
pub const PROPERTY_POLICY: &str = "policy";
/// … at the end: the result (`reached`, `unreachable`, `timeout`,
/// `interrupted`; text) …
pub const PROPERTY_RESULT: &str = "result";
/// … the steps (count) …
pub const PROPERTY_STEPS: &str = "steps";
/// … the level-set updates (count) …
pub const PROPERTY_UPDATES: &str = "level_set_updates";
/// … the failed matching checks (count) …
pub const PROPERTY_FAILURES: &str = "matching_failures";
/// … and the collisions (count).
pub const PROPERTY_COLLISIONS: &str = "collisions";

/// The run's summary as JSON, at the end.
pub const META_SUMMARY: &str = "meta/summary";
/// The executed track as full-precision CSV, at the end.
pub const META_TRACK: &str = "meta/track";
/// The same CSV's rows (no header) as they are executed: one TextLog per
/// step (the start sample at step 0), so a recording that never reached
/// its end still holds its track up to its last step.
pub const META_TRACK_ROWS: &str = "meta/track_rows";
/// A branched run (`rhplan replay --from-step`): its parent (file,
/// recording id, step) and the changes, with a JSON block that
/// reproduces it.
pub const META_FORK: &str = "meta/fork";
/// A branched run's INFO lines: where it branched and where its track
/// first left the parent's.
pub const EVENTS_FORK: &str = "events/fork";
/// A branched run's lane: re-simulated parent, changed, differs.
pub const STATE_FORK: &str = "state/fork";

/// Every attempt's margin of (6), one point per check (failures below 0).
pub const MATCHING_ATTEMPTS: &str = "plots/matching/attempts";
/// The applied plan's margin on a signed-log scale, sign(m)·log10(1 + |m|),
/// so a −1000 near-land failure and a +1.5 pass are both readable.
pub const MATCHING_SYMLOG_MARGIN: &str = "plots/matching/symlog/margin";
/// Every attempt's margin on that scale.
pub const MATCHING_SYMLOG_ATTEMPTS: &str = "plots/matching/symlog/attempts";
/// The zero line of the margin plots: a check passes on or above it.
pub const MATCHING_ZERO: &str = "plots/matching/zero";
/// The stall rule's quantity: how far Q at the trajectory end fell over
/// the last `stall_steps` steps (policies with the rule only).
pub const STALL_FELL: &str = "plots/stall/fell";
/// The stall rule's threshold on that fall.
pub const STALL_NEED: &str = "plots/stall/need";
/// The step's matching outcome as a state lane: pass, fail → Q updated,
/// fail → horizon lengthened, fail → proceeding, unchecked.
pub const STATE_MATCHING: &str = "state/matching";
/// The applied local plans of the previous [`TRAIL_STEPS`] steps, fading
/// with age (the newest most opaque): how the plan changed from step to
/// step.
pub const PLAN_TRAIL: &str = "world/plan/trail";
/// Steps in [`PLAN_TRAIL`].
pub const TRAIL_STEPS: usize = 8;
/// Every optimizer start's final trajectory of the applied plan, labelled
/// with its start, costs and evaluations; the winner drawn thick.
pub const PLAN_CANDIDATES: &str = "world/plan/candidates";
/// `--debug-optimizer`: the trajectory end of every cost evaluation of the
/// step's searches, coloured by cost.
pub const PLAN_SEARCH: &str = "world/plan/search";
/// Which start won (0 = warm, 1 = straight, 2 = hard right, 3 = hard left,
/// 4… = random).
pub const OPTIMIZER_WINNER: &str = "plots/optimizer/winner";
/// Both sides of (6) over the applied plan's window [T − δ, T], at the
/// check's samples (bar charts over t): the margin −∇W·ẋ − q …
pub const INEQUALITY_MARGIN: &str = "plots/inequality/margin";
/// … the right side −∇W·ẋ …
pub const INEQUALITY_RATE: &str = "plots/inequality/rate";
/// … and the left side q.
pub const INEQUALITY_Q: &str = "plots/inequality/q";
/// q along the whole applied plan (bar chart over t).
pub const INEQUALITY_Q_PLAN: &str = "plots/inequality/q_along_plan";

/// A WARN line when, after a level-set computation, the global path runs
/// more than 30 m through the near-land band or over land at all.
pub const EVENTS_GLOBAL_PATH: &str = "events/global_path";
/// How far the global path runs through the near-land band, m, at each
/// level-set computation.
pub const GLOBAL_PATH_BAND: &str = "plots/global_path/band_m";
/// The no-progress watchdog's WARN lines (every policy).
pub const EVENTS_WATCHDOG: &str = "events/watchdog";
/// The watchdog's quantity: how far Q at the vehicle fell over the last
/// `WATCHDOG_STEPS` steps, on the current Q …
pub const WATCHDOG_FELL: &str = "plots/watchdog/fell";
/// … and its threshold.
pub const WATCHDOG_NEED: &str = "plots/watchdog/need";

/// The paths every `rhplan run` recording must hold (CI checks these).
pub const REQUIRED: &[&str] = &[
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
    MATCHING_ATTEMPTS,
    MATCHING_ZERO,
    MATCHING_SYMLOG_MARGIN,
    MATCHING_SYMLOG_ATTEMPTS,
    MATCHING_ANGLE,
    STATE_MATCHING,
    PLAN_TRAIL,
    WATCHDOG_FELL,
    WATCHDOG_NEED,
    GLOBAL_PATH_BAND,
    PLAN_CANDIDATES,
    OPTIMIZER_WINNER,
    INEQUALITY_MARGIN,
    INEQUALITY_RATE,
    INEQUALITY_Q,
    INEQUALITY_Q_PLAN,
    TIMING_REPLAN,
    TIMING_LEVEL_SET,
    COST_TOTAL,
    META_SCENARIO,
    META_SUMMARY,
    META_TRACK,
    META_TRACK_ROWS,
    PROPERTIES_ENTITY,
];

/// The layers every `rhplan run` recording must hold tiles of (at
/// `LAYER/tile_R_C`) as `DepthImage`s; the picture layers ([`PICTURES`])
/// hold PNG tiles there.
pub const REQUIRED_TILED: &[&str] = &[
    VALUES_Q,
    VALUES_RISK,
    VALUES_LAND,
    VALUES_WATER,
    VALUES_UNKNOWN,
];
