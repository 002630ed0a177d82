//! Issue 6: bad input never panics, interrupts lose nothing, a lost viewer
//! does not lose the saved recording.

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use crate::workflow::{call, rhplan, scratch, SMALL};

/// One bad input: exit code 2, stderr one line naming `needle`, no panic,
/// and no output file left under a real name.
fn rejects(args: &[&str], needle: &str) {
    let (code, out, err) = call(args);
    assert_eq!(code, 2, "{args:?}: {out}{err}");
    assert!(
        err.contains(needle),
        "{args:?}: expected {needle:?} in {err}"
    );
    assert!(!err.contains("panicked"), "{args:?}: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> String {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p.to_str().unwrap().to_owned()
}

/// A copy of the small scenario in `dir` with `edit` applied to its text
/// (the pictures are copied next to it).
fn small_with(dir: &Path, name: &str, edit: impl Fn(String) -> String) -> String {
    let src = Path::new(SMALL).parent().unwrap();
    for f in ["imagery.jpg", "truth.png"] {
        std::fs::copy(src.join(f), dir.join(f)).unwrap();
    }
    let text = std::fs::read_to_string(SMALL).unwrap();
    write(dir, name, edit(text).as_bytes())
}

#[test]
fn bad_input_is_one_line_naming_the_problem_with_exit_code_2() {
    let dir = scratch("bad");
    let d = dir.to_str().unwrap();
    let empty = write(&dir, "empty.toml", b"");
    let syntax = write(&dir, "syntax.toml", b"name = \"x\"\n[map\n");
    let text_png = write(&dir, "text.png", b"this is not a picture");
    let png = std::fs::read(Path::new(SMALL).parent().unwrap().join("truth.png")).unwrap();
    let truncated = write(&dir, "truncated.png", &png[..png.len() / 2]);
    let one_px = {
        let p = dir.join("onepx.png");
        image::RgbImage::new(1, 1).save(&p).unwrap();
        p.to_str().unwrap().to_owned()
    };
    let small_png = {
        let p = dir.join("small.png");
        image::RgbImage::new(40, 30).save(&p).unwrap();
        p.to_str().unwrap().to_owned()
    };
    // A PNG whose header claims 100000 × 100000 pixels (no pixel data).
    let huge_png = {
        let mut ihdr = b"IHDR".to_vec();
        ihdr.extend(100_000u32.to_be_bytes());
        ihdr.extend(100_000u32.to_be_bytes());
        ihdr.extend([8, 2, 0, 0, 0]);
        let mut b = b"\x89PNG\r\n\x1a\n".to_vec();
        for chunk in [ihdr, b"IDAT".to_vec(), b"IEND".to_vec()] {
            b.extend((chunk.len() as u32 - 4).to_be_bytes());
            b.extend(&chunk);
            b.extend(crc32(&chunk).to_be_bytes());
        }
        write(&dir, "huge.png", &b)
    };
    let npy = |name: &str, shape: &str, values: usize| {
        let mut hdr = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({shape}), }}");
        while (10 + hdr.len() + 1) % 64 != 0 {
            hdr.push(' ');
        }
        hdr.push('\n');
        let mut b = b"\x93NUMPY\x01\x00".to_vec();
        b.extend((hdr.len() as u16).to_le_bytes());
        b.extend(hdr.as_bytes());
        b.extend(std::iter::repeat_n(1.0f64.to_le_bytes(), values).flatten());
        write(&dir, name, &b)
    };
    let npy_huge = npy("huge.npy", "100000, 100000", 0);
    let npy_short = npy("short.npy", "3, 4", 5);
    let npy_3d = npy("cube.npy", "2, 2, 2", 8);
    let sc = |name: &str, from: &str, to: &str| {
        let (from, to) = (from.to_owned(), to.to_owned());
        small_with(&dir, name, move |t| {
            assert!(t.contains(&from), "{from}");
            t.replacen(&from, &to, 1)
        })
    };
    let unknown_key = sc("unknown.toml", "seed = 3", "seed = 3\ncolour = \"red\"");
    let wrong_type = sc("type.toml", "cell_size = 1.0", "cell_size = \"big\"");
    let missing = sc("missing.toml", "goal = [115.0, 440.0]\n", "");
    let on_land = sc("land.toml", "goal = [115.0, 440.0]", "goal = [5.0, 440.0]");
    let outside = sc(
        "outside.toml",
        "start = [150.0, 30.0]",
        "start = [150.0, 9000.0]",
    );
    let size = sc(
        "size.toml",
        "imagery = \"imagery.jpg\"",
        &format!("imagery = {small_png:?}"),
    );
    let tiny = sc(
        "tiny.toml",
        "imagery = \"imagery.jpg\"",
        &format!("imagery = {one_px:?}"),
    );
    let not_png = sc(
        "notpng.toml",
        "truth = \"truth.png\"",
        &format!("truth = {text_png:?}"),
    );
    let trunc = sc(
        "trunc.toml",
        "truth = \"truth.png\"",
        &format!("truth = {truncated:?}"),
    );
    let dir_pic = sc(
        "dirpic.toml",
        "truth = \"truth.png\"",
        &format!("truth = {d:?}"),
    );
    let huge = sc(
        "huge.toml",
        "imagery = \"imagery.jpg\"",
        &format!("imagery = {huge_png:?}"),
    );
    let ls = |file: &str| -> Vec<String> {
        [
            "levelset",
            "--slowness",
            file,
            "--cell-size",
            "1",
            "--goal",
            "0,0",
            "--out",
        ]
        .map(str::to_owned)
        .into_iter()
        .chain([format!("{d}/q.npy")])
        .collect()
    };
    let s = |v: &str| ["run", "--scenario", SMALL, "--set", v].map(str::to_owned);
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec![
                "run".into(),
                "--scenario".into(),
                "/nonexistent/x.toml".into(),
            ],
            "/nonexistent/x.toml",
        ),
        (
            vec!["run".into(), "--scenario".into(), format!("{d}/")],
            "is a directory",
        ),
        (
            vec!["run".into(), "--scenario".into(), empty.clone()],
            "the file is empty",
        ),
        (
            vec!["run".into(), "--scenario".into(), syntax.clone()],
            "line 2",
        ),
        (
            vec!["run".into(), "--scenario".into(), unknown_key],
            "unknown field `colour`",
        ),
        (
            vec!["run".into(), "--scenario".into(), wrong_type],
            "cell_size = \"big\"",
        ),
        (
            vec!["run".into(), "--scenario".into(), missing],
            "missing field `goal`",
        ),
        (
            vec!["run".into(), "--scenario".into(), on_land],
            "mission.goal = [5, 440] is on land",
        ),
        (
            vec!["run".into(), "--scenario".into(), outside],
            "mission.start = [150, 9000] lies outside the map",
        ),
        (vec!["run".into(), "--scenario".into(), size], "must match"),
        (
            vec!["run".into(), "--scenario".into(), tiny],
            "at least 8×8",
        ),
        (
            vec!["run".into(), "--scenario".into(), not_png],
            "is not a PNG, JPEG or TIFF picture",
        ),
        (
            vec!["run".into(), "--scenario".into(), trunc],
            "cannot decode",
        ),
        (
            vec!["run".into(), "--scenario".into(), dir_pic],
            "is a directory, not a picture",
        ),
        (
            s("vehicle.speed=nan").to_vec(),
            "vehicle.speed = NaN must be a positive number",
        ),
        (
            s("vehicle.speed=inf").to_vec(),
            "vehicle.speed = inf must be a positive number",
        ),
        (
            s("map.cell_size=0").to_vec(),
            "map.cell_size = 0 must be a positive number",
        ),
        (
            s("horizon.delta=-6").to_vec(),
            "horizon.delta = -6 must be a positive number",
        ),
        (
            s("vehicle.tau_r=0").to_vec(),
            "vehicle.tau_r = 0 must be a positive number",
        ),
        (
            s("vehicle.k_r=-1.44").to_vec(),
            "vehicle.k_r = -1.44 must be a positive number",
        ),
        (
            s("horizon.t=4").to_vec(),
            "horizon.t = 4 must be a whole number",
        ),
        (
            s("horizon.t=65").to_vec(),
            "horizon.t = 65 must be a whole number",
        ),
        (
            s("horizon.t_max=30").to_vec(),
            "horizon.t_max = 30 must be ≥ horizon.t",
        ),
        (
            s("optimizer.shrink=1.5").to_vec(),
            "optimizer.shrink = 1.5 must be in (0, 1)",
        ),
        (s("fusion.hit=[0.8, 0.5]").to_vec(), "fusion.hit"),
        (
            s("replanning.policy=sometimes").to_vec(),
            "unknown policy \"sometimes\"",
        ),
        (
            vec!["run".into(), "--policy".into(), "periodic=-1".into()],
            "invalid value 'periodic=-1' for '--policy",
        ),
        (
            vec!["run".into(), "--level-set-update".into(), "half".into()],
            "invalid value 'half' for '--level-set-update",
        ),
        // clap's own errors are one line too, usage left out.
        (
            vec!["batch".into()],
            "required arguments were not provided: --count <N>; --csv <FILE>",
        ),
        (
            vec!["run".into(), "--bogus".into()],
            "unexpected argument '--bogus'",
        ),
        (
            vec!["run".into(), "--scenario".into(), "atlantis".into()],
            "unknown scenario \"atlantis\"",
        ),
        (
            vec![
                "run".into(),
                "--save".into(),
                "/nonexistent-dir/r.rrd".into(),
            ],
            "does not exist",
        ),
        (
            vec!["run".into(), "--track-csv".into(), d.into()],
            "--track-csv",
        ),
        (
            vec!["compare".into(), "--out".into(), SMALL.into()],
            "is a file",
        ),
        (
            vec![
                "batch".into(),
                "--count".into(),
                "2".into(),
                "--jobs".into(),
                "0".into(),
                "--csv".into(),
                format!("{d}/b.csv"),
            ],
            "--jobs 0",
        ),
        (vec!["inspect".into(), empty], "not a"),
        (
            vec!["run".into(), "--scenario".into(), huge],
            "estimated memory: the run needs",
        ),
        (ls(&npy_huge), "more than this solver takes"),
        (ls(&npy_short), "short.npy"),
        (ls(&npy_3d), "expected a 2-D array"),
        (
            vec![
                "levelset".into(),
                "--slowness".into(),
                text_png,
                "--cell-size".into(),
                "1".into(),
                "--goal".into(),
                "0,0".into(),
                "--out".into(),
                format!("{d}/q.npy"),
            ],
            "not a .npy file",
        ),
    ];
    assert!(cases.len() >= 25);
    for (args, needle) in &cases {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        rejects(&args, needle);
    }
    // Nothing was written under a real name.
    assert!(!dir.join("b.csv").exists() && !dir.join("q.npy").exists());
    std::fs::remove_dir_all(&dir).ok();
}

/// CRC-32 (IEEE), for the hand-made PNG header.
fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 == 1 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

/// Sends `signal` to a paced run after `after`, and checks that it ends
/// `interrupted` with `code`, a complete recording and summary.
fn interrupt(signal: &str, code: i32) {
    let dir = scratch(&format!("sig{signal}"));
    let (rrd, json) = (dir.join("run.rrd"), dir.join("s.json"));
    let child = rhplan()
        .args(["run", "--scenario", SMALL, "--pace", "30", "--save"])
        .arg(&rrd)
        .arg("--summary-json")
        .arg(&json)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(2500));
    let sent = Command::new("kill")
        .args([&format!("-{signal}"), &child.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(code), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(s["result"], "interrupted");
    let steps = s["steps"].as_u64().unwrap();
    // 2.5 s at 30× real time is 75 s: about 12 steps, far from the goal (47).
    assert!((3..40).contains(&steps), "{steps}");
    no_partials(&dir);
    let rec = rhplan::rrd::read(&rrd).unwrap();
    assert_eq!(
        rec.rows["world/plan/local"] as u64, steps,
        "every completed step is recorded"
    );
    let track = rec.track_csv.unwrap();
    assert_eq!(track.lines().count() as u64, 2 + 6 * steps);
    assert!(rec
        .events
        .last()
        .unwrap()
        .text
        .starts_with("END Interrupted"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn sigint_stops_at_a_step_boundary_with_exit_code_130_and_loses_nothing() {
    interrupt("INT", 130);
}

#[test]
fn sigterm_stops_at_a_step_boundary_with_exit_code_143_and_loses_nothing() {
    interrupt("TERM", 143);
}

/// Issue 14, item 5: a closed terminal (SIGHUP) is handled like SIGTERM.
#[test]
fn sighup_stops_at_a_step_boundary_with_exit_code_129_and_loses_nothing() {
    interrupt("HUP", 129);
}

/// Issue 14, item 3: a track CSV that cannot be written does not strand
/// the complete recording under its partial name.
#[test]
fn an_unwritable_track_csv_leaves_the_recording_complete() {
    let dir = scratch("csvfail");
    let rrd = dir.join("run.rrd");
    // A dangling link into a directory that does not exist: it passes the
    // up-front check (nothing is there), and the write fails, even as root.
    let csv = dir.join("t.csv");
    std::os::unix::fs::symlink("/nonexistent-rhplan-dir/t.csv", &csv).unwrap();
    let (code, out, err) = call(&[
        "run",
        "--scenario",
        SMALL,
        "--max-steps",
        "3",
        "--save",
        rrd.to_str().unwrap(),
        "--track-csv",
        csv.to_str().unwrap(),
    ]);
    assert_eq!(code, 1, "{out}{err}");
    assert!(
        err.contains("the recording") && err.contains("is complete"),
        "{err}"
    );
    no_partials(&dir);
    assert_eq!(
        rhplan::rrd::read(&rrd).unwrap().summary().unwrap()["steps"],
        3
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_viewer_that_is_not_there_does_not_stop_the_run_or_lose_the_file() {
    let dir = scratch("noviewer");
    let rrd = dir.join("run.rrd");
    // Port 9 (discard) has no viewer: the connection fails throughout.
    let (code, out, err) = call(&[
        "run",
        "--scenario",
        SMALL,
        "--max-steps",
        "6",
        "--connect",
        "rerun+http://127.0.0.1:9/proxy",
        "--save",
        rrd.to_str().unwrap(),
    ]);
    assert_eq!(code, 130, "{out}{err}");
    assert!(
        format!("{out}{err}").contains("live viewer stream failed"),
        "{out}{err}"
    );
    let rec = rhplan::rrd::read(&rrd).unwrap();
    assert_eq!(rec.rows["world/plan/local"], 6);
    assert!(rec.track_csv.is_some());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn unreachable_and_timeout_end_honestly_with_a_valid_recording() {
    let dir = scratch("honest");
    // A lake cut in two by a wall of land: the goal is walled off on the
    // prior (and true) map. Water is blue, land green (the classifier).
    let (w, h) = (200u32, 120u32);
    let img = image::RgbImage::from_fn(w, h, |x, y| {
        let land = (95..105).contains(&x) || y < 5 || y >= h - 5;
        if land {
            image::Rgb([40, 120, 40])
        } else {
            image::Rgb([30, 60, 140])
        }
    });
    img.save(dir.join("lake.png")).unwrap();
    let toml =
        "name = \"walled\"\n[map]\nimagery = \"lake.png\"\ntruth = \"prior\"\ncell_size = 1.0\n\
                [mission]\nstart = [60.0, 30.0]\nstart_heading_deg = 90.0\ngoal = [60.0, 170.0]\n";
    let scen = write(&dir, "walled.toml", toml.as_bytes());
    for (extra, result, note) in [
        (None, "unreachable", "END Unreachable"),
        (Some("mission.goal=[60.0, 80.0]"), "timeout", "END Timeout"),
    ] {
        let rrd = dir.join(format!("{result}.rrd"));
        let json = dir.join(format!("{result}.json"));
        let mut args = vec!["run", "--scenario", &scen, "--save", rrd.to_str().unwrap()];
        args.extend(["--summary-json", json.to_str().unwrap()]);
        // The timeout case: a reachable goal, but only 12 s to get there.
        if let Some(set) = extra {
            args.extend(["--set", set, "--set", "mission.max_sim_time=12"]);
        }
        let (code, out, err) = call(&args);
        assert_eq!(code, 1, "{out}{err}");
        let s: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
        assert_eq!(s["result"], result, "{s}");
        let rec = rhplan::rrd::read(&rrd).unwrap();
        assert!(
            rec.events.last().unwrap().text.starts_with(note),
            "{:?}",
            rec.events.last()
        );
        assert!(rec.summary().unwrap()["result"] == result);
        assert!(rec.track_csv.is_some() && rec.scenario_toml().is_some());
        if result == "unreachable" {
            // At once: no step taken.
            assert_eq!(s["steps"], 0, "{s}");
        } else {
            assert_eq!(s["steps"], 2, "{s}");
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// No `*.partial` file is left in `dir`.
fn no_partials(dir: &Path) {
    let left: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".partial"))
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}

/// Issue 14, item 2: `--save` never replaces what is not a regular file,
/// follows a symlink to its target, survives two runs racing for one name,
/// and a scenario name cannot leave `recordings/`.
#[test]
fn saving_never_clobbers_nodes_links_or_a_racing_run() {
    use std::os::unix::fs::FileTypeExt;
    let dir = scratch("clobber");
    let d = |n: &str| dir.join(n).to_str().unwrap().to_owned();
    // A device node and a FIFO are refused; /dev/null stays a device.
    rejects(
        &["run", "--scenario", SMALL, "--save", "/dev/null"],
        "not a regular file",
    );
    assert!(std::fs::metadata("/dev/null")
        .unwrap()
        .file_type()
        .is_char_device());
    let fifo = d("fifo");
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    rejects(
        &["run", "--scenario", SMALL, "--save", &fifo],
        "not a regular file",
    );
    rejects(
        &["run", "--scenario", SMALL, "--track-csv", &fifo],
        "not a regular file",
    );
    assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo());
    rejects(
        &[
            "run",
            "--scenario",
            SMALL,
            "--save",
            &format!("{}/x.rrd", d("fifo")),
        ],
        "is a file, not a directory",
    );
    // A symlink is followed: the link stays, its target gets the recording.
    std::fs::write(dir.join("target.rrd"), b"old").unwrap();
    std::os::unix::fs::symlink("target.rrd", dir.join("link.rrd")).unwrap();
    let (code, _, err) = call(&[
        "run",
        "--scenario",
        SMALL,
        "--max-steps",
        "3",
        "--save",
        &d("link.rrd"),
    ]);
    assert_eq!(code, 130, "{err}");
    assert!(std::fs::symlink_metadata(dir.join("link.rrd"))
        .unwrap()
        .file_type()
        .is_symlink());
    let rec = rhplan::rrd::read(&dir.join("target.rrd")).unwrap();
    assert_eq!(rec.summary().unwrap()["steps"], 3);
    // Two runs saving to one name: each writes its own partial file, and
    // the file under the name is one complete recording.
    let race = d("race.rrd");
    let spawn = |steps: &str| {
        rhplan()
            .args([
                "run",
                "--scenario",
                SMALL,
                "--max-steps",
                steps,
                "--save",
                &race,
            ])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap()
    };
    let (mut a, mut b) = (spawn("20"), spawn("21"));
    assert_eq!(a.wait().unwrap().code(), Some(130));
    assert_eq!(b.wait().unwrap().code(), Some(130));
    let rec = rhplan::rrd::read(Path::new(&race)).unwrap();
    let steps = rec.summary().unwrap()["steps"].as_u64().unwrap();
    assert!(steps == 20 || steps == 21, "{steps}");
    assert_eq!(
        rec.rows["world/plan/local"] as u64, steps,
        "one run's rows, not both"
    );
    no_partials(&dir);
    // A name is a file name, never a path.
    for (name, needle) in [
        ("\"../../x\"", "'/' is not allowed"),
        ("\"\"", "name is empty"),
        ("\"a\\u0000b\"", "is not allowed"),
        ("\".hidden\"", "must not start with"),
    ] {
        rejects(
            &["run", "--scenario", SMALL, "--set", &format!("name={name}")],
            needle,
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// Issue 14, item 1: a panic mid-run still leaves a complete recording
/// that says what happened and where, with `result = "crashed"`, exit 101;
/// the crashed run replays as far as it went.
#[test]
fn a_panic_ends_the_recording_with_the_message_and_exit_101() {
    let dir = scratch("crash");
    let rrd = dir.join("crash.rrd");
    let out = rhplan()
        .env(rhplan::app::panics::FAULT_ENV, "5")
        .args(["run", "--scenario", SMALL, "--save"])
        .arg(&rrd)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(101), "{err}");
    assert!(err.contains("injected fault after step 5"), "{err}");
    no_partials(&dir);
    let rec = rhplan::rrd::read(&rrd).unwrap();
    let summary = rec.summary().expect("the summary is written");
    assert_eq!(summary["result"], "crashed");
    assert_eq!(summary["steps"], 5);
    assert_eq!(
        rec.rows["world/plan/local"], 5,
        "every finished step is recorded"
    );
    let crash: Vec<_> = rec
        .events
        .iter()
        .filter(|e| e.path == "events/run" && e.text.starts_with("CRASH"))
        .collect();
    assert_eq!(crash.len(), 1, "{:?}", rec.events);
    assert_eq!(crash[0].step, 5);
    assert!(crash[0].text.contains("injected fault") && crash[0].text.contains("src/app/runs.rs:"));
    assert!(rec.track_csv.is_some());
    let (code, out, err) = call(&["replay", rrd.to_str().unwrap()]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(
        out.contains("track matches the recording: 31 samples"),
        "{out}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// Issue 14, item 1: `kill -9` leaves `NAME.<pid>.partial` holding whole
/// steps up to its last flush (at most `FILE_FLUSH_EVERY` before the
/// kill), which decodes and replays as far as it goes.
#[test]
fn a_killed_run_leaves_a_partial_file_that_replays_as_far_as_it_goes() {
    let dir = scratch("kill9");
    let rrd = dir.join("k.rrd");
    // 30× real time: a 6 s step every 0.2 s.
    let mut child = rhplan()
        .args(["run", "--scenario", SMALL, "--pace", "30", "--save"])
        .arg(&rrd)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(2500));
    let pid = child.id();
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    assert!(
        !rrd.exists(),
        "a killed run never names its file as complete"
    );
    let partial = dir.join(format!("k.rrd.{pid}.partial"));
    let rec = rhplan::rrd::read(&partial).unwrap();
    assert!(rec.summary_json.is_none());
    let (track, complete) = rec.track().unwrap();
    assert!(!complete);
    let last_step: u64 = track
        .lines()
        .last()
        .unwrap()
        .rsplit(',')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    // About 12 steps were made; the last flush was at most 0.5 s (2–3
    // steps) before the kill.
    assert!(last_step >= 5, "only {last_step} steps survived");
    let (code, out, err) = call(&["replay", partial.to_str().unwrap()]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(
        out.contains("bit for bit (as far as the recording goes)"),
        "{out}"
    );

    // recover: the name it was to have, whole: the surviving steps, the
    // summary and the track rebuilt from them.
    let (code, out, err) = call(&["recover", partial.to_str().unwrap()]);
    assert_eq!(code, 0, "{out}{err}");
    let whole = rhplan::rrd::read(&rrd).unwrap();
    assert_eq!(whole.track_csv.as_deref(), Some(track.as_str()));
    let summary = whole.summary().unwrap();
    assert_eq!(summary["result"], "interrupted");
    assert_eq!(summary["steps"], last_step + 1);
    assert!(whole
        .texts("events/run")
        .iter()
        .any(|t| t.starts_with("RECOVERED")));
    assert_eq!(whole.rows("world/plan/local"), rec.rows("world/plan/local"));
    assert_eq!(whole.recording_id, rec.recording_id);
    let (code, out, err) = call(&["replay", rrd.to_str().unwrap()]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("track matches the recording"), "{out}");
    // Never over an existing file.
    let (code, _, err) = call(&["recover", partial.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("exists") && err.lines().count() == 1, "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

/// Issue 14, item 6: a closed standard output (`rhplan … | head -c1`) is
/// not a panic: the command goes on and exits with its own code.
#[test]
fn a_closed_stdout_never_panics_and_keeps_the_exit_code() {
    let dir = scratch("epipe");
    let rrd = dir.join("r.rrd");
    let (code, _, err) = call(&[
        "run",
        "--scenario",
        SMALL,
        "--max-steps",
        "4",
        "--save",
        rrd.to_str().unwrap(),
    ]);
    assert_eq!(code, 130, "{err}");
    let r = rrd.to_str().unwrap();
    let gen = dir.join("gen");
    let cases: Vec<(Vec<&str>, i32)> = vec![
        (vec!["scenarios"], 0),
        (vec!["scenario", "show", "riverine"], 0),
        (vec!["scenario", "doc"], 0),
        (vec!["inspect", r], 0),
        (vec!["inspect", r, "--json"], 0),
        (vec!["replay", r], 0),
        (vec!["diff", r, r], 0),
        (
            vec!["generate", "--river", "2", "--out", gen.to_str().unwrap()],
            0,
        ),
    ];
    for (args, want) in cases {
        let mut child = rhplan()
            .args(&args)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        drop(child.stdout.take()); // the reader went away before the first byte
        let out = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert_eq!(out.status.code(), Some(want), "{args:?}: {err}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// Issue 14, item 8: input files are regular files, read no further than
/// their format needs, and decoded honestly.
#[test]
fn input_files_are_regular_bounded_and_decoded_honestly() {
    let dir = scratch("inputs");
    // Devices: refused before a byte is read (`/dev/zero` grew to 6 GB).
    rejects(&["run", "--scenario", "/dev/zero"], "not a regular file");
    let img = small_with(&dir, "zero.toml", |t| {
        t.replace("imagery = \"imagery.jpg\"", "imagery = \"/dev/zero\"")
    });
    rejects(&["run", "--scenario", &img], "not a regular file");
    rejects(
        &[
            "levelset",
            "--slowness",
            "/dev/zero",
            "--cell-size",
            "1",
            "--goal",
            "0,0",
            "--out",
            dir.join("q.npy").to_str().unwrap(),
        ],
        "not a regular file",
    );
    // A FIFO as the scenario: an error at once, not a read that never ends.
    let fifo = dir.join("fifo.toml");
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    let mut child = rhplan()
        .args(["run", "--scenario", fifo.to_str().unwrap()])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t0.elapsed() > Duration::from_secs(20) {
            child.kill().ok();
            panic!("a FIFO scenario hangs");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("not a regular file"));
    // A truncated JPEG is not a picture (it used to decode, gray-filled,
    // into a run that ended `unreachable`).
    let small_dir = Path::new(SMALL).parent().unwrap();
    let jpeg = std::fs::read(small_dir.join("imagery.jpg")).unwrap();
    let cut = small_with(&dir, "cut.toml", |t| {
        t.replace("imagery = \"imagery.jpg\"", "imagery = \"cut.jpg\"")
    });
    std::fs::write(dir.join("cut.jpg"), &jpeg[..jpeg.len() * 6 / 10]).unwrap();
    rejects(&["run", "--scenario", &cut], "truncated");
    // A grayscale picture classifies to no water at all: say so.
    let gray = image::load_from_memory(&jpeg).unwrap().to_luma8();
    gray.save(dir.join("gray.png")).unwrap();
    let g = small_with(&dir, "gray.toml", |t| {
        t.replace("imagery = \"imagery.jpg\"", "imagery = \"gray.png\"")
    });
    rejects(&["run", "--scenario", &g], "is the picture in colour?");
    std::fs::remove_dir_all(&dir).ok();
}

/// Issue 14, item 7 (in part): every key that could hang a run or blow up
/// its memory has a range, and an array has exactly its length.
#[test]
fn parameters_outside_their_ranges_are_refused() {
    for (set, needle) in [
        (
            "cost.inflate=1e6",
            "cost.inflate = 1000000 is outside its range 0..=50",
        ),
        (
            "optimizer.starts=100000000",
            "optimizer.starts = 100000000 is outside its range 1..=64",
        ),
        (
            "map.cell_size=1e-3",
            "map.cell_size = 0.001 is outside its range",
        ),
        (
            "vehicle.speed=1e6",
            "vehicle.speed = 1000000 is outside its range",
        ),
        (
            "mission.start_heading_deg=1e300",
            "start_heading_deg = 1e300 is outside its range",
        ),
        (
            "mission.goal=[115,440,99999]",
            "expected exactly 2 numbers, found 3",
        ),
        ("fusion.hit=[0.1]", "expected exactly 2 numbers, found 1"),
    ] {
        rejects(&["run", "--scenario", SMALL, "--set", set], needle);
    }
    rejects(
        &[
            "batch",
            "--count",
            "2",
            "--jobs",
            "100000",
            "--csv",
            "/tmp/x.csv",
        ],
        "--jobs 100000: at most 256",
    );
}

/// Issue 14, item 5 (in part): a batch appends and flushes each row as its
/// run finishes, so a batch killed midway keeps the rows it finished.
#[test]
fn a_killed_batch_keeps_the_rows_it_finished() {
    let dir = scratch("batchkill");
    let csv = dir.join("rows.csv");
    let mut child = rhplan()
        .args([
            "batch",
            "--count",
            "40",
            "--jobs",
            "1",
            "--scenario",
            SMALL,
            "--csv",
        ])
        .arg(&csv)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // A small run takes about 0.3 s: some finish, most do not.
    std::thread::sleep(Duration::from_millis(4000));
    child.kill().unwrap();
    child.wait().unwrap();
    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert!(lines.len() >= 2, "no finished row was kept: {text:?}");
    assert!(lines.len() < 61, "the batch finished before the kill");
    assert!(
        lines[0].starts_with("index,") || lines[0].contains(",seed,"),
        "{}",
        lines[0]
    );
    let cols = lines[0].split(',').count();
    for l in &lines[1..] {
        assert_eq!(l.split(',').count(), cols, "a torn row: {l}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// A version-1 `.npy` with header text `hdr` (padded to 64 bytes with a
/// final newline, as numpy writes it) and `data` after it.
fn npy_file(dir: &Path, name: &str, hdr: &str, data: &[u8]) -> String {
    let mut hdr = hdr.to_owned();
    while !(10 + hdr.len() + 1).is_multiple_of(64) {
        hdr.push(' ');
    }
    hdr.push('\n');
    let mut b = b"\x93NUMPY\x01\x00".to_vec();
    b.extend((hdr.len() as u16).to_le_bytes());
    b.extend(hdr.as_bytes());
    b.extend(data);
    write(dir, name, &b)
}

/// `n` little-endian f64s of value `v`.
fn f8s(v: f64, n: usize) -> Vec<u8> {
    std::iter::repeat_n(v.to_le_bytes(), n).flatten().collect()
}

/// `rhplan levelset` on `slowness` with `cell` and `--out out`.
fn levelset_args<'a>(slowness: &'a str, cell: &'a str, out: &'a str) -> [&'a str; 9] {
    [
        "levelset",
        "--slowness",
        slowness,
        "--cell-size",
        cell,
        "--goal",
        "0,0",
        "--out",
        out,
    ]
}

/// Issue 14, item 9: every problem with a `.npy` is one line naming the
/// file (an all-spaces header gave the parser's 6-line diagram), exit 2,
/// no panic, no output.
#[test]
fn npy_errors_are_one_line() {
    let dir = scratch("npylines");
    let out = dir.join("q.npy");
    let out = out.to_str().unwrap();
    let f8 =
        |shape: &str| format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({shape}), }}");
    let blank = {
        let mut b = b"\x93NUMPY\x01\x00\x76\x00".to_vec();
        b.extend([b' '; 117]);
        b.push(b'\n');
        write(&dir, "blank.npy", &b)
    };
    let cases = [
        (blank, "blank.npy: not a .npy file (its 118-byte header is blank"),
        (
            npy_file(&dir, "words.npy", "hello world", &f8s(1.0, 6)),
            "words.npy: not a .npy file (its header is not a Python dict literal: expected value at column 1)",
        ),
        (
            npy_file(
                &dir,
                "open.npy",
                "{'descr': '<f8', 'fortran_order': False, 'shape': (2, 3), ",
                &f8s(1.0, 6),
            ),
            "open.npy: not a .npy file (its header is not a Python dict literal",
        ),
        (
            write(&dir, "v2cut.npy", b"\x93NUMPY\x02\x00\x10\x00"),
            "v2cut.npy: not a .npy file (truncated header)",
        ),
        (
            npy_file(
                &dir,
                "int.npy",
                "{'descr': '<i4', 'fortran_order': False, 'shape': (2, 3), }",
                &[0; 24],
            ),
            "int.npy: dtype '<i4' is not supported",
        ),
        (
            npy_file(
                &dir,
                "big-endian.npy",
                "{'descr': '>f8', 'fortran_order': False, 'shape': (2, 3), }",
                &f8s(1.0, 6),
            ),
            "big-endian.npy: dtype '>f8' is not supported",
        ),
        (
            npy_file(&dir, "cube.npy", &f8("2, 2, 2"), &f8s(1.0, 8)),
            "cube.npy: expected a 2-D array, found 3 dimension(s)",
        ),
        (
            npy_file(&dir, "claims.npy", &f8("16000, 16000"), &f8s(1.0, 6)),
            "claims.npy: its 48 bytes of data cannot hold 16000 × 16000 values of 8 bytes",
        ),
        (
            npy_file(&dir, "cut.npy", &f8("3, 4"), &f8s(1.0, 11)),
            "cut.npy: its 88 bytes of data cannot hold 3 × 4 values",
        ),
        (
            npy_file(&dir, "negative.npy", &f8("-3, 4"), &f8s(1.0, 12)),
            "negative.npy: not a .npy file (dimension cannot be negative)",
        ),
        (
            npy_file(&dir, "nan.npy", &f8("1, 2"), &[f8s(1.0, 1), f8s(f64::NAN, 1)].concat()),
            "nan.npy: slowness at row 0, column 1 is NaN",
        ),
        (
            npy_file(&dir, "tiny.npy", &f8("1, 2"), &[f8s(1.0, 1), f8s(-5e-324, 1)].concat()),
            "tiny.npy: slowness at row 0, column 1 is -5e-324; values must be > 0",
        ),
    ];
    for (file, needle) in &cases {
        rejects(&levelset_args(file, "1", out), needle);
    }
    // A whole file cut anywhere is refused on one line, never a panic.
    let whole = std::fs::read(npy_file(&dir, "whole.npy", &f8("3, 4"), &f8s(2.0, 12))).unwrap();
    for cut in [0, 5, 9, 10, 40, 63, 64, 65, whole.len() - 1] {
        let f = write(&dir, &format!("cut{cut}.npy"), &whole[..cut]);
        rejects(&levelset_args(&f, "1", out), &format!("cut{cut}.npy: "));
    }
    assert!(!Path::new(out).exists());
    // Fortran order is read as such: the same Q as the C-order file.
    let c_order = npy_file(
        &dir,
        "c.npy",
        &f8("2, 3"),
        &[1.0f64, 2.0, 3.0, 4.0, 5.0, 6.0]
            .map(f64::to_le_bytes)
            .concat(),
    );
    let f_order = npy_file(
        &dir,
        "f.npy",
        "{'descr': '<f8', 'fortran_order': True, 'shape': (2, 3), }",
        &[1.0f64, 4.0, 2.0, 5.0, 3.0, 6.0]
            .map(f64::to_le_bytes)
            .concat(),
    );
    let (qc, qf) = (dir.join("qc.npy"), dir.join("qf.npy"));
    for (input, q) in [(&c_order, &qc), (&f_order, &qf)] {
        let (code, _, err) = call(&levelset_args(input, "1", q.to_str().unwrap()));
        assert_eq!(code, 0, "{err}");
    }
    assert_eq!(std::fs::read(&qc).unwrap(), std::fs::read(&qf).unwrap());
    std::fs::remove_dir_all(&dir).ok();
}

/// Issue 14, item 9: a slowness or cell size whose step cost F·h would
/// overflow Q (1e308 wrote reachable cells as unreachable, exit 0), or
/// underflow it, is refused on one line naming the figures; at the limits
/// Q is written, finite, through a symlink, with no partial file left.
#[test]
fn levelset_inputs_that_would_overflow_are_refused() {
    let dir = scratch("npyovf");
    let d = dir.to_str().unwrap();
    let out = format!("{d}/q.npy");
    let grid = |name: &str, v: f64| {
        npy_file(
            &dir,
            name,
            "{'descr': '<f8', 'fortran_order': False, 'shape': (3, 4), }",
            &f8s(v, 12),
        )
    };
    let huge = grid("huge.npy", 1e308);
    let one = grid("one.npy", 1.0);
    let tiny = grid("tiny.npy", 1e-300);
    for (args, needle) in [
        (
            levelset_args(&huge, "1", &out),
            "huge.npy: its largest finite slowness 1e308 × --cell-size 1 is a step cost of 1e308 per cell, above 1e150, where Q would overflow",
        ),
        (
            levelset_args(&one, "1e308", &out),
            "its largest finite slowness 1 × --cell-size 1e308 is a step cost of 1e308 per cell, above 1e150",
        ),
        (levelset_args(&huge, "1e10", &out), "step cost of inf per cell, above 1e150"),
        (levelset_args(&one, "2e150", &out), "above 1e150, where Q would overflow"),
        (
            levelset_args(&tiny, "1", &out),
            "step cost of 1e-300 per cell, below 1e-150, where Q would underflow",
        ),
        (
            levelset_args(&one, "5e-324", &out),
            "1 × --cell-size 5e-324 is a step cost of 5e-324 per cell, below 1e-150",
        ),
    ] {
        rejects(&args, needle);
    }
    let mut negative = levelset_args(&one, "", &out);
    negative[3] = "--cell-size=-5e-324";
    negative[4] = "--order=2";
    rejects(&negative, "--cell-size -5e-324: must be a positive number");
    no_partials(&dir);
    assert!(!Path::new(&out).exists());
    // At the limits, through a symlink: the link stays, its file is Q.
    let real = dir.join("real.npy");
    std::fs::write(&real, b"old").unwrap();
    std::os::unix::fs::symlink("real.npy", dir.join("link.npy")).unwrap();
    let link = format!("{d}/link.npy");
    for (slowness, cell) in [
        (&one, "1e150"),
        (&one, "1e-150"),
        (&grid("edge.npy", 1e150), "1"),
    ] {
        let (code, _, err) = call(&levelset_args(slowness, cell, &link));
        assert_eq!(code, 0, "{slowness} {cell}: {err}");
        assert!(std::fs::symlink_metadata(&link).unwrap().is_symlink());
        let q = std::fs::read(&real).unwrap();
        let values: Vec<f64> = q[q.len() - 96..]
            .chunks(8)
            .map(|b| f64::from_le_bytes(b.try_into().unwrap()))
            .collect();
        let scale = cell.parse::<f64>().unwrap()
            * if slowness.ends_with("edge.npy") {
                1e150
            } else {
                1.0
            };
        // Q of the far corner (row 2, column 3) from (0, 0) is about
        // √(2² + 3²) = 3.6 cells: finite, and scaled exactly.
        let corner = values[11] / scale;
        assert!(
            (3.0..4.5).contains(&corner),
            "{slowness} {cell}: {values:?}"
        );
        assert!(values.iter().all(|v| v.is_finite()), "{values:?}");
    }
    no_partials(&dir);
    // A scenario's level set: the same bound on 1 + κ·q/ν times the cell.
    for (set, needle) in [
        (
            "cost.risk_scale=1e300",
            "cost.land = 1000000, cost.risk_scale = 1e300 and vehicle.speed = 1.5 give the level set a slowness of 1 + risk_scale × q / speed = 6.666666666666667e305 s/m; times map.cell_size = 1 m, a step cost of 6.666666666666667e305 per cell, above 1e150, where Q would overflow",
        ),

        (
            "cost.land=1e200",
            "cost.land = 1e200 is above 3.4e38, the largest running cost",
        ),
        ("cost.near_land=1e39", "cost.near_land = 1e39 is above 3.4e38"),
    ] {
        rejects(&["run", "--scenario", SMALL, "--set", set], needle);
    }
    // With q at most 3.4e38, a huge risk_scale is what overflows; the
    // larger of the two costs is named.
    rejects(
        &[
            "run",
            "--scenario",
            SMALL,
            "--set",
            "cost.near_land=2e6",
            "--set",
            "cost.risk_scale=1e146",
        ],
        "cost.near_land = 2000000, cost.risk_scale = 1e146 and vehicle.speed = 1.5 give the level set a slowness of",
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// Issue 14, item 10 (in part): numbers a user gave are shown compactly
/// (a subnormal `cell_size` printed hundreds of digits), and a start or
/// goal on land or outside the map says what likely went wrong.
#[test]
fn messages_give_hints() {
    let dir = scratch("hints");
    // Compact numbers, whatever the key.
    for (set, needle) in [
        (
            "map.cell_size=5e-324",
            "map.cell_size = 5e-324 is outside its range 0.05..=100",
        ),
        (
            "map.cell_size=1e300",
            "map.cell_size = 1e300 is outside its range",
        ),
        (
            "horizon.t=1e-300",
            "horizon.t = 1e-300 must be a whole number (≥ 1) of horizon.delta = 6",
        ),
        (
            "vehicle.k_r=-5e-324",
            "vehicle.k_r = -5e-324 must be a positive number",
        ),
        (
            "cost.risk_scale=1e-300",
            "cost.risk_scale = 1e-300 must be ≥ 1",
        ),
        (
            "optimizer.shrink=1e300",
            "optimizer.shrink = 1e300 must be in (0, 1)",
        ),
        (
            "mission.start=[1e300, 5e-324]",
            "mission.start = [1e300, 5e-324] lies outside the map (0..300 north, 0..480 east)",
        ),
        (
            "fusion.hit=[1e300, 0]",
            "fusion.hit = [1e300, 0]: masses must be in [0, 1]",
        ),
    ] {
        rejects(&["run", "--scenario", SMALL, "--set", set], needle);
        let (_, _, err) = call(&["run", "--scenario", SMALL, "--set", set]);
        assert!(err.len() < 300, "{set}: {err}");
    }
    rejects(&["run", "--pace", "1e-320"], "--pace 1e-320: must be");
    // Positions in pixels: with 0.5 m pixels, the small scenario's start
    // [150, 30] lies outside its 150 m × 240 m map, but on water as pixels.
    let half = small_with(&dir, "half.toml", |t| {
        t.replace("cell_size = 1.0", "cell_size = 0.5")
    });
    rejects(
        &["run", "--scenario", &half],
        "mission.start = [150, 30] lies outside the map (0..150 north, 0..240 east); read as pixels it would be [75, 15] m, on water: positions are meters [north, east], pixels × map.cell_size (0.5)",
    );
    // A truth mask that is nearly all land (a river drawn white on black,
    // the colours swapped): the start is on land, and so is 99% of it.
    let mut inv = image::GrayImage::from_pixel(480, 300, image::Luma([255]));
    for (x, y, p) in inv.enumerate_pixels_mut() {
        if x >= 400 && y < 40 {
            *p = image::Luma([0]);
        }
    }
    inv.save(dir.join("inverted.png")).unwrap();
    let land = inv.pixels().filter(|p| p.0[0] >= 128).count() as f64 / inv.len() as f64;
    assert!(land > 0.9, "{land}");
    let inverted = small_with(&dir, "inverted.toml", |t| {
        t.replace("truth = \"truth.png\"", "truth = \"inverted.png\"")
    });
    rejects(
        &["run", "--scenario", &inverted],
        &format!(
            "mission.start = [150, 30] is on land in map.truth; most of map.truth is land ({}%): is the mask inverted? land is luma >= 128",
            (100.0 * land).floor()
        ),
    );
    // The plain cases keep their plain messages (no hint to give).
    let (_, _, err) = call(&["run", "--scenario", SMALL, "--set", "mission.goal=[5, 440]"]);
    assert!(
        err.trim_end()
            .ends_with("mission.goal = [5, 440] is on land in map.truth"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// Issue 14, item 9 (the output): racing `levelset`s onto one `--out`
/// each write their own partial file and rename it into place, so every
/// one succeeds and what is left is one complete Q (a shared
/// `q.npy.partial` was truncated under a writer, or renamed away from it).
#[test]
fn racing_levelsets_never_leave_a_torn_file() {
    let dir = scratch("npyrace");
    let (rows, cols) = (600, 700);
    let input = npy_file(
        &dir,
        "s.npy",
        &format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({rows}, {cols}), }}"),
        &f8s(1.0, rows * cols),
    );
    let out = dir.join("q.npy");
    let children: Vec<_> = (0..4)
        .map(|_| {
            rhplan()
                .args(levelset_args(&input, "1", out.to_str().unwrap()))
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for child in children {
        let o = child.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    no_partials(&dir);
    let q = std::fs::read(&out).unwrap();
    let header = 128;
    assert_eq!(q.len(), header + rows * cols * 8);
    let last = f64::from_le_bytes(q[q.len() - 8..].try_into().unwrap());
    let want = (((rows - 1).pow(2) + (cols - 1).pow(2)) as f64).sqrt();
    assert!((last - want).abs() < 0.02 * want, "{last} vs {want}");
    std::fs::remove_dir_all(&dir).ok();
}

/// A PNG that is a header only: `w` × `h` RGB pixels claimed, no pixel
/// data (decoding it fails; its size is all there is to read).
fn header_only_png(w: u32, h: u32) -> Vec<u8> {
    let mut ihdr = b"IHDR".to_vec();
    ihdr.extend(w.to_be_bytes());
    ihdr.extend(h.to_be_bytes());
    ihdr.extend([8, 2, 0, 0, 0]);
    let mut b = b"\x89PNG\r\n\x1a\n".to_vec();
    for chunk in [ihdr, b"IDAT".to_vec(), b"IEND".to_vec()] {
        b.extend((chunk.len() as u32 - 4).to_be_bytes());
        b.extend(&chunk);
        b.extend(crc32(&chunk).to_be_bytes());
    }
    b
}

/// Issue 14, item 7: a run whose estimated memory exceeds the limit is
/// refused with exit 2 and one line naming the estimate and the limit,
/// before anything is allocated or written; the limit comes from
/// `--memory-limit`, else `RHPLAN_MEMORY_LIMIT`; `batch` multiplies by its
/// jobs; a malformed limit is bad input.
#[test]
fn a_run_over_its_memory_limit_is_refused_before_anything_is_allocated() {
    let dir = scratch("budget");
    let d = dir.to_str().unwrap();
    let save = format!("{d}/x.rrd");
    // The built-in map: 1,020,000 cells, about 84 MiB recorded.
    rejects(
        &["run", "--memory-limit", "50M", "--save", &save],
        "more than the memory limit 50 MiB (--memory-limit 50M)",
    );
    rejects(
        &["run", "--memory-limit", "50M", "--save", &save],
        "1020000 cells × ",
    );
    // The size comes from the header: this picture has no pixels at all,
    // so decoding it would fail ("cannot decode"); 7000 × 7000 is under
    // the memory limit of the machine but not under 1 GiB.
    let fake = write(&dir, "fake.png", &header_only_png(7000, 7000));
    let big = small_with(&dir, "big.toml", |t| {
        t.replace("imagery = \"imagery.jpg\"", &format!("imagery = {fake:?}"))
            .replace("truth = \"truth.png\"", "truth = \"prior\"")
    });
    let args = [
        "run",
        "--scenario",
        &big,
        "--memory-limit",
        "1G",
        "--save",
        &save,
    ];
    rejects(&args, "estimated memory: the run needs");
    let (_, _, err) = call(&args);
    assert!(err.contains("49000000 cells"), "{err}");
    // No fixed pixel cap (issue 15): a 9000 × 8000 map (72 M cells, above
    // the old 64 Mpixel cap) passes a 100 GiB limit's estimate and fails only
    // when its (absent) pixels are decoded; under 2 GiB its estimate is
    // refused.
    let wide = write(&dir, "wide.png", &header_only_png(9000, 8000));
    let wide = small_with(&dir, "wide.toml", |t| {
        t.replace("imagery = \"imagery.jpg\"", &format!("imagery = {wide:?}"))
            .replace("truth = \"truth.png\"", "truth = \"prior\"")
    });
    let mut args = args;
    args[2] = &wide;
    args[4] = "100G";
    rejects(&args, "cannot decode the Png picture");
    args[4] = "2G";
    rejects(&args, "72000000 cells");
    // A picture the estimate does not size (it reads the imagery's header;
    // here the truth is huge) is capped by what decoding it takes: 8 bytes
    // a pixel within the limit.
    let tall = write(&dir, "tall.png", &header_only_png(4000, 4000));
    let tall = small_with(&dir, "tall.toml", |t| {
        t.replace("truth = \"truth.png\"", &format!("truth = {tall:?}"))
    });
    let out = rhplan()
        .args(["run", "--scenario", &tall, "--save", &save])
        .env("RHPLAN_MEMORY_LIMIT", "100M")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("the picture is 4000×4000 pixels; decoding it needs 122 MiB, more than the memory limit 100 MiB (RHPLAN_MEMORY_LIMIT 100M)"),
        "{err}"
    );
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    // The environment variable, when there is no flag.
    let out = rhplan()
        .args(["run", "--save", &save])
        .env("RHPLAN_MEMORY_LIMIT", "50M")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("(RHPLAN_MEMORY_LIMIT 50M)"), "{err}");
    // One run (about 84 MiB unrecorded) fits in 150 MiB, two at once do
    // not.
    let csv = format!("{d}/b.csv");
    rejects(
        &[
            "batch",
            "--count",
            "2",
            "--jobs",
            "2",
            "--scenario",
            "riverine",
            "--csv",
            &csv,
            "--memory-limit",
            "150M",
        ],
        "2 runs in parallel (--jobs) need 2 × ",
    );
    // The other commands that run the planner check it too.
    let out_dir = format!("{d}/out");
    rejects(
        &["compare", "--out", &out_dir, "--memory-limit", "50M"],
        "more than the memory limit",
    );
    rejects(
        &["figures", "--out", &out_dir, "--memory-limit", "50M"],
        "more than the memory limit",
    );
    // replay re-runs a recording's scenario: checked on the pictures it
    // holds.
    let rec = format!("{d}/one.rrd");
    let (code, _, err) = call(&["run", "--max-steps", "1", "--save", &rec]);
    assert_eq!(code, 130, "{err}");
    rejects(
        &["replay", &rec, "--memory-limit", "50M"],
        "more than the memory limit",
    );
    std::fs::remove_file(&rec).unwrap();
    for bad in ["8X", "0", "150%", "1e3", ""] {
        rejects(
            &["run", "--memory-limit", bad, "--save", &save],
            "--memory-limit",
        );
    }
    // Nothing was written: no recording, no partial file, no CSV, no
    // output directory.
    assert!(!dir.join("x.rrd").exists());
    assert!(!dir.join("b.csv").exists());
    assert!(!dir.join("out").exists());
    no_partials(&dir);
}

/// The built-in scenario runs under the default limit (half the RAM).
#[test]
fn the_built_in_scenario_runs_under_the_default_memory_limit() {
    let dir = scratch("budget-default");
    let save = dir.join("x.rrd");
    let out = rhplan()
        .args(["run", "--max-steps", "1", "--save"])
        .arg(&save)
        .env_remove("RHPLAN_MEMORY_LIMIT")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(!err.contains("memory"), "{err}");
    assert!(save.is_file());
}

/// A run whose work estimate is over an hour is warned about in one line,
/// and runs (the search stops at its minimum step long before a huge
/// evaluation budget).
#[test]
fn a_run_estimated_to_take_hours_is_warned_about_and_runs() {
    let dir = scratch("budget-work");
    let save = dir.join("x.rrd");
    let out = rhplan()
        .args([
            "run",
            "--set",
            "optimizer.max_evals=100000000",
            "--max-steps",
            "1",
            "--save",
        ])
        .arg(&save)
        .env_remove("RHPLAN_MEMORY_LIMIT")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    let warnings: Vec<&str> = err
        .lines()
        .filter(|l| l.contains("could take up to"))
        .collect();
    assert_eq!(warnings.len(), 1, "{err}");
    assert!(warnings[0].starts_with("rhplan: warning:"), "{err}");
    assert!(warnings[0].contains("hours"), "{err}");
    assert!(save.is_file());
}

/// The estimate bounds what a run really uses: the built-in scenario with
/// a full level-set recomputation every 30 s (the estimate's peak case),
/// its peak resident memory read from `/proc/PID/status` (VmHWM) while it
/// runs, is below the estimate, and not far below (BENCHMARKS.md measures
/// 1.1–1.35× on 0.14–25 M cells; here at most 2× is asserted, for a
/// loaded machine's variance).
#[test]
fn the_memory_estimate_bounds_the_measured_peak() {
    let dir = scratch("budget-peak");
    let save = dir.join("x.rrd");
    let mut child = rhplan()
        .args([
            "run",
            "--level-set-update",
            "full",
            "--policy",
            "periodic=30",
            "--max-steps",
            "60",
            "--save",
        ])
        .arg(&save)
        .env_remove("RHPLAN_MEMORY_LIMIT")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let status = format!("/proc/{}/status", child.id());
    let mut peak_kb = 0u64;
    loop {
        if let Ok(text) = std::fs::read_to_string(&status) {
            let hwm = text
                .lines()
                .find_map(|l| l.strip_prefix("VmHWM:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok());
            peak_kb = peak_kb.max(hwm.unwrap_or(0));
        }
        if child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    assert_eq!(child.wait().unwrap().code(), Some(130));
    let s = rhplan::config::Scenario::builtin("riverine").unwrap();
    let estimate = rhplan::budget::Estimate::of(&s, 1700 * 600, true).bytes;
    let peak = peak_kb * 1024;
    assert!(peak > 0, "no VmHWM read");
    assert!(
        peak <= estimate,
        "peak {peak} B above the estimate {estimate} B"
    );
    assert!(
        estimate <= 2 * peak,
        "estimate {estimate} B over 2× the peak {peak} B"
    );
}

/// Not a test: writes the built-in riverine scenario upscaled `k`× (nearest
/// neighbour, cells of 1/k m, the same river in meters) as
/// `$RHPLAN_UPSCALE_DIR/xK/scenario.toml` for each K in `$RHPLAN_UPSCALE`
/// (e.g. `2,3,4`): the maps of BENCHMARKS.md's memory-estimate table.
/// `RHPLAN_UPSCALE_DIR=/tmp/up RHPLAN_UPSCALE=2,3 cargo test --release
/// --test it upscaled_riverine -- --ignored`
#[test]
#[ignore]
fn upscaled_riverine() {
    let root = std::path::PathBuf::from(std::env::var("RHPLAN_UPSCALE_DIR").unwrap());
    let factors = std::env::var("RHPLAN_UPSCALE").unwrap_or_else(|_| "2".into());
    for k in factors.split(',').map(|k| k.trim().parse::<u32>().unwrap()) {
        crate::workflow::upscale_riverine(&root, k);
    }
}
