//! Issue 14, items 3–5: signals in every subcommand, a hung viewer, and
//! writes that fail (a full disk, a closed pipe) reported with their cause.

use std::io::Read as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::workflow::{rhplan, scratch, SMALL};

/// Sends `signal` (`INT`, `TERM`, `HUP`) to `child`.
fn signal(child: &Child, signal: &str) {
    let sent = Command::new("kill")
        .args([&format!("-{signal}"), &child.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
}

/// Waits (at most `limit`) until `ready` holds, polling.
fn wait_for(limit: Duration, what: &str, ready: impl Fn() -> bool) {
    let t0 = Instant::now();
    while !ready() {
        assert!(t0.elapsed() < limit, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The files in `dir` whose names end with `suffix`.
fn files(dir: &Path, suffix: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.to_string_lossy().ends_with(suffix))
        .collect();
    v.sort();
    v
}

/// Waits for `child`, returning its exit code, stdout, stderr and the time
/// from `since` to its exit.
fn finish(child: Child, since: Instant) -> (i32, String, String, Duration) {
    let out = child.wait_with_output().unwrap();
    let took = since.elapsed();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
        took,
    )
}

/// Starts `rhplan args`, waits (at most 2 min) until `ready` holds, then
/// `pause`, sends `sig`; returns the exit code, stdout and stderr.
fn interrupt_when(
    args: &[&std::ffi::OsStr],
    what: &str,
    ready: impl Fn() -> bool,
    pause: Duration,
    sig: &str,
) -> (i32, String, String) {
    let child = rhplan()
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_for(Duration::from_secs(120), what, ready);
    std::thread::sleep(pause);
    let sent = Instant::now();
    signal(&child, sig);
    let (code, out, err, _) = finish(child, sent);
    (code, out, err)
}

/// `OsStr`s of `parts`, for [`interrupt_when`].
fn os<'a>(parts: &'a [&'a dyn AsRef<std::ffi::OsStr>]) -> Vec<&'a std::ffi::OsStr> {
    parts.iter().map(|p| p.as_ref()).collect()
}

/// A complete rhplan recording (`rerun rrd verify` passes a file cut to
/// 100 bytes, so it is no proof): every chunk decodes (the reader reports a
/// broken or cut tail as truncated), the summary and the track are there,
/// and so is every step the summary counts; returns the summary.
fn complete(path: &Path) -> serde_json::Value {
    let rec = rhplan::rrd::read(path).unwrap();
    assert!(
        rec.truncated.is_none(),
        "{} is cut short: {:?}",
        path.display(),
        rec.truncated
    );
    let summary = rec
        .summary()
        .unwrap_or_else(|| panic!("{}: no meta/summary", path.display()));
    assert!(rec.track_csv.is_some(), "{}: no meta/track", path.display());
    // The last step is there: one local plan a step.
    assert_eq!(
        rec.rows.get("world/plan/local").copied().unwrap_or(0) as u64,
        summary["steps"].as_u64().unwrap(),
        "{}: steps recorded",
        path.display()
    );
    summary
}

/// A viewer that accepts the connection and never answers.
fn hung_viewer() -> (u16, std::thread::JoinHandle<()>) {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let handle = std::thread::spawn(move || {
        let mut held = Vec::new();
        for c in listener.incoming().take(8) {
            // Held open, never read, never answered.
            held.push(c);
        }
        std::thread::sleep(Duration::from_secs(3600));
    });
    (port, handle)
}

/// Item 5: SIGTERM while the initial level set is computed (a 4096² map:
/// seconds of setup) ends the process at once — there is nothing to save
/// yet — with exit code 143 and no file left behind.
#[test]
fn sigterm_during_the_initial_level_set_ends_at_once() {
    let dir = scratch("sig-setup");
    let n = 4096;
    image::RgbImage::from_pixel(n, n, image::Rgb([20, 60, 160]))
        .save(dir.join("imagery.png"))
        .unwrap();
    std::fs::write(
        dir.join("scenario.toml"),
        "name = \"big\"\n[map]\nimagery = \"imagery.png\"\ntruth = \"prior\"\n\
         cell_size = 1.0\n[mission]\nstart = [100.0, 100.0]\nstart_heading_deg = 0.0\n\
         goal = [4000.0, 4000.0]\nmax_sim_time = 600.0\n",
    )
    .unwrap();
    let rrd = dir.join("big.rrd");
    let child = rhplan()
        .args(["run", "--scenario"])
        .arg(dir.join("scenario.toml"))
        .arg("--save")
        .arg(&rrd)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The setup of this map takes about 5 s here (decoding, the layers, a
    // 2.5 s level set): 1.5 s in, it is well inside it.
    std::thread::sleep(Duration::from_millis(1500));
    let sent = Instant::now();
    signal(&child, "TERM");
    let (code, _, err, took) = finish(child, sent);
    assert_eq!(code, 143, "{err}");
    assert!(took < Duration::from_secs(1), "took {took:?} after SIGTERM");
    assert!(!rrd.exists());
    assert!(files(&dir, ".partial").is_empty());
    std::fs::remove_dir_all(&dir).ok();
}

/// Item 4: a viewer that accepts the connection and never answers holds
/// neither a finished run nor an interrupted one: the first SIGINT ends
/// the run at its next step, with a complete file.
#[test]
fn a_hung_viewer_does_not_hold_the_run_up() {
    let (port, _viewer) = hung_viewer();
    let url = format!("rerun+http://127.0.0.1:{port}/proxy");
    let dir = scratch("hung-viewer");
    // To the goal: the live stream's flush gives up after its 2 s.
    let done = dir.join("done.rrd");
    let t0 = Instant::now();
    let out = rhplan()
        .args(["run", "--scenario", SMALL, "--connect", &url, "--save"])
        .arg(&done)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    let said = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{err}");
    assert!(said.contains("the live viewer stream failed"), "{said}");
    assert!(t0.elapsed() < Duration::from_secs(30), "{:?}", t0.elapsed());
    assert_eq!(complete(&done)["result"], "reached");
    // Interrupted mid-run.
    let cut = dir.join("cut.rrd");
    let child = rhplan()
        .args([
            "run",
            "--scenario",
            SMALL,
            "--pace",
            "30",
            "--connect",
            &url,
        ])
        .arg("--save")
        .arg(&cut)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(2000));
    let sent = Instant::now();
    signal(&child, "INT");
    let (code, _, err, took) = finish(child, sent);
    assert_eq!(code, 130, "{err}");
    // A paced step is 0.2 s here; the bound leaves room for a loaded machine.
    assert!(took < Duration::from_secs(2), "took {took:?} after SIGINT");
    assert_eq!(complete(&cut)["result"], "interrupted");
    assert!(files(&dir, ".partial").is_empty());
    std::fs::remove_dir_all(&dir).ok();
}

/// Item 5: `replay --save` stopped by SIGINT completes its recording
/// (`interrupted`) and exits 130, leaving no partial file.
#[test]
fn an_interrupted_replay_completes_its_recording() {
    let dir = scratch("sig-replay");
    let parent = dir.join("parent.rrd");
    let status = rhplan()
        .args(["run", "--max-steps", "120", "--save"])
        .arg(&parent)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert_eq!(status.code(), Some(130));
    let fork = dir.join("fork.rrd");
    let (code, out, err) = interrupt_when(
        &os(&[
            &"replay",
            &parent,
            &"--set",
            &"replanning.stall_steps=3",
            &"--save",
            &fork,
        ]),
        "the fork's partial file",
        || !files(&dir, ".partial").is_empty(),
        Duration::from_millis(300),
        "INT",
    );
    assert_eq!(code, 130, "{out}{err}");
    assert!(out.contains("interrupted (SIGINT)"), "{out}");
    let s = complete(&fork);
    assert_eq!(s["result"], "interrupted");
    assert!(s["steps"].as_u64().unwrap() < 120, "{s}");
    assert!(files(&dir, ".partial").is_empty());
    std::fs::remove_dir_all(&dir).ok();
}

/// Item 5: `compare` stopped by SIGINT keeps the policies it finished (each
/// recording complete), writes no side-by-side file and leaves no partial.
#[test]
fn an_interrupted_compare_keeps_what_it_finished() {
    let dir = scratch("sig-compare");
    // Once the first policy's recording is in place, the second is under way.
    let (code, out, err) = interrupt_when(
        &os(&[&"compare", &"--out", &dir]),
        "the first policy's recording",
        || !files(&dir, ".rrd").is_empty(),
        Duration::ZERO,
        "INT",
    );
    assert_eq!(code, 130, "{out}{err}");
    assert!(files(&dir, ".partial").is_empty());
    assert!(!dir.join("riverine-compare.rrd").exists());
    let kept = files(&dir, ".rrd");
    assert!(!kept.is_empty() && kept.len() < 5, "{kept:?}");
    for f in &kept {
        complete(f);
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// Item 5: `batch` stopped by SIGINT ends the runs under way, keeps the
/// finished rows (none of them `interrupted`), prints the aggregate and
/// exits 130.
#[test]
fn an_interrupted_batch_keeps_the_finished_rows() {
    let dir = scratch("sig-batch");
    let csv = dir.join("rows.csv");
    let (code, out, err) = interrupt_when(
        &os(&[
            &"batch",
            &"--count",
            &"40",
            &"--jobs",
            &"2",
            &"--scenario",
            &SMALL,
            &"--csv",
            &csv,
        ]),
        "two finished rows",
        || std::fs::read_to_string(&csv).is_ok_and(|t| t.lines().count() >= 3),
        Duration::ZERO,
        "INT",
    );
    assert_eq!(code, 130, "{out}{err}");
    assert!(out.contains("interrupted (SIGINT)"), "{out}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let rows = text.lines().count() - 1;
    assert!((2..40).contains(&rows), "{rows} rows");
    assert!(!text.contains("interrupted"), "{text}");
    assert!(
        out.contains(&format!("{rows} of 40 runs finished")),
        "{out}"
    );
    assert!(files(&dir, ".partial").is_empty());
    std::fs::remove_dir_all(&dir).ok();
}

/// Item 5: `figures` stopped by SIGINT while writing removes its partial
/// files, writes no figure and exits 130.
#[test]
fn interrupted_figures_leave_nothing_half_written() {
    let dir = scratch("sig-figures");
    let (code, out, err) = interrupt_when(
        &os(&[&"figures", &"--out", &dir]),
        "the figures' partial files",
        || files(&dir, ".partial").len() == 5,
        Duration::from_millis(300),
        "INT",
    );
    assert_eq!(code, 130, "{out}{err}");
    assert!(out.contains("no figures written"), "{out}");
    assert!(std::fs::read_dir(&dir).unwrap().next().is_none());
    std::fs::remove_dir_all(&dir).ok();
}

/// Item 3: a recording on a standard output that fails (`/dev/full`: no
/// space; a reader that went away: a broken pipe) is exit 1 with the cause.
#[test]
fn a_failing_stdout_is_exit_1_with_its_cause() {
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    let out = rhplan()
        .args(["run", "--scenario", SMALL, "--stdout"])
        .stdout(full)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    let last = err.trim_end().lines().last().unwrap();
    assert!(
        last.contains("standard output") && last.contains("No space left on device"),
        "{last}"
    );
    // A reader that takes 10 bytes and goes away.
    let mut child = rhplan()
        .args(["run", "--scenario", SMALL, "--stdout"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut head = [0u8; 10];
    child.stdout.take().unwrap().read_exact(&mut head).unwrap();
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("Broken pipe"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

/// Item 3: a full disk under `--save` is reported as such (ENOSPC), and the
/// partial file it leaves is one `rhplan recover` makes whole. Needs a
/// 4 MB tmpfs (root: the riverine recording is 8.7 MB); elsewhere the test says so and checks nothing.
#[test]
fn a_full_disk_is_reported_with_its_cause() {
    let dir = scratch("enospc");
    let mounted = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=4m", "tmpfs"])
        .arg(&dir)
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !mounted {
        eprintln!("a_full_disk_is_reported_with_its_cause: no tmpfs here (not root?); not checked");
        return;
    }
    let rrd = dir.join("run.rrd");
    let out = rhplan().args(["run", "--save"]).arg(&rrd).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    // The partial file, copied off the full disk.
    let kept = scratch("enospc-kept");
    let partial = files(&dir, ".partial");
    for p in &partial {
        std::fs::copy(p, kept.join(p.file_name().unwrap())).unwrap();
    }
    let _ = Command::new("umount").arg(&dir).status();
    assert_eq!(out.status.code(), Some(1), "{err}");
    let last = err.trim_end().lines().last().unwrap();
    assert!(
        last.contains("No space left on device") && last.contains("rhplan recover"),
        "{last}"
    );
    assert_eq!(partial.len(), 1, "{partial:?}");
    let copy = kept.join(partial[0].file_name().unwrap());
    let status = rhplan()
        .arg("recover")
        .arg(&copy)
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert_eq!(status.code(), Some(0));
    let s = complete(&kept.join("run.rrd"));
    assert!(s["steps"].as_u64().unwrap() > 0, "{s}");
    std::fs::remove_dir_all(&dir).ok();
    std::fs::remove_dir_all(&kept).ok();
}
