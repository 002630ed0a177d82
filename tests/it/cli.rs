//! The command line: bad input is a one-line error and exit code 2; a run
//! writes its recording and summary.

use std::process::Command;

fn rhplan() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rhplan"))
}

fn fails_with_2(args: &[&str], needle: &str) {
    let out = rhplan().args(args).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert!(err.contains(needle), "{args:?}: {err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn bad_input_is_a_clear_error_with_exit_code_2() {
    fails_with_2(&["run", "--scenario", "nile"], "unknown scenario \"nile\"");
    fails_with_2(&["run", "--pace", "0"], "--pace");
    fails_with_2(&["run", "--pace", "fast"], "invalid value");
    fails_with_2(&["run", "--pace", "1e-300"], "--pace 1e-300");
    fails_with_2(&["run", "--connect", "http://x"], "--connect");
    fails_with_2(
        &["run", "--connect", "rerun+http://127.0.0.1:9876/nope"],
        "--connect",
    );
    fails_with_2(&["run", "--connect", "rerun://x"], "must end in /proxy");
    let dir = std::env::temp_dir();
    let dir = dir.to_str().unwrap().trim_end_matches('/');
    let _ = std::fs::remove_file(format!("{dir}.partial"));
    fails_with_2(&["run", "--save", dir], "is a directory");
    fails_with_2(
        &["run", "--summary-json", "/nonexistent-rhplan-dir/s.json"],
        "does not exist",
    );
    assert!(!std::path::Path::new(&format!("{dir}.partial")).exists());
    fails_with_2(
        &["run", "--stdout", "--save", "a.rrd"],
        "cannot be used with",
    );
    fails_with_2(&["fly"], "unrecognized subcommand");
}

#[test]
fn run_saves_a_complete_recording_and_the_summary() {
    let dir = std::env::temp_dir().join(format!("rhplan-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let rrd = dir.join("run.rrd");
    let json = dir.join("summary.json");
    let out = rhplan()
        .args(["run", "--save"])
        .arg(&rrd)
        .arg("--summary-json")
        .arg(&json)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("Reached"), "{stdout}");
    let meta = std::fs::metadata(&rrd).unwrap();
    assert!(meta.len() > 100_000, "{meta:?}");
    assert!(!dir.join("run.rrd.partial").exists());
    // An .rrd starts with the "RRF2" magic.
    let head = std::fs::read(&rrd).unwrap();
    assert_eq!(&head[..4], b"RRF2");

    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    for key in [
        "result",
        "sim_time_s",
        "steps",
        "level_set_updates",
        "matching_failures",
        "path_length_m",
        "min_clearance_m",
        "collisions",
        "wall_time_s",
        "replan_ms_median",
        "replan_ms_p99",
        "level_set_ms_median",
        "recording",
    ] {
        assert!(v.get(key).is_some(), "summary lacks {key}: {v}");
    }
    assert_eq!(v["result"], "reached");
    assert_eq!(v["collisions"], 0);
    assert!(v["steps"].as_u64().unwrap() > 100);
    assert!(v["recording"].as_str().unwrap().ends_with("run.rrd"));
    std::fs::remove_dir_all(&dir).ok();
}
