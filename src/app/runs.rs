//! The commands that run the planner: `run`, `compare`, `replay`, and
//! `inspect`, which reads what a run recorded.

use std::path::Path;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context;

use super::args::{check_output_file, CompareConfig, RunConfig};
use super::cli::{CompareArgs, RunArgs};
use super::console::{compare_table, summary_text, Console};
use super::Failure;
use crate::config::{self, Scenario};
use crate::paths;
use crate::sim::{self, Each, Observer, Outcome, RunOptions, Simulation};
use crate::viz::combined::{self, prefix_for, Part};
use crate::viz::sinks::{self, partial_path, Sinks};
use crate::viz::Scenery;

/// SIGINT and SIGTERM: the first one asks the run to stop at the next step
/// boundary (the recording and summary are then completed as usual); a
/// second one ends the process at once.
struct Signals {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    which: std::sync::Arc<std::sync::atomic::AtomicUsize>,
}

impl Signals {
    fn install() -> anyhow::Result<Self> {
        use signal_hook::consts::{SIGINT, SIGTERM};
        use signal_hook::flag;
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let which = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
        for sig in [SIGINT, SIGTERM] {
            // Registered first, so it sees the flag as it was: set means
            // this is the second signal.
            flag::register_conditional_shutdown(sig, 128 + sig, std::sync::Arc::clone(&stop))?;
            flag::register_usize(sig, std::sync::Arc::clone(&which), sig as usize)?;
            flag::register(sig, std::sync::Arc::clone(&stop))?;
        }
        Ok(Self { stop, which })
    }

    /// The exit code of a run that ended `interrupted`: 128 + the signal,
    /// or 130 when it was stopped by `--max-steps`.
    fn exit_code(&self) -> u8 {
        match self.which.load(std::sync::atomic::Ordering::Relaxed) {
            0 => 130,
            sig => (128 + sig).min(255) as u8,
        }
    }
}

/// `rhplan run`: one run, recorded; exit 0 when it reached the goal, 1
/// when not, 128 + the signal when interrupted.
pub fn run(args: RunArgs) -> Result<ExitCode, Failure> {
    let cfg = RunConfig::from_cli(args).map_err(Failure::Input)?;
    let assets = cfg.scenario.load_assets().map_err(Failure::Input)?;
    let signals = Signals::install()
        .context("installing the signal handlers")
        .map_err(Failure::Runtime)?;
    let console = Console::new(cfg.sinks.stdout, true);
    let wall0 = Instant::now();
    let stop = &signals.stop;
    let pacer = cfg
        .pace
        .map(|p| move |sim: &Simulation| pace_until(wall0, sim.time() / p, stop));
    let summary = recorded_run(
        cfg.scenario.clone(),
        assets,
        &cfg.sinks,
        RunOptions {
            after_step: pacer.as_ref().map(|f| f as &dyn Fn(&Simulation)),
            stop: Some(&signals.stop),
            max_steps: cfg.max_steps,
            trace_search: cfg.debug_optimizer,
        },
        console,
        cfg.track_csv.as_deref(),
    )?;
    if let Some(path) = &cfg.summary_json {
        write_json(path, &summary)?;
    }
    Ok(match summary.result {
        Outcome::Reached => ExitCode::SUCCESS,
        Outcome::Interrupted => ExitCode::from(signals.exit_code()),
        Outcome::Unreachable | Outcome::Timeout => ExitCode::from(1),
    })
}

/// Sleeps until `seconds` after `start` (`--pace`: the run at a multiple of
/// real time), in slices of 50 ms so that a stop request is seen at once.
fn pace_until(start: Instant, seconds: f64, stop: &AtomicBool) {
    let Ok(due) = Duration::try_from_secs_f64(seconds) else {
        return;
    };
    while let Some(wait) = due.checked_sub(start.elapsed()) {
        if wait.is_zero() || stop.load(Ordering::Relaxed) {
            break;
        }
        std::thread::sleep(wait.min(Duration::from_millis(50)));
    }
}

/// Writes `value` as pretty JSON.
pub(super) fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<(), Failure> {
    let json = serde_json::to_string_pretty(value).expect("summaries serialize");
    std::fs::write(path, json + "\n")
        .with_context(|| format!("writing {}", path.display()))
        .map_err(Failure::Runtime)
}

/// One run of `scenario`, recorded to `sinks` and reported on the console;
/// the saved recording appears under its name only once it is complete.
fn recorded_run(
    scenario: Scenario,
    assets: config::Assets,
    sinks: &Sinks,
    opts: RunOptions,
    mut console: Console,
    track_csv: Option<&Path>,
) -> Result<sim::Summary, Failure> {
    let wall0 = Instant::now();
    let (mut sim, scenery) = Scenery::simulation(scenario, assets).map_err(Failure::Input)?;
    let streams = sinks::open(sinks, &scenery).map_err(Failure::Runtime)?;
    let names = streams.names;
    let mut primary = streams.primary;
    let mut live = streams.live;
    let mut summary = {
        let mut all: Vec<&mut dyn Observer> = Vec::new();
        if let Some(o) = primary.as_mut() {
            all.push(o);
        }
        if let Some(o) = live.as_mut() {
            all.push(o);
        }
        all.push(&mut console);
        sim::run(&mut sim, &mut Each(all), opts)
    };
    let log_error = primary.as_ref().and_then(|o| o.error()).map(str::to_owned);
    if let Some(e) = live.as_ref().and_then(|o| o.error()) {
        console.say(&format!(
            "rhplan: warning: the live viewer stream failed ({e}); the run went on{}",
            if sinks.save.is_some() {
                " and the saved recording is complete"
            } else {
                ""
            }
        ));
    }
    drop(live);
    drop(primary); // closes the file sink and writes its footer
    if let Some(path) = track_csv {
        std::fs::write(path, sim.track_csv())
            .with_context(|| format!("writing {}", path.display()))
            .map_err(Failure::Runtime)?;
    }
    if let Some(path) = &sinks.save {
        let tmp = partial_path(path);
        if let Some(e) = &log_error {
            return Err(Failure::Runtime(anyhow::anyhow!(
                "recording failed ({e}); the partial file is {}",
                tmp.display()
            )));
        }
        sinks::publish(path)
            .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
            .map_err(Failure::Runtime)?;
    }
    summary.wall_time_s = wall0.elapsed().as_secs_f64();
    summary.recording = names.join(", ");
    console.say(&summary_text(&summary));
    if let Some(path) = &sinks.save {
        let size = std::fs::metadata(path).map_or(String::new(), |m| {
            format!(", {:.1} MB", m.len() as f64 / 1e6)
        });
        let mut text = format!(
            "recording: {0}{size}  (open it with: rerun {0})",
            path.display()
        );
        if !sinks.spawn && sinks.connect.is_none() {
            text.push_str("\n  no viewer here? `pip install rerun-sdk==0.36.3` gives you `rerun`");
        }
        console.say(&text);
    }
    Ok(summary)
}

/// `rhplan compare`: the replanning policies (`--policy`, by default
/// [`crate::config::Policy::COMPARED`]) on one scenario, one recording each, one recording
/// with every policy under its own prefix (`<scenario>-compare.rrd`), and
/// the table.
pub fn compare(a: CompareArgs) -> Result<ExitCode, Failure> {
    let a = CompareConfig::from_cli(a).map_err(Failure::Input)?;
    let base = a.base;
    let assets = base.load_assets().map_err(Failure::Input)?;
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("creating {}", a.out.display()))
        .map_err(Failure::Runtime)?;
    let mut rows = Vec::new();
    let mut parts = Vec::new();
    for &policy in &a.policies {
        let mut s = base.clone();
        s.replanning.policy = policy;
        let file = a.out.join(format!(
            "{}-{}.rrd",
            s.name,
            policy.to_string().replace('=', "-")
        ));
        let sinks = Sinks::file(Some(file.clone()));
        println!("\n== policy {policy}");
        let console = Console::new(false, true);
        let summary = recorded_run(
            s,
            assets.clone(),
            &sinks,
            RunOptions::default(),
            console,
            None,
        )?;
        rows.push(summary);
        parts.push(Part {
            prefix: prefix_for(&policy.to_string()),
            label: policy.to_string(),
            file,
        });
    }
    let all = a.out.join(format!("{}-compare.rrd", base.name));
    // The table and the summaries even when the merge fails (its error
    // then ends the command).
    let merged = combined::write(&all, &parts);
    if merged.is_ok() {
        let prefixes: Vec<String> = parts.iter().map(|p| format!("{}/", p.prefix)).collect();
        println!(
            "\nside by side: {0}  ({1}; open it with: rerun {0})",
            all.display(),
            prefixes.join(", ")
        );
    }
    print!("\n{}", compare_table(&rows));
    if let Some(path) = &a.summary_json {
        write_json(path, &rows)?;
    }
    merged.map_err(Failure::Runtime)?;
    Ok(ExitCode::SUCCESS)
}

/// `rhplan replay`: re-runs the recorded scenario on the recorded maps and
/// compares the executed tracks (exit 0 when identical, 1 when not).
pub fn replay(path: &Path, save: Option<&Path>) -> Result<ExitCode, Failure> {
    if let Some(out) = save {
        check_output_file("--save", out).map_err(Failure::Input)?;
    }
    let rec = crate::rrd::read(path).map_err(Failure::Input)?;
    let ctx = |e: anyhow::Error| Failure::Input(e.context(path.display().to_string()));
    let scenario = rec.scenario().map_err(ctx)?;
    let assets = rec.assets(&scenario).map_err(ctx)?;
    let recorded = rec.track_csv.clone().ok_or_else(|| {
        ctx(anyhow::anyhow!(
            "the recording has no meta/track: the run did not finish"
        ))
    })?;
    let summary = rec.summary().unwrap_or_default();
    // An interrupted run is replayed for as many steps as it made.
    let max_steps = (summary["result"] == "interrupted")
        .then(|| summary["steps"].as_u64())
        .flatten();
    println!(
        "replaying {} (scenario {}, seed {}, policy {}{})",
        path.display(),
        scenario.name,
        scenario.seed,
        scenario.replanning.policy,
        max_steps.map_or(String::new(), |n| format!(", {n} steps"))
    );
    let opts = RunOptions {
        after_step: None,
        stop: None,
        max_steps,
        ..RunOptions::default()
    };
    let dir = std::env::temp_dir().join(format!("rhplan-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir)
        .with_context(|| format!("creating {}", dir.display()))
        .map_err(Failure::Runtime)?;
    let track = dir.join("track.csv");
    let sinks = Sinks::file(save.map(Path::to_path_buf));
    let console = Console::new(false, true);
    let res = recorded_run(scenario, assets, &sinks, opts, console, Some(&track));
    let replayed = std::fs::read_to_string(&track);
    let _ = std::fs::remove_dir_all(&dir);
    res?;
    let replayed = replayed
        .context("reading the replayed track")
        .map_err(Failure::Runtime)?;
    match first_difference(&recorded, &replayed) {
        None => {
            println!(
                "track matches the recording: {} samples, bit for bit",
                recorded.lines().count().saturating_sub(1)
            );
            Ok(ExitCode::SUCCESS)
        }
        Some(text) => {
            println!("track DIFFERS from the recording: {text}");
            Ok(ExitCode::from(1))
        }
    }
}

/// Where two track CSVs first differ, and by how much they drift apart.
fn first_difference(recorded: &str, replayed: &str) -> Option<String> {
    if recorded == replayed {
        return None;
    }
    let parse = |l: &str| -> Vec<f64> { l.split(',').filter_map(|v| v.parse().ok()).collect() };
    let (a, b): (Vec<&str>, Vec<&str>) = (recorded.lines().collect(), replayed.lines().collect());
    let k = a
        .iter()
        .zip(&b)
        .position(|(x, y)| x != y)
        .unwrap_or(a.len().min(b.len()));
    let max_dev = a
        .iter()
        .zip(&b)
        .skip(1)
        .map(|(x, y)| {
            let (p, q) = (parse(x), parse(y));
            if p.len() < 3 || q.len() < 3 {
                return 0.0;
            }
            (p[1] - q[1]).hypot(p[2] - q[2])
        })
        .fold(0.0, f64::max);
    Some(format!(
        "{} recorded samples, {} replayed; first difference at sample {} \
         (recorded `{}`, replayed `{}`); largest position difference {:.3} m",
        a.len().saturating_sub(1),
        b.len().saturating_sub(1),
        k.saturating_sub(1),
        a.get(k).unwrap_or(&"(none)"),
        b.get(k).unwrap_or(&"(none)"),
        max_dev
    ))
}

/// `rhplan inspect`: what a recording holds, in text.
pub fn inspect(path: &Path) -> Result<ExitCode, Failure> {
    let rec = crate::rrd::read(path).map_err(Failure::Input)?;
    let toml = rec.scenario_toml().ok_or_else(|| {
        Failure::Input(anyhow::anyhow!(
            "{}: no meta/scenario document: not an rhplan recording",
            path.display()
        ))
    })?;
    let header = rec
        .scenario_doc
        .as_deref()
        .and_then(|d| d.lines().find(|l| l.starts_with("seed ")))
        .unwrap_or("");
    println!("== scenario ({header})\n{toml}");
    match rec.summary_json.as_deref() {
        Some(json) => println!("== summary\n{json}\n"),
        None => println!("== summary\n(none: the run did not finish)\n"),
    }
    println!("== matching events");
    let mut fails = 0;
    for ev in rec
        .events
        .iter()
        .filter(|e| e.path == paths::EVENTS_MATCHING)
    {
        fails += usize::from(ev.text.starts_with("FAIL"));
        println!("step {:>4}  {}", ev.step, ev.text);
    }
    let checks = rec
        .events
        .iter()
        .filter(|e| e.path == paths::EVENTS_MATCHING)
        .count();
    println!("({checks} checks, {fails} failed)");
    for ev in rec.events.iter().filter(|e| e.path == paths::EVENTS_RUN) {
        println!("\n== end (step {})\n{}", ev.step, ev.text);
    }
    Ok(ExitCode::SUCCESS)
}
