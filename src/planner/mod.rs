//! The local planner: the cost (3) of a piecewise-constant control sequence,
//! Hooke–Jeeves over it with parallel restarts, and the matching condition (6).

pub mod hooke_jeeves;
pub mod matching;

use rayon::prelude::*;

use crate::grid::{ClassGrid, Pos};
use crate::levelset::LevelSet;
use crate::rng;
use std::ops::ControlFlow;

use crate::vehicle::{CourseState, SegmentStepper, State, VehicleParams};
use hooke_jeeves::{HookeJeeves, Objective};

/// One sample of a trajectory: the state at time `t` (seconds from the start
/// of the optimization interval) under control `u`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// Time since the start of the interval, s.
    pub t: f64,
    /// The vehicle state.
    pub x: State,
    /// The control applied over the sub-step that ended here.
    pub u: f64,
}

/// What the cost of a trajectory reads: the running-cost grid q on the
/// current map, the terminal cost Q_i and the goal.
#[derive(Clone, Copy)]
pub struct CostInputs<'a> {
    /// Running cost per second, per cell (current fused map). Must be ≥ 0,
    /// like `q_outside` and the level set: the optimizer stops a rollout
    /// once its running cost alone reaches the cost it must beat.
    pub q: &'a ClassGrid,
    /// Terminal cost W_i(x) = Q_i(Lx).
    pub level_set: &'a LevelSet,
    /// Goal ξ.
    pub goal: Pos,
    /// Goal radius; a trajectory that enters it ends there.
    pub goal_radius: f64,
    /// q outside the map (treated as land).
    pub q_outside: f64,
}

impl CostInputs<'_> {
    /// q at a world position (the cell it lies in, as [`crate::grid::Grid::cell_of`]
    /// finds it).
    ///
    /// The same cell as `cell_of` without its two `floor` calls (library
    /// calls on baseline x86-64, an eighth of a solve): for `v ≥ 0`,
    /// truncation is the floor, and `floor(v) ≥ 0 ⇔ v ≥ 0` (−0.0 and NaN
    /// included).
    #[inline]
    pub fn q_at(&self, p: Pos) -> f64 {
        let h = self.q.cell();
        let (r, c) = (p.x / h, p.y / h);
        if r >= 0.0 && c >= 0.0 {
            let (r, c) = (r as usize, c as usize);
            if r < self.q.rows() && c < self.q.cols() {
                return self.q.get(r * self.q.cols() + c);
            }
        }
        self.q_outside
    }
}

/// The cost (3) of one trajectory, term by term.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CostTerms {
    /// ∫ q dt over the horizon (rectangle rule on the sub-steps).
    pub running: f64,
    /// W_i(x(T)) = Q_i(Lx(T)); 0 when the trajectory reaches the goal.
    pub terminal: f64,
    /// True when the trajectory enters the goal radius (and ends there).
    pub reaches_goal: bool,
}

impl CostTerms {
    /// Total cost J.
    pub fn total(&self) -> f64 {
        self.running + self.terminal
    }
}

/// Horizon geometry of one solve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segments {
    /// Number of control segments (T = count · δ).
    pub count: usize,
    /// Segment length δ, s.
    pub delta: f64,
    /// Integration sub-steps per segment.
    pub substeps: usize,
}

impl Segments {
    /// The optimization horizon T, s.
    pub fn horizon(&self) -> f64 {
        self.count as f64 * self.delta
    }
}

/// Rolls `controls` out from `x0`, writing the samples (not including x0)
/// into `out`, and returns the cost terms. The rollout stops at the first
/// sample inside the goal radius: after the goal the mission is over, so
/// its cost-to-go is 0.
pub fn rollout(
    vehicle: &VehicleParams,
    seg: Segments,
    inputs: &CostInputs,
    x0: &State,
    controls: &[f64],
    out: &mut Vec<Sample>,
) -> CostTerms {
    out.clear();
    let roller = Roller::new(vehicle, seg, inputs, x0);
    let mut ends = vec![Boundary::default(); controls.len()];
    match roller.run(controls, 0, &mut ends, f64::INFINITY, |s| out.push(s)) {
        (End::Done(terms), _, _) => terms,
        (End::Pruned(_), _, _) => unreachable!("an unbounded rollout is never pruned"),
    }
}

/// The cost of a rollout without keeping its samples. Same arithmetic as
/// [`rollout`], so the same cost to the bit; the optimizer uses a faster
/// equivalent (it reuses shared prefixes and stops early, see `PrefixCost`).
pub fn rollout_cost(
    vehicle: &VehicleParams,
    seg: Segments,
    inputs: &CostInputs,
    x0: &State,
    controls: &[f64],
) -> CostTerms {
    let roller = Roller::new(vehicle, seg, inputs, x0);
    let mut ends = vec![Boundary::default(); controls.len()];
    match roller.run(controls, 0, &mut ends, f64::INFINITY, |_| {}) {
        (End::Done(terms), _, _) => terms,
        (End::Pruned(_), _, _) => unreachable!("an unbounded rollout is never pruned"),
    }
}

/// A rollout's progress at the end of a segment: the state (with its
/// course's sine and cosine) and the running cost so far.
#[derive(Clone, Copy, Debug, Default)]
struct Boundary {
    at: CourseState,
    running: f64,
}

/// How a rollout ended.
#[derive(Clone, Copy, Debug)]
enum End {
    /// Rolled out to the horizon or the goal.
    Done(CostTerms),
    /// Stopped once the running cost (a lower bound on J, see
    /// [`Roller::run`]) reached the bound.
    Pruned(f64),
}

/// What every rollout of one solve shares: the horizon, the cost inputs,
/// the start and the segment propagator (its exponentials computed once).
struct Roller<'a> {
    seg: Segments,
    inputs: &'a CostInputs<'a>,
    start: Boundary,
    stepper: SegmentStepper,
    dt: f64,
    r2: f64,
}

impl<'a> Roller<'a> {
    fn new(vehicle: &VehicleParams, seg: Segments, inputs: &'a CostInputs<'a>, x0: &State) -> Self {
        Self {
            seg,
            inputs,
            start: Boundary {
                at: CourseState::new(*x0),
                running: 0.0,
            },
            stepper: SegmentStepper::new(vehicle, seg.delta, seg.substeps),
            dt: seg.delta / seg.substeps as f64,
            r2: inputs.goal_radius * inputs.goal_radius,
        }
    }

    /// Rolls `controls[k0..]` out from the end of segment `k0 − 1`
    /// (`ends[k0 − 1]`, or the start when `k0 = 0`), writing the end of
    /// every segment it completes into `ends` and every sample into `emit`.
    /// Returns how it ended, how many segments from 0 are now complete in
    /// `ends` (those of the goal and of pruning are not) and how many
    /// sub-steps it integrated.
    ///
    /// With a finite `bound` it stops as soon as the running cost reaches
    /// it: q ≥ 0 and Q ≥ 0 (the costs are validated positive; Q is a
    /// non-negative combination of arrival times ≥ 0), and adding a
    /// non-negative term never lowers a floating-point sum, so then
    /// J ≥ running ≥ bound.
    fn run(
        &self,
        controls: &[f64],
        k0: usize,
        ends: &mut [Boundary],
        bound: f64,
        mut emit: impl FnMut(Sample),
    ) -> (End, usize, usize) {
        let inputs = self.inputs;
        let (dt, r2, substeps) = (self.dt, self.r2, self.seg.substeps);
        let prune = bound < f64::INFINITY;
        let mut b = if k0 == 0 { self.start } else { ends[k0 - 1] };
        let mut integrated = 0;
        for (k, &u) in controls.iter().enumerate().skip(k0) {
            let mut running = b.running;
            let mut j = 0;
            let mut end = None;
            let flow = self.stepper.propagate(&b.at, u, |s| {
                j += 1;
                let t = (k * substeps + j) as f64 * dt;
                running += inputs.q_at(s.position()) * dt;
                emit(Sample { t, x: *s, u });
                if (s.position() - inputs.goal).norm_squared() <= r2 {
                    end = Some(End::Done(CostTerms {
                        running,
                        terminal: 0.0,
                        reaches_goal: true,
                    }));
                    return ControlFlow::Break(());
                }
                if prune && running >= bound {
                    end = Some(End::Pruned(running));
                    return ControlFlow::Break(());
                }
                ControlFlow::Continue(())
            });
            integrated += j;
            match flow {
                ControlFlow::Continue(at) => {
                    b = Boundary { at, running };
                    ends[k] = b;
                }
                ControlFlow::Break(()) => {
                    return (end.expect("set before breaking"), k, integrated)
                }
            }
        }
        let terms = CostTerms {
            running: b.running,
            terminal: inputs.level_set.value(b.at.x.position()),
            reaches_goal: false,
        };
        (End::Done(terms), controls.len(), integrated)
    }
}

/// One rollout's segment ends, for the controls they were computed with.
#[derive(Clone, Debug)]
struct Prefix {
    controls: Vec<f64>,
    ends: Vec<Boundary>,
    /// `ends[..valid]` (and `controls[..valid]`) hold.
    valid: usize,
}

impl Prefix {
    fn new(count: usize) -> Self {
        Self {
            controls: vec![0.0; count],
            ends: vec![Boundary::default(); count],
            valid: 0,
        }
    }

    /// How many leading segments of `u` this prefix has already rolled out
    /// (controls compared bit for bit).
    fn shared(&self, u: &[f64]) -> usize {
        self.controls[..self.valid]
            .iter()
            .zip(u)
            .take_while(|(a, b)| a.to_bits() == b.to_bits())
            .count()
    }
}

/// The cost J of a control sequence for Hooke–Jeeves: exact below the bound
/// and bit-identical to [`rollout_cost`], but
/// - it resumes from the longest prefix of segments it already rolled out
///   (a trial changes one control, so the segments before it are the same
///   as its base point's), and
/// - it stops once the running cost reaches the bound.
///
/// It keeps two prefixes: `slots[0]`, the last point that beat its bound
/// (the point the search explores around), and `slots[1]`, scratch space
/// where every rollout is written.
struct PrefixCost<'a> {
    roller: &'a Roller<'a>,
    slots: [Prefix; 2],
    /// Sub-steps integrated so far.
    substeps: usize,
}

impl<'a> PrefixCost<'a> {
    fn new(roller: &'a Roller<'a>) -> Self {
        let count = roller.seg.count;
        Self {
            roller,
            slots: [Prefix::new(count), Prefix::new(count)],
            substeps: 0,
        }
    }
}

impl Objective for PrefixCost<'_> {
    fn eval(&mut self, u: &[f64], bound: f64) -> f64 {
        let [base, scratch] = &mut self.slots;
        let (from_base, from_scratch) = (base.shared(u), scratch.shared(u));
        let k0 = if from_base > from_scratch {
            scratch.ends[..from_base].copy_from_slice(&base.ends[..from_base]);
            scratch.controls[..from_base].copy_from_slice(&base.controls[..from_base]);
            from_base
        } else {
            from_scratch
        };
        let (end, valid, integrated) = self.roller.run(u, k0, &mut scratch.ends, bound, |_| {});
        self.substeps += integrated;
        scratch.controls[k0..valid].copy_from_slice(&u[k0..valid]);
        scratch.valid = valid;
        match end {
            End::Done(terms) => {
                let v = terms.total();
                if v < bound {
                    self.slots.swap(0, 1);
                }
                v
            }
            End::Pruned(partial) => partial,
        }
    }
}

/// A solved local trajectory.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// The control of each segment.
    pub controls: Vec<f64>,
    /// The state trajectory (sub-step samples, x0 excluded).
    pub samples: Vec<Sample>,
    /// Its cost terms.
    pub cost: CostTerms,
    /// Horizon geometry it was solved for.
    pub segments: Segments,
    /// Cost evaluations spent over all starts.
    pub evals: usize,
    /// Sub-steps integrated over all starts: the work of the evaluations
    /// (a full rollout is `count · substeps`; one that reuses a rolled-out
    /// prefix or stops early integrates fewer).
    pub substeps: usize,
    /// Which start won (0 = warm start).
    pub start_index: usize,
    /// Every start's result, in start order (the winner is
    /// `candidates[start_index]`): what the optimizer chose from.
    pub candidates: Vec<Candidate>,
}

/// Where a Hooke–Jeeves search started.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Start {
    /// The previous plan shifted by one segment.
    Warm,
    /// u = 0 throughout.
    Straight,
    /// u = +u_max in the first segment (ψ grows: a turn to starboard).
    HardRight,
    /// u = −u_max in the first segment (a turn to port).
    HardLeft,
    /// The k-th seeded random sequence (k from 1).
    Random(usize),
}

impl Start {
    /// The start of index `i` in [`LocalPlanner::solve`]'s order.
    pub fn of_index(i: usize) -> Start {
        match i {
            0 => Start::Warm,
            1 => Start::Straight,
            2 => Start::HardRight,
            3 => Start::HardLeft,
            k => Start::Random(k - 3),
        }
    }
}

impl std::fmt::Display for Start {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Start::Warm => f.write_str("warm"),
            Start::Straight => f.write_str("straight"),
            Start::HardRight => f.write_str("hard right"),
            Start::HardLeft => f.write_str("hard left"),
            Start::Random(k) => write!(f, "random {k}"),
        }
    }
}

/// One start's search: its final controls, their trajectory and cost.
#[derive(Clone, Debug, PartialEq)]
pub struct Candidate {
    /// Where the search started.
    pub start: Start,
    /// The best controls it found.
    pub controls: Vec<f64>,
    /// Their trajectory (sub-step samples, x0 excluded).
    pub samples: Vec<Sample>,
    /// Their cost terms; `cost.total()` is the search's best value, to the bit.
    pub cost: CostTerms,
    /// Cost evaluations the search spent.
    pub evals: usize,
    /// Every evaluation of the search, in order, when the planner traces
    /// ([`LocalPlanner::trace`]); empty otherwise.
    pub trace: Vec<Evaluation>,
}

/// One cost evaluation of a traced search.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Evaluation {
    /// Where the evaluated controls' trajectory ends (at the goal radius
    /// when it reaches the goal).
    pub end: Pos,
    /// Its exact total cost.
    pub cost: f64,
}

/// An objective that records every point it is asked about.
struct Recorder<O> {
    inner: O,
    points: Option<Vec<Vec<f64>>>,
}

impl<O: Objective> Objective for Recorder<O> {
    fn eval(&mut self, x: &[f64], bound: f64) -> f64 {
        if let Some(p) = &mut self.points {
            p.push(x.to_vec());
        }
        self.inner.eval(x, bound)
    }
}

/// The local trajectory optimizer: Hooke–Jeeves from several starts, solved
/// in parallel; the best cost wins, ties to the lower start index, so the
/// result does not depend on the number of threads.
#[derive(Clone, Copy, Debug)]
pub struct LocalPlanner {
    /// The vehicle model.
    pub vehicle: VehicleParams,
    /// The pattern search.
    pub search: HookeJeeves,
    /// Number of starts (≥ 1).
    pub starts: usize,
    /// Record every evaluation of every search ([`Candidate::trace`]):
    /// a debugging aid that about doubles the work of a solve.
    pub trace: bool,
    /// Seed of the random starts.
    pub seed: u64,
}

impl LocalPlanner {
    /// Minimizes the cost (3) over piecewise-constant controls from `x0`,
    /// warm-started from `warm` (resized to the segment count). `salt`
    /// varies the random starts from one step to the next.
    pub fn solve(
        &self,
        x0: &State,
        warm: &[f64],
        seg: Segments,
        inputs: &CostInputs,
        salt: u64,
    ) -> Plan {
        let u_max = self.vehicle.u_max;
        let starts = self.start_points(warm, seg.count, salt);
        let lower = vec![-u_max; seg.count];
        let upper = vec![u_max; seg.count];
        let results: Vec<_> = starts
            .par_iter()
            .enumerate()
            .map(|(i, x_start)| {
                let roller = Roller::new(&self.vehicle, seg, inputs, x0);
                let mut cost = Recorder {
                    inner: PrefixCost::new(&roller),
                    points: self.trace.then(Vec::new),
                };
                let result = self
                    .search
                    .minimize_bounded(&mut cost, x_start, &lower, &upper);
                let trace = cost
                    .points
                    .unwrap_or_default()
                    .iter()
                    .map(|u| {
                        let mut out = Vec::new();
                        let c = rollout(&self.vehicle, seg, inputs, x0, u, &mut out);
                        let end = out.last().map_or(x0.position(), |s| s.x.position());
                        Evaluation {
                            end,
                            cost: c.total(),
                        }
                    })
                    .collect();
                let mut samples = Vec::new();
                let terms = rollout(&self.vehicle, seg, inputs, x0, &result.x, &mut samples);
                let candidate = Candidate {
                    start: Start::of_index(i),
                    controls: result.x.clone(),
                    samples,
                    cost: terms,
                    evals: result.evals,
                    trace,
                };
                (result, cost.inner.substeps, candidate)
            })
            .collect();
        let evals = results.iter().map(|r| r.0.evals).sum();
        let substeps = results.iter().map(|r| r.1).sum();
        let start_index = results
            .iter()
            .map(|r| &r.0)
            .enumerate()
            .min_by(|a, b| a.1.f.total_cmp(&b.1.f).then(a.0.cmp(&b.0)))
            .expect("at least one start")
            .0;
        let candidates: Vec<Candidate> = results.into_iter().map(|r| r.2).collect();
        let best = &candidates[start_index];
        Plan {
            controls: best.controls.clone(),
            samples: best.samples.clone(),
            cost: best.cost,
            segments: seg,
            evals,
            substeps,
            start_index,
            candidates,
        }
    }

    /// The starts: the warm start, straight ahead, a hard turn either way
    /// in the first segment, then seeded random sequences.
    fn start_points(&self, warm: &[f64], count: usize, salt: u64) -> Vec<Vec<f64>> {
        let u = self.vehicle.u_max;
        let mut w: Vec<f64> = warm.iter().copied().take(count).collect();
        let last = w.last().copied().unwrap_or(0.0);
        w.resize(count, last);
        let mut out = vec![w, vec![0.0; count]];
        for sign in [1.0, -1.0] {
            let mut v = vec![0.0; count];
            v[0] = sign * u;
            out.push(v);
        }
        let mut random = rng::seeded(self.seed ^ salt.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        while out.len() < self.starts {
            out.push(
                (0..count)
                    .map(|_| (rng::unit(&mut random) * 2.0 - 1.0) * u)
                    .collect(),
            );
        }
        out.truncate(self.starts.max(1));
        out
    }
}

/// Shifts a plan's controls by one segment for the next warm start.
pub fn shift_controls(controls: &[f64], count: usize) -> Vec<f64> {
    let mut w: Vec<f64> = controls.iter().skip(1).copied().collect();
    let last = controls.last().copied().unwrap_or(0.0);
    w.resize(count, last);
    w
}

#[cfg(test)]
mod tests {
    use super::hooke_jeeves::HjResult;
    use super::*;
    use crate::grid::Grid;
    use crate::rng::{below, seeded, unit, Rng};
    use crate::testkit::CostField;

    /// Open water with the goal near the east edge, mid-height.
    fn open_water(rows: usize, cols: usize) -> CostField {
        CostField::open_water(rows, cols, Pos::new(rows as f64 / 2.0, cols as f64 - 20.0))
    }

    #[test]
    fn planner_heads_for_the_goal_in_open_water() {
        let field = open_water(200, 400);
        let (inputs, ls) = (field.inputs(), &field.level_set);
        let seg = Segments {
            count: 10,
            delta: 6.0,
            substeps: 6,
        };
        let planner = LocalPlanner {
            vehicle: VehicleParams::default(),
            search: HookeJeeves::default(),
            starts: 4,
            trace: false,
            seed: 1,
        };
        // Start pointing north while the goal is due east.
        let x0 = State {
            s: 100.0,
            e: 50.0,
            beta: 0.0,
            psi: 0.0,
            r: 0.0,
        };
        let plan = planner.solve(&x0, &[0.0; 10], seg, &inputs, 0);
        let end = plan.samples.last().unwrap().x;
        // 90 m of travel; turning costs a few meters, so the end lies at
        // least 75 m closer to the goal in Q (= distance here).
        let q0 = ls.value(x0.position());
        assert!(q0 - ls.value(end.position()) > 75.0, "{plan:?}");
        assert_eq!(plan.samples.len(), 60);
        assert!(plan.cost.running == 0.0);
    }

    #[test]
    fn candidates_are_every_start_with_the_cost_its_search_found() {
        let field = open_water(200, 400);
        let inputs = field.inputs();
        let seg = Segments {
            count: 10,
            delta: 6.0,
            substeps: 6,
        };
        let x0 = State {
            s: 100.0,
            e: 50.0,
            beta: 0.0,
            psi: 0.0,
            r: 0.0,
        };
        let mut planner = LocalPlanner {
            vehicle: VehicleParams::default(),
            search: HookeJeeves::default(),
            starts: 6,
            trace: false,
            seed: 1,
        };
        let plan = planner.solve(&x0, &[0.1; 10], seg, &inputs, 0);
        let names: Vec<String> = plan
            .candidates
            .iter()
            .map(|c| c.start.to_string())
            .collect();
        assert_eq!(
            names,
            [
                "warm",
                "straight",
                "hard right",
                "hard left",
                "random 1",
                "random 2"
            ]
        );
        let winner = &plan.candidates[plan.start_index];
        assert_eq!(
            (&winner.controls, &winner.samples, winner.cost),
            (&plan.controls, &plan.samples, plan.cost)
        );
        // The winner is the cheapest; the evaluations add up.
        assert!(plan
            .candidates
            .iter()
            .all(|c| c.cost.total() >= plan.cost.total()));
        assert_eq!(
            plan.candidates.iter().map(|c| c.evals).sum::<usize>(),
            plan.evals
        );
        assert!(plan.candidates.iter().all(|c| c.trace.is_empty()));
        // Each candidate's cost is its search's best value, to the bit.
        let (lower, upper) = (vec![-0.5; 10], vec![0.5; 10]);
        let starts = planner.start_points(&[0.1; 10], 10, 0);
        for (c, s) in plan.candidates.iter().zip(&starts) {
            let f = |u: &[f64]| rollout_cost(&planner.vehicle, seg, &inputs, &x0, u).total();
            let exact = planner.search.minimize(f, s, &lower, &upper);
            assert_eq!(c.cost.total().to_bits(), exact.f.to_bits(), "{}", c.start);
            assert_eq!(c.evals, exact.evals);
        }
        // Traced: one evaluation per eval, the best of them the candidate's
        // cost, and the plan itself unchanged.
        planner.trace = true;
        let traced = planner.solve(&x0, &[0.1; 10], seg, &inputs, 0);
        assert_eq!(traced.controls, plan.controls);
        for c in &traced.candidates {
            assert_eq!(c.trace.len(), c.evals);
            let best = c.trace.iter().map(|e| e.cost).fold(f64::INFINITY, f64::min);
            assert_eq!(best.to_bits(), c.cost.total().to_bits(), "{}", c.start);
        }
    }

    #[test]
    fn a_positive_control_turns_to_starboard() {
        // Heading north, u = +u_max: ψ grows and the track bends east, as
        // the name "hard right" says.
        let field = open_water(200, 400);
        let seg = Segments {
            count: 1,
            delta: 3.0,
            substeps: 6,
        };
        let x0 = State {
            s: 100.0,
            e: 100.0,
            beta: 0.0,
            psi: 0.0,
            r: 0.0,
        };
        let v = VehicleParams::default();
        let mut out = Vec::new();
        rollout(&v, seg, &field.inputs(), &x0, &[v.u_max], &mut out);
        let end = out.last().unwrap().x;
        assert!(
            end.psi > 0.3 && end.psi < 3.0 && end.e > x0.e + 0.5,
            "{end:?}"
        );
    }

    #[test]
    fn rollout_stops_at_the_goal_with_zero_terminal_cost() {
        let field = open_water(100, 200);
        let (inputs, goal) = (field.inputs(), field.goal);
        let x0 = State {
            s: goal.x,
            e: goal.y - 40.0,
            beta: 0.0,
            psi: std::f64::consts::FRAC_PI_2,
            r: 0.0,
        };
        let seg = Segments {
            count: 10,
            delta: 6.0,
            substeps: 6,
        };
        let mut out = Vec::new();
        let c = rollout(
            &VehicleParams::default(),
            seg,
            &inputs,
            &x0,
            &[0.0; 10],
            &mut out,
        );
        assert!(c.reaches_goal && c.terminal == 0.0);
        // 30 m at 1.5 m/s = 20 s; 1 s sub-steps.
        assert_eq!(out.len(), 20);
    }

    /// `n` random states on water (open water and the near-land band) of
    /// `field`, a quarter of them within 60 m of the goal.
    fn states(field: &CostField, n: usize, rng: &mut Rng) -> Vec<State> {
        let q = &field.q;
        let g = q.geometry();
        let goal = field.goal;
        let mut out = Vec::new();
        while out.len() < n {
            let p = if out.len() % 4 == 0 {
                goal + Pos::new(unit(rng) - 0.5, unit(rng) - 0.5) * 120.0
            } else {
                let e = g.extent();
                Pos::new(unit(rng) * e.x, unit(rng) * e.y)
            };
            if matches!(g.cell_of(p), Some((r, c)) if q.at(r, c) < 1e6) {
                out.push(State {
                    s: p.x,
                    e: p.y,
                    beta: (unit(rng) - 0.5) * 0.6,
                    psi: (unit(rng) - 0.5) * 4.0 * std::f64::consts::PI,
                    r: (unit(rng) - 0.5) * 1.2,
                });
            }
        }
        out
    }

    fn riverine_segments() -> Segments {
        Segments {
            count: 10,
            delta: 6.0,
            substeps: 6,
        }
    }

    #[test]
    fn q_at_finds_the_cell_that_cell_of_finds() {
        let q = Grid::from_vec(3, 5, 0.7, (0..15).map(f64::from).collect()).unwrap();
        let classes = ClassGrid::of(&q).unwrap();
        let inputs = CostInputs {
            q: &classes,
            level_set: &LevelSet::compute(&Grid::new(3, 5, 0.7, 1.0), Pos::new(1.0, 1.0)),
            goal: Pos::new(1.0, 1.0),
            goal_radius: 1.0,
            q_outside: -1.0,
        };
        let reference = |p: Pos| match q.cell_of(p) {
            Some((r, c)) => *q.get(r, c),
            None => -1.0,
        };
        let edges = [
            -1.0,
            -0.7,
            -0.35,
            -1e-300,
            -0.0,
            0.0,
            1e-300,
            0.35,
            0.7,
            1.4,
            2.1 - 1e-15,
            2.1,
            2.1 + 1e-15,
            3.5 - 1e-15,
            3.5,
            3.5 + 1e-15,
            1e300,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ];
        for &x in &edges {
            for &y in &edges {
                let (a, b) = (inputs.q_at(Pos::new(x, y)), reference(Pos::new(x, y)));
                assert_eq!(a.to_bits(), b.to_bits(), "({x}, {y})");
            }
        }
        let rng = &mut seeded(7);
        for _ in 0..10_000 {
            let p = Pos::new(unit(rng) * 3.0 - 0.5, unit(rng) * 4.5 - 0.5);
            assert_eq!(inputs.q_at(p).to_bits(), reference(p).to_bits(), "{p:?}");
        }
    }

    #[test]
    fn prefix_cost_is_exact_below_the_bound_and_at_least_the_bound_above_it() {
        // Hooke–Jeeves-like sequences: one control changed at a time, with
        // bounds around the exact cost, so every prefix and pruning path runs.
        let river = CostField::riverine();
        let inputs = river.inputs();
        let (vehicle, seg) = (VehicleParams::default(), riverine_segments());
        let rng = &mut seeded(11);
        let (mut pruned, mut resumed) = (0, 0);
        for x0 in states(&river, 30, rng) {
            let roller = Roller::new(&vehicle, seg, &inputs, &x0);
            let mut cost = PrefixCost::new(&roller);
            let mut u: Vec<f64> = (0..seg.count).map(|_| unit(rng) - 0.5).collect();
            for n in 0..300 {
                if n > 0 {
                    let i = below(rng, seg.count);
                    u[i] = (u[i] + (unit(rng) - 0.5) * 0.2).clamp(-0.5, 0.5);
                }
                let exact = rollout_cost(&vehicle, seg, &inputs, &x0, &u).total();
                let bound = match n % 5 {
                    0 => f64::INFINITY,
                    1 => exact,
                    2 => exact * (0.5 + unit(rng)),
                    3 => exact + 1.0,
                    _ => unit(rng) * 2000.0,
                };
                let shared = cost.slots.iter().map(|s| s.shared(&u)).max().unwrap();
                resumed += usize::from(shared > 0);
                let v = cost.eval(&u, bound);
                if exact < bound {
                    assert_eq!(v.to_bits(), exact.to_bits(), "{x0:?} {u:?}");
                } else {
                    assert!(v >= bound, "{v} < {bound} (exact {exact})");
                    pruned += usize::from(v != exact);
                }
            }
        }
        assert!(
            pruned > 100 && resumed > 5000,
            "{pruned} pruned, {resumed} resumed"
        );
    }

    #[test]
    fn pruned_search_equals_the_exact_search_on_the_riverine_map() {
        // The optimizer's result with prefix reuse and pruning is the result
        // of the plain search over the exact cost, to the bit, evals included.
        let river = CostField::riverine();
        let inputs = river.inputs();
        let (vehicle, seg) = (VehicleParams::default(), riverine_segments());
        let planner = LocalPlanner {
            vehicle,
            search: HookeJeeves::default(),
            starts: 6,
            trace: false,
            seed: 3,
        };
        let (lower, upper) = (vec![-0.5; seg.count], vec![0.5; seg.count]);
        let rng = &mut seeded(5);
        for (n, x0) in states(&river, 24, rng).into_iter().enumerate() {
            let warm: Vec<f64> = (0..seg.count).map(|_| unit(rng) - 0.5).collect();
            let starts = planner.start_points(&warm, seg.count, n as u64);
            let mut best: Option<(f64, usize, HjResult)> = None;
            for (k, start) in starts.iter().enumerate() {
                let f = |u: &[f64]| rollout_cost(&vehicle, seg, &inputs, &x0, u).total();
                let exact = planner.search.minimize(f, start, &lower, &upper);
                let roller = Roller::new(&vehicle, seg, &inputs, &x0);
                let fast = planner.search.minimize_bounded(
                    PrefixCost::new(&roller),
                    start,
                    &lower,
                    &upper,
                );
                assert_eq!(exact, fast, "state {n} start {k}");
                if best.as_ref().is_none_or(|b| exact.f < b.0) {
                    best = Some((exact.f, k, exact));
                }
            }
            let plan = planner.solve(&x0, &warm, seg, &inputs, n as u64);
            let (_, k, best) = best.unwrap();
            assert_eq!((plan.start_index, &plan.controls), (k, &best.x));
        }
    }

    #[test]
    fn shift_drops_the_applied_segment_and_repeats_the_last() {
        assert_eq!(shift_controls(&[1.0, 2.0, 3.0], 3), vec![2.0, 3.0, 3.0]);
        assert_eq!(
            shift_controls(&[1.0, 2.0, 3.0], 4),
            vec![2.0, 3.0, 3.0, 3.0]
        );
    }
}
