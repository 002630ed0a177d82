//! Triage (issue 13, item 4): `inspect`'s views, `snapshot` in the real
//! viewer, `batch --save-failures`, and the recording properties.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use rhplan::paths;

use super::workflow::{call, rhplan, scratch, viewer_path_or_skip, ISLAND90, SMALL};

/// island90 for 20 steps (about 0.3 s): two stall failures with their
/// updates (steps 8 and 17), watchdog warnings, Theorem 3.2 rises.
fn island90_20(dir: &Path) -> (PathBuf, PathBuf) {
    let rrd = dir.join("i90.rrd");
    let track = dir.join("track.csv");
    let (code, _, err) = call(&[
        "run",
        "--scenario",
        ISLAND90,
        "--max-steps",
        "20",
        "--save",
        rrd.to_str().unwrap(),
        "--track-csv",
        track.to_str().unwrap(),
    ]);
    assert_eq!(code, 130, "{err}");
    (rrd, track)
}

fn json(text: &str) -> serde_json::Value {
    serde_json::from_str(text).unwrap_or_else(|e| panic!("{e}: {text}"))
}

#[test]
fn inspect_gives_a_compact_overview_the_failures_and_one_step() {
    let dir = scratch("triage-inspect");
    let (rrd, track) = island90_20(&dir);
    let rrd_s = rrd.to_str().unwrap();
    let rec = rhplan::rrd::read(&rrd).unwrap();

    // The overview: header, summary, one line per notable step.
    let (code, out, err) = call(&["inspect", rrd_s]);
    assert_eq!(code, 0, "{err}");
    let lines: Vec<&str> = out.lines().collect();
    assert!(
        lines[0].starts_with("island90  seed 1  policy matching+stall  rhplan "),
        "{out}"
    );
    assert!(lines[0].contains("(commit "), "{out}");
    assert!(
        out.contains("interrupted after 20 steps (120 s simulated): 2 level-set updates, 2 matching failures, 0 collisions"),
        "{out}"
    );
    assert!(out.contains("stuck at north 94 m, east 250 m"), "{out}");
    assert!(lines.len() < 30, "{} lines:\n{out}", lines.len());
    let notable: Vec<&str> = lines
        .iter()
        .copied()
        .filter(|l| l.starts_with("step "))
        .collect();
    let has = |step: &str, kind: &str| {
        notable
            .iter()
            .any(|l| l.starts_with(&format!("step {step:>4}  {kind}")))
    };
    for (step, kind) in [
        ("8", "fail"),
        ("8", "update"),
        ("17", "fail"),
        ("17", "update"),
        ("9", "watchdog"),
        ("17", "theorem"),
        ("20", "end"),
    ] {
        assert!(has(step, kind), "no {kind} line at step {step}:\n{out}");
    }
    // No plain PASS line: those steps are counted.
    assert!(!notable.iter().any(|l| l.contains("  PASS")), "{out}");

    // The same as JSON, consistent with the text and the recording.
    let (code, text, _) = call(&["inspect", rrd_s, "--json"]);
    assert_eq!(code, 0);
    let o = json(&text);
    assert_eq!(o["scenario"], "island90");
    assert_eq!(o["seed"], 1);
    assert_eq!(o["last_step"], 20);
    assert_eq!(o["missing"], serde_json::json!([]));
    assert_eq!(o["summary"]["result"], "interrupted");
    assert_eq!(o["summary"]["level_set_updates"], 2);
    let checks = rec.texts(paths::EVENTS_MATCHING).len();
    assert_eq!(o["checks"], checks);
    assert_eq!(o["failed_checks"], 2);
    assert_eq!(o["notable"].as_array().unwrap().len(), notable.len());
    let plain = o["plain_pass_steps"].as_u64().unwrap();
    assert!(
        out.contains(&format!(
            "{checks} checks, 2 failed; {plain} steps passed every check"
        )),
        "{out}"
    );
    let listed: BTreeSet<u64> = o["notable"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n["step"].as_u64().unwrap())
        .collect();
    let checked: BTreeSet<i64> = rec
        .events
        .iter()
        .filter(|e| e.path == paths::EVENTS_MATCHING)
        .map(|e| e.step)
        .collect();
    let unlisted = checked
        .iter()
        .filter(|s| !listed.contains(&(**s as u64)))
        .count();
    assert_eq!(plain as usize, unlisted);

    // --failures: the two failed attempts.
    let (code, text, _) = call(&["inspect", rrd_s, "--failures", "--json"]);
    assert_eq!(code, 0);
    let f = json(&text);
    let fails = f["failures"].as_array().unwrap();
    let steps: Vec<u64> = fails.iter().map(|a| a["step"].as_u64().unwrap()).collect();
    assert_eq!(steps, [8, 17]);
    for a in fails {
        assert_eq!(a["attempt"], 0);
        assert_eq!(a["pass"], false);
        assert!(a["reason"].as_str().unwrap().starts_with("stall: "), "{a}");
        assert!(a["margin"].as_f64().unwrap() > 0.0, "{a}");
        assert_eq!(a["action"], "update level set on current map, re-optimize");
    }
    let (code, out, _) = call(&["inspect", rrd_s, "--failures"]);
    assert_eq!(code, 0);
    let rows: Vec<&str> = out
        .lines()
        .filter(|l| l.starts_with(' ') && l.trim_start().starts_with(|c: char| c.is_ascii_digit()))
        .collect();
    assert_eq!(rows.len(), 2, "{out}");
    assert!(
        rows[0].trim_start().starts_with("8       0     1.499"),
        "{out}"
    );

    // --step 8: both checks, the optimizer's starts, the scalars, the events.
    let (code, text, err) = call(&["inspect", rrd_s, "--step", "8", "--json"]);
    assert_eq!(code, 0, "{err}");
    let s = json(&text);
    assert_eq!(s["step"], 8);
    assert_eq!(s["state"], "stall → Q updated");
    let attempts = s["attempts"].as_array().unwrap();
    assert_eq!(attempts.len(), 2);
    assert_eq!(
        (attempts[0]["pass"].clone(), attempts[1]["pass"].clone()),
        (false.into(), true.into())
    );
    let candidates = s["candidates"].as_array().unwrap();
    assert_eq!(candidates.len(), 6, "{text}");
    assert_eq!(candidates.iter().filter(|c| c["winner"] == true).count(), 1);
    for c in candidates {
        let (j, run, term) = (
            c["cost"].as_f64().unwrap(),
            c["running"].as_f64().unwrap(),
            c["terminal"].as_f64().unwrap(),
        );
        assert!((j - run - term).abs() < 0.2, "{c}");
    }
    let margin = rec.scalars[paths::MATCHING_MARGIN]
        .iter()
        .find(|e| e.0 == 8)
        .unwrap()
        .1;
    // (JSON numbers read back to within an ulp or so.)
    let near =
        |v: &serde_json::Value, x: f64| (v.as_f64().unwrap() - x).abs() <= 1e-12 * x.abs().max(1.0);
    assert!(near(&s["scalars"][paths::MATCHING_MARGIN][0], margin));
    assert!((attempts[1]["margin"].as_f64().unwrap() - margin).abs() < 6e-4);
    for p in [
        paths::MATCHING_ATTEMPTS,
        paths::STALL_FELL,
        paths::COST_TOTAL,
    ] {
        assert!(s["scalars"][p].is_array(), "no {p}: {text}");
    }
    assert_eq!(
        s["scalars"][paths::MATCHING_ATTEMPTS]
            .as_array()
            .unwrap()
            .len(),
        2
    );
    let events: Vec<&str> = s["events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["path"].as_str().unwrap())
        .collect();
    assert!(events.contains(&paths::EVENTS_MATCHING), "{events:?}");
    // The vehicle where step 7 ended, from the recorded track.
    let csv = std::fs::read_to_string(&track).unwrap();
    let last7: Vec<f64> = csv
        .lines()
        .rfind(|l| l.ends_with(",7"))
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    assert!(near(&s["vehicle"]["north"], last7[1]), "{text}");
    assert!(near(&s["vehicle"]["east"], last7[2]), "{text}");
    let (code, out, _) = call(&["inspect", rrd_s, "--step", "8"]);
    assert_eq!(code, 0);
    for needle in [
        "== step 8 (state: stall → Q updated)",
        "WINNER",
        "attempt 1  PASS",
    ] {
        assert!(out.contains(needle), "{needle}:\n{out}");
    }

    // A watchdog step: its quantity and its warning.
    let (code, text, _) = call(&["inspect", rrd_s, "--step", "13", "--json"]);
    assert_eq!(code, 0);
    let s = json(&text);
    assert!(s["scalars"][paths::WATCHDOG_FELL].is_array(), "{text}");
    assert!(
        s["events"]
            .as_array()
            .unwrap()
            .iter()
            .any(|e| e["path"] == paths::EVENTS_WATCHDOG),
        "{text}"
    );

    // Past the end: exit 2, naming the last step.
    let (code, _, err) = call(&["inspect", rrd_s, "--step", "21"]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("last step is 20") && err.lines().count() == 1,
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn inspect_reads_a_partial_recording_and_says_what_is_missing() {
    let dir = scratch("triage-partial");
    let (rrd, _) = island90_20(&dir);
    // A run that crashed after step 10: its rows up to step 10, no
    // summary, no track (built from the complete one).
    let (msgs, _) = rhplan::rrd::messages(&rrd).unwrap();
    let (msgs, _) = rhplan::viz::cut::cut_messages(msgs, 10);
    let msgs: Vec<_> = msgs
        .into_iter()
        .filter(|m| match m {
            rerun::log::LogMsg::ArrowMsg(_, a) => {
                let c = rerun::log::Chunk::from_arrow_msg(a).unwrap();
                let p = c.entity_path().to_string();
                p != "/meta/summary" && p != "/meta/track"
            }
            _ => true,
        })
        .collect();
    let crashed = dir.join("crashed.rrd");
    rhplan::viz::cut::write(msgs, &crashed).unwrap();
    let crashed_s = crashed.to_str().unwrap();
    let (code, out, err) = call(&["inspect", crashed_s]);
    assert_eq!(code, 0, "{err}");
    assert!(!out.contains("not an rhplan recording"), "{out}");
    assert!(
        out.starts_with("island90  seed 1  policy matching+stall"),
        "{out}"
    );
    assert!(
        out.contains("partial recording: no meta/summary, meta/track (a run that did not finish, a cut file, or a figure, which ends at its moment); it goes up to step 10"),
        "{out}"
    );
    assert!(out.contains("no summary (the run did not finish)"), "{out}");
    assert!(out.contains("step    8  fail"), "{out}");
    let (code, text, _) = call(&["inspect", crashed_s, "--json"]);
    assert_eq!(code, 0);
    let o = json(&text);
    assert_eq!(o["last_step"], 10);
    assert_eq!(o["summary"], serde_json::Value::Null);
    assert_eq!(
        o["missing"],
        serde_json::json!(["meta/summary", "meta/track"])
    );
    let (code, _, err) = call(&["inspect", crashed_s, "--step", "11"]);
    assert_eq!(code, 2);
    assert!(err.contains("last step is 10"), "{err}");
    let (code, out, _) = call(&["inspect", crashed_s, "--step", "10"]);
    assert_eq!(code, 0);
    assert!(out.contains("== step 10"), "{out}");

    // The file cut in the middle: what was written before the cut.
    let bytes = std::fs::read(&rrd).unwrap();
    let cut = dir.join("cut.rrd");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let (code, out, err) = call(&["inspect", cut.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(!out.contains("not an rhplan recording"), "{out}");
    assert!(out.contains("partial recording: no "), "{out}");

    // A Rerun recording rhplan did not write: read as far as it goes.
    let other = dir.join("other.rrd");
    {
        let rec = rerun::RecordingStreamBuilder::new("other")
            .save(&other)
            .unwrap();
        rec.set_time_sequence(paths::STEP, 3);
        rec.log("plots/x", &rerun::Scalars::single(1.0)).unwrap();
        rec.flush_blocking().unwrap();
    }
    let (code, out, err) = call(&["inspect", other.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("partial recording: no meta/scenario, meta/summary, meta/track")
            && out.contains("up to step 3"),
        "{out}"
    );
    let (code, out, _) = call(&["inspect", other.to_str().unwrap(), "--step", "3"]);
    assert_eq!(code, 0);
    assert!(out.contains("plots/x"), "{out}");

    // Not a Rerun recording: exit 2, one line.
    let (code, _, err) = call(&["inspect", SMALL]);
    assert_eq!(code, 2);
    assert!(
        err.contains("not a readable Rerun recording") && err.lines().count() == 1,
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn every_recording_carries_its_run_as_recording_properties() {
    let dir = scratch("triage-props");
    let (rrd, _) = island90_20(&dir);
    let rec = rhplan::rrd::read(&rrd).unwrap();
    for (field, value) in [
        (paths::PROPERTY_SCENARIO, "island90"),
        (paths::PROPERTY_SEED, "1"),
        (paths::PROPERTY_POLICY, "matching+stall"),
        (paths::PROPERTY_RESULT, "interrupted"),
        (paths::PROPERTY_STEPS, "20"),
        (paths::PROPERTY_UPDATES, "2"),
        (paths::PROPERTY_FAILURES, "2"),
        (paths::PROPERTY_COLLISIONS, "0"),
    ] {
        assert_eq!(
            rec.property(field),
            Some(value),
            "{field}: {:?}",
            rec.properties
        );
    }
    assert_eq!(
        rec.properties["__properties"]
            .get("RecordingInfo:name")
            .map(String::as_str),
        Some("island90 seed 1 matching+stall")
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn snapshot_renders_a_step_in_the_real_viewer_or_says_how_to_get_one() {
    let dir = scratch("triage-snapshot");
    let (rrd, _) = island90_20(&dir);
    let rrd_s = rrd.to_str().unwrap();
    let png = dir.join("s.png");
    let png_s = png.to_str().unwrap();

    // No viewer on PATH: exit 2, one line with the way to get one.
    let empty = dir.join("empty-bin");
    std::fs::create_dir_all(&empty).unwrap();
    let out = rhplan()
        .env("PATH", &empty)
        .args(["snapshot", rrd_s, "--step", "8", "--out", png_s])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("pip install rerun-sdk==0.36.3") && err.lines().count() == 1,
        "{err}"
    );
    assert!(!png.exists());
    // Bad input, whatever the viewer.
    for (args, needle) in [
        (vec!["--step", "21", "--out", png_s], "last step is 20"),
        (
            vec!["--step", "8", "--out", png_s, "--size", "big"],
            "--size big",
        ),
        (
            vec!["--step", "8", "--out", png_s, "--size", "10x10"],
            "between 200 and 4096",
        ),
        (
            vec!["--step", "8", "--out", dir.to_str().unwrap()],
            "is a directory",
        ),
    ] {
        let (code, _, err) = call(&[&["snapshot", rrd_s][..], &args].concat());
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(
            err.contains(needle) && err.lines().count() == 1,
            "{args:?}: {err}"
        );
    }

    // The cut the viewer is given: nothing after step 8, the map entities
    // down to their latest rows, the plots whole up to 8.
    let (msgs, _) = rhplan::rrd::messages(&rrd).unwrap();
    let (cut, stats) = rhplan::viz::cut::cut_messages(msgs, 8);
    assert_eq!(stats.last_step, Some(20));
    let c = rhplan::rrd::decode(cut);
    assert_eq!(c.last_step, Some(8));
    assert_eq!(c.rows(paths::PLAN_LOCAL), 1);
    assert_eq!(c.rows(paths::VEHICLE_TRACK), 1);
    let margins: Vec<i64> = c.scalars[paths::MATCHING_MARGIN]
        .iter()
        .map(|e| e.0)
        .collect();
    assert_eq!(margins, (0..=8).collect::<Vec<_>>());
    assert!(c.scenario_toml().is_some() && c.imagery.is_some());

    let Some(path) = viewer_path_or_skip("the snapshot test") else {
        std::fs::remove_dir_all(&dir).ok();
        return;
    };
    let render = |extra: &[&str]| {
        let out = rhplan()
            .env("PATH", &path)
            .args([
                "snapshot", rrd_s, "--step", "8", "--out", png_s, "--size", "800x450",
            ])
            .args(extra)
            .output()
            .unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let (code, out, err) = render(&[]);
    assert_eq!(code, Some(0), "{out}{err}");
    assert!(out.contains("step 8 of"), "{out}");
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    let (w, h) = image::image_dimensions(&png).unwrap();
    assert!(w >= 800 && h >= 450 && w * 450 == h * 800, "{w}×{h}");
    // It is not overwritten without --force.
    let (code, _, err) = render(&[]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--force"), "{err}");
    assert_eq!(std::fs::read(&png).unwrap(), bytes);
    // With the viewer's default port taken (by the user's viewer, or by
    // another render at the same time), the snapshot's viewer takes a free
    // one: it used to hand the recording to whatever listened there and
    // exit with no screenshot. (Skipped if the port is already in use.)
    if let Ok(_taken) = std::net::TcpListener::bind(("127.0.0.1", 9876)) {
        std::fs::remove_file(&png).unwrap();
        let (code, out, err) = render(&[]);
        assert_eq!(code, Some(0), "{out}{err}");
        assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn batch_save_failures_keeps_exactly_the_failed_runs_recordings() {
    let dir = scratch("triage-batch");
    let keep = dir.join("failed");
    let csv = dir.join("rows.csv");
    // small takes 45-47 steps depending on the seed: with 276 s some seeds
    // reach the goal and some time out.
    let batch = |keep: &Path, csv: &Path| {
        call(&[
            "batch",
            "--count",
            "3",
            "--seed",
            "0",
            "--scenario",
            SMALL,
            "--set",
            "mission.max_sim_time=276",
            "--level-set-update",
            "full",
            "--jobs",
            "2",
            "--csv",
            csv.to_str().unwrap(),
            "--save-failures",
            keep.to_str().unwrap(),
        ])
    };
    let (code, out, err) = batch(&keep, &csv);
    assert_eq!(code, 0, "{out}{err}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let header: Vec<&str> = lines[0].split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let mut failed = BTreeSet::new();
    let mut reached = 0;
    for line in &lines[1..] {
        let cells: Vec<&str> = line.split(',').collect();
        let bad = cells[col("result")] != "reached" || cells[col("collisions")] != "0";
        let rec = cells[col("recording")];
        if bad {
            let file = keep.join(format!("small-seed{}.rrd", cells[col("seed")]));
            assert_eq!(rec, file.to_str().unwrap(), "{line}");
            failed.insert(file);
        } else {
            reached += 1;
            assert_eq!(rec, "", "{line}");
        }
    }
    assert!(!failed.is_empty() && reached > 0, "{text}");
    let present: BTreeSet<PathBuf> = std::fs::read_dir(&keep)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(present, failed, "{out}");
    assert!(
        out.contains(&format!(
            "recordings of the failed runs: {} in",
            failed.len()
        )),
        "{out}"
    );
    // Each kept recording is the run: complete, its scenario with the flags.
    for file in &failed {
        let rec = rhplan::rrd::read(file).unwrap();
        assert_eq!(rec.summary().unwrap()["result"], "timeout");
        assert_eq!(rec.property(paths::PROPERTY_RESULT), Some("timeout"));
        let toml = rec.scenario_toml().unwrap();
        assert!(toml.contains("level_set_update = \"full\""), "{toml}");
        assert!(toml.contains("max_sim_time = 276.0"), "{toml}");
    }
    // The same directory again: refused, nothing overwritten.
    let before: Vec<Vec<u8>> = failed.iter().map(|f| std::fs::read(f).unwrap()).collect();
    let (code, _, err) = batch(&keep, &dir.join("again.csv"));
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("exists") && err.lines().count() == 1, "{err}");
    let after: Vec<Vec<u8>> = failed.iter().map(|f| std::fs::read(f).unwrap()).collect();
    assert!(before == after);
    // A file is not a directory.
    let (code, _, err) = batch(&csv, &dir.join("again.csv"));
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("is not a directory"), "{err}");

    // No run reaches the goal: the aggregate says n/a, never NaN.
    let (code, out, err) = call(&[
        "batch",
        "--count",
        "2",
        "--scenario",
        SMALL,
        "--set",
        "mission.max_sim_time=30",
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(!out.contains("NaN"), "{out}");
    assert!(
        out.contains("path / shortest path (reached runs): n/a"),
        "{out}"
    );
    assert!(
        out.contains("timeout in 5 steps, 0 updates, 0 collisions")
            || out.contains("Timeout in 5 steps, 0 updates, 0 collisions"),
        "{out}"
    );
    assert!(out.contains("collisions 0 (in 0 runs)"), "{out}");
    std::fs::remove_dir_all(&dir).ok();
}
