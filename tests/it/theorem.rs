//! The paper's Theorem 3.2, numerically. Its proof (appendix) follows the
//! value J_{T−δ}(t_i) = ∫_{t_i}^{t_i+T−δ} q dτ + Q_i(x̄(t_i + T − δ)) along the
//! trajectory x̄ optimized at t_i: one step later, along the same
//! trajectory, J_{T−δ}(t_{i+1}) = ∫_{t_i+δ}^{t_i+T} q dτ + Q_i(x̄(t_i + T)),
//! and the matching condition (6) on [T − δ, T] is exactly what makes
//! J_{T−δ}(t_{i+1}) ≤ J_{T−δ}(t_i) − ∫_{t_i}^{t_i+δ} q dτ ≤ J_{T−δ}(t_i).
//!
//! Checked on every applied plan whose check passed (goal outside the
//! horizon), on the discretization the planner uses (q by the rectangle
//! rule on the sub-steps, Q bilinear). Stated tolerance: the value may rise
//! by at most 0.05 (5 cm of cost-to-go): (6) is checked at the sub-step
//! samples only, and −∇Q is the upwind gradient while Q is sampled
//! bilinearly.

use rhplan::config::Scenario;
use rhplan::planner::Plan;
use rhplan::sim::{self, Observer, RunOptions, Simulation, StepReport};

/// (J_{T−δ} now, J_{T−δ} one step later along the same plan) for each
/// applied plan that passed (6) with the goal beyond its horizon.
#[derive(Default)]
struct Values(Vec<(u64, f64, f64)>);

/// ∫ q dt over the samples with t in (from, to], plus Q at the last of them.
fn value(sim: &Simulation, plan: &Plan, from: f64, to: f64) -> f64 {
    let seg = plan.segments;
    let dt = seg.delta / seg.substeps as f64;
    let inputs = sim.cost_inputs();
    let mut running = 0.0;
    let mut end = None;
    for s in plan
        .samples
        .iter()
        .filter(|s| s.t > from + 1e-9 && s.t <= to + 1e-9)
    {
        running += inputs.q_at(s.x.position()) * dt;
        end = Some(s.x.position());
    }
    running + end.map_or(f64::NAN, |p| inputs.level_set.value(p))
}

impl Observer for Values {
    fn step(&mut self, sim: &Simulation, rep: &StepReport) {
        let plan = &rep.plan;
        if !rep.check.pass || plan.cost.reaches_goal {
            return;
        }
        let (t, d) = (plan.segments.horizon(), plan.segments.delta);
        let now = value(sim, plan, 0.0, t - d);
        let next = value(sim, plan, d, t);
        self.0.push((rep.step, now, next));
    }
}

#[test]
fn theorem_3_2_the_value_falls_while_the_matching_condition_holds() {
    for name in [crate::workflow::SMALL, "riverine", "random-1"] {
        let s = Scenario::resolve(name, &[]).unwrap();
        let assets = s.load_assets().unwrap();
        let mut sim = Simulation::new(s, assets).unwrap();
        let mut v = Values::default();
        sim::run(&mut sim, &mut v, RunOptions::default());
        assert!(v.0.len() > 30, "{name}: {} steps checked", v.0.len());
        let worst =
            v.0.iter()
                .map(|r| r.2 - r.1)
                .fold(f64::NEG_INFINITY, f64::max);
        let falls = v.0.iter().filter(|r| r.2 < r.1).count();
        eprintln!(
            "{name}: {} steps, J fell at {falls}, largest change {worst:.4}",
            v.0.len()
        );
        for &(step, now, next) in &v.0 {
            assert!(
                next <= now + 0.05,
                "{name} step {step}: J_(T-δ) {now} → {next}"
            );
        }
    }
}
