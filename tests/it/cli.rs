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
    let partials = std::fs::read_dir(&dir)
        .unwrap()
        .filter(|e| {
            let e = e.as_ref().unwrap();
            e.file_name().to_string_lossy().ends_with(".partial")
        })
        .count();
    assert_eq!(partials, 0, "no partial file is left");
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

#[test]
fn levelset_solves_a_npy_grid_and_rejects_bad_files() {
    let dir = std::env::temp_dir().join(format!("rhplan-ls-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (n, h) = (101usize, 0.5);
    let slow = dir.join("slow.npy");
    let mut buf = vec![];
    {
        use npyz::WriterBuilder;
        let mut w = npyz::WriteOptions::new()
            .default_dtype()
            .shape(&[n as u64, n as u64])
            .writer(&mut buf)
            .begin_nd()
            .unwrap();
        w.extend(std::iter::repeat_n(1.0f32, n * n)).unwrap();
        w.finish().unwrap();
    }
    std::fs::write(&slow, &buf).unwrap();
    let q = dir.join("q.npy");
    let out = rhplan()
        .args([
            "levelset",
            "--cell-size",
            "0.5",
            "--goal",
            "50,50",
            "--slowness",
        ])
        .arg(&slow)
        .arg("--out")
        .arg(&q)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{stdout}");
    assert!(stdout.starts_with("solve_ms="), "{stdout}");
    let bytes = std::fs::read(&q).unwrap();
    let file = npyz::NpyFile::new(&bytes[..]).unwrap();
    assert_eq!(file.shape(), &[n as u64, n as u64]);
    let v = file.into_vec::<f64>().unwrap();
    // Second order from a point source: within 0.4 h of the exact distance.
    for (k, &qv) in v.iter().enumerate() {
        let (i, j) = ((k / n) as f64 - 50.0, (k % n) as f64 - 50.0);
        let exact = (i * i + j * j).sqrt() * h;
        assert!((qv - exact).abs() < 0.4 * h, "cell {k}: {qv} vs {exact}");
    }
    let q = q.to_str().unwrap();
    let slow = slow.to_str().unwrap();
    let base = [
        "levelset",
        "--slowness",
        slow,
        "--cell-size",
        "0.5",
        "--out",
        q,
    ];
    let with = |extra: &[&'static str]| [&base[..], extra].concat();
    fails_with_2(&with(&["--goal", "101,0"]), "outside the 101 × 101 grid");
    fails_with_2(&with(&["--goal", "a,b"]), "expected ROW,COL");
    fails_with_2(&with(&["--goal", "1,1", "--order", "3"]), "--order");
    let bad = dir.join("bad.npy");
    std::fs::write(&bad, b"nope").unwrap();
    let bad = bad.to_str().unwrap();
    fails_with_2(
        &[
            "levelset",
            "--slowness",
            bad,
            "--cell-size",
            "1",
            "--goal",
            "1,1",
            "--out",
            q,
        ],
        "not a .npy file",
    );
    std::fs::remove_dir_all(&dir).ok();
}
