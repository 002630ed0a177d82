//! The receding-horizon loop on small constructed rivers: the paper's
//! remedies in order, and the honest endings.

use image::RgbImage;
use rhplan::config::{Assets, Scenario};
use rhplan::grid::Grid;
use rhplan::sim::{self, Action, MatchingEvent, Observer, Outcome, RunOptions, Simulation};

/// A straight channel running east: water in rows `lo..hi`, land elsewhere,
/// plus `extra_land` cells (truth only). Start at the west end heading east,
/// goal near the east end.
fn channel(lo: usize, hi: usize, extra_land: &[(usize, usize)], max_time: f64) -> Simulation {
    let (rows, cols) = (120, 400);
    let mut prior = Grid::new(rows, cols, 1.0, true);
    for r in lo..hi {
        for c in 0..cols {
            prior.set(r, c, false);
        }
    }
    let mut truth = prior.clone();
    for &(r, c) in extra_land {
        truth.set(r, c, true);
    }
    let mid = (lo + hi) as f64 / 2.0;
    let mut s = Scenario::builtin("riverine").unwrap();
    s.name = "channel".into();
    s.mission.start = [mid, 20.0];
    s.mission.start_heading_deg = 90.0;
    s.mission.goal = [mid, 370.0];
    s.mission.max_sim_time = max_time;
    let assets = Assets {
        imagery: RgbImage::new(cols as u32, rows as u32),
        prior,
        truth,
    };
    Simulation::new(s, assets).unwrap()
}

#[derive(Default)]
struct Events(Vec<MatchingEvent>);

impl Observer for Events {
    fn matching(&mut self, _sim: &Simulation, ev: &MatchingEvent) {
        self.0.push(ev.clone());
    }
}

#[test]
fn failing_on_a_current_level_set_lengthens_t_to_t_max_then_proceeds_with_a_warning() {
    // 16 m wide: every point is within 10 m of land, so q = 1e3 on the whole
    // window and (6) cannot hold; the map is right, so Q is never stale.
    let mut sim = channel(52, 68, &[], 100.0);
    let mut ev = Events::default();
    sim.step(&mut ev);
    let actions: Vec<Action> = ev.0.iter().map(|e| e.action).collect();
    let horizons: Vec<f64> = ev.0.iter().map(|e| e.horizon).collect();
    assert_eq!(
        horizons,
        (0..=10).map(|k| 60.0 + 6.0 * k as f64).collect::<Vec<_>>()
    );
    assert!(
        actions[..10].iter().all(|&a| a == Action::LengthenHorizon),
        "{actions:?}"
    );
    assert_eq!(actions[10], Action::ProceedWithWarning);
    assert!(ev.0.iter().all(|e| !e.check.pass && e.check.q_max == 1e3));
    assert_eq!(sim.stats().level_set_updates, 0);
    assert_eq!(sim.stats().matching_failures, 11);
    // The next step starts again from the base horizon.
    ev.0.clear();
    sim.step(&mut ev);
    assert_eq!(ev.0[0].horizon, 60.0);
}

#[test]
fn a_river_closed_by_unseen_land_ends_unreachable_without_collision() {
    // A 60 m channel closed by a 6 m wall at east 200 that the prior lacks.
    let wall: Vec<(usize, usize)> = (30..90)
        .flat_map(|r| (200..206).map(move |c| (r, c)))
        .collect();
    let mut sim = channel(30, 90, &wall, 1500.0);
    let summary = sim::run(&mut sim, &mut Events::default(), RunOptions::default());
    assert_eq!(summary.result, Outcome::Unreachable, "{summary:?}");
    assert!(summary.level_set_updates >= 1, "{summary:?}");
    assert_eq!(summary.collisions, 0, "{summary:?}");
    // It stopped before the wall.
    assert!(sim.state().e < 200.0, "{:?}", sim.state());
}

#[test]
fn the_clock_ends_a_run_with_timeout() {
    let mut sim = channel(30, 90, &[], 30.0);
    let summary = sim::run(&mut sim, &mut Events::default(), RunOptions::default());
    assert_eq!(summary.result, Outcome::Timeout);
    // Steps of δ = 6 s: the first that reaches 30 s is the fifth.
    assert_eq!(summary.steps, 5);
    assert!((summary.sim_time_s - 30.0).abs() < 1e-9);
}

/// Issue 5's acceptance figures for the policies on the riverine scenario:
/// the matching policy needs at least 10× fewer level-set updates than
/// recomputing every step or every second, for a path at most 5% longer,
/// and never recomputing shows why updates are needed.
#[test]
fn riverine_matching_needs_ten_times_fewer_updates_for_a_path_within_five_percent() {
    use rhplan::config::Policy;
    let base = Scenario::builtin("riverine").unwrap();
    let assets = base.load_assets().unwrap();
    let runs: Vec<sim::Summary> = Policy::COMPARED
        .iter()
        .map(|&p| {
            let mut s = base.clone();
            s.replanning.policy = p;
            let mut sim = Simulation::new(s, assets.clone()).unwrap();
            sim::run(&mut sim, &mut sim::NoopObserver, RunOptions::default())
        })
        .collect();
    let [m, _stall, every, periodic, never] = &runs[..] else {
        unreachable!()
    };
    for r in [m, every, periodic] {
        assert_eq!(r.result, Outcome::Reached, "{r:?}");
        assert_eq!(r.collisions, 0, "{r:?}");
    }
    assert!(m.level_set_updates >= 1);
    assert!(
        10 * m.level_set_updates <= every.level_set_updates,
        "{m:?} {every:?}"
    );
    assert!(
        10 * m.level_set_updates <= periodic.level_set_updates,
        "{m:?} {periodic:?}"
    );
    let best = every.path_length_m.min(periodic.path_length_m);
    assert!(
        m.path_length_m <= 1.05 * best,
        "{} vs {best}",
        m.path_length_m
    );
    // Without updates the vehicle keeps steering into the peninsula base the
    // prior does not have: a path at least 25% longer (or no arrival).
    assert_eq!(never.level_set_updates, 0);
    assert!(
        never.result != Outcome::Reached || never.path_length_m > 1.25 * m.path_length_m,
        "{never:?}"
    );
}
