//! The riverine run end to end, recorded into memory and decoded again.

use std::collections::BTreeSet;

use crate::decode::{decode, Decoded};
use rhplan::config::Scenario;
use rhplan::paths;
use rhplan::sim::{self, NoopObserver, Outcome, RunOptions, Simulation, Summary};
use rhplan::viz::{sinks, RerunObserver, Scenery};
use std::sync::Arc;

fn riverine() -> (Simulation, Arc<Scenery>) {
    let scenario = Scenario::builtin("riverine").unwrap();
    let assets = scenario.load_assets().unwrap();
    Scenery::simulation(scenario, assets).unwrap()
}

fn record_riverine() -> (Summary, Decoded) {
    let (rec, storage) = sinks::memory_stream().unwrap();
    let (mut sim, scenery) = riverine();
    let mut obs = RerunObserver::new(rec, scenery);
    let summary = sim::run(&mut sim, &mut obs, RunOptions::default());
    assert!(obs.error().is_none(), "{:?}", obs.error());
    drop(obs);
    (summary, decode(storage.take()))
}

#[test]
fn riverine_reaches_the_goal_and_the_recording_holds_the_contract() {
    let (s, rec) = record_riverine();

    // The run: goal reached, no collision, the paper's situations happened.
    assert_eq!(s.result, Outcome::Reached, "{s:?}");
    assert_eq!(s.collisions, 0, "{s:?}");
    assert!(s.level_set_updates >= 1, "{s:?}");
    assert!(s.matching_failures >= 1, "{s:?}");
    assert!(s.min_clearance_m > 0.0, "{s:?}");
    assert!(s.final_distance_to_goal_m <= 10.0, "{s:?}");
    // 1.6 km of river at 1.5 m/s, with a detour around the loop.
    assert!((1500.0..3000.0).contains(&s.path_length_m), "{s:?}");

    // Every path of the contract is present.
    let present: BTreeSet<&str> = rec.rows.keys().map(String::as_str).collect();
    for p in paths::REQUIRED {
        assert!(present.contains(p), "missing {p}; have {present:?}");
    }
    // One local trajectory per step, one scan per step.
    assert_eq!(rec.rows(paths::PLAN_LOCAL), s.steps as usize);
    assert_eq!(rec.rows(paths::SENSOR_SCAN), s.steps as usize);
    // Q logged at the start and at each update, one marker set per update.
    // (The riverine map is one picture tile; each computation changes it.)
    let q_tile = format!("{}/tile_0_0", paths::LEVEL_SET);
    assert_eq!(rec.rows(&q_tile), 1 + s.level_set_updates as usize);
    assert_eq!(rec.picture_logs(paths::LEVEL_SET), rec.rows(&q_tile));
    for layer in paths::PICTURES {
        assert!(
            present.contains(format!("{layer}/tile_0_0").as_str()),
            "{layer}"
        );
    }
    assert_eq!(
        rec.rows(paths::LEVEL_SET_UPDATES),
        s.level_set_updates as usize
    );

    // Each matching TextLog starts with PASS or FAIL, then margin, angle, action.
    let fails = rec
        .texts(paths::EVENTS_MATCHING)
        .iter()
        .filter(|t| t.starts_with("FAIL"))
        .count();
    assert_eq!(fails, s.matching_failures as usize);
    assert!(rec.texts(paths::EVENTS_MATCHING).len() >= s.steps as usize);
    for t in rec.texts(paths::EVENTS_MATCHING) {
        assert!(t.starts_with("PASS ") || t.starts_with("FAIL "), "{t}");
        assert!(
            t.contains("margin=") && t.contains("angle=") && t.contains("action: "),
            "{t}"
        );
    }
}

#[test]
fn same_scenario_and_seed_give_the_same_trajectory_whatever_the_thread_count() {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let (mut sim, _) = riverine();
            sim::run(&mut sim, &mut NoopObserver, RunOptions::default());
            sim.track()
                .iter()
                .flat_map(|s| {
                    let x = s.x;
                    [s.t, x.s, x.e, x.beta, x.psi, x.r, s.u].map(f64::to_bits)
                })
                .collect::<Vec<_>>()
        })
    };
    let one = run(1);
    assert!(one.len() > 100 * 7);
    assert_eq!(one, run(4));
}

/// The incremental level-set update is exact: the riverine run with it and
/// with full recomputes executes the same track, bit for bit, and repairs
/// only part of the grid.
#[test]
fn incremental_and_full_level_set_updates_give_the_same_run() {
    use rhplan::config::LevelSetUpdate;
    let run = |mode: LevelSetUpdate| {
        let mut s = Scenario::builtin("riverine").unwrap();
        s.replanning.level_set_update = mode;
        let assets = s.load_assets().unwrap();
        let mut sim = s.simulation(assets).unwrap();
        let summary = sim::run(&mut sim, &mut NoopObserver, RunOptions::default());
        (summary, sim.track_csv(), sim.last_update().cloned())
    };
    let (full, full_track, none) = run(LevelSetUpdate::Full);
    let (inc, inc_track, last) = run(LevelSetUpdate::Incremental);
    assert!(full.level_set_updates >= 1);
    assert!(none.is_none());
    let last = last.expect("an incremental update ran");
    assert_eq!(last.full_recompute, None, "{last:?}");
    assert!(
        last.recomputed_cells > 0 && last.recomputed_cells < 1_020_000 / 2,
        "{last:?}"
    );
    assert_eq!(inc.level_set_updates, full.level_set_updates);
    assert!(full_track == inc_track, "the tracks differ");
}
