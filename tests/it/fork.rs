//! Branching a recorded run (issue 13, item 1): `replay --from-step N
//! --set …` re-simulates up to N, checks the recording bit for bit, then
//! goes on with the changes; the fork's recording knows its parent; a
//! recording is a scenario for `run`; a cut recording still replays.

use super::workflow::{call, scratch, SMALL};

/// The track CSV's rows (no header) executed before `step` (the start
/// sample counts as step 0's).
fn rows_before(csv: &str, step: u64) -> Vec<&str> {
    csv.lines()
        .skip(1)
        .enumerate()
        .filter(|(i, l)| *i == 0 || l.rsplit(',').next().unwrap().parse::<u64>().unwrap() < step)
        .map(|(_, l)| l)
        .collect()
}

/// The index (sample) and step of the first row where two track CSVs differ.
fn first_difference(a: &str, b: &str) -> Option<(usize, u64)> {
    let (ra, rb): (Vec<&str>, Vec<&str>) =
        (a.lines().skip(1).collect(), b.lines().skip(1).collect());
    let k = ra
        .iter()
        .zip(&rb)
        .position(|(x, y)| x != y)
        .or((ra.len() != rb.len()).then(|| ra.len().min(rb.len())))?;
    let row = rb.get(k).or(ra.get(k)).unwrap();
    Some((k, row.rsplit(',').next().unwrap().parse().unwrap()))
}

#[test]
fn a_fork_retraces_its_parent_then_changes_and_says_where_it_parts() {
    let dir = scratch("fork");
    let parent = dir.join("parent.rrd");
    let p = parent.to_str().unwrap();
    let (code, _, err) = call(&["run", "--scenario", SMALL, "--save", p]);
    assert_eq!(code, 0, "{err}");
    let fork = dir.join("fork.rrd");
    let (code, out, err) = call(&[
        "replay",
        p,
        "--from-step",
        "10",
        "--set",
        "horizon.t=48",
        "--save",
        fork.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(
        out.contains("steps 0–9 retraced the recording bit for bit (61 samples)"),
        "{out}"
    );

    let a = rhplan::rrd::read(&parent).unwrap();
    let b = rhplan::rrd::read(&fork).unwrap();
    let (ta, tb) = (a.track_csv.clone().unwrap(), b.track_csv.clone().unwrap());
    // Steps 0..9 are the parent's, bit for bit; the fork then parts where
    // it says.
    assert_eq!(rows_before(&ta, 10), rows_before(&tb, 10));
    let (k, step) = first_difference(&ta, &tb).expect("T = 48 s changes the track");
    assert!(step >= 10, "differs at step {step}, before the branch");
    assert!(
        out.contains(&format!(
            "first differs from the recording at step {step} (sample {k}"
        )),
        "{out}"
    );
    // The recording: its parent, the changes, the branch and the parting
    // as events, the lane, the summary's fork report, the new scenario.
    let json = b.fork_json().expect("meta/fork");
    let lineage: serde_json::Value = serde_json::from_str(json).unwrap();
    assert_eq!(lineage["parent_file"], p);
    assert_eq!(
        lineage["parent_recording_id"],
        a.recording_id.clone().unwrap().as_str()
    );
    assert_eq!(lineage["branches"][0]["step"], 10);
    assert_eq!(lineage["branches"][0]["sets"][0], "horizon.t=48");
    let events: Vec<_> = b
        .events
        .iter()
        .filter(|e| e.path == "events/fork")
        .collect();
    assert_eq!(events.len(), 2, "{events:?}");
    assert_eq!((events[0].step, &events[0].text[..6]), (10, "BRANCH"));
    assert_eq!(
        (events[1].step as u64, &events[1].text[..7]),
        (step, "DIFFERS")
    );
    let lane: Vec<i64> = b.states["state/fork"].iter().map(|s| s.0).collect();
    assert_eq!(lane, [0, 10, step as i64]);
    let summary = b.summary().unwrap();
    assert_eq!(summary["fork"]["from_step"], 10);
    assert_eq!(summary["fork"]["first_difference_step"], step);
    assert_eq!(summary["fork"]["first_difference_sample"], k);
    assert!(b.scenario_toml().unwrap().contains("t = 48.0"));
    assert_eq!(
        summary["recording"],
        fork.to_str().unwrap(),
        "the summary names its file"
    );

    // The fork replays as itself.
    let (code, out, err) = call(&["replay", fork.to_str().unwrap()]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("track matches the recording"), "{out}");

    // A fork of the fork before its branch drops that branch: at step 5
    // with T = 54 it is the parent with one change.
    let fork2 = dir.join("fork2.rrd");
    let (code, out, err) = call(&[
        "replay",
        fork.to_str().unwrap(),
        "--from-step",
        "5",
        "--set",
        "horizon.t=54",
        "--save",
        fork2.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{out}{err}");
    let c = rhplan::rrd::read(&fork2).unwrap();
    let l2: serde_json::Value = serde_json::from_str(c.fork_json().unwrap()).unwrap();
    assert_eq!(l2["branches"].as_array().unwrap().len(), 1, "{l2}");
    assert_eq!(l2["branches"][0]["step"], 5);
    assert!(c.scenario_toml().unwrap().contains("t = 54.0"));
    let (code, out, _) = call(&["replay", fork2.to_str().unwrap()]);
    assert_eq!(code, 0, "{out}");

    // --set without --from-step branches at 0: the same track as a run of
    // the recording's scenario with that change (`run --scenario X.rrd`).
    let at0 = dir.join("at0.rrd");
    let (code, out, err) = call(&[
        "replay",
        p,
        "--set",
        "seed=7",
        "--set",
        "horizon.t=42",
        "--save",
        at0.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{out}{err}");
    let csv = dir.join("run.csv");
    let (code, _, err) = call(&[
        "run",
        "--scenario",
        p,
        "--set",
        "horizon.t=42",
        "--seed",
        "7",
        "--save",
        dir.join("run.rrd").to_str().unwrap(),
        "--track-csv",
        csv.to_str().unwrap(),
    ]);
    assert!(code == 0 || code == 1, "{err}");
    let run_track = std::fs::read_to_string(&csv).unwrap();
    let at0_track = rhplan::rrd::read(&at0).unwrap().track_csv.unwrap();
    assert_eq!(run_track, at0_track);
    assert_ne!(run_track, ta);

    // What a branch cannot do: exit 2, one line naming it.
    for (args, needle) in [
        (vec!["--from-step", "10"], "changes nothing"),
        (
            vec!["--from-step", "1000", "--set", "seed=2"],
            "holds 46 steps",
        ),
        (
            vec!["--from-step", "10", "--set", "map.cell_size=2"],
            "map.cell_size cannot change at step 10",
        ),
        (
            vec!["--from-step", "10", "--set", "mission.start=[20, 20]"],
            "mission.start cannot change at step 10",
        ),
        (
            vec!["--set", "map.imagery=\"x.png\""],
            "map.imagery cannot change in a replay",
        ),
        (
            vec!["--from-step", "3", "--set", "horizon.tt=1"],
            "horizon.tt",
        ),
        (
            vec!["--save", p, "--set", "seed=2"],
            "is the recording being replayed",
        ),
    ] {
        let mut argv = vec!["replay", p];
        argv.extend(args.iter());
        let (code, out, err) = call(&argv);
        assert_eq!(code, 2, "{argv:?}: {out}{err}");
        assert!(
            err.contains(needle) && err.lines().count() == 1,
            "{argv:?}: {err}"
        );
    }
    assert!(
        rhplan::rrd::read(&parent).is_ok(),
        "the parent is untouched"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_recording_cut_short_still_replays_as_far_as_it_goes() {
    let dir = scratch("cut");
    let full = dir.join("full.rrd");
    // At 60× real time the 46 steps take about 4.6 s, so the file is
    // flushed (every 0.5 s, at step boundaries) about 9 times before the
    // end writes meta/summary and meta/track.
    let (code, _, err) = call(&[
        "run",
        "--scenario",
        SMALL,
        "--pace",
        "60",
        "--save",
        full.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    // What a killed writer leaves: the first 60% of the bytes, no
    // meta/track, no summary, the last message broken.
    let bytes = std::fs::read(&full).unwrap();
    let cut = dir.join("cut.rrd");
    std::fs::write(&cut, &bytes[..bytes.len() * 6 / 10]).unwrap();
    let rec = rhplan::rrd::read(&cut).unwrap();
    assert!(rec.track_csv.is_none() && rec.summary_json.is_none());
    let (track, complete) = rec.track().expect("the track rows up to the cut");
    assert!(!complete);
    let full_track = rhplan::rrd::read(&full).unwrap().track_csv.unwrap();
    assert!(
        full_track.starts_with(&track),
        "the rows are the full track's first ones"
    );
    let samples = track.lines().count() - 1;
    assert!(
        samples > 10 && samples < full_track.lines().count() - 1,
        "{samples}"
    );
    let (code, out, err) = call(&["replay", cut.to_str().unwrap()]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(
        out.contains(&format!(
            "track matches the recording: {samples} samples, bit for bit (as far as the recording goes)"
        )),
        "{out}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_generated_river_written_to_disk_runs_from_anywhere_as_the_same_scenario() {
    let dir = scratch("generate");
    let out = dir.join("r5");
    let (code, text, err) = call(&["generate", "--river", "5", "--out", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(text.contains("scenario.toml"), "{text}");
    let toml = out.join("scenario.toml");
    let csv = |name: &str| dir.join(name);
    // From another working directory, the pictures resolve next to the TOML.
    let run = |spec: &str, name: &str| {
        let out = super::workflow::rhplan()
            .current_dir("/")
            .args([
                "run",
                "--scenario",
                spec,
                "--max-steps",
                "8",
                "--save",
                dir.join(format!("{name}.rrd")).to_str().unwrap(),
                "--track-csv",
                csv(name).to_str().unwrap(),
            ])
            .output()
            .unwrap();
        assert_eq!(
            out.status.code(),
            Some(130),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        std::fs::read_to_string(csv(name)).unwrap()
    };
    assert_eq!(
        run(toml.to_str().unwrap(), "file"),
        run("random-5", "builtin")
    );
    // A recording given where a TOML is wanted says what to do instead.
    let (code, _, err) = call(&["scenario", "show", dir.join("file.rrd").to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(
        err.contains("is a Rerun recording") && err.contains("rhplan replay"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn figures_take_a_scenario_file_or_a_recording_like_every_other_command() {
    let dir = scratch("figures-file");
    let island = super::workflow::ISLAND90;
    let out = dir.join("figs");
    let (code, text, err) = call(&[
        "figures",
        "--scenario",
        island,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{text}{err}");
    // The whole-run figure is the run `run --scenario FILE` makes under
    // the paper's policy (the figures' own).
    let rrd = dir.join("run.rrd");
    let (code, _, err) = call(&[
        "run",
        "--scenario",
        island,
        "--policy",
        "matching",
        "--save",
        rrd.to_str().unwrap(),
    ]);
    assert!(code == 0 || code == 1, "{err}");
    let run = rhplan::rrd::read(&rrd).unwrap().summary().unwrap();
    for f in ["fig2", "fig3", "fig4", "fig5", "fig6"] {
        assert!(out.join(format!("{f}.rrd")).is_file(), "{f}: {text}");
    }
    assert!(
        text.contains(&format!("fig6.rrd  ({} steps, ", run["steps"])),
        "{text}"
    );
    // A recording names the same scenario and pictures.
    let out2 = dir.join("figs2");
    let (code, text2, err) = call(&[
        "figures",
        "--scenario",
        rrd.to_str().unwrap(),
        "--out",
        out2.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{text2}{err}");
    let strip = |t: &str, d: &std::path::Path| t.replace(d.to_str().unwrap(), "DIR");
    assert_eq!(strip(&text, &out), strip(&text2, &out2));
    std::fs::remove_dir_all(&dir).ok();
}
