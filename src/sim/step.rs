//! One receding-horizon step as named stages, in the order of the paper's
//! Sections III–IV:
//!
//! ```text
//! sense → schedule → optimize, check and remedy → apply
//! ```
//!
//! [`Simulation::step`] calls them in turn; each is timed in [`StageTimes`].

use std::time::Instant;

use super::{
    clearance, is_land, ms, Action, Applied, MatchingEvent, Observer, Outcome, RiseCause,
    Simulation, StageTimes, Stall, StepReport, TheoremStep, UpdateReason, Watchdog, CLEARANCE_CAP,
    FINE_CHECKS, THEOREM_TOLERANCE, WATCHDOG_FRACTION, WATCHDOG_STEPS,
};
use crate::grid::{Land, Pos};
use crate::planner::matching::{self, MatchingCheck};
use crate::planner::{shift_controls, Plan, Sample};
use crate::vehicle::{propagate_segment, State};

/// The least of `m` and the clearances (capped at [`CLEARANCE_CAP`]) of
/// `points`. Only a clearance below the least so far changes it, so each
/// search is capped one cell beyond that least: every square it then leaves
/// out lies farther away (with a cell to spare for the rounding of cap / h),
/// and the result equals `min(m, clearance(p, CLEARANCE_CAP), …)` bit for
/// bit while the square scanned shrinks from 100 m to about the least on a
/// side (~100× fewer cells on a fine map once the track has come near a bank).
fn least_clearance(truth: &impl Land, m: f64, points: impl Iterator<Item = Pos>) -> f64 {
    let h = truth.cell();
    points.fold(m, |m, p| {
        let cap = (m + h).min(CLEARANCE_CAP);
        m.min(clearance(truth, p, cap))
    })
}

/// What the optimize-and-check stage hands to the apply stage.
struct Solved {
    /// The plan to apply and its last check.
    plan: Plan,
    check: MatchingCheck,
    /// The warm start's cost before the first solve (Theorem 3.2).
    j_warm: Option<f64>,
}

/// Where and when the step began, and what the map did in its scan.
struct StepStart {
    t: f64,
    state: State,
    clock: Instant,
    /// Cells whose class flipped in this step's scan.
    changed: Vec<(usize, usize)>,
    /// Level-set updates before this step's.
    updates_before: u32,
}

impl Simulation {
    /// Runs one receding-horizon step; returns the outcome once the run ends.
    pub fn step(&mut self, obs: &mut dyn Observer) -> Option<Outcome> {
        if let Some(o) = self.outcome {
            return Some(o);
        }
        let clock = Instant::now();
        let (t, state) = (self.t, self.state);
        let mut times = StageTimes::default();
        let changed = self.sense(obs, &mut times);
        let start = StepStart {
            t,
            state,
            clock,
            changed,
            updates_before: self.stats.level_set_updates,
        };
        if self.schedule(obs, &mut times).is_err() {
            return self.outcome;
        }
        let Some(solved) = self.optimize_check_and_remedy(obs, &mut times) else {
            return self.outcome;
        };
        self.apply(obs, solved, start, times)
    }

    /// Sense the true map and fuse the scan into the belief and the risk
    /// map; returns the cells whose class flipped.
    fn sense(&mut self, obs: &mut dyn Observer, times: &mut StageTimes) -> Vec<(usize, usize)> {
        let t0 = Instant::now();
        let scan = self
            .setup
            .scanner
            .scan(&self.maps.truth, self.state.position(), self.state.psi);
        times.sense_ms = ms(t0.elapsed());
        let t0 = Instant::now();
        let evidence = scan.evidence(
            self.belief.land(),
            self.setup.fusion.free,
            self.setup.fusion.hit,
        );
        let changed = self.belief.fuse(&evidence);
        if !changed.is_empty() {
            self.layers.update(self.belief.land(), &changed);
            self.map_version += 1;
            // Only the stall rule's gate reads them.
            if self.setup.replanning.policy.has_stall_rule() {
                let grid = &self.layers.q;
                self.changed_since_q
                    .extend(changed.iter().map(|&(r, c)| grid.geometry().center(r, c)));
            }
        }
        times.fuse_ms = ms(t0.elapsed());
        obs.sensed(self, &scan, &changed);
        changed
    }

    /// The policy's schedule (the paper's policy has none). `Err` when the
    /// recomputed Q shows the goal unreachable (the run has ended).
    fn schedule(&mut self, obs: &mut dyn Observer, times: &mut StageTimes) -> Result<(), ()> {
        if self.setup.replanning.policy.due(self.t - self.level_set_t) {
            times.level_set_ms += self.update_level_set(obs, UpdateReason::Scheduled);
            if self.goal_unreachable() {
                self.outcome = Some(Outcome::Unreachable);
                return Err(());
            }
        }
        Ok(())
    }

    /// Optimize with Q_i as terminal cost, check (6), and remedy a failure
    /// as the policy says; `None` when an update shows the goal unreachable.
    fn optimize_check_and_remedy(
        &mut self,
        obs: &mut dyn Observer,
        times: &mut StageTimes,
    ) -> Option<Solved> {
        let base = (self.setup.horizon.t / self.setup.horizon.delta).round() as usize;
        let max = (self.setup.horizon.t_max / self.setup.horizon.delta).floor() as usize;
        let mut count = base;
        let salt = self.step;
        let mut warm = shift_controls(&self.controls, count);
        // The warm start's own cost: Theorem 3.2's candidate.
        let j_warm = self.previous.map(|_| {
            crate::planner::rollout_cost(
                &self.setup.vehicle,
                self.segments(count),
                &self.cost_inputs(),
                &self.state,
                &warm,
            )
            .total()
        });
        let mut attempt = 0u32;
        let mut evals = 0usize;
        let (plan, check) = loop {
            let t0 = Instant::now();
            let plan = self.planner.solve(
                &self.state,
                &warm,
                self.segments(count),
                &self.cost_inputs(),
                salt,
            );
            times.replan_ms += ms(t0.elapsed());
            evals += plan.evals;
            let mut check = matching::check(&plan, &self.cost_inputs(), &self.setup.vehicle);
            let stall = self.stall(&plan);
            let failed_on_stall = check.pass && stall.is_some_and(|s| s.fails());
            if failed_on_stall {
                check.pass = false;
            }
            let action = self.setup.replanning.policy.on_check(
                check.pass,
                self.level_set_is_stale(),
                count < max,
            );
            if !check.pass {
                self.stats.matching_failures += 1;
            }
            let updates_after =
                self.stats.level_set_updates + u32::from(action == Action::UpdateLevelSet);
            let event = MatchingEvent {
                step: self.step,
                t: self.t,
                attempt,
                check,
                horizon: self.segments(count).horizon(),
                level_set_updates: updates_after,
                action,
                plan: plan.clone(),
                stall,
                failed_on_stall,
            };
            obs.matching(self, &event);
            attempt += 1;
            match action {
                Action::Apply | Action::ProceedWithWarning | Action::ApplyUnchecked => {
                    break (plan, check)
                }
                Action::UpdateLevelSet => {
                    times.level_set_ms += self.update_level_set(obs, UpdateReason::MatchingFailed);
                    if self.goal_unreachable() {
                        self.outcome = Some(Outcome::Unreachable);
                        return None;
                    }
                    warm = plan.controls.clone();
                }
                Action::LengthenHorizon => {
                    count += 1;
                    warm = plan.controls.clone();
                    warm.resize(count, *plan.controls.last().unwrap_or(&0.0));
                }
            }
        };
        self.stats.replan_ms.push(times.replan_ms);
        self.stats.evals.push(evals as f64);
        Some(Solved {
            plan,
            check,
            j_warm,
        })
    }

    /// Apply the first δ seconds of the plan: execute, check them against
    /// the true map, record Theorem 3.2 across the step, and report.
    fn apply(
        &mut self,
        obs: &mut dyn Observer,
        solved: Solved,
        start: StepStart,
        mut times: StageTimes,
    ) -> Option<Outcome> {
        let Solved {
            plan,
            check,
            j_warm,
        } = solved;
        let t_start = start.t;
        let x_start = start.state;
        let per_seg = self.setup.horizon.substeps;
        let goal = self.setup.mission.goal;
        let r = self.setup.mission.goal_radius;
        let mut executed = Vec::with_capacity(per_seg);
        let mut reached = false;
        for s in plan.samples.iter().take(per_seg) {
            executed.push(Sample {
                t: self.t + s.t,
                ..*s
            });
            if (s.x.position() - goal).norm() <= r {
                reached = true;
                break;
            }
        }
        let last = *executed
            .last()
            .expect("a step executes at least one sample");
        // Check the executed motion against the true map far more finely
        // than the planner samples it (0.1 s ≈ 0.15 m), so no corner of
        // land slips between samples; clearance on the planner's samples.
        let u0 = plan.controls[0];
        let mut fine = Vec::with_capacity(FINE_CHECKS);
        propagate_segment(
            &self.setup.vehicle,
            &self.state,
            u0,
            self.setup.horizon.delta,
            FINE_CHECKS,
            &mut fine,
        );
        let executed_time = last.t - t_start;
        let dt_fine = self.setup.horizon.delta / FINE_CHECKS as f64;
        let collided = fine
            .iter()
            .enumerate()
            .take_while(|(k, _)| (*k + 1) as f64 * dt_fine <= executed_time + 1e-9)
            .any(|(_, x)| is_land(&self.maps.truth, x.position()));
        if collided {
            self.stats.collisions += 1;
        }
        self.stats.min_clearance = least_clearance(
            &self.maps.truth,
            self.stats.min_clearance,
            executed.iter().map(|s| s.x.position()),
        );
        // Constant speed: the arc length is exact.
        self.stats.path_length += self.setup.vehicle.speed * executed_time;
        let theorem = self.theorem_step(j_warm, &plan, &start);
        self.step_starts.push(x_start.position());
        let watchdog = self.watchdog(last.x.position());
        self.previous = (!plan.cost.reaches_goal).then(|| {
            let inputs = self.cost_inputs();
            let dt = plan.segments.delta / plan.segments.substeps as f64;
            Applied {
                j: plan.cost.total(),
                running_applied: plan
                    .samples
                    .iter()
                    .take(per_seg)
                    .fold(0.0, |acc, s| acc + inputs.q_at(s.x.position()) * dt),
                count: plan.segments.count,
                passed: check.pass,
            }
        });
        self.state = last.x;
        self.t = last.t;
        self.controls = plan.controls.clone();
        if !plan.cost.reaches_goal {
            self.terminal_history.push(plan.cost.terminal);
        }
        self.track.extend_from_slice(&executed);
        self.track_steps.resize(self.track.len(), self.step);
        times.step_ms = ms(start.clock.elapsed());
        let report = StepReport {
            step: self.step,
            t: t_start,
            start: x_start,
            plan,
            check,
            executed,
            times,
            collided,
            theorem,
            watchdog,
        };
        self.step += 1;
        obs.step(self, &report);
        if reached {
            self.outcome = Some(Outcome::Reached);
        } else if self.t >= self.setup.mission.max_sim_time {
            self.outcome = Some(Outcome::Timeout);
        }
        self.outcome
    }

    /// The watchdog's Q at `p`: the least Q on the cells within
    /// `near_land_distance + inflate` of it, so a vehicle that enters the
    /// near-land band (where Q carries the band's price) is not taken for
    /// one that lost ground.
    fn ground_to_go(&self, p: Pos) -> f64 {
        let q = self.level_set.q();
        let h = q.cell();
        let r = self.setup.cost.near_land_distance + self.setup.cost.inflate;
        let Some((r0, c0)) = q.cell_of(p) else {
            return self.level_set.value(p);
        };
        let reach = (r / h).ceil() as isize;
        let mut best = f64::INFINITY;
        for dr in -reach..=reach {
            for dc in -reach..=reach {
                let (i, j) = (r0 as isize + dr, c0 as isize + dc);
                if q.contains(i, j) && (q.center(i as usize, j as usize) - p).norm() <= r {
                    best = best.min(*q.get(i as usize, j as usize));
                }
            }
        }
        best
    }

    /// The no-progress watchdog after this step, the vehicle now at `now`.
    fn watchdog(&mut self, now: Pos) -> Option<Watchdog> {
        let k = WATCHDOG_STEPS;
        let n = self.step_starts.len();
        if n < k {
            return None;
        }
        let then = self.step_starts[n - k];
        let fell = self.ground_to_go(then) - self.ground_to_go(now);
        let need =
            WATCHDOG_FRACTION * self.setup.vehicle.speed * self.setup.horizon.delta * k as f64;
        let stuck = fell < need;
        let warn = stuck
            && self
                .watchdog_warned
                .is_none_or(|w| self.step >= w + k as u64);
        if stuck {
            self.stats.stuck_steps += 1;
        } else {
            self.watchdog_warned = None;
        }
        if warn {
            self.watchdog_warned = Some(self.step);
            self.stats.stuck_at = Some(now);
        }
        Some(Watchdog {
            steps: k,
            since_step: self.step + 1 - k as u64,
            fell,
            need,
            stuck,
            warn,
        })
    }

    /// Theorem 3.2 across the previous step and this one: J* of this
    /// step's plan against J* of the previous plan less the running cost
    /// it spent over its applied δ, and the cause when it rose above that.
    fn theorem_step(
        &mut self,
        j_warm: Option<f64>,
        plan: &Plan,
        start: &StepStart,
    ) -> Option<TheoremStep> {
        self.previous.zip(j_warm).map(|(prev, j_warm)| {
            let j_now = plan.cost.total();
            let excess = j_now - (prev.j - prev.running_applied);
            let reach = self.setup.vehicle.speed * plan.segments.horizon()
                + self.setup.cost.near_land_distance;
            let near = start.changed.iter().any(|&(r, c)| {
                (self.layers.q.geometry().center(r, c) - start.state.position()).norm() <= reach
            });
            let cause = if self.stats.level_set_updates > start.updates_before {
                RiseCause::LevelSetUpdate
            } else if near {
                RiseCause::NewLandNearPlan
            } else if plan.segments.count != prev.count {
                RiseCause::HorizonChanged
            } else if !prev.passed {
                RiseCause::PreviousCheckFailed
            } else {
                RiseCause::Extension
            };
            let rise = (excess > THEOREM_TOLERANCE * prev.j.abs().max(1.0)).then_some(cause);
            if rise.is_some() {
                self.stats.theorem_rises += 1;
            }
            TheoremStep {
                j_prev: prev.j,
                running_applied: prev.running_applied,
                j_warm,
                j_now,
                excess,
                rise,
            }
        })
    }

    /// The stall rule's quantity for `plan`: see
    /// [`super::policy::Replanning::stall_steps`].
    pub(super) fn stall(&self, plan: &Plan) -> Option<Stall> {
        let r = &self.setup.replanning;
        let k = r.stall_steps;
        if !r.policy.has_stall_rule()
            || k == 0
            || plan.cost.reaches_goal
            || self.terminal_history.len() < k
        {
            return None;
        }
        let before = self.terminal_history[self.terminal_history.len() - k];
        let fell = before - plan.cost.terminal;
        let need =
            r.stall_fraction * self.setup.vehicle.speed * self.setup.horizon.delta * k as f64;
        Some(Stall {
            steps: k,
            fell,
            need,
            armed: self.map_changed_near_vehicle(),
        })
    }

    /// True when a cell within sensor range of the vehicle changed class
    /// since Q was computed (the stall rule's gate).
    fn map_changed_near_vehicle(&self) -> bool {
        let (p, range) = (self.state.position(), self.setup.scanner.range);
        self.changed_since_q
            .iter()
            .any(|c| (c - p).norm_squared() <= range * range)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Grid;
    use crate::rng::{below, seeded};

    /// The capped searches give the least of the full ones, bit for bit, on
    /// random maps and cell sizes, along random walks that pass near land,
    /// off the grid and far from it.
    #[test]
    fn least_clearance_equals_the_least_of_full_searches() {
        let rng = &mut seeded(5);
        for &(n, h, per_mille) in &[
            (80, 1.0, 4),
            (120, 0.3, 1),
            (60, 2.5, 20),
            (90, 1.0 / 7.0, 2),
        ] {
            let data = (0..n * n).map(|_| below(rng, 1000) < per_mille).collect();
            let truth = Grid::from_vec(n, n, h, data).unwrap();
            let side = n as f64 * h;
            let mut m = CLEARANCE_CAP;
            let mut lowered = 0;
            let mut p = Pos::new(side / 2.0, side / 2.0);
            for _ in 0..40 {
                let step = Pos::new(
                    below(rng, 2001) as f64 - 1000.0,
                    below(rng, 2001) as f64 - 1000.0,
                );
                let points: Vec<Pos> = (0..6)
                    .map(|k| p + step * (side * 1e-5 * (k + 1) as f64))
                    .collect();
                p = points[5];
                let want = points
                    .iter()
                    .fold(m, |m, &q| m.min(clearance(&truth, q, CLEARANCE_CAP)));
                let got = least_clearance(&truth, m, points.iter().copied());
                assert_eq!(got.to_bits(), want.to_bits(), "n {n} h {h}");
                lowered += usize::from(got < m && got > 0.0);
                m = got;
            }
            // The least came down on the grid several times, not only once.
            assert!(lowered >= 3, "n {n} h {h}: lowered {lowered} times");
        }
    }
}
