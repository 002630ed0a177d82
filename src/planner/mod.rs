//! The local planner: the cost (3) of a piecewise-constant control sequence,
//! Hooke–Jeeves over it with parallel restarts, and the matching condition (6).

pub mod hooke_jeeves;
pub mod matching;

use rayon::prelude::*;

use crate::grid::{Grid, Pos};
use crate::levelset::LevelSet;
use crate::vehicle::{propagate_segment, State, VehicleParams};
use hooke_jeeves::HookeJeeves;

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
    /// Running cost per second, per cell (current fused map).
    pub q: &'a Grid<f32>,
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
    /// q at a world position (the cell it lies in).
    #[inline]
    pub fn q_at(&self, p: Pos) -> f64 {
        match self.q.cell_of(p) {
            Some((r, c)) => *self.q.get(r, c) as f64,
            None => self.q_outside,
        }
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
    let mut states = Vec::with_capacity(seg.substeps);
    rollout_into(vehicle, seg, inputs, x0, controls, &mut states, |s| {
        out.push(s)
    })
}

/// The cost of a rollout without keeping its samples: the optimizer's
/// inner loop. `states` is scratch space reused across calls. Same
/// arithmetic as [`rollout`], so the same cost to the bit.
pub fn rollout_cost(
    vehicle: &VehicleParams,
    seg: Segments,
    inputs: &CostInputs,
    x0: &State,
    controls: &[f64],
    states: &mut Vec<State>,
) -> CostTerms {
    rollout_into(vehicle, seg, inputs, x0, controls, states, |_| {})
}

fn rollout_into(
    vehicle: &VehicleParams,
    seg: Segments,
    inputs: &CostInputs,
    x0: &State,
    controls: &[f64],
    states: &mut Vec<State>,
    mut emit: impl FnMut(Sample),
) -> CostTerms {
    let dt = seg.delta / seg.substeps as f64;
    let mut x = *x0;
    let mut running = 0.0;
    let r2 = inputs.goal_radius * inputs.goal_radius;
    for (k, &u) in controls.iter().enumerate() {
        states.clear();
        x = propagate_segment(vehicle, &x, u, seg.delta, seg.substeps, states);
        for (j, s) in states.iter().enumerate() {
            let t = (k * seg.substeps + j + 1) as f64 * dt;
            running += inputs.q_at(s.position()) * dt;
            emit(Sample { t, x: *s, u });
            if (s.position() - inputs.goal).norm_squared() <= r2 {
                return CostTerms {
                    running,
                    terminal: 0.0,
                    reaches_goal: true,
                };
            }
        }
    }
    CostTerms {
        running,
        terminal: inputs.level_set.value(x.position()),
        reaches_goal: false,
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
    /// Which start won (0 = warm start).
    pub start_index: usize,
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
            .map(|x_start| {
                let mut states = Vec::with_capacity(seg.substeps);
                let f = |u: &[f64]| {
                    rollout_cost(&self.vehicle, seg, inputs, x0, u, &mut states).total()
                };
                self.search.minimize(f, x_start, &lower, &upper)
            })
            .collect();
        let evals = results.iter().map(|r| r.evals).sum();
        let (start_index, best) = results
            .into_iter()
            .enumerate()
            .min_by(|a, b| a.1.f.total_cmp(&b.1.f).then(a.0.cmp(&b.0)))
            .expect("at least one start");
        let mut samples = Vec::new();
        let cost = rollout(&self.vehicle, seg, inputs, x0, &best.x, &mut samples);
        Plan {
            controls: best.x,
            samples,
            cost,
            segments: seg,
            evals,
            start_index,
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
        let mut rng = SplitMix64(self.seed ^ salt.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        while out.len() < self.starts {
            out.push(
                (0..count)
                    .map(|_| (rng.next_f64() * 2.0 - 1.0) * u)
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

/// SplitMix64: a tiny, well-known seeded generator for the random starts.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn open_water(rows: usize, cols: usize) -> (Grid<f32>, LevelSet, Pos) {
        let q = Grid::new(rows, cols, 1.0, 0.0f32);
        let slow = Grid::new(rows, cols, 1.0, 1.0);
        let goal = Pos::new(rows as f64 / 2.0, cols as f64 - 20.0);
        (q, LevelSet::compute(&slow, goal), goal)
    }

    #[test]
    fn planner_heads_for_the_goal_in_open_water() {
        let (q, ls, goal) = open_water(200, 400);
        let inputs = CostInputs {
            q: &q,
            level_set: &ls,
            goal,
            goal_radius: 10.0,
            q_outside: 1e6,
        };
        let seg = Segments {
            count: 10,
            delta: 6.0,
            substeps: 6,
        };
        let planner = LocalPlanner {
            vehicle: VehicleParams::default(),
            search: HookeJeeves::default(),
            starts: 4,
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
    fn rollout_stops_at_the_goal_with_zero_terminal_cost() {
        let (q, ls, goal) = open_water(100, 200);
        let inputs = CostInputs {
            q: &q,
            level_set: &ls,
            goal,
            goal_radius: 10.0,
            q_outside: 1e6,
        };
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

    #[test]
    fn shift_drops_the_applied_segment_and_repeats_the_last() {
        assert_eq!(shift_controls(&[1.0, 2.0, 3.0], 3), vec![2.0, 3.0, 3.0]);
        assert_eq!(
            shift_controls(&[1.0, 2.0, 3.0], 4),
            vec![2.0, 3.0, 3.0, 3.0]
        );
    }
}
