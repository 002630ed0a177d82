//! The paper's Theorem 3.2 across receding-horizon steps.
//!
//! The mechanism: the warm start of step i + 1 is the plan of step i
//! shifted by δ (its last control repeated over [T, T + δ]), and the
//! optimizer never returns worse than its warm start, so
//! `J*ᵢ₊₁ ≤ J(warm) = J*ᵢ − ∫₀^δ q dt + [∫_T^{T+δ} q dt + W(x(T+δ)) − W(x(T))]`.
//! When (4) holds over the extension the bracket is ≤ 0 and
//! `J*ᵢ₊₁ ≤ J*ᵢ − ∫q dt`: the cost falls by at least the running cost spent.
//! With a map that never changes (truth = prior) Q is never updated, so the
//! inequality must hold at every step whose previous plan passed (6). The
//! simulation records it per step ([`rhplan::sim::TheoremStep`]) and flags
//! every rise with its cause; these tests read those records.

use rhplan::config::Scenario;
use rhplan::sim::{self, Observer, RiseCause, RunOptions, Simulation, StepReport, TheoremStep};

/// Every step's Theorem 3.2 record.
#[derive(Default)]
struct Records(Vec<(u64, TheoremStep)>);

impl Observer for Records {
    fn step(&mut self, _sim: &Simulation, rep: &StepReport) {
        if let Some(th) = rep.theorem {
            self.0.push((rep.step, th));
        }
    }
}

fn run(name: &str, sets: &[&str]) -> (sim::Summary, Vec<(u64, TheoremStep)>) {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let s = Scenario::resolve(name, &sets).unwrap();
    let assets = s.load_assets().unwrap();
    let mut sim = s.simulation(assets).unwrap();
    let mut rec = Records::default();
    let summary = sim::run(&mut sim, &mut rec, RunOptions::default());
    (summary, rec.0)
}

#[test]
fn theorem_3_2_j_star_falls_by_the_running_cost_on_a_perfect_map() {
    for name in [crate::workflow::SMALL, crate::workflow::CHANNEL18, "narrow"] {
        let (summary, recs) = run(name, &["map.truth=\"prior\""]);
        assert_eq!(
            summary.level_set_updates, 0,
            "{name}: Q never needs an update"
        );
        assert!(recs.len() > 20, "{name}: {} steps checked", recs.len());
        let worst = recs.iter().map(|r| r.1.excess).fold(f64::MIN, f64::max);
        let fell = recs.iter().filter(|r| r.1.j_now < r.1.j_prev).count();
        eprintln!(
            "{name}: {} steps, J* fell at {fell}, largest excess {worst:.3e}",
            recs.len()
        );
        for (step, th) in &recs {
            let tol = sim::THEOREM_TOLERANCE * th.j_prev.abs().max(1.0);
            assert!(
                th.excess <= tol,
                "{name} step {step}: J* {} > J*_prev {} - ∫q {} ({:?})",
                th.j_now,
                th.j_prev,
                th.running_applied,
                th.rise
            );
            assert_eq!(th.rise, None, "{name} step {step}");
        }
        assert_eq!(summary.theorem_rises, 0, "{name}");
    }
}

#[test]
fn every_rise_of_j_star_is_flagged_with_its_cause() {
    // Riverine with its wrong prior: the map changes, Q is updated, and J*
    // can rise. Each rise is counted in the summary and has a cause.
    let (summary, recs) = run("riverine", &[]);
    let rises: Vec<_> = recs.iter().filter(|r| r.1.rise.is_some()).collect();
    assert_eq!(rises.len() as u32, summary.theorem_rises);
    for (step, th) in &recs {
        let tol = sim::THEOREM_TOLERANCE * th.j_prev.abs().max(1.0);
        assert_eq!(th.excess > tol, th.rise.is_some(), "step {step}: {th:?}");
        // Same Q, same horizon: the plan came from the step's first solve,
        // which never returns worse than its warm start.
        if matches!(
            th.rise,
            Some(RiseCause::Extension | RiseCause::PreviousCheckFailed)
        ) {
            assert!(th.j_now <= th.j_warm + tol, "step {step}: {th:?}");
        }
    }
    let mut causes: Vec<String> = rises.iter().map(|r| format!("{:?}", r.1.rise)).collect();
    causes.sort();
    causes.dedup();
    eprintln!(
        "riverine: {} rises of {} steps, causes {causes:?}",
        rises.len(),
        recs.len()
    );
}
