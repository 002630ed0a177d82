//! The built-in `long-river` scenario (20.1 km × 2 km, 40.2 M cells of
//! 1 m, its pictures drawn at load time): listed and shown like the other
//! built-ins, sized without drawing anything, and loaded, checked and run
//! for a few steps on a coarse grid (a whole run at 1 m is too big for the
//! tests: BENCHMARKS.md has one).

use rhplan::budget::Estimate;
use rhplan::config::Scenario;
use rhplan::generate::long;
use rhplan::grid::Pos;

use crate::workflow::rhplan;

#[test]
fn long_river_is_listed_and_shown_like_the_other_built_ins() {
    let out = rhplan().arg("scenarios").output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success());
    assert!(
        text.lines().any(|l| l.starts_with("long-river\t")),
        "{text}"
    );
    let out = rhplan()
        .args(["scenario", "show", "long-river"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let shown = String::from_utf8_lossy(&out.stdout);
    let builtin = Scenario::builtin("long-river").unwrap();
    assert_eq!(Scenario::from_toml(&shown).unwrap(), builtin);
    assert_eq!(builtin.map.imagery, "generated:long-river/imagery.png");
}

#[test]
fn long_river_has_40m_cells_and_a_20_km_route_without_drawing_it() {
    let s = Scenario::builtin("long-river").unwrap();
    // Read from the generator's dimensions: nothing is drawn.
    let e = Estimate::of_scenario(&s, None, true).unwrap().unwrap();
    assert!(e.cells >= 40_000_000, "{}", e.cells);
    assert!(long::channel_length() >= 20_000.0);
    // At 0.5 m (161 M cells) the estimate is read without drawing, and it
    // is 4 times the 1 m one's per-cell part.
    let fine = Scenario::resolve("long-river", &["map.cell_size=0.5".into()]).unwrap();
    let f = Estimate::of_scenario(&fine, None, true).unwrap().unwrap();
    assert_eq!(f.cells, 4 * e.cells);
}

#[test]
fn long_river_loads_on_a_coarse_grid_with_start_and_goal_on_water() {
    let s = Scenario::resolve("long-river", &["map.cell_size=10".into()]).unwrap();
    let a = s.load_assets().unwrap();
    assert_eq!((a.truth.rows(), a.truth.cols()), long::dimensions(10.0));
    for p in [s.start(), s.goal()] {
        for g in [&a.prior, &a.truth] {
            let (r, c) = g.cell_of(p).unwrap();
            assert!(!*g.get(r, c), "{p:?} on land");
        }
    }
    // Every plug of a closed side channel is land in truth and water in
    // the prior: the prior's level set routes through the side channel.
    for e in long::prior_errors()
        .iter()
        .filter(|e| e.kind == long::ErrorKind::ClosedSideChannel)
    {
        let (r, c) = a.truth.cell_of(Pos::new(e.at[0], e.at[1])).unwrap();
        assert!(*a.truth.get(r, c) && !*a.prior.get(r, c), "{e:?}");
    }
    // The same scenario draws the same maps.
    let again = s.load_assets().unwrap();
    assert_eq!((again.prior, again.truth), (a.prior, a.truth));
    assert_eq!(again.imagery.as_raw(), a.imagery.as_raw());
}

#[test]
fn long_river_runs_a_few_steps_on_a_coarse_grid() {
    let dir = std::env::temp_dir().join(format!("rhplan-long-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let rrd = dir.join("long.rrd");
    let out = rhplan()
        .args([
            "run",
            "--scenario",
            "long-river",
            "--set",
            "map.cell_size=10",
            "--max-steps",
            "3",
            "--save",
        ])
        .arg(&rrd)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let ok = rhplan::config::is_recording_file(&rrd);
    std::fs::remove_dir_all(&dir).ok();
    // --max-steps ends the run as `interrupted`.
    assert!(
        stdout.contains("long-river: Interrupted after 3 steps"),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(ok);
}

/// `rhplan generate --scenario long-river` writes the generated pictures as
/// a scenario directory (`Scenario::write_generated`, here at 10 m): the
/// written scenario loads the same maps as the generated one, bit for bit.
#[test]
fn the_long_river_is_written_as_a_scenario_directory_that_loads_the_same_maps() {
    let dir = std::env::temp_dir().join(format!("rhplan-lr-gen-{}", std::process::id()));
    let s = Scenario::resolve("long-river", &["map.cell_size=10".into()]).unwrap();
    let written = s.write_generated(&dir).unwrap();
    assert_eq!(written.map.imagery, "imagery.png");
    let again = Scenario::from_file(&dir.join("scenario.toml")).unwrap();
    let (a, b) = (s.load_assets().unwrap(), again.load_assets().unwrap());
    assert_eq!(a.imagery.as_raw(), b.imagery.as_raw());
    assert_eq!(a.truth, b.truth);
    assert_eq!(a.prior, b.prior);
    assert_eq!((again.start(), again.goal()), (s.start(), s.goal()));
    // A scenario with pictures on disk has nothing to generate.
    let err = again
        .write_generated(&dir.join("x"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("its pictures are not generated"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}
