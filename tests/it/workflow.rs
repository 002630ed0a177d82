//! The debugging workflow of issue 5 on the small test scenario
//! (`tests/data/small`: JPEG imagery, relative paths): scenario files and
//! overrides, `scenario show`, and `compare`.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The small scenario's file.
pub const SMALL: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/data/small/scenario.toml"
);
/// A straight 18 m channel, truth = prior (issue 10).
pub const CHANNEL18: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/data/channel18/scenario.toml"
);
/// A 90 m river with a 50 m island the prior lacks (issue 10).
pub const ISLAND90: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/data/island90/scenario.toml"
);

pub fn rhplan() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rhplan"))
}

/// A fresh scratch directory for one test.
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rhplan-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The `rerun` viewer to render with: on PATH, or in the CI venv.
fn viewer_dir() -> Option<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .chain([PathBuf::from("/tmp/rhplan-ci-venv/bin")])
        .find(|d| d.join("rerun").is_file())
}

/// For a test that renders in the real viewer: a `PATH` with
/// [`viewer_dir`] first, for the `rhplan` it runs; `None` (and a note)
/// when there is no viewer, unless `RHPLAN_REQUIRE_VIEWER` is set (CI sets
/// it after installing the viewer): then the test fails instead of passing
/// without rendering.
pub fn viewer_path_or_skip(test: &str) -> Option<std::ffi::OsString> {
    let Some(dir) = viewer_dir() else {
        assert!(
            std::env::var_os("RHPLAN_REQUIRE_VIEWER").is_none(),
            "{test}: RHPLAN_REQUIRE_VIEWER is set and no `rerun` binary was found"
        );
        eprintln!("note: no `rerun` binary found; {test} does not render");
        return None;
    };
    let rest = std::env::var_os("PATH").unwrap_or_default();
    Some(std::env::join_paths([dir].into_iter().chain(std::env::split_paths(&rest))).unwrap())
}

/// Writes the built-in riverine scenario upscaled `k`× (nearest neighbour,
/// cells of 1/k m, the same river in meters) as `root/xK/scenario.toml`
/// with its pictures, and returns that file.
pub fn upscale_riverine(root: &Path, k: u32) -> PathBuf {
    let assets = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/riverine");
    let imagery = image::open(assets.join("imagery.png")).unwrap().to_rgb8();
    let truth = image::open(assets.join("truth.png")).unwrap().to_luma8();
    let toml = std::fs::read_to_string(assets.join("scenario.toml")).unwrap();
    let dir = root.join(format!("x{k}"));
    std::fs::create_dir_all(&dir).unwrap();
    let (w, h) = imagery.dimensions();
    image::RgbImage::from_fn(w * k, h * k, |x, y| *imagery.get_pixel(x / k, y / k))
        .save(dir.join("imagery.png"))
        .unwrap();
    image::GrayImage::from_fn(w * k, h * k, |x, y| *truth.get_pixel(x / k, y / k))
        .save(dir.join("truth.png"))
        .unwrap();
    let text = toml
        .replace("builtin:riverine/imagery.png", "imagery.png")
        .replace("builtin:riverine/truth.png", "truth.png")
        .replace(
            "cell_size = 1.0",
            &format!("cell_size = {}", 1.0 / f64::from(k)),
        )
        .replace("name = \"riverine\"", &format!("name = \"riverine-x{k}\""));
    let file = dir.join("scenario.toml");
    std::fs::write(&file, text).unwrap();
    file
}

/// Runs `rhplan args`, returning (exit code, stdout, stderr).
pub fn call(args: &[&str]) -> (i32, String, String) {
    let out: Output = rhplan().args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

#[test]
fn scenario_show_prints_a_documented_file_that_runs_as_is() {
    let (code, list, _) = call(&["scenarios"]);
    assert_eq!(code, 0);
    assert!(list.starts_with("riverine\t"), "{list}");
    let (code, shown, err) = call(&["scenario", "show", "riverine"]);
    assert_eq!(code, 0, "{err}");
    // Every key is there, each under a comment.
    for key in [
        "k_beta = 0.96",
        "t = 60.0",
        "policy = \"matching+stall\"",
        "beams = 181",
    ] {
        assert!(shown.contains(key), "{key} missing:\n{shown}");
    }
    let lines: Vec<&str> = shown.lines().collect();
    for (k, l) in lines.iter().enumerate() {
        if l.contains(" = ") && !l.starts_with('#') {
            assert!(lines[k - 1].starts_with("# "), "undocumented: {l}");
        }
    }
    // Written to a file it is the same scenario, and it runs.
    let dir = scratch("show");
    let file = dir.join("mine.toml");
    std::fs::write(&file, &shown).unwrap();
    let (code, again, err) = call(&["scenario", "show", file.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(again, shown);
    let summary = dir.join("s.json");
    let (code, _, err) = call(&[
        "run",
        "--scenario",
        file.to_str().unwrap(),
        "--max-steps",
        "2",
        "--save",
        dir.join("r.rrd").to_str().unwrap(),
        "--summary-json",
        summary.to_str().unwrap(),
    ]);
    assert_eq!(code, 130, "{err}");
    assert_eq!(json(&summary)["steps"], 2);
    // The reference page names every key.
    let (code, doc, _) = call(&["scenario", "doc"]);
    assert_eq!(code, 0);
    assert!(doc.contains("| `vehicle.tau_r` | `2.22` |"), "{doc}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_scenario_file_with_jpeg_imagery_and_overrides_runs() {
    let dir = scratch("small");
    let summary = dir.join("s.json");
    let track = dir.join("track.csv");
    let (code, out, err) = call(&[
        "run",
        "--scenario",
        SMALL,
        "--set",
        "mission.max_sim_time=60",
        "--set",
        "horizon.t=48",
        "--save",
        dir.join("r.rrd").to_str().unwrap(),
        "--summary-json",
        summary.to_str().unwrap(),
        "--track-csv",
        track.to_str().unwrap(),
    ]);
    // 60 s of simulated time at δ = 6 s: ten steps, then `timeout` (exit 1).
    assert_eq!(code, 1, "{out}{err}");
    let s = json(&summary);
    assert_eq!(s["scenario"], "small");
    assert_eq!(s["result"], "timeout");
    assert_eq!(s["steps"], 10);
    assert_eq!(s["policy"], "matching+stall");
    // The track: a header, the start, 6 samples per step.
    let csv = std::fs::read_to_string(&track).unwrap();
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(rows[0], "t,north,east,beta,psi,r,u,step");
    assert_eq!(rows.len(), 1 + 1 + 10 * 6);
    assert!(rows[1].starts_with("0,150,30,0,"), "{}", rows[1]);
    assert!(rows.last().unwrap().ends_with(",9"));

    // The same file with the truth taken from the prior: no island to find.
    let (code, _, err) = call(&[
        "run",
        "--scenario",
        SMALL,
        "--set",
        "map.truth=prior",
        "--save",
        dir.join("p.rrd").to_str().unwrap(),
        "--summary-json",
        summary.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let s = json(&summary);
    assert_eq!(s["result"], "reached");
    assert_eq!(s["matching_failures"], 0);

    // Overrides are checked like the file.
    for (set, needle) in [
        (
            "vehicle.speed=0",
            "vehicle.speed = 0 must be a positive number",
        ),
        ("vehicle.sped=1", "unknown field `sped`"),
        ("horizon.t=50", "horizon.t = 50 must be a whole number"),
        ("map.imagery=nope.png", "nope.png"),
    ] {
        let (code, _, err) = call(&["run", "--scenario", SMALL, "--set", set]);
        assert_eq!(code, 2, "{set}: {err}");
        assert!(err.contains(needle), "{set}: {err}");
        assert!(
            err.contains(&format!("--set {set}")) || set.starts_with("map."),
            "{set}: {err}"
        );
        assert_eq!(err.lines().count(), 1, "{err}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn compare_runs_the_five_policies_with_one_recording_each() {
    let dir = scratch("compare");
    let summary = dir.join("all.json");
    let (code, out, err) = call(&[
        "compare",
        "--scenario",
        SMALL,
        "--out",
        dir.to_str().unwrap(),
        "--summary-json",
        summary.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{out}{err}");
    let rows = json(&summary);
    let rows = rows.as_array().unwrap();
    let policies: Vec<&str> = rows.iter().map(|r| r["policy"].as_str().unwrap()).collect();
    assert_eq!(
        policies,
        [
            "matching",
            "matching+stall",
            "every-step",
            "periodic=1",
            "never"
        ]
    );
    let updates = |k: usize| rows[k]["level_set_updates"].as_u64().unwrap();
    let steps = |k: usize| rows[k]["steps"].as_u64().unwrap();
    // every-step recomputes at each step; periodic=1 at each step after
    // the first (δ = 6 s > 1 s); never does not; the matching policies
    // recompute at least 10× less often than every-step.
    assert_eq!(updates(2), steps(2));
    assert_eq!(updates(3), steps(3) - 1);
    assert_eq!(updates(4), 0);
    assert!(updates(0) * 10 <= updates(2), "{rows:?}");
    assert!(updates(1) * 10 <= updates(2), "{rows:?}");
    for (k, p) in [
        "matching",
        "matching+stall",
        "every-step",
        "periodic-1",
        "never",
    ]
    .iter()
    .enumerate()
    {
        let rrd = dir.join(format!("small-{p}.rrd"));
        assert!(std::fs::metadata(&rrd).unwrap().len() > 10_000, "{rrd:?}");
        assert_eq!(rows[k]["collisions"], 0);
    }
    // The table has a row per policy.
    let table: Vec<&str> = out
        .lines()
        .skip_while(|l| !l.starts_with("policy"))
        .filter(|l| !l.is_empty())
        .collect();
    assert_eq!(table.len(), 6, "{out}");
    assert!(table[0].contains("failures"), "{out}");
    assert!(table[3].starts_with("every-step") && table[3].contains("reached"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_recording_reproduces_itself_and_inspect_reads_it() {
    let dir = scratch("replay");
    let rrd = dir.join("small.rrd");
    let (code, _, err) = call(&[
        "run",
        "--scenario",
        SMALL,
        "--max-steps",
        "12",
        "--save",
        rrd.to_str().unwrap(),
    ]);
    assert_eq!(code, 130, "{err}");

    // inspect: the run and its summary (the rest in tests/it/triage.rs).
    let (code, out, err) = call(&["inspect", rrd.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.starts_with("small  seed 3  policy matching+stall"),
        "{out}"
    );
    assert!(out.contains("commit "), "{out}");
    assert!(out.contains("interrupted after 12 steps"), "{out}");

    // replay: the same 12 steps, bit for bit, recorded again on request.
    let again = dir.join("again.rrd");
    let (code, out, err) = call(&[
        "replay",
        rrd.to_str().unwrap(),
        "--save",
        again.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(
        out.contains("track matches the recording: 73 samples, bit for bit"),
        "{out}"
    );
    let rec = rhplan::rrd::read(&rrd).unwrap();
    let rec2 = rhplan::rrd::read(&again).unwrap();
    assert_eq!(rec.track_csv, rec2.track_csv);
    assert_eq!(rec.scenario_toml(), rec2.scenario_toml());

    // A recording whose track was not made by its scenario: replay says so.
    let forged = dir.join("forged.rrd");
    {
        let stream = rerun::RecordingStreamBuilder::new("rhplan")
            .save(&forged)
            .unwrap();
        let text = |s: &Option<String>| rerun::TextDocument::new(s.clone().unwrap());
        let track = rec.track_csv.clone().unwrap();
        let mut rows: Vec<String> = track.lines().map(str::to_owned).collect();
        let cols: Vec<&str> = rows[40].split(',').collect();
        let north: f64 = cols[1].parse().unwrap();
        rows[40] = [
            &[cols[0]],
            &[format!("{}", north + 0.5).as_str()],
            &cols[2..],
        ]
        .concat()
        .join(",");
        let forged_track = rows.join("\n") + "\n";
        stream
            .log_static(
                "meta/scenario",
                &rerun::TextDocument::from_markdown(rec.scenario_doc.clone().unwrap()),
            )
            .unwrap();
        stream
            .log_static("meta/summary", &text(&rec.summary_json))
            .unwrap();
        stream
            .log_static("meta/track", &rerun::TextDocument::new(forged_track))
            .unwrap();
        for (path, png) in [
            ("world/imagery", &rec.imagery),
            ("world/map/truth", &rec.truth),
        ] {
            stream
                .log_static(
                    path,
                    &rerun::EncodedImage::from_file_contents(png.clone().unwrap()),
                )
                .unwrap();
        }
        stream.flush_blocking().unwrap();
    }
    let (code, out, _) = call(&["replay", forged.to_str().unwrap()]);
    assert_eq!(code, 1, "{out}");
    assert!(out.contains("track DIFFERS from the recording"), "{out}");
    assert!(out.contains("first difference at sample 39"), "{out}");
    assert!(out.contains("largest position difference 0.500 m"), "{out}");

    // Not a recording, or not rhplan's: exit 2, one line.
    for (file, needle) in [
        (SMALL, "not a readable Rerun recording"),
        ("/nonexistent.rrd", "opening"),
    ] {
        for cmd in ["replay", "inspect"] {
            let (code, _, err) = call(&[cmd, file]);
            assert_eq!(code, 2, "{cmd} {file}: {err}");
            assert!(err.contains(needle) && err.lines().count() == 1, "{err}");
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn batch_runs_seeds_in_parallel_with_a_row_each_and_the_aggregate() {
    let dir = scratch("batch");
    let csv = dir.join("rows.csv");
    let agg = dir.join("agg.json");
    // One scenario, three optimizer seeds, two at a time.
    let (code, out, err) = call(&[
        "batch",
        "--count",
        "3",
        "--seed",
        "40",
        "--scenario",
        SMALL,
        "--policy",
        "every-step",
        "--jobs",
        "2",
        "--csv",
        csv.to_str().unwrap(),
        "--summary-json",
        agg.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{out}{err}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 4, "{text}");
    let header: Vec<&str> = lines[0].split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    for (k, line) in lines[1..].iter().enumerate() {
        let cells: Vec<&str> = line.split(',').collect();
        assert_eq!(cells.len(), header.len(), "{line}");
        assert_eq!(cells[col("index")], k.to_string());
        assert_eq!(cells[col("seed")], (40 + k).to_string());
        assert_eq!(cells[col("scenario")], "small");
        assert_eq!(cells[col("policy")], "every-step");
        assert_eq!(cells[col("result")], "reached");
        let ratio: f64 = cells[col("path_ratio")].parse().unwrap();
        assert!((1.0..1.3).contains(&ratio), "{line}");
    }
    let a = json(&agg);
    assert_eq!(a["runs"], 3);
    assert_eq!(a["reached"], 3);
    assert_eq!(a["collisions"], 0);
    assert!(out.contains("success rate 100.0%"), "{out}");
    // Plain progress lines when not on a terminal, one per run.
    assert_eq!(
        out.lines().filter(|l| l.starts_with('[')).count(),
        3,
        "{out}"
    );

    // Generated rivers: random-SEED, the same river for the same seed.
    let (code, out, err) = call(&[
        "batch",
        "--count",
        "2",
        "--seed",
        "3",
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{out}{err}");
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(
        text.contains("\n0,random-3,3,matching+stall,")
            && text.contains("\n1,random-4,4,matching+stall,"),
        "{text}"
    );
    let (code, _, err) = call(&["batch", "--count", "0", "--csv", csv.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--count 0"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_track_csv_is_byte_identical_with_one_or_two_threads() {
    let dir = scratch("threads");
    let track = |threads: &str| {
        let file = dir.join(format!("track-{threads}.csv"));
        let out = rhplan()
            .env("RAYON_NUM_THREADS", threads)
            .args(["run", "--scenario", SMALL, "--save"])
            .arg(dir.join(format!("r-{threads}.rrd")))
            .arg("--track-csv")
            .arg(&file)
            .output()
            .unwrap();
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        std::fs::read(&file).unwrap()
    };
    let one = track("1");
    assert!(one.len() > 10_000);
    assert!(
        one == track("2"),
        "the tracks differ between 1 and 2 threads"
    );
    std::fs::remove_dir_all(&dir).ok();
}
