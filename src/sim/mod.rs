//! The receding-horizon loop of the paper, one step at a time:
//!
//! ```text
//! sense (true map) → fuse (belief) → risk/q layers → optimize (Q_i terminal) → matching?
//!    ↑                                                        │ fail: update Q_i, retry, lengthen T
//!    └──────────── apply u over δ, integrate dynamics ←───────┘ pass
//! ```
//!
//! The core is pure: it reports through [`Observer`], and never touches the
//! file system or the viewer.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

mod fork;
pub mod policy;
mod setup;
mod step;

pub use fork::{check_branch, Branch, CannotBranch, Fork, ForkReport};
pub use setup::{Horizon, Maps, Mission, Setup};

use crate::grid::{Land, LandMask, Pos};
use crate::levelset::{LevelSet, UpdateStats};
use crate::map::belief::Belief;
use crate::map::Layers;
use crate::planner::matching::MatchingCheck;
use crate::planner::{shift_controls, CostInputs, LocalPlanner, Plan, Sample, Segments};
use crate::sensor::Scan;
use crate::vehicle::{State, VehicleParams};
use policy::LevelSetUpdate;

/// How a run ended (`Interrupted` by default: a run that has not ended).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    /// The vehicle entered the goal radius.
    Reached,
    /// The current map has no water route to the goal.
    Unreachable,
    /// The maximum simulated time passed.
    Timeout,
    /// Stopped from outside (a signal).
    #[default]
    Interrupted,
    /// A panic ended it (the recording says where).
    Crashed,
}

/// The header of [`Simulation::track_csv`].
pub const TRACK_CSV_HEADER: &str = "t,north,east,beta,psi,r,u,step";

/// Why the level set was computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UpdateReason {
    /// At the start, on the prior map.
    Initial,
    /// The matching condition failed on a stale level set (step (i)).
    MatchingFailed,
    /// The replanning policy's schedule (`every-step`, `periodic=…`).
    Scheduled,
    /// A branched run changed the cost, the speed or the goal
    /// ([`Simulation::branch`]).
    Branched,
}

/// What the planner did after a check.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Action {
    /// Passed: apply the plan, keep Q_i.
    Apply,
    /// Failed: recompute Q on the current map and re-optimize.
    UpdateLevelSet,
    /// Failed on an up-to-date Q: lengthen T by δ and re-optimize.
    LengthenHorizon,
    /// Failed at T_max on an up-to-date Q: apply the best plan anyway.
    ProceedWithWarning,
    /// The replanning policy does not use the matching condition: apply
    /// the plan whatever the check says.
    ApplyUnchecked,
}

impl Action {
    /// Text for the event log.
    pub fn describe(&self) -> &'static str {
        match self {
            Action::Apply => "apply plan, keep level set",
            Action::UpdateLevelSet => "update level set on current map, re-optimize",
            Action::LengthenHorizon => "level set is current: lengthen T by δ, re-optimize",
            Action::ProceedWithWarning => "WARNING: still failing at T_max, applying best plan",
            Action::ApplyUnchecked => "policy ignores matching: apply plan",
        }
    }
}

/// One matching-condition check and what followed.
#[derive(Clone, Debug)]
pub struct MatchingEvent {
    /// Step index.
    pub step: u64,
    /// Simulated time at the start of the step, s.
    pub t: f64,
    /// Which check within the step (0 = first).
    pub attempt: u32,
    /// The check.
    pub check: MatchingCheck,
    /// The optimization horizon used, s.
    pub horizon: f64,
    /// Level-set updates so far (including this step's).
    pub level_set_updates: u32,
    /// What the planner does next.
    pub action: Action,
    /// The plan that was checked.
    pub plan: Plan,
    /// The stall rule's quantity, under a policy with the rule once it has
    /// `stall_steps` steps of history (plans reaching the goal excluded).
    pub stall: Option<Stall>,
    /// The check failed on the stall rule: `check.pass` is false although
    /// (6) held.
    pub failed_on_stall: bool,
}

/// The stall rule's quantity at a check (see `replanning.stall_steps`):
/// Q at the end of the applied trajectories fell by `fell` over `steps`
/// steps; the rule fails a check that passed (6) when that is less than
/// `need` and it is `armed` (the map changed near the vehicle since Q was
/// computed).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stall {
    /// Steps looked back.
    pub steps: usize,
    /// How much Q at the trajectory end fell over them.
    pub fell: f64,
    /// The least fall that counts as progress.
    pub need: f64,
    /// The map changed within sensor range since Q was computed.
    pub armed: bool,
}

impl Stall {
    /// True when the rule fails the check.
    pub fn fails(&self) -> bool {
        self.armed && self.fell < self.need
    }
}

/// Why J* rose from one step to the next (see [`TheoremStep`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum RiseCause {
    /// Q was recomputed in this step: the terminal cost W changed.
    LevelSetUpdate,
    /// Cells within reach of the plan changed class in this step's scan:
    /// the running cost q along the old plan changed.
    NewLandNearPlan,
    /// The applied horizon differs from the previous step's.
    HorizonChanged,
    /// The previous step's plan did not pass (6) (applied with a warning,
    /// or by a policy that ignores the check): the theorem does not apply.
    PreviousCheckFailed,
    /// None of the above: the shifted previous plan, extended by its last
    /// control over [T, T + δ], went uphill on Q there (the theorem's
    /// mechanism assumes that extension satisfies (4)).
    Extension,
}

impl RiseCause {
    /// Text for the event log.
    pub fn describe(&self) -> &'static str {
        match self {
            RiseCause::LevelSetUpdate => "Q was recomputed this step",
            RiseCause::NewLandNearPlan => "new land near the plan changed q",
            RiseCause::HorizonChanged => "the horizon T changed",
            RiseCause::PreviousCheckFailed => "the previous plan did not pass (6)",
            RiseCause::Extension => "the warm start's extension over [T, T+δ] went uphill on Q",
        }
    }
}

/// Theorem 3.2's mechanism across one step. With the warm start (the
/// previous plan shifted by δ) among the candidates and (6) holding,
/// `J*ᵢ₊₁ ≤ J*ᵢ − ∫q dt` over the applied δ; `excess` is how far the
/// new optimum exceeds that bound.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TheoremStep {
    /// J*ᵢ: the previous step's applied plan's total cost.
    pub j_prev: f64,
    /// ∫q dt over the δ of the previous plan that was applied.
    pub running_applied: f64,
    /// J(warm): the cost of the warm start (previous plan shifted, its
    /// last control repeated) from the current state, on the current maps.
    pub j_warm: f64,
    /// J*ᵢ₊₁: this step's applied plan's total cost.
    pub j_now: f64,
    /// `J*ᵢ₊₁ − (J*ᵢ − ∫q dt)`: ≤ 0 when the theorem's inequality holds.
    pub excess: f64,
    /// Set when `excess` exceeds the rounding tolerance: the first cause
    /// that applies, in the order of [`RiseCause`]'s variants.
    pub rise: Option<RiseCause>,
}

/// Rounding tolerance of [`TheoremStep::excess`], relative to J*ᵢ.
pub const THEOREM_TOLERANCE: f64 = 1e-9;

impl MatchingEvent {
    /// The log line: `PASS`/`FAIL`, margin, angle, action.
    pub fn text(&self) -> String {
        let c = &self.check;
        let verdict = if c.pass { "PASS" } else { "FAIL" };
        if let Some(st) = self.stall.filter(|_| self.failed_on_stall) {
            return format!(
                "FAIL stall: Q at the trajectory end fell {:.1} in {} steps (< {:.1}) while the map changed; (6) margin={:.3} angle={:.1}° T={:.0}s step={} attempt={} action: {}",
                st.fell,
                st.steps,
                st.need,
                c.margin,
                c.angle_deg,
                self.horizon,
                self.step,
                self.attempt,
                self.action.describe()
            );
        }
        if c.goal_in_horizon {
            return format!(
                "{verdict} margin=n/a angle=n/a (goal within the horizon) T={:.0}s action: {}",
                self.horizon,
                self.action.describe()
            );
        }
        format!(
            "{verdict} margin={:.3} angle={:.1}° (max {:.1}°, q_max={:.0}) T={:.0}s step={} attempt={} action: {}",
            c.margin,
            c.angle_deg,
            c.max_angle_deg,
            c.q_max,
            self.horizon,
            self.step,
            self.attempt,
            self.action.describe()
        )
    }
}

/// Wall-clock time of each stage of one step, milliseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageTimes {
    /// Laser scan.
    pub sense_ms: f64,
    /// Fusion and cost-layer update.
    pub fuse_ms: f64,
    /// All optimizations of the step.
    pub replan_ms: f64,
    /// Level-set recomputation (0 when none).
    pub level_set_ms: f64,
    /// The whole step.
    pub step_ms: f64,
}

/// What one step did, for observers.
#[derive(Clone, Debug)]
pub struct StepReport {
    /// Step index.
    pub step: u64,
    /// Simulated time at the start of the step, s.
    pub t: f64,
    /// The state at the start of the step.
    pub start: State,
    /// The applied plan.
    pub plan: Plan,
    /// The final matching check of the applied plan.
    pub check: MatchingCheck,
    /// The executed part (δ seconds, or less at the goal).
    pub executed: Vec<Sample>,
    /// Stage timings.
    pub times: StageTimes,
    /// True when this step entered true land.
    pub collided: bool,
    /// Theorem 3.2 across the previous step and this one (`None` at the
    /// first step and after a step whose plan reached the goal).
    pub theorem: Option<TheoremStep>,
    /// The no-progress watchdog (`None` for the first
    /// [`WATCHDOG_STEPS`] steps).
    pub watchdog: Option<Watchdog>,
}

/// Counters and per-step timings of a run.
#[derive(Clone, Debug, Default)]
pub struct Stats {
    /// Level-set computations after the initial one.
    pub level_set_updates: u32,
    /// Matching checks that failed.
    pub matching_failures: u32,
    /// Steps that entered true land.
    pub collisions: u32,
    /// Executed path length, m.
    pub path_length: f64,
    /// Smallest distance from the executed path to true land, m.
    pub min_clearance: f64,
    /// Replanning time of each step, ms.
    pub replan_ms: Vec<f64>,
    /// Cost evaluations of each step (all starts, all attempts).
    pub evals: Vec<f64>,
    /// Time of each level-set computation, ms (the initial one included).
    pub level_set_ms: Vec<f64>,
    /// Steps where J* rose above Theorem 3.2's bound.
    pub theorem_rises: u32,
    /// Steps the no-progress watchdog flagged.
    pub stuck_steps: u32,
    /// Where the vehicle was when the watchdog last fired.
    pub stuck_at: Option<Pos>,
}

/// How far the global path may run through the near-land band before
/// [`PathRisk::warns`], m: about two band crossings (in and out at a
/// narrow start or goal), each `near_land_distance + inflate` = 13 m deep.
pub const PATH_BAND_WARN_M: f64 = 30.0;

/// Where the global path (descent on Q from the vehicle, 2 m steps, as
/// drawn at `world/plan/global`) runs where q forbids: the evidence for a
/// Q that routes the vessel along or through shore.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PathRisk {
    /// Length of the path, m.
    pub length_m: f64,
    /// Of it, within the near-land band (q = `near_land`), m.
    pub band_m: f64,
    /// Of it, over land (q = `land`), m.
    pub land_m: f64,
    /// Where it first enters the band or land after leaving the band the
    /// vehicle may start in.
    pub first: Option<Pos>,
}

impl PathRisk {
    /// True when the path runs more than [`PATH_BAND_WARN_M`] through the
    /// band, or over land at all.
    pub fn warns(&self) -> bool {
        self.band_m > PATH_BAND_WARN_M || self.land_m > 0.0
    }

    /// The warning line.
    pub fn text(&self) -> String {
        let at = self.first.map_or(String::new(), |p| {
            format!(", first at north {:.0} m, east {:.0} m", p.x, p.y)
        });
        format!(
            "GLOBAL PATH runs {:.0} m through the near-land band and {:.0} m over land of its {:.0} m{at}: Q routes the vessel where q forbids",
            self.band_m, self.land_m, self.length_m
        )
    }
}

/// Steps the no-progress watchdog looks back over (60 s at δ = 6 s).
pub const WATCHDOG_STEPS: usize = 10;
/// The watchdog's threshold, as a share of the distance the vehicle could
/// cover over [`WATCHDOG_STEPS`] steps: Q at the vehicle must fall by at
/// least `WATCHDOG_FRACTION · ν · δ · WATCHDOG_STEPS` (22.5 m by default).
pub const WATCHDOG_FRACTION: f64 = 0.25;

impl Watchdog {
    /// The warning line.
    pub fn text(&self, step: u64, at: Pos) -> String {
        format!(
            "NO PROGRESS steps {}-{}: Q at the vehicle fell {:.1} m in {} steps (< {:.1} m); the vehicle is at north {:.0} m, east {:.0} m",
            self.since_step, step, self.fell, self.steps, self.need, at.x, at.y
        )
    }
}

/// The no-progress watchdog's reading at a step, for every policy (it
/// only warns; the planner does not act on it): Q at the vehicle, both
/// ends read on the current Q (the least Q within `near_land_distance +
/// inflate` of the vehicle, so the near-land band's price does not count
/// as lost ground), fell by `fell` over the last `steps` steps, and
/// `stuck` when that is less than `need`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Watchdog {
    /// Steps looked back.
    pub steps: usize,
    /// The first step of the window.
    pub since_step: u64,
    /// Q(vehicle then) − Q(vehicle now), on the current Q.
    pub fell: f64,
    /// The least fall that counts as progress.
    pub need: f64,
    /// `fell < need`.
    pub stuck: bool,
    /// The first stuck step of a stuck stretch, or one [`WATCHDOG_STEPS`]
    /// after the last warning: the step to warn at.
    pub warn: bool,
}

/// The run's summary (the `--summary-json` document); the default is the
/// summary of a run that did not start.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// Seed.
    pub seed: u64,
    /// Replanning policy.
    pub policy: String,
    /// How the run ended.
    pub result: Outcome,
    /// Simulated time, s.
    pub sim_time_s: f64,
    /// Receding-horizon steps.
    pub steps: u64,
    /// Level-set recomputations after the initial one.
    pub level_set_updates: u32,
    /// Failed matching checks.
    pub matching_failures: u32,
    /// Steps where J* rose above Theorem 3.2's bound (each logged with its
    /// cause).
    pub theorem_rises: u32,
    /// Steps the no-progress watchdog flagged ([`Watchdog`]).
    pub stuck_steps: u32,
    /// Where the vehicle was (north, east, m) when the watchdog last
    /// warned: where a `timeout` run got stuck.
    pub stuck_at: Option<[f64; 2]>,
    /// Executed path length, m.
    pub path_length_m: f64,
    /// Smallest distance to true land, m (capped at the clearance search radius).
    pub min_clearance_m: f64,
    /// Steps that entered true land.
    pub collisions: u32,
    /// Wall time of the run, s.
    pub wall_time_s: f64,
    /// Median replanning time per step, ms.
    pub replan_ms_median: f64,
    /// 99th-percentile replanning time, ms.
    pub replan_ms_p99: f64,
    /// Median level-set computation time, ms (the initial one included).
    pub level_set_ms_median: f64,
    /// Total time of the level-set updates (the initial computation
    /// excluded), ms.
    pub level_set_update_ms_total: f64,
    /// Median cost evaluations per step.
    pub evals_per_step_median: f64,
    /// Where the recording went (empty when none).
    pub recording: String,
    /// Distance from the final position to the goal, m.
    pub final_distance_to_goal_m: f64,
    /// A branched run's relation to its parent (`rhplan replay --from-step`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fork: Option<ForkReport>,
}

/// Receives everything the simulation computes. Every method has a no-op
/// default; [`NoopObserver`] implements none of them.
pub trait Observer {
    /// Once, before the first step (the initial level set is ready).
    fn start(&mut self, _sim: &Simulation) {}
    /// After each level-set computation (the initial one included).
    fn level_set(&mut self, _sim: &Simulation, _reason: UpdateReason, _ms: f64) {}
    /// After a scan is fused; `changed` lists the cells whose class flipped.
    fn sensed(&mut self, _sim: &Simulation, _scan: &Scan, _changed: &[(usize, usize)]) {}
    /// After every matching check.
    fn matching(&mut self, _sim: &Simulation, _event: &MatchingEvent) {}
    /// After a step has been applied.
    fn step(&mut self, _sim: &Simulation, _report: &StepReport) {}
    /// A branched run's parameters changed before the current step
    /// ([`Fork`]); `label` says what changed.
    fn branched(&mut self, _sim: &Simulation, _label: &str) {}
    /// A branched run's track first left its parent's: at track sample
    /// `sample`, executed by step `step`.
    fn diverged(&mut self, _sim: &Simulation, _step: u64, _sample: usize) {}
    /// Once, at the end.
    fn finish(&mut self, _sim: &Simulation, _summary: &Summary) {}
}

/// An observer that ignores everything (tests, benches).
pub struct NoopObserver;
impl Observer for NoopObserver {}

/// Several observers, called in order (the recording streams, the
/// console, the figures' cuts).
pub struct Each<'a>(pub Vec<&'a mut dyn Observer>);

impl Observer for Each<'_> {
    fn start(&mut self, sim: &Simulation) {
        self.0.iter_mut().for_each(|o| o.start(sim));
    }
    fn level_set(&mut self, sim: &Simulation, reason: UpdateReason, ms: f64) {
        self.0.iter_mut().for_each(|o| o.level_set(sim, reason, ms));
    }
    fn sensed(&mut self, sim: &Simulation, scan: &Scan, changed: &[(usize, usize)]) {
        self.0.iter_mut().for_each(|o| o.sensed(sim, scan, changed));
    }
    fn matching(&mut self, sim: &Simulation, event: &MatchingEvent) {
        self.0.iter_mut().for_each(|o| o.matching(sim, event));
    }
    fn step(&mut self, sim: &Simulation, report: &StepReport) {
        self.0.iter_mut().for_each(|o| o.step(sim, report));
    }
    fn branched(&mut self, sim: &Simulation, label: &str) {
        self.0.iter_mut().for_each(|o| o.branched(sim, label));
    }
    fn diverged(&mut self, sim: &Simulation, step: u64, sample: usize) {
        self.0
            .iter_mut()
            .for_each(|o| o.diverged(sim, step, sample));
    }
    fn finish(&mut self, sim: &Simulation, summary: &Summary) {
        self.0.iter_mut().for_each(|o| o.finish(sim, summary));
    }
}

/// Search radius for the clearance figure, m.
const CLEARANCE_CAP: f64 = 100.0;

/// Sub-steps of the fine collision check of each executed segment.
const FINE_CHECKS: usize = 60;

/// What a simulation keeps of its [`Maps`]: the truth. The prior lives on
/// as the belief's one bit a cell ([`Belief::prior_land`]), so a run holds
/// no byte-a-cell copy of it.
#[derive(Clone)]
pub struct SimMaps {
    /// The ground truth the sensor sees and collisions are checked on,
    /// packed a bit a cell.
    pub truth: LandMask,
}

/// The whole simulated world and planner state.
pub struct Simulation {
    setup: Setup,
    maps: SimMaps,
    planner: LocalPlanner,
    belief: Belief,
    layers: Layers,
    /// Q, which also records the slowness it was computed on (one byte a
    /// cell: the incremental update repairs from it,
    /// [`LevelSet::marched_slowness`]).
    level_set: LevelSet,
    /// What the latest level-set update recomputed.
    last_update: Option<UpdateStats>,
    /// Bumped each time the belief's land/water classes change.
    map_version: u64,
    /// The map version the level set was computed on.
    level_set_version: u64,
    /// Simulated time of the latest level-set computation, s.
    level_set_t: f64,
    /// Q at the end of each applied plan since the latest level-set
    /// computation (plans that reach the goal excluded): the stall rule.
    terminal_history: Vec<f64>,
    /// Centers of the cells that changed class since Q was computed (kept
    /// under a policy with the stall rule only): the rule's gate looks for
    /// one within sensor range.
    changed_since_q: Vec<Pos>,
    /// The global path's risk after the latest level-set computation.
    path_risk: PathRisk,
    /// The previous applied plan, for Theorem 3.2 across steps.
    previous: Option<Applied>,
    /// The vehicle's position at the start of every step (the watchdog).
    step_starts: Vec<Pos>,
    /// The step the watchdog last warned at.
    watchdog_warned: Option<u64>,
    state: State,
    t: f64,
    step: u64,
    controls: Vec<f64>,
    track: Vec<Sample>,
    /// The step that executed each track sample (the start: 0).
    track_steps: Vec<u64>,
    stats: Stats,
    outcome: Option<Outcome>,
}

impl Simulation {
    /// Builds the world from a run's parameters and maps, and computes the
    /// initial level set on the prior map.
    pub fn new(setup: Setup, maps: Maps) -> Self {
        // The prior lives on as the belief's bits and the truth as a
        // packed mask: neither byte-a-cell grid is kept (or held through
        // the first march).
        let Maps {
            prior,
            truth: whole,
        } = maps;
        let belief = Belief::from_prior(&prior, setup.fusion);
        drop(prior);
        let truth = LandMask::from_grid(&whole);
        drop(whole);
        let goal = setup.mission.goal;
        let layers = Layers::new(belief.land(), setup.cost, setup.vehicle.speed).with_goal(goal);
        let start = setup.mission.start;
        let state = State {
            s: start.x,
            e: start.y,
            beta: 0.0,
            psi: setup.mission.heading,
            r: 0.0,
        };
        let planner = LocalPlanner {
            vehicle: setup.vehicle,
            search: setup.search,
            starts: setup.starts,
            trace: false,
            seed: setup.seed,
        };
        let count = (setup.horizon.t / setup.horizon.delta).round() as usize;
        let t0 = Instant::now();
        let level_set = level_set_of(&layers, goal);
        let ls_ms = ms(t0.elapsed());
        let stats = Stats {
            min_clearance: clearance(&truth, start, CLEARANCE_CAP),
            level_set_ms: vec![ls_ms],
            ..Stats::default()
        };
        let mut sim = Self {
            planner,
            belief,
            layers,
            level_set,
            last_update: None,
            map_version: 0,
            level_set_version: 0,
            path_risk: PathRisk::default(),
            level_set_t: 0.0,
            terminal_history: Vec::new(),
            changed_since_q: Vec::new(),
            previous: None,
            step_starts: Vec::new(),
            watchdog_warned: None,
            state,
            t: 0.0,
            step: 0,
            controls: vec![0.0; count],
            track: vec![Sample {
                t: 0.0,
                x: state,
                u: 0.0,
            }],
            track_steps: vec![0],
            stats,
            outcome: None,
            setup,
            maps: SimMaps { truth },
        };
        sim.path_risk = sim.compute_path_risk();
        sim
    }

    /// The run's parameters.
    pub fn setup(&self) -> &Setup {
        &self.setup
    }
    /// The truth (the prior is the belief's: [`Belief::prior_land`]).
    pub fn maps(&self) -> &SimMaps {
        &self.maps
    }
    /// The fused map.
    pub fn belief(&self) -> &Belief {
        &self.belief
    }
    /// The cost layers of the fused map.
    pub fn layers(&self) -> &Layers {
        &self.layers
    }
    /// The current level set Q_i.
    pub fn level_set(&self) -> &LevelSet {
        &self.level_set
    }
    /// What the latest incremental level-set update recomputed (`None`
    /// before the first one and with full updates).
    pub fn last_update(&self) -> Option<&UpdateStats> {
        self.last_update.as_ref()
    }
    /// The vehicle state.
    pub fn state(&self) -> &State {
        &self.state
    }
    /// The vehicle model.
    pub fn vehicle(&self) -> &VehicleParams {
        &self.setup.vehicle
    }
    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.t
    }
    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.step
    }
    /// The executed track (absolute times).
    pub fn track(&self) -> &[Sample] {
        &self.track
    }
    /// The step that executed each track sample (the start: 0).
    pub fn track_steps(&self) -> &[u64] {
        &self.track_steps
    }
    /// The executed track as CSV: a header, then one row per sample with
    /// t (s), north, east (m), β, ψ (rad), r (rad/s), u and the step that
    /// executed it; full precision, so equal runs give equal bytes.
    pub fn track_csv(&self) -> String {
        format!("{TRACK_CSV_HEADER}\n{}", self.track_csv_rows(0))
    }
    /// The rows of [`Self::track_csv`] from track sample `from` on (no
    /// header).
    pub fn track_csv_rows(&self, from: usize) -> String {
        let mut out = String::new();
        for (s, step) in self.track.iter().zip(&self.track_steps).skip(from) {
            let x = &s.x;
            out.push_str(&format!(
                "{},{},{},{},{},{},{},{step}\n",
                s.t, x.s, x.e, x.beta, x.psi, x.r, s.u
            ));
        }
        out
    }
    /// Counters so far.
    pub fn stats(&self) -> &Stats {
        &self.stats
    }
    /// How the run ended, once it has.
    pub fn outcome(&self) -> Option<Outcome> {
        self.outcome
    }
    /// Marks the run as ended by a panic ([`Outcome::Crashed`]).
    pub fn mark_crashed(&mut self) {
        self.outcome = Some(Outcome::Crashed);
    }
    /// True when the level set predates the latest map change.
    pub fn level_set_is_stale(&self) -> bool {
        self.level_set_version < self.map_version
    }

    fn segments(&self, count: usize) -> Segments {
        Segments {
            count,
            delta: self.setup.horizon.delta,
            substeps: self.setup.horizon.substeps,
        }
    }

    /// What the cost (3) of a trajectory reads now: the running-cost grid
    /// of the fused map, Q_i and the goal.
    pub fn cost_inputs(&self) -> CostInputs<'_> {
        CostInputs {
            q: &self.layers.q,
            level_set: &self.level_set,
            goal: self.setup.mission.goal,
            goal_radius: self.setup.mission.goal_radius,
            q_outside: self.setup.cost.land,
        }
    }

    /// Recomputes Q on the current map.
    fn update_level_set(&mut self, obs: &mut dyn Observer, reason: UpdateReason) -> f64 {
        let t0 = Instant::now();
        // Incremental: the slowness takes a few values (a palette, one byte
        // a cell), and the level set's record of the last one is exact, so
        // the update compares the two and repairs Q; a map of more values
        // (never seen) is recomputed in full, as under Full.
        let goal = self.setup.mission.goal;
        let new = match self.setup.replanning.level_set_update {
            LevelSetUpdate::Full => None,
            LevelSetUpdate::Incremental => self.layers.slowness_classes(),
        };
        self.last_update = match new {
            Some(new) => Some(self.level_set.update_classes(new)),
            None => {
                self.level_set = level_set_of(&self.layers, goal);
                None
            }
        };
        let took = ms(t0.elapsed());
        self.level_set_version = self.map_version;
        self.level_set_t = self.t;
        self.terminal_history.clear();
        self.changed_since_q.clear();
        self.stats.level_set_ms.push(took);
        if reason != UpdateReason::Initial {
            self.stats.level_set_updates += 1;
        }
        self.path_risk = self.compute_path_risk();
        obs.level_set(self, reason, took);
        took
    }

    /// How much of the global path from the vehicle ran where q forbids,
    /// computed once after each level-set computation (the initial one
    /// included), from where the vehicle was then.
    pub fn global_path_risk(&self) -> PathRisk {
        self.path_risk
    }

    fn compute_path_risk(&self) -> PathRisk {
        let path = self
            .level_set
            .descent_path(self.state.position(), 2.0, 4000.0);
        let inputs = self.cost_inputs();
        let cost = &self.setup.cost;
        let mut risk = PathRisk {
            length_m: 0.0,
            band_m: 0.0,
            land_m: 0.0,
            first: None,
        };
        let mut left_start_band = false;
        for w in path.windows(2) {
            let len = (w[1] - w[0]).norm();
            let q = inputs.q_at((w[0] + w[1]) * 0.5);
            risk.length_m += len;
            let risky = q >= cost.near_land;
            if !risky {
                left_start_band = true;
            }
            if q >= cost.land {
                risk.land_m += len;
            } else if risky {
                risk.band_m += len;
            }
            if risky && left_start_band && risk.first.is_none() {
                risk.first = Some(w[0]);
            }
        }
        risk
    }

    /// True when no water route joins the vehicle to the goal on the
    /// current map: a search from the goal through level-set water (land
    /// inflated as for Q; [`water_joins`]) reaches no water cell within
    /// `inflate + 2h` of the vehicle (the vehicle itself may sit inside the
    /// inflation).
    pub fn goal_unreachable(&self) -> bool {
        let q = self.layers.q.geometry();
        let (Some(goal), Some((r0, c0))) = (
            q.cell_of(self.setup.mission.goal),
            q.cell_of(self.state.position()),
        ) else {
            return true;
        };
        let h = q.cell();
        let reach = ((self.setup.cost.inflate + 2.0 * h) / h).ceil() as usize;
        let near = [
            r0.saturating_sub(reach),
            (r0 + reach).min(q.rows() - 1),
            c0.saturating_sub(reach),
            (c0 + reach).min(q.cols() - 1),
        ];
        let water = |r: usize, c: usize| self.layers.is_level_set_water(r, c);
        !water_joins(q.rows(), q.cols(), water, goal, near)
    }

    /// Records every evaluation of the optimizer's searches in each plan's
    /// candidates (`--debug-optimizer`; about doubles the planning work and
    /// changes nothing else).
    pub fn trace_search(&mut self, on: bool) {
        self.planner.trace = on;
    }

    /// The solve the next step would start with (base horizon, warm start
    /// from the last plan), without changing anything: for benchmarks and
    /// debugging.
    pub fn replan(&self) -> Plan {
        let count = (self.setup.horizon.t / self.setup.horizon.delta).round() as usize;
        let warm = shift_controls(&self.controls, count);
        self.planner.solve(
            &self.state,
            &warm,
            self.segments(count),
            &self.cost_inputs(),
            self.step,
        )
    }

    /// The summary as of now.
    pub fn summary(&self, wall: Duration, recording: &str) -> Summary {
        let s = &self.stats;
        Summary {
            scenario: self.setup.name.clone(),
            seed: self.setup.seed,
            policy: self.setup.replanning.policy.to_string(),
            result: self.outcome.unwrap_or_default(),
            sim_time_s: self.t,
            steps: self.step,
            level_set_updates: s.level_set_updates,
            matching_failures: s.matching_failures,
            theorem_rises: s.theorem_rises,
            stuck_steps: s.stuck_steps,
            stuck_at: s.stuck_at.map(|p| [p.x, p.y]),
            path_length_m: s.path_length,
            min_clearance_m: s.min_clearance,
            collisions: s.collisions,
            wall_time_s: wall.as_secs_f64(),
            replan_ms_median: percentile(&s.replan_ms, 0.5),
            replan_ms_p99: percentile(&s.replan_ms, 0.99),
            level_set_ms_median: percentile(&s.level_set_ms, 0.5),
            level_set_update_ms_total: s.level_set_ms.iter().skip(1).fold(0.0, |a, b| a + b),
            evals_per_step_median: percentile(&s.evals, 0.5),
            recording: recording.to_owned(),
            final_distance_to_goal_m: (self.state.position() - self.setup.mission.goal).norm(),
            fork: None,
        }
    }
}

/// The applied plan of a step, as the next step's Theorem 3.2 check needs it.
#[derive(Clone, Copy, Debug)]
struct Applied {
    /// Its total cost J*.
    j: f64,
    /// ∫q dt over its applied δ (the same sum as its running cost's first
    /// segment).
    running_applied: f64,
    /// Its segment count.
    count: usize,
    /// It passed (6).
    passed: bool,
}

/// Options of [`run`].
#[derive(Clone, Copy, Default)]
pub struct RunOptions<'a> {
    /// Called after every step: where a caller paces the run (the core
    /// never sleeps). It should return promptly once `stop` is set.
    pub after_step: Option<&'a dyn Fn(&Simulation)>,
    /// Checked between steps; when set the run ends as `interrupted`.
    pub stop: Option<&'a AtomicBool>,
    /// Stop (as `interrupted`) after this many steps, to look at one moment.
    pub max_steps: Option<u64>,
    /// Record every evaluation of the optimizer's searches
    /// ([`Simulation::trace_search`]).
    pub trace_search: bool,
    /// Branch from a parent's track ([`Fork`]).
    pub fork: Option<&'a Fork>,
    /// Where the recording goes, for the summary (empty when nowhere).
    pub recording: &'a str,
}

/// Runs the loop to its end and returns the summary.
pub fn run(sim: &mut Simulation, obs: &mut dyn Observer, opts: RunOptions) -> Summary {
    let wall0 = Instant::now();
    if opts.trace_search {
        sim.trace_search(true);
    }
    obs.start(sim);
    obs.level_set(sim, UpdateReason::Initial, sim.stats.level_set_ms[0]);
    if sim.goal_unreachable() {
        sim.outcome = Some(Outcome::Unreachable);
    }
    let mut fork = opts.fork.map(ForkTracker::new);
    while sim.outcome.is_none() {
        if opts.stop.is_some_and(|s| s.load(Ordering::Relaxed))
            || opts.max_steps.is_some_and(|n| sim.step >= n)
        {
            sim.outcome = Some(Outcome::Interrupted);
            break;
        }
        if let Some(f) = fork.as_mut() {
            if !f.before_step(sim, obs) {
                sim.outcome = Some(Outcome::Interrupted);
                break;
            }
        }
        sim.step(obs);
        if let Some(f) = fork.as_mut() {
            f.after_step(sim, obs);
        }
        if let Some(after) = opts.after_step {
            after(sim);
        }
    }
    let mut summary = sim.summary(wall0.elapsed(), opts.recording);
    summary.fork = fork.map(|f| f.finish(sim));
    obs.finish(sim, &summary);
    summary
}

/// Applies a [`Fork`]'s branches and watches where the run leaves the
/// parent's track.
struct ForkTracker<'a> {
    fork: &'a Fork,
    next: usize,
    /// Track samples already found equal to the parent's.
    same: usize,
    report: ForkReport,
}

impl<'a> ForkTracker<'a> {
    fn new(fork: &'a Fork) -> Self {
        Self {
            fork,
            next: 0,
            same: 0,
            report: ForkReport {
                from_step: fork.from_step,
                retraced_parent: true,
                first_difference_step: None,
                first_difference_sample: None,
            },
        }
    }

    /// Applies the branches due at this step; false when the run must stop
    /// (it did not retrace the parent, or a change is impossible).
    fn before_step(&mut self, sim: &mut Simulation, obs: &mut dyn Observer) -> bool {
        while let Some(b) = self
            .fork
            .branches
            .get(self.next)
            .filter(|b| b.at <= sim.step)
        {
            if b.at == self.fork.from_step {
                if let Some(k) = sim.first_difference(&self.fork.parent, 0) {
                    self.report.retraced_parent = false;
                    self.note(sim, k);
                    return false;
                }
            }
            if sim.branch(b.setup.clone(), obs).is_err() {
                self.report.retraced_parent = false;
                return false;
            }
            obs.branched(sim, &b.label);
            self.next += 1;
        }
        true
    }

    fn after_step(&mut self, sim: &Simulation, obs: &mut dyn Observer) {
        if self.report.first_difference_sample.is_some() || sim.step <= self.fork.from_step {
            return;
        }
        let parent = &self.fork.parent;
        // Only the samples since the last step are new.
        let k = sim
            .first_difference(parent, self.same)
            .or((sim.track.len() > parent.len()).then_some(parent.len()));
        self.same = sim.track.len().min(parent.len());
        if let Some(k) = k {
            self.note(sim, k);
            obs.diverged(sim, sim.track_steps[k.min(sim.track_steps.len() - 1)], k);
        }
    }

    fn note(&mut self, sim: &Simulation, k: usize) {
        self.report.first_difference_sample = Some(k);
        self.report.first_difference_step = sim.track_steps.get(k).copied().or(Some(sim.step));
    }

    fn finish(mut self, sim: &Simulation) -> ForkReport {
        // The parent went on after the fork ended: they differ there.
        if self.report.first_difference_sample.is_none()
            && self.report.retraced_parent
            && self.fork.parent.len() > sim.track.len()
        {
            self.report.first_difference_sample = Some(sim.track.len());
            self.report.first_difference_step = Some(sim.step + 1);
        }
        self.report
    }
}

/// The level set of `layers`' slowness for `goal`, marched on its palette
/// (one byte a cell) when it has one.
pub(crate) fn level_set_of(layers: &Layers, goal: Pos) -> LevelSet {
    match layers.slowness_classes() {
        Some(classes) => LevelSet::compute_classes(classes, goal),
        None => LevelSet::compute(&layers.slowness(), goal),
    }
}

/// True when a 4-connected path of `water` cells (of a `rows` × `cols`
/// grid) joins the cell `from` to a cell of the box `near` (rows
/// `near[0]..=near[1]`, columns `near[2]..=near[3]`, inside the grid): the
/// box meets the water component of `from` (empty when `from` is not
/// water), as a flood fill of that whole component would tell.
///
/// The search is best-first, the cell nearest the box (rows plus columns
/// to go) expanded first, and stops at the box: on a river it follows the
/// water towards the vessel instead of filling every water cell of the map
/// (50 M cells at 1/7 m), and it marks cells in a bit set (1 bit a cell,
/// not a byte). Only a box the water does not reach costs the whole
/// component.
fn water_joins(
    rows: usize,
    cols: usize,
    water: impl Fn(usize, usize) -> bool,
    from: (usize, usize),
    near: [usize; 4],
) -> bool {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;
    let [r_lo, r_hi, c_lo, c_hi] = near;
    let to_go = |r: usize, c: usize| {
        (r_lo.saturating_sub(r) + r.saturating_sub(r_hi))
            + (c_lo.saturating_sub(c) + c.saturating_sub(c_hi))
    };
    if !water(from.0, from.1) {
        return false;
    }
    let mut seen = vec![0u64; (rows * cols).div_ceil(64)];
    let mut mark = |k: usize| {
        let (w, b) = (k / 64, 1u64 << (k % 64));
        let new = seen[w] & b == 0;
        seen[w] |= b;
        new
    };
    mark(from.0 * cols + from.1);
    let mut heap = BinaryHeap::from([Reverse((to_go(from.0, from.1), from.0, from.1))]);
    while let Some(Reverse((d, r, c))) = heap.pop() {
        if d == 0 {
            return true;
        }
        let around = [
            (r > 0).then(|| (r - 1, c)),
            (r + 1 < rows).then_some((r + 1, c)),
            (c > 0).then(|| (r, c - 1)),
            (c + 1 < cols).then_some((r, c + 1)),
        ];
        for (nr, nc) in around.into_iter().flatten() {
            if mark(nr * cols + nc) && water(nr, nc) {
                heap.push(Reverse((to_go(nr, nc), nr, nc)));
            }
        }
    }
    false
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn is_land(truth: &impl Land, p: Pos) -> bool {
    truth.cell_of(p).is_none_or(|(r, c)| truth.is_land(r, c))
}

/// Distance from `p` to the nearest true land cell (its square), capped.
///
/// Rows are searched outwards from `p`'s, and in each row only the columns
/// that could still beat the best distance so far: the minimum is that of
/// the whole `cap` window (the skipped cells are no nearer), at a cost that
/// grows with the clearance rather than with the cap (on a 0.14 m grid the
/// 50 m window is 500 k cells a step).
fn clearance(truth: &impl Land, p: Pos, cap: f64) -> f64 {
    let h = truth.cell();
    let reach = (cap / h).ceil() as isize;
    let Some((r, c)) = truth.cell_of(p) else {
        return 0.0;
    };
    let mut best = cap;
    let band = |rr: isize| {
        // Distance from p to the row band of cells rr.
        let lo = rr as f64 * h;
        (lo - p.x).max(p.x - (lo + h)).max(0.0)
    };
    for k in 0..=reach {
        // Each side's rows only get further from p.
        if band(r as isize - k) >= best && band(r as isize + k) >= best {
            break;
        }
        let rows: &[isize] = if k == 0 { &[0] } else { &[-k, k] };
        for &dr in rows {
            let rr = r as isize + dr;
            let dy = band(rr);
            if dy >= best {
                continue;
            }
            // Only columns whose band lies within `best` of p can beat it.
            let span = ((best / h).ceil() as isize + 1).min(reach);
            for dc in -span..=span {
                let cc = c as isize + dc;
                let lo = cc as f64 * h;
                let dx = (lo - p.y).max(p.y - (lo + h)).max(0.0);
                let d = (dx * dx + dy * dy).sqrt();
                if d < best && (!truth.contains(rr, cc) || truth.is_land(rr as usize, cc as usize))
                {
                    best = d;
                }
            }
        }
    }
    best
}

/// The q-th quantile (nearest rank) of `v`; 0 for an empty slice.
pub fn percentile(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let k = ((q * s.len() as f64).ceil() as usize).clamp(1, s.len()) - 1;
    s[k]
}

#[cfg(test)]
mod tests {
    use super::policy::Policy;
    use super::*;
    use crate::grid::Grid;
    use crate::map::belief::FusionParams;
    use crate::sensor::LaserScanner;

    #[test]
    fn clearance_is_the_distance_to_the_nearest_land_square() {
        let mut g = Grid::new(50, 50, 1.0, false);
        g.set(20, 30, true);
        // From (20.5, 20.5) to the square [20,21]×[30,31]: 9.5 m east.
        assert!((clearance(&g, Pos::new(20.5, 20.5), 100.0) - 9.5).abs() < 1e-12);
        // Inside land: 0. Capped far away (grid edge counts as land: 20.5 m).
        assert_eq!(clearance(&g, Pos::new(20.5, 30.5), 100.0), 0.0);
        assert!((clearance(&g, Pos::new(25.0, 10.0), 5.0) - 5.0).abs() < 1e-12);
    }

    #[test]
    fn clearance_is_the_minimum_over_the_whole_window_bit_for_bit() {
        // The search outwards with pruning against every cell of the cap
        // window, on random maps, cells and points (the grid edge included).
        let brute = |truth: &Grid<bool>, p: Pos, cap: f64| {
            let h = truth.cell();
            let reach = (cap / h).ceil() as isize;
            let Some((r, c)) = truth.cell_of(p) else {
                return 0.0;
            };
            let mut best = cap;
            for dr in -reach..=reach {
                for dc in -reach..=reach {
                    let (rr, cc) = (r as isize + dr, c as isize + dc);
                    let (lr, lc) = (rr as f64 * h, cc as f64 * h);
                    let dy = (lr - p.x).max(p.x - (lr + h)).max(0.0);
                    let dx = (lc - p.y).max(p.y - (lc + h)).max(0.0);
                    let d = (dx * dx + dy * dy).sqrt();
                    if d < best && (!truth.contains(rr, cc) || *truth.get(rr as usize, cc as usize))
                    {
                        best = d;
                    }
                }
            }
            best
        };
        let rng = &mut crate::rng::seeded(5);
        for case in 0..300 {
            let h = [1.0, 0.25, 0.7][case % 3];
            let (rows, cols) = (
                5 + crate::rng::below(rng, 60),
                5 + crate::rng::below(rng, 60),
            );
            let mut g = Grid::new(rows, cols, h, false);
            let per_mille = [2, 20, 200][(case / 3) % 3];
            for k in 0..g.len() {
                if crate::rng::below(rng, 1000) < per_mille {
                    g.data_mut()[k] = true;
                }
            }
            let e = g.extent();
            let p = Pos::new(crate::rng::unit(rng) * e.x, crate::rng::unit(rng) * e.y);
            let cap = [3.0, 10.0, 100.0][crate::rng::below(rng, 3)];
            let (a, b) = (clearance(&g, p, cap), brute(&g, p, cap));
            assert_eq!(a.to_bits(), b.to_bits(), "case {case}: {a} vs {b}");
        }
    }

    /// A 120 × 400 m water map walled by land, start at (60, 100), with
    /// the given policy.
    fn open_water(policy: Policy) -> Simulation {
        let mut prior = Grid::new(120, 400, 1.0, false);
        for c in 0..400 {
            prior.set(0, c, true);
            prior.set(119, c, true);
        }
        let setup = Setup {
            name: "open water".into(),
            seed: 1,
            mission: Mission {
                start: Pos::new(60.0, 100.0),
                heading: std::f64::consts::FRAC_PI_2,
                goal: Pos::new(60.0, 380.0),
                goal_radius: 10.0,
                max_sim_time: 3000.0,
            },
            vehicle: VehicleParams::default(),
            horizon: Horizon::default(),
            cost: crate::map::CostParams::default(),
            search: crate::planner::hooke_jeeves::HookeJeeves::default(),
            starts: 6,
            scanner: LaserScanner::default(),
            fusion: FusionParams::default(),
            replanning: policy::Replanning {
                policy,
                ..Default::default()
            },
        };
        let maps = Maps {
            truth: prior.clone(),
            prior,
        };
        Simulation::new(setup, maps)
    }

    /// The stall rule's gate: Q at the trajectory end has not fallen over
    /// the last 6 steps, but only a map change within sensor range (80 m)
    /// of the vessel arms the rule, and only under `matching+stall`.
    #[test]
    fn the_stall_rule_is_armed_only_by_map_changes_near_the_vehicle() {
        for policy in [Policy::MatchingStall, Policy::Matching] {
            let mut sim = open_water(policy);
            let plan = sim.replan();
            assert!(!plan.cost.reaches_goal);
            sim.terminal_history = vec![plan.cost.terminal; 6];
            let fails = |sim: &Simulation| sim.stall(&plan).is_some_and(|s| s.fails());
            assert!(!fails(&sim), "no map change");
            sim.changed_since_q = vec![Pos::new(60.5, 250.5)]; // 150 m away
            assert!(!fails(&sim), "a change far away");
            sim.changed_since_q.push(Pos::new(60.5, 160.5)); // 60 m away
            let stall = sim.stall(&plan);
            if policy == Policy::MatchingStall {
                let st = stall.expect("the rule's quantity under its policy");
                assert!(st.fails(), "a change within sensor range arms the rule");
                assert_eq!((st.steps, st.fell, st.armed), (6, 0.0, true));
                assert!((st.need - 0.2 * 1.5 * 6.0 * 6.0).abs() < 1e-12);
            } else {
                assert_eq!(stall, None, "the paper's rule has no stall check");
            }
        }
    }

    #[test]
    fn percentile_nearest_rank() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(percentile(&v, 0.5), 50.0);
        assert_eq!(percentile(&v, 0.99), 99.0);
        assert_eq!(percentile(&[], 0.5), 0.0);
    }

    #[test]
    fn water_joins_is_the_flood_fill_of_the_goals_water() {
        // Random maps of water and land (a few densities, so some boxes are
        // cut off and some are not), random starts and boxes: the answer of
        // a whole flood fill from the start.
        let mut rng = crate::rng::seeded(0x9E37_79B9_7F4A_7C15);
        let mut next = move |n: usize| crate::rng::below(&mut rng, n);
        let (mut joined, mut apart) = (0, 0);
        for round in 0..400 {
            let (rows, cols) = (1 + next(40), 1 + next(40));
            let land_pct = [30, 40, 45, 55][round % 4];
            let wet: Vec<bool> = (0..rows * cols).map(|_| next(100) >= land_pct).collect();
            let water = |r: usize, c: usize| wet[r * cols + c];
            let from = (next(rows), next(cols));
            let (ra, rb, ca, cb) = (next(rows), next(rows), next(cols), next(cols));
            let near = [ra.min(rb), ra.max(rb), ca.min(cb), ca.max(cb)];
            let mut seen = vec![false; rows * cols];
            let mut stack = Vec::new();
            if water(from.0, from.1) {
                seen[from.0 * cols + from.1] = true;
                stack.push(from);
            }
            let g = Grid::new(rows, cols, 1.0, false);
            while let Some((r, c)) = stack.pop() {
                for (nr, nc) in g.neighbours4(r, c) {
                    if !seen[nr * cols + nc] && water(nr, nc) {
                        seen[nr * cols + nc] = true;
                        stack.push((nr, nc));
                    }
                }
            }
            let want = (near[0]..=near[1]).any(|r| (near[2]..=near[3]).any(|c| seen[r * cols + c]));
            assert_eq!(
                water_joins(rows, cols, water, from, near),
                want,
                "round {round}: {rows}×{cols}, from {from:?}, box {near:?}"
            );
            if want {
                joined += 1;
            } else {
                apart += 1;
            }
        }
        assert!(joined > 50 && apart > 50, "{joined} joined, {apart} apart");
    }
}
