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
    channel_with(lo, hi, extra_land, max_time, |_| {})
}

/// [`channel`], with the scenario changed by `tweak` before the run is built.
fn channel_with(
    lo: usize,
    hi: usize,
    extra_land: &[(usize, usize)],
    max_time: f64,
    tweak: impl FnOnce(&mut Scenario),
) -> Simulation {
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
    tweak(&mut s);
    let assets = Assets {
        imagery: RgbImage::new(cols as u32, rows as u32),
        prior,
        truth,
        geo: None,
    };
    s.simulation(assets).unwrap()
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
    // A vessel that cannot turn within the horizon: u_max = 0.002 gives a
    // turning radius of ν/(Kr·u_max) ≈ 520 m, and it starts mid-channel
    // heading west, away from the goal. Every plan up to T_max = 120 s ends
    // heading uphill on Q, so (6) fails; the map is right, so Q is never
    // stale.
    let mut sim = channel_with(30, 90, &[], 1000.0, |s| {
        s.vehicle.u_max = 0.002;
        s.mission.start = [60.0, 200.0];
        s.mission.start_heading_deg = 270.0;
    });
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
    assert!(ev
        .0
        .iter()
        .all(|e| !e.check.pass && e.check.angle_deg > 90.0 && e.check.q_max == 0.0));
    assert_eq!(sim.stats().level_set_updates, 0);
    assert_eq!(sim.stats().matching_failures, 11);
    // The next step starts again from the base horizon.
    ev.0.clear();
    sim.step(&mut ev);
    assert_eq!(ev.0[0].horizon, 60.0);
}

/// Regression (issue 10): the level set once treated water 3–10 m from land
/// as free while q charged 10³ there, so in a channel narrower than 20 m
/// (all of it within 10 m of land) (6) could never hold: every step
/// lengthened T to T_max. With Q and q from one risk map it passes.
#[test]
fn a_16_m_channel_inside_the_near_land_band_passes_the_matching_condition() {
    let mut sim = channel(52, 68, &[], 1000.0);
    let mut ev = Events::default();
    let summary = sim::run(&mut sim, &mut ev, RunOptions::default());
    assert_eq!(summary.result, Outcome::Reached, "{summary:?}");
    assert_eq!(summary.matching_failures, 0, "{summary:?}");
    assert!(ev
        .0
        .iter()
        .all(|e| e.check.goal_in_horizon || e.check.q_max == 1e3));
    assert!(ev.0.iter().all(|e| e.horizon == 60.0));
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
/// the default policy (matching+stall) needs at least 10× fewer level-set
/// updates than recomputing every step or every second, for a path at most
/// 5% longer, and never recomputing shows why updates are needed. The
/// paper's rule alone reaches the goal too; how much longer its path is
/// depends on the seed (see the next test).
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
            let mut sim = s.simulation(assets.clone()).unwrap();
            sim::run(&mut sim, &mut sim::NoopObserver, RunOptions::default())
        })
        .collect();
    let [paper, m, every, periodic, never] = &runs[..] else {
        unreachable!()
    };
    assert_eq!(m.policy, "matching+stall");
    for r in [paper, m, every, periodic] {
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
    // The paper's condition (6) alone: reached, and never shorter than
    // with the stall rule.
    assert!(paper.path_length_m >= m.path_length_m, "{paper:?} {m:?}");
    // Without updates the vehicle keeps steering into the peninsula base the
    // prior does not have: a path at least 25% longer (or no arrival).
    assert_eq!(never.level_set_updates, 0);
    assert!(
        never.result != Outcome::Reached || never.path_length_m > 1.25 * m.path_length_m,
        "{never:?}"
    );
}

/// The measurement that keeps the stall rule (issue 10): on riverine the
/// paper's rule alone waits in front of shore Q does not know. How long it
/// waits depends on the optimizer's random starts: over the seeds 0–9 its
/// paths are together more than 10% longer than the default's (measured
/// 1.142 with the ChaCha8 starts; 1.002 for the scenario's own seed 1, and
/// 1.333 for seed 2), and no seed's is shorter.
#[test]
fn riverine_paper_rule_alone_waits_for_paths_ten_percent_longer_over_ten_seeds() {
    use rhplan::config::Policy;
    let base = Scenario::builtin("riverine").unwrap();
    let assets = base.load_assets().unwrap();
    let run = |policy: Policy, seed: u64| {
        let mut s = base.clone();
        s.replanning.policy = policy;
        s.seed = seed;
        let mut sim = s.simulation(assets.clone()).unwrap();
        sim::run(&mut sim, &mut sim::NoopObserver, RunOptions::default())
    };
    let (mut paper_total, mut default_total) = (0.0, 0.0);
    for seed in 0..10 {
        let paper = run(Policy::Matching, seed);
        let m = run(Policy::MatchingStall, seed);
        assert_eq!(m.policy, "matching+stall");
        for r in [&paper, &m] {
            assert_eq!(r.result, Outcome::Reached, "{r:?}");
            assert_eq!(r.collisions, 0, "{r:?}");
        }
        assert!(paper.path_length_m >= m.path_length_m, "{paper:?} {m:?}");
        paper_total += paper.path_length_m;
        default_total += m.path_length_m;
    }
    assert!(
        paper_total > 1.10 * default_total,
        "the stall rule is no longer needed on riverine: {paper_total} m against {default_total} m"
    );
}

/// Issue 10's narrow-water acceptance: on the built-in `narrow` scenario
/// (channels of 18–40 m, a 25 m passage between islands) a perfect map
/// needs no failed matching check at all, and with its wrong prior (a gravel
/// bar the picture lacks) the vessel still reaches the goal, with no
/// collision and no timeout; so does the straight 18 m channel.
#[test]
fn narrow_water_passes_on_a_perfect_map_and_is_crossed_with_a_wrong_prior() {
    let run = |name: &str, sets: &[&str]| {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let s = Scenario::resolve(name, &sets).unwrap();
        let assets = s.load_assets().unwrap();
        let mut sim = s.simulation(assets).unwrap();
        sim::run(&mut sim, &mut sim::NoopObserver, RunOptions::default())
    };
    for name in ["narrow", crate::workflow::CHANNEL18] {
        let perfect = run(name, &["map.truth=\"prior\""]);
        assert_eq!(perfect.result, Outcome::Reached, "{perfect:?}");
        assert_eq!(perfect.matching_failures, 0, "{perfect:?}");
        assert_eq!(perfect.level_set_updates, 0, "{perfect:?}");
        assert_eq!(perfect.collisions, 0, "{perfect:?}");
    }
    for policy in ["matching", "matching+stall"] {
        let wrong = run("narrow", &[&format!("replanning.policy=\"{policy}\"")]);
        assert_eq!(wrong.result, Outcome::Reached, "{wrong:?}");
        assert_eq!(wrong.collisions, 0, "{wrong:?}");
    }
}

/// Issue 10: a 90 m river with a 50 m island the prior lacks (20 m channels
/// either side). Once the vessel had circled beside the island for 227 steps,
/// every check `PASS`, until `timeout`. The default policy reaches the goal.
/// The paper's rule alone still times out here: the island's newly sensed
/// shore makes the channel that the stale Q routes through costlier than
/// Q knows, and the vessel waits in front of it; this is the second
/// measurement that keeps the stall rule (see the README).
#[test]
fn a_river_with_an_unmapped_island_is_crossed_by_the_default_policy() {
    let s = Scenario::resolve(crate::workflow::ISLAND90, &[]).unwrap();
    let assets = s.load_assets().unwrap();
    let mut sim = s.simulation(assets.clone()).unwrap();
    let summary = sim::run(&mut sim, &mut sim::NoopObserver, RunOptions::default());
    assert_eq!(summary.policy, "matching+stall");
    assert_eq!(summary.result, Outcome::Reached, "{summary:?}");
    assert_eq!(summary.collisions, 0, "{summary:?}");
    let mut paper = s;
    paper.replanning.policy = rhplan::config::Policy::Matching;
    let mut sim = paper.simulation(assets).unwrap();
    let summary = sim::run(&mut sim, &mut sim::NoopObserver, RunOptions::default());
    assert_eq!(
        summary.result,
        Outcome::Timeout,
        "the paper's rule alone now crosses island90: {summary:?}"
    );
}
