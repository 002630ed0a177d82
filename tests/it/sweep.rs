//! Issue 6's randomized sweep, the CI subset: 20 generated rivers
//! (`random-0` … `random-19`: width, meanders, missing shore, phantom shore,
//! unseen obstacles). The full sweep is
//! `rhplan batch --count 200 --seed 0 --csv sweep.csv`.

use rhplan::batch::{run_all, Aggregate};
use rhplan::config::Scenario;
use rhplan::sim::Outcome;

#[test]
fn twenty_random_rivers_no_collisions_and_honest_endings() {
    let scenarios = (0..20u64)
        .map(|seed| Scenario::resolve(&format!("random-{seed}"), &[]))
        .collect();
    let rows = run_all(scenarios, &|_| {});
    let agg = Aggregate::of(&rows);
    let table = agg.table();
    assert_eq!(agg.errors, 0, "{table}");
    assert_eq!(agg.collisions, 0, "{table}");
    // At least 98% of the scenarios with a true path reach the goal: with
    // 20 runs, all of them.
    assert!(agg.reached as f64 >= 0.98 * agg.with_path as f64, "{table}");
    for r in &rows {
        let s = &r.summary;
        if r.truth_has_path {
            assert_eq!(s.result, Outcome::Reached, "{}: {s:?}", s.scenario);
            assert!(r.path_ratio < 2.0, "{}: {}", s.scenario, r.path_ratio);
        } else {
            assert!(
                matches!(s.result, Outcome::Unreachable | Outcome::Timeout),
                "{s:?}"
            );
        }
    }
}
