//! The recording as a debugger (issue 12): every attempt of every check,
//! the stall quantity, the state lane, the optimizer's candidates and the
//! traced search, read back from real recordings.

use std::collections::BTreeSet;
use std::sync::OnceLock;

use crate::decode::{decode, number_after, Decoded};
use rhplan::config::{Policy, Scenario};
use rhplan::paths;
use rhplan::sim::{self, RunOptions, Summary};
use rhplan::viz::{sinks, RerunObserver, Scenery, STATES};

/// The riverine run under `policy`, recorded into memory.
fn record(name: &str, policy: Option<Policy>, opts: RunOptions) -> (Summary, Decoded) {
    let mut scenario = Scenario::builtin(name).unwrap();
    if let Some(p) = policy {
        scenario.replanning.policy = p;
    }
    let assets = scenario.load_assets().unwrap();
    let (rec, storage) = sinks::memory_stream().unwrap();
    let (mut sim, scenery) = Scenery::simulation(scenario, assets).unwrap();
    let mut obs = RerunObserver::new(rec, scenery);
    let summary = sim::run(&mut sim, &mut obs, opts);
    assert!(obs.error().is_none(), "{:?}", obs.error());
    drop(obs);
    (summary, decode(storage.take()))
}

/// The paper's rule on riverine: a check fails on (6) itself.
fn matching() -> &'static (Summary, Decoded) {
    static R: OnceLock<(Summary, Decoded)> = OnceLock::new();
    R.get_or_init(|| record("riverine", Some(Policy::Matching), RunOptions::default()))
}

/// The default policy on riverine: checks fail on the stall rule.
fn default_run() -> &'static (Summary, Decoded) {
    static R: OnceLock<(Summary, Decoded)> = OnceLock::new();
    R.get_or_init(|| record("riverine", None, RunOptions::default()))
}

fn scalars<'a>(rec: &'a Decoded, path: &str) -> &'a [(i64, f64)] {
    rec.scalars
        .get(path)
        .unwrap_or_else(|| panic!("no scalars at {path}"))
}

fn at(values: &[(i64, f64)], step: i64) -> Vec<f64> {
    values.iter().filter(|v| v.0 == step).map(|v| v.1).collect()
}

#[test]
fn a_failed_attempts_negative_margin_is_in_the_plot_at_its_step() {
    let (s, rec) = matching();
    let fails: Vec<_> = rec
        .events
        .iter()
        .filter(|e| e.path == paths::EVENTS_MATCHING && e.text.starts_with("FAIL margin="))
        .collect();
    assert!(!fails.is_empty() && s.matching_failures as usize >= fails.len());
    let attempts = scalars(rec, paths::MATCHING_ATTEMPTS);
    let symlog = scalars(rec, paths::MATCHING_SYMLOG_ATTEMPTS);
    let applied = scalars(rec, paths::MATCHING_MARGIN);
    let mut negative = 0;
    for e in &fails {
        let m = number_after(&e.text, "margin=").unwrap();
        let plotted = at(attempts, e.step);
        assert!(
            plotted.iter().any(|v| (v - m).abs() < 5e-4),
            "step {}: margin {m} not among the plotted attempts {plotted:?}",
            e.step
        );
        if m < 0.0 {
            negative += 1;
            assert!(at(symlog, e.step).iter().any(|&v| v < 0.0));
            // The applied plan's line shows the last attempt, which passed.
            assert!(at(applied, e.step).iter().all(|&v| v >= 0.0));
        }
    }
    assert!(
        negative >= 1,
        "no failure with a negative margin: {fails:?}"
    );
    // The zero line runs along every step.
    let zero = scalars(rec, paths::MATCHING_ZERO);
    assert_eq!(zero.len() as u64, s.steps);
    assert!(zero.iter().all(|v| v.1 == 0.0));
}

#[test]
fn the_stall_quantity_is_below_its_threshold_where_the_rule_failed_a_check() {
    let (_, rec) = default_run();
    let (fell, need) = (
        scalars(rec, paths::STALL_FELL),
        scalars(rec, paths::STALL_NEED),
    );
    assert_eq!(fell.len(), need.len());
    let stalls: Vec<_> = rec
        .events
        .iter()
        .filter(|e| e.text.starts_with("FAIL stall"))
        .collect();
    assert!(!stalls.is_empty());
    for e in &stalls {
        let f = number_after(&e.text, "fell ").unwrap();
        let (fs, ns) = (at(fell, e.step), at(need, e.step));
        assert!(
            fs.iter()
                .zip(&ns)
                .any(|(a, b)| (a - f).abs() < 0.05 && a < b),
            "step {}: fell {f}: plotted {fs:?} vs {ns:?}",
            e.step
        );
    }
    // Where nothing failed the quantity is still plotted, mostly above the
    // threshold (the vessel makes progress).
    let above = fell.iter().zip(need).filter(|(a, b)| a.1 >= b.1).count();
    assert!(above * 2 > fell.len(), "{above} of {}", fell.len());
}

#[test]
fn the_state_lane_names_every_steps_outcome() {
    for (s, rec) in [matching(), default_run()] {
        let lane = &rec.states[paths::STATE_MATCHING];
        assert_eq!(lane.len() as u64, s.steps, "one state per step");
        let known: BTreeSet<&str> = STATES.iter().map(|s| s.0).collect();
        assert!(lane.iter().all(|(_, v)| known.contains(v.as_str())));
        let failed_steps: BTreeSet<i64> = rec
            .events
            .iter()
            .filter(|e| e.path == paths::EVENTS_MATCHING && e.text.starts_with("FAIL"))
            .map(|e| e.step)
            .collect();
        for (step, state) in lane {
            let failed = failed_steps.contains(step);
            assert_eq!(state != "pass", failed, "step {step}: {state}");
            if failed {
                assert!(state.contains("Q updated"), "step {step}: {state}");
            }
        }
    }
    let (_, rec) = default_run();
    assert!(rec.states[paths::STATE_MATCHING]
        .iter()
        .any(|(_, v)| v == "stall → Q updated"));
}

#[test]
fn candidates_hold_every_start_and_the_winner_costs_what_the_plan_costs() {
    let (s, rec) = default_run();
    let rows = &rec.labels[paths::PLAN_CANDIDATES];
    assert_eq!(rows.len() as u64, s.steps, "one row per step");
    let total = scalars(rec, paths::COST_TOTAL);
    let names = [
        "warm",
        "straight",
        "hard right",
        "hard left",
        "random 1",
        "random 2",
    ];
    let mut winners = BTreeSet::new();
    for (step, labels) in rows {
        assert_eq!(labels.len(), 6, "step {step}: one trajectory per start");
        for (label, name) in labels.iter().zip(names) {
            let bare = label.trim_start_matches("WINNER ");
            assert!(bare.starts_with(&format!("{name}: J=")), "{label}");
            // J = running + terminal, as printed.
            let j = number_after(bare, "J=").unwrap();
            let run = number_after(bare, "running ").unwrap();
            let term = number_after(bare, "terminal ").unwrap();
            assert!((j - (run + term)).abs() <= 0.11, "{label}");
        }
        let won: Vec<_> = labels.iter().filter(|l| l.starts_with("WINNER ")).collect();
        assert_eq!(won.len(), 1, "step {step}: {labels:?}");
        let j = number_after(won[0], "J=").unwrap();
        let plotted = at(total, *step);
        assert!(
            plotted
                .iter()
                .any(|t| (t - j).abs() <= 0.05 + 1e-9 * t.abs()),
            "step {step}: winner J={j}, plotted total {plotted:?}"
        );
        // No other start is cheaper than the winner.
        for l in labels {
            assert!(number_after(l.trim_start_matches("WINNER "), "J=").unwrap() >= j - 0.05);
        }
        winners.insert(
            won[0]
                .trim_start_matches("WINNER ")
                .split(':')
                .next()
                .unwrap()
                .to_owned(),
        );
    }
    // More than one kind of start wins over a run.
    assert!(winners.len() >= 2, "{winners:?}");
    // The plain run records no search.
    assert!(!rec.rows.contains_key(paths::PLAN_SEARCH));
}

#[test]
fn the_traced_search_records_one_point_per_evaluation() {
    let opts = RunOptions {
        max_steps: Some(3),
        trace_search: true,
        ..RunOptions::default()
    };
    let (s, rec) = record("riverine", None, opts);
    assert_eq!(s.steps, 3);
    let rows = &rec.labels[paths::PLAN_SEARCH];
    assert_eq!(rows.len(), 3);
    let evals = scalars(&rec, paths::PLAN_EVALS);
    for (step, labels) in rows {
        let e = at(evals, *step);
        assert_eq!(e, vec![labels.len() as f64], "step {step}");
    }
    // The traced run plans what the plain one plans.
    let plain = record(
        "riverine",
        None,
        RunOptions {
            max_steps: Some(3),
            ..RunOptions::default()
        },
    );
    assert!(rec.track_csv.is_some());
    assert_eq!(plain.1.track_csv, rec.track_csv);
}

#[test]
fn the_watchdog_fires_where_the_vessel_is_stuck_and_is_silent_on_the_default_run() {
    let (s, rec) = default_run();
    assert_eq!(s.result, sim::Outcome::Reached);
    assert_eq!((s.stuck_steps, s.stuck_at), (0, None), "{s:?}");
    assert!(!rec.texts.contains_key(paths::EVENTS_WATCHDOG));
    // Its quantity is plotted at every step from the tenth on.
    let fell = scalars(rec, paths::WATCHDOG_FELL);
    assert_eq!(fell.len() as u64, s.steps + 1 - sim::WATCHDOG_STEPS as u64);
    // `never` keeps the prior's Q, whose shortcut is closed: the vessel
    // times out in front of it, and the watchdog says so, and where.
    let (s, rec) = record("riverine", Some(Policy::Never), RunOptions::default());
    assert_eq!(s.result, sim::Outcome::Timeout, "{s:?}");
    assert!(s.stuck_steps as u64 > s.steps / 2, "{s:?}");
    let [n, e] = s.stuck_at.expect("the summary says where");
    let end: Vec<f64> = rec
        .track_csv
        .as_ref()
        .unwrap()
        .lines()
        .last()
        .unwrap()
        .split(',')
        .skip(1)
        .take(2)
        .map(|v| v.parse().unwrap())
        .collect();
    assert!(
        ((n - end[0]).powi(2) + (e - end[1]).powi(2)).sqrt() < 150.0,
        "stuck at ({n}, {e}), ended at {end:?}"
    );
    let warnings = &rec.texts[paths::EVENTS_WATCHDOG];
    assert!(warnings.len() >= 10, "{}", warnings.len());
    assert!(warnings.iter().all(|w| w.starts_with("NO PROGRESS steps ")));
    // Each warning's fall is below its threshold, as plotted.
    for w in warnings {
        assert!(number_after(w, "fell ").unwrap() < number_after(w, "(< ").unwrap());
    }
}

#[test]
fn a_global_path_through_the_near_land_band_is_warned_about() {
    // Riverine: the global path keeps out of the band; its length in the
    // band is plotted at every level-set computation.
    let (s, rec) = default_run();
    let band = scalars(rec, paths::GLOBAL_PATH_BAND);
    assert_eq!(band.len() as u32, 1 + s.level_set_updates);
    assert!(
        band.iter().all(|b| b.1 <= sim::PATH_BAND_WARN_M),
        "{band:?}"
    );
    assert!(!rec.texts.contains_key(paths::EVENTS_GLOBAL_PATH));
    // An 18 m channel: both banks' bands overlap, so the whole path runs in
    // the band, and the recording says how far.
    let dir = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/channel18/scenario.toml"
    );
    let scenario = Scenario::from_file(std::path::Path::new(dir)).unwrap();
    let assets = scenario.load_assets().unwrap();
    let (rec_stream, storage) = sinks::memory_stream().unwrap();
    let (mut sim, scenery) = Scenery::simulation(scenario, assets).unwrap();
    let mut obs = RerunObserver::new(rec_stream, scenery);
    sim::run(&mut sim, &mut obs, RunOptions::default());
    drop(obs);
    let rec = decode(storage.take());
    let warnings = &rec.texts[paths::EVENTS_GLOBAL_PATH];
    let m = number_after(&warnings[0], "runs ").unwrap();
    let total = number_after(&warnings[0], "of its ").unwrap();
    assert!(m > 0.9 * total && total > 300.0, "{warnings:?}");
    let band = scalars(&rec, paths::GLOBAL_PATH_BAND);
    assert!((band[0].1 - m).abs() < 0.5, "{band:?}");
}

#[test]
fn the_track_is_one_strip_per_step_labelled_with_its_step_and_time() {
    let (s, rec) = default_run();
    let rows = &rec.labels[paths::VEHICLE_TRACK];
    let (_, last) = rows.last().unwrap();
    assert_eq!(last.len() as u64, s.steps);
    for (k, label) in last.iter().enumerate() {
        assert!(
            label.starts_with(&format!("step {k}, t = ")),
            "{k}: {label}"
        );
        let t = number_after(label, "t = ").unwrap();
        assert!((t - 6.0 * k as f64).abs() <= 0.5, "{label}");
    }
}

#[test]
fn the_trail_holds_the_previous_applied_plans() {
    let (s, rec) = default_run();
    let rows = &rec.labels[paths::PLAN_TRAIL];
    assert_eq!(rows.len() as u64, s.steps - 1, "from the second step on");
    for (step, labels) in rows {
        let n = (*step as usize).min(paths::TRAIL_STEPS);
        let want: Vec<String> = (*step as usize - n..*step as usize)
            .map(|k| format!("applied plan of step {k}"))
            .collect();
        assert_eq!(labels, &want, "step {step}");
    }
}
