//! `rhplan diff` and the side-by-side recordings of `diff --save` and
//! `compare` (issue 13, items 2 and 3), on the small test scenarios.

use std::collections::BTreeSet;
use std::path::Path;

use rhplan::rrd::{self, Recording};
use rhplan::viz::combined::SHARED_SERIES;

use crate::workflow::{call, scratch, ISLAND90, SMALL};

/// `rhplan run ARGS --save DIR/NAME.rrd --track-csv DIR/NAME.csv`; the
/// paths.
fn run(dir: &Path, name: &str, args: &[&str]) -> (String, String) {
    let rrd = dir.join(format!("{name}.rrd"));
    let csv = dir.join(format!("{name}.csv"));
    let mut all = vec!["run"];
    all.extend_from_slice(args);
    all.extend_from_slice(&[
        "--save",
        rrd.to_str().unwrap(),
        "--track-csv",
        csv.to_str().unwrap(),
    ]);
    let (code, out, err) = call(&all);
    assert!(matches!(code, 0 | 1 | 130), "{all:?}: {out}{err}");
    (
        rrd.to_str().unwrap().to_owned(),
        csv.to_str().unwrap().to_owned(),
    )
}

/// The first sample (row after the header) where two track CSVs differ,
/// and its `step` column, computed here independently of rhplan.
fn first_differing_sample(a: &str, b: &str) -> (usize, String) {
    let (a, b) = (
        std::fs::read_to_string(a).unwrap(),
        std::fs::read_to_string(b).unwrap(),
    );
    let (ra, rb): (Vec<&str>, Vec<&str>) =
        (a.lines().skip(1).collect(), b.lines().skip(1).collect());
    let k = (0..ra.len().min(rb.len()))
        .find(|&k| ra[k] != rb[k])
        .unwrap_or(ra.len().min(rb.len()));
    let row = ra.get(k).or(rb.get(k)).unwrap();
    (k, row.rsplit(',').next().unwrap().to_owned())
}

/// The scenario keys `diff` lists as differing.
fn differing_keys(out: &str) -> Vec<String> {
    out.lines()
        .skip_while(|l| !l.starts_with("== scenario"))
        .skip(1)
        .take_while(|l| l.starts_with("  ") && l.contains(" a ") && l.contains("|  b "))
        .map(|l| l.split_whitespace().next().unwrap().to_owned())
        .collect()
}

#[test]
fn a_recording_and_its_replay_are_identical() {
    let dir = scratch("diff-same");
    let (rrd, _) = run(&dir, "r", &["--scenario", SMALL, "--max-steps", "12"]);
    let again = dir.join("again.rrd");
    let (code, out, err) = call(&["replay", &rrd, "--save", again.to_str().unwrap()]);
    assert_eq!(code, 0, "{out}{err}");
    let (code, out, err) = call(&["diff", &rrd, again.to_str().unwrap()]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("identical: 73 samples, bit for bit"), "{out}");
    assert!(out.contains("== scenario: the same"), "{out}");
    assert!(
        out.contains("== matching outcome: the same on the 12 steps"),
        "{out}"
    );
    assert!(out.contains("the runs are identical"), "{out}");
    // And with itself.
    let (code, out, _) = call(&["diff", &rrd, &rrd]);
    assert_eq!(code, 0, "{out}");
    // On `small` no check ever fails, so `never` drives the same track as
    // the default: identical runs from scenarios one key apart.
    let (p, cp) = run(
        &dir,
        "p",
        &[
            "--scenario",
            SMALL,
            "--max-steps",
            "12",
            "--policy",
            "never",
        ],
    );
    let (q, cq) = run(&dir, "q", &["--scenario", SMALL, "--max-steps", "12"]);
    assert_eq!(std::fs::read(&cp).unwrap(), std::fs::read(&cq).unwrap());
    let (code, out, err) = call(&["diff", &p, &q]);
    assert_eq!(code, 0, "{out}{err}");
    assert_eq!(differing_keys(&out), ["replanning.policy"], "{out}");
    assert!(
        out.contains("(from scenarios that differ in 1 key)"),
        "{out}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn two_seeds_differ_from_the_first_differing_track_sample_on() {
    let dir = scratch("diff-seed");
    // Seeds 3 (the scenario's) and 1 part ways in the middle of the run.
    let (a, ca) = run(&dir, "a", &["--scenario", SMALL]);
    let (b, cb) = run(&dir, "b", &["--scenario", SMALL, "--seed", "1"]);
    let (k, step) = first_differing_sample(&ca, &cb);
    assert!(k > 6, "the tracks differ from the start: {k}");
    let (code, out, err) = call(&["diff", &a, &b]);
    assert_eq!(code, 1, "{out}{err}");
    assert!(
        out.contains(&format!("first difference at step {step} (sample {k},")),
        "expected step {step}, sample {k}:\n{out}"
    );
    assert!(out.contains("largest position gap"), "{out}");
    assert_eq!(differing_keys(&out), ["seed"], "{out}");
    assert!(out.contains("the runs DIFFER"), "{out}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn two_policies_differ_in_the_policy_key_and_the_matching_outcome() {
    let dir = scratch("diff-policy");
    // On island90 the paper's rule alone and the default part ways.
    let common = ["--scenario", ISLAND90, "--max-steps", "40"];
    let (a, ca) = run(
        &dir,
        "a",
        &[&common[..], &["--policy", "matching"]].concat(),
    );
    let (b, cb) = run(
        &dir,
        "b",
        &[&common[..], &["--policy", "matching+stall"]].concat(),
    );
    let (k, step) = first_differing_sample(&ca, &cb);
    let (code, out, err) = call(&["diff", &a, &b]);
    assert_eq!(code, 1, "{out}{err}");
    assert!(
        out.contains(&format!("first difference at step {step} (sample {k},")),
        "expected step {step}, sample {k}:\n{out}"
    );
    assert_eq!(differing_keys(&out), ["replanning.policy"], "{out}");
    // The matching outcomes, compared per step from the events.
    let outcomes = |rec: &Recording| -> Vec<(i64, String)> {
        rec.events
            .iter()
            .filter(|e| e.path == "events/matching")
            .map(|e| {
                (
                    e.step,
                    e.text
                        .split(':')
                        .next()
                        .unwrap()
                        .split(" margin")
                        .next()
                        .unwrap()
                        .to_owned(),
                )
            })
            .collect()
    };
    let (ra, rb) = (
        rrd::read(Path::new(&a)).unwrap(),
        rrd::read(Path::new(&b)).unwrap(),
    );
    let steps = |o: &[(i64, String)]| o.iter().map(|e| e.0).collect::<BTreeSet<_>>();
    let (oa, ob) = (outcomes(&ra), outcomes(&rb));
    let differing = steps(&oa)
        .intersection(&steps(&ob))
        .filter(|s| {
            let of = |o: &[(i64, String)]| {
                o.iter()
                    .filter(|e| e.0 == **s)
                    .map(|e| e.1.clone())
                    .collect::<Vec<_>>()
            };
            of(&oa) != of(&ob)
        })
        .count();
    let line = out
        .lines()
        .find(|l| l.starts_with("== matching outcome"))
        .unwrap();
    if differing == 0 {
        assert!(line.contains("the same"), "{out}");
    } else {
        assert!(
            line.contains(&format!("differs at {differing} of")),
            "{differing}: {out}"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn diff_save_holds_both_runs_under_a_and_b_with_their_rows() {
    let dir = scratch("diff-save");
    let (a, _) = run(&dir, "a", &["--scenario", SMALL, "--max-steps", "10"]);
    let (b, _) = run(
        &dir,
        "b",
        &["--scenario", SMALL, "--max-steps", "8", "--seed", "1"],
    );
    let ab = dir.join("ab.rrd");
    let (code, out, err) = call(&["diff", &a, &b, "--save", ab.to_str().unwrap()]);
    assert_eq!(code, 1, "{out}{err}");
    assert!(out.contains("combined recording:"), "{out}");
    assert!(!dir.join("ab.rrd.partial").exists());
    let comb = rrd::read(&ab).unwrap();
    let shared: BTreeSet<&str> = SHARED_SERIES.iter().map(|s| s.0).collect();
    for (prefix, input) in [("a", &a), ("b", &b)] {
        let rec = rrd::read(Path::new(input)).unwrap();
        assert!(
            comb.rows(&format!("{prefix}/world/vehicle")) > 0,
            "{prefix}"
        );
        assert!(
            comb.rows(&format!("{prefix}/world/imagery/tile_0_0")) > 0,
            "{prefix}"
        );
        for (path, n) in &rec.rows {
            if path.starts_with("__") {
                continue;
            }
            // The shared plots' series get one more static style row.
            let extra = usize::from(shared.contains(path.as_str()));
            assert_eq!(
                comb.rows(&format!("{prefix}/{path}")),
                n + extra,
                "{prefix}/{path}"
            );
        }
        // Timelines kept: the same values at the same steps; static stays static.
        for (path, v) in &rec.scalars {
            assert_eq!(
                &comb.scalars[&format!("{prefix}/{path}")],
                v,
                "{prefix}/{path}"
            );
        }
        for (path, v) in &rec.states {
            assert_eq!(
                &comb.states[&format!("{prefix}/{path}")],
                v,
                "{prefix}/{path}"
            );
        }
        let start = &comb.labels[&format!("{prefix}/world/start")];
        assert!(start.iter().all(|(s, _)| *s == -1), "{start:?}");
    }
    // Nothing but the two prefixes at the top (and no copied properties).
    let tops: BTreeSet<&str> = comb
        .rows
        .keys()
        .map(|p| p.split('/').next().unwrap())
        .filter(|p| !p.starts_with("__"))
        .collect();
    assert_eq!(tops, BTreeSet::from(["a", "b"]));

    // It does not overwrite an input.
    let before = std::fs::read(&a).unwrap();
    let (code, _, err) = call(&["diff", &a, &b, "--save", &a]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("is an input") && err.lines().count() == 1,
        "{err}"
    );
    assert_eq!(std::fs::read(&a).unwrap(), before);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_truncated_recording_is_compared_as_far_as_it_goes() {
    let dir = scratch("diff-trunc");
    // Paced, so the file is flushed (at step boundaries, every 0.5 s)
    // several times before the end writes meta/summary and meta/track.
    let (a, _) = run(&dir, "a", &["--scenario", SMALL, "--pace", "60"]);
    let bytes = std::fs::read(&a).unwrap();
    let cut = dir.join("cut.rrd");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let cut = cut.to_str().unwrap();
    assert!(rrd::read(Path::new(cut)).unwrap().track_csv.is_none());
    let (code, out, err) = call(&["diff", &a, cut]);
    assert_eq!(code, 1, "{out}{err}");
    assert!(out.contains("b has no meta/track"), "{out}");
    assert!(out.contains("compared as far as it goes"), "{out}");
    // The cut track is the full one's beginning: they part where it ends.
    assert!(out.contains("only one track has it"), "{out}");
    assert!(
        out.contains("== matching outcome: the same on the"),
        "{out}"
    );
    let (code, out, err) = call(&["diff", cut, cut]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(
        out.contains("identical as far as the recordings go"),
        "{out}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_input_to_diff_is_one_line_and_exit_2() {
    let dir = scratch("diff-bad");
    let (a, _) = run(&dir, "a", &["--scenario", SMALL, "--max-steps", "2"]);
    // A Rerun recording that is not rhplan's.
    let other = dir.join("other.rrd");
    {
        let rec = rerun::RecordingStreamBuilder::new("x")
            .save(&other)
            .unwrap();
        rec.log_static("p", &rerun::TextDocument::new("hi"))
            .unwrap();
        rec.flush_blocking().unwrap();
    }
    let nowhere = dir.join("no/such/dir/ab.rrd");
    for (args, needle) in [
        (vec!["diff", &a, "/nonexistent.rrd"], "opening"),
        (vec!["diff", SMALL, &a], "not a readable Rerun recording"),
        (
            vec!["diff", &a, other.to_str().unwrap()],
            "not an rhplan recording",
        ),
        (vec!["diff", &a, dir.to_str().unwrap()], "is a directory"),
        (
            vec!["diff", &a, &a, "--save", nowhere.to_str().unwrap()],
            "does not exist",
        ),
        (vec!["diff", &a], "required"),
    ] {
        let (code, _, err) = call(&args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn compare_runs_only_the_policies_asked_for_and_writes_them_side_by_side() {
    let dir = scratch("compare-subset");
    let summary = dir.join("rows.json");
    let (code, out, err) = call(&[
        "compare",
        "--scenario",
        SMALL,
        "--policy",
        "matching+stall",
        "--policy",
        "never,periodic=1",
        "--out",
        dir.to_str().unwrap(),
        "--summary-json",
        summary.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{out}{err}");
    let rows: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&summary).unwrap()).unwrap();
    let policies: Vec<&str> = rows
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["policy"].as_str().unwrap())
        .collect();
    assert_eq!(policies, ["matching+stall", "never", "periodic=1"]);
    let mut files: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|f| f.ends_with(".rrd") || f.ends_with(".partial"))
        .collect();
    files.sort();
    assert_eq!(
        files,
        [
            "small-compare.rrd",
            "small-matching+stall.rrd",
            "small-never.rrd",
            "small-periodic-1.rrd"
        ]
    );
    // The table has a row per policy run, and the failures column.
    let table: Vec<&str> = out
        .lines()
        .skip_while(|l| !l.starts_with("policy"))
        .take_while(|l| !l.is_empty())
        .collect();
    assert_eq!(table.len(), 4, "{out}");
    assert!(table[0].contains("failures"), "{out}");
    let comb = rrd::read(&dir.join("small-compare.rrd")).unwrap();
    let tops: BTreeSet<&str> = comb
        .rows
        .keys()
        .map(|p| p.split('/').next().unwrap())
        .filter(|p| !p.starts_with("__"))
        .collect();
    assert_eq!(
        tops,
        BTreeSet::from(["matching_stall", "never", "periodic_1"])
    );
    for (prefix, file) in [
        ("matching_stall", "small-matching+stall.rrd"),
        ("never", "small-never.rrd"),
        ("periodic_1", "small-periodic-1.rrd"),
    ] {
        let rec = rrd::read(&dir.join(file)).unwrap();
        let key = format!("{prefix}/meta/track");
        assert_eq!(comb.rows(&key), rec.rows("meta/track"), "{key}");
        assert_eq!(
            comb.states[&format!("{prefix}/state/matching")],
            rec.states["state/matching"]
        );
    }
    // A policy that does not exist: exit 2, one line, nothing run.
    let (code, out, err) = call(&[
        "compare",
        "--scenario",
        SMALL,
        "--policy",
        "matching,sometimes",
        "--out",
        dir.join("x").to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{out}{err}");
    assert!(
        err.contains("sometimes") && err.lines().count() == 1,
        "{err}"
    );
    assert!(!dir.join("x").exists());
    std::fs::remove_dir_all(&dir).ok();
}
