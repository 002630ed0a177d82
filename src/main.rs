//! `rhplan`: parse the command line, build the run, report.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Context};
use clap::Parser;

use rhplan::cli::{Cli, Command, LevelsetArgs, RunArgs, SinkArgs};
use rhplan::config::{self, Scenario};
use rhplan::sim::{
    self, Both, MatchingEvent, Observer, Outcome, RunOptions, Simulation, UpdateReason,
};
use rhplan::viz::{blueprint::blueprint, RerunObserver};

/// Bad input (exit 2) versus a failure while running (exit 1).
enum Failure {
    Input(anyhow::Error),
    Runtime(anyhow::Error),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let res = match cli.command {
        Command::Run(args) => run(args),
        Command::Figures { out, scenario } => figures(&out, &scenario),
        Command::Levelset(args) => levelset(args),
        Command::Scenarios => {
            for name in config::builtin_names() {
                let s = Scenario::builtin(name).expect("built-in scenarios are valid");
                println!("{name}\t{}", s.description);
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Generate { out } => rhplan::generate::write_riverine(&out)
            .map(|_| {
                println!("wrote {}/imagery.png and truth.png", out.display());
                ExitCode::SUCCESS
            })
            .map_err(Failure::Runtime),
    };
    match res {
        Ok(code) => code,
        Err(Failure::Input(e)) => {
            eprintln!("rhplan: error: {}", chain(&e));
            ExitCode::from(2)
        }
        Err(Failure::Runtime(e)) => {
            eprintln!("rhplan: error: {}", chain(&e));
            ExitCode::from(1)
        }
    }
}

/// The error and its causes on one line.
fn chain(e: &anyhow::Error) -> String {
    e.chain()
        .map(|c| c.to_string())
        .collect::<Vec<_>>()
        .join(": ")
}

/// A validated `run`.
struct RunConfig {
    scenario: Scenario,
    pace: Option<f64>,
    max_steps: Option<u64>,
    summary_json: Option<PathBuf>,
    sinks: Sinks,
}

/// Where the recording goes.
struct Sinks {
    save: Option<PathBuf>,
    connect: Option<String>,
    spawn: bool,
    stdout: bool,
}

impl RunConfig {
    fn from_cli(args: RunArgs) -> anyhow::Result<Self> {
        let mut scenario = Scenario::builtin(&args.scenario)?;
        if let Some(seed) = args.seed {
            scenario.seed = seed;
        }
        if let Some(p) = args.pace {
            if !(p.is_finite() && (1e-3..=1e6).contains(&p)) {
                let shown = if format!("{p}").len() > 16 {
                    format!("{p:e}")
                } else {
                    format!("{p}")
                };
                bail!("--pace {shown}: must be a number of times real time between 0.001 and 1e6");
            }
        }
        if let Some(url) = &args.sink.connect {
            proxy_uri(url)?;
        }
        for (flag, path) in [
            ("--save", &args.sink.save),
            ("--summary-json", &args.summary_json),
        ] {
            let Some(path) = path else { continue };
            if path.is_dir() {
                bail!(
                    "{flag} {}: is a directory; give a file name",
                    path.display()
                );
            }
            if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
                if !parent.is_dir() {
                    bail!(
                        "{flag} {}: the directory {} does not exist",
                        path.display(),
                        parent.display()
                    );
                }
            }
        }
        let sinks = Sinks::resolve(&args.sink, &scenario.name);
        Ok(Self {
            scenario,
            pace: args.pace,
            max_steps: args.max_steps,
            summary_json: args.summary_json,
            sinks,
        })
    }
}

impl Sinks {
    /// With no sink flag: always save `recordings/<scenario>.rrd`, and also
    /// stream to a viewer when there is a screen and `rerun` on PATH.
    fn resolve(a: &SinkArgs, scenario: &str) -> Self {
        if !a.is_default() {
            return Self {
                save: a.save.clone(),
                connect: a.connect.clone(),
                spawn: a.spawn,
                stdout: a.stdout,
            };
        }
        Self {
            save: Some(Path::new("recordings").join(format!("{scenario}.rrd"))),
            connect: None,
            spawn: has_screen() && on_path("rerun"),
            stdout: false,
        }
    }
}

fn has_screen() -> bool {
    cfg!(target_os = "macos")
        || cfg!(windows)
        || std::env::var_os("DISPLAY").is_some_and(|v| !v.is_empty())
        || std::env::var_os("WAYLAND_DISPLAY").is_some_and(|v| !v.is_empty())
}

fn on_path(bin: &str) -> bool {
    std::env::var_os("PATH")
        .map(|p| std::env::split_paths(&p).any(|d| d.join(bin).is_file()))
        .unwrap_or(false)
}

/// The recording file is written under a temporary name and renamed when
/// complete, so a crash never leaves a half-written file under the real name.
fn partial_path(p: &Path) -> PathBuf {
    let mut s = p.as_os_str().to_owned();
    s.push(".partial");
    PathBuf::from(s)
}

/// A viewer URL, checked: `rerun+http(s)://HOST:PORT/proxy`.
fn proxy_uri(url: &str) -> anyhow::Result<rerun::external::re_uri::ProxyUri> {
    use rerun::external::re_uri::RedapUri;
    match url.parse::<RedapUri>() {
        Ok(RedapUri::Proxy(uri)) => Ok(uri),
        Ok(_) => bail!("--connect {url}: not a viewer URL; it must end in /proxy"),
        Err(e) => bail!("--connect {url}: {e} (expected rerun+http://HOST:PORT/proxy)"),
    }
}

fn open_stream(sinks: &Sinks) -> anyhow::Result<(rerun::RecordingStream, Vec<String>)> {
    use rerun::sink::{FileSink, GrpcSink, LogSink};
    let builder = rerun::RecordingStreamBuilder::new("rhplan").with_blueprint(blueprint());
    if sinks.stdout {
        return Ok((builder.stdout()?, vec!["stdout".into()]));
    }
    let mut out: Vec<Box<dyn LogSink>> = Vec::new();
    let mut names = Vec::new();
    if let Some(path) = &sinks.save {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        let tmp = partial_path(path);
        out.push(Box::new(
            FileSink::new(&tmp).with_context(|| format!("opening {}", tmp.display()))?,
        ));
        names.push(path.display().to_string());
    }
    let mut urls = Vec::new();
    if let Some(url) = &sinks.connect {
        urls.push(url.clone());
    }
    if sinks.spawn {
        match rerun::spawn(&rerun::SpawnOptions::default()) {
            Ok(info) => urls.push(format!("rerun+http://127.0.0.1:{}/proxy", info.port)),
            Err(e) => eprintln!("rhplan: warning: could not start the viewer ({e}); saving only"),
        }
    }
    for url in urls {
        out.push(Box::new(GrpcSink::new(proxy_uri(&url)?)));
        names.push(url);
    }
    Ok((builder.set_sinks(out)?, names))
}

fn levelset(a: LevelsetArgs) -> Result<ExitCode, Failure> {
    use rhplan::levelset::{fast_marching, Order};
    let input = || -> anyhow::Result<_> {
        if !(a.cell_size.is_finite() && a.cell_size > 0.0) {
            bail!(
                "--cell-size {}: must be a positive number of meters",
                a.cell_size
            );
        }
        let (r, c) = a
            .goal
            .split_once(',')
            .and_then(|(r, c)| {
                Some((
                    r.trim().parse::<usize>().ok()?,
                    c.trim().parse::<usize>().ok()?,
                ))
            })
            .with_context(|| format!("--goal {}: expected ROW,COL (two cell indices)", a.goal))?;
        let g = rhplan::npy::read_grid(&a.slowness, a.cell_size)?;
        rhplan::npy::check_slowness(&a.slowness, &g)?;
        if r >= g.rows() || c >= g.cols() {
            bail!(
                "--goal {r},{c}: outside the {} × {} grid",
                g.rows(),
                g.cols()
            );
        }
        if g.get(r, c).is_infinite() {
            bail!("--goal {r},{c}: the source is on an obstacle (inf slowness)");
        }
        if let Some(dir) = a.out.parent().filter(|d| !d.as_os_str().is_empty()) {
            if !dir.is_dir() {
                bail!(
                    "--out {}: the directory {} does not exist",
                    a.out.display(),
                    dir.display()
                );
            }
        }
        Ok((g, (r, c)))
    };
    let (g, src) = input().map_err(Failure::Input)?;
    let order = if a.order == 1 {
        Order::First
    } else {
        Order::Second
    };
    let t0 = Instant::now();
    let q = fast_marching(&g, src, order);
    let solve_ms = t0.elapsed().as_secs_f64() * 1e3;
    rhplan::npy::write_grid(&a.out, &q).map_err(Failure::Runtime)?;
    println!("solve_ms={solve_ms:.3}");
    Ok(ExitCode::SUCCESS)
}

fn figures(out: &Path, name: &str) -> Result<ExitCode, Failure> {
    use rhplan::viz::figures::{record_figures, Figure};
    let scenario = Scenario::builtin(name).map_err(Failure::Input)?;
    let assets = scenario.load_assets().map_err(Failure::Input)?;
    std::fs::create_dir_all(out)
        .with_context(|| format!("creating {}", out.display()))
        .map_err(Failure::Runtime)?;
    let path = |f: Figure| out.join(format!("{}.rrd", f.name()));
    let report = record_figures(&scenario, assets, |f| {
        let tmp = partial_path(&path(f));
        let sink = rerun::sink::FileSink::new(&tmp)
            .with_context(|| format!("opening {}", tmp.display()))?;
        Ok(rerun::RecordingStreamBuilder::new("rhplan").set_sinks((sink,))?)
    })
    .map_err(Failure::Runtime)?;
    if let Some((f, e)) = report.errors.first() {
        return Err(Failure::Runtime(anyhow::anyhow!(
            "recording {} failed: {e}",
            f.name()
        )));
    }
    let m = &report.moments;
    for f in Figure::ALL {
        let final_path = path(f);
        std::fs::rename(partial_path(&final_path), &final_path)
            .with_context(|| format!("writing {}", final_path.display()))
            .map_err(Failure::Runtime)?;
        let when = match f {
            Figure::Fig2 => "at the start".to_owned(),
            Figure::Fig3 => format!("step {}, first check", m.fail_step),
            Figure::Fig4 => format!("step {}, after the update", m.fail_step),
            Figure::Fig5 => format!("step {}", m.circumvent_step),
            Figure::Fig6 => format!("{} steps, {:?}", m.summary.steps, m.summary.result),
        };
        println!("{}  ({when}): {}", final_path.display(), f.caption());
    }
    println!("open one with: rerun {}", path(Figure::Fig3).display());
    Ok(ExitCode::SUCCESS)
}

fn run(args: RunArgs) -> Result<ExitCode, Failure> {
    let cfg = RunConfig::from_cli(args).map_err(Failure::Input)?;
    let assets = cfg.scenario.load_assets().map_err(Failure::Input)?;
    let wall0 = Instant::now();
    let mut sim = Simulation::new(cfg.scenario.clone(), assets).map_err(Failure::Input)?;
    let (rec, names) = open_stream(&cfg.sinks).map_err(Failure::Runtime)?;
    let mut obs = RerunObserver::new(rec);
    // With --stdout the recording owns standard output: talk on stderr.
    let mut console = Console {
        to_stderr: cfg.sinks.stdout,
    };
    let mut summary = sim::run(
        &mut sim,
        &mut Both(&mut obs, &mut console),
        RunOptions {
            pace: cfg.pace,
            stop: None,
            max_steps: cfg.max_steps,
        },
    );
    let log_error = obs.error().map(|e| e.to_string());
    drop(obs); // closes the file sink and writes its footer
    if let Some(path) = &cfg.sinks.save {
        let tmp = partial_path(path);
        if let Some(e) = &log_error {
            return Err(Failure::Runtime(anyhow::anyhow!(
                "recording failed ({e}); the partial file is {}",
                tmp.display()
            )));
        }
        std::fs::rename(&tmp, path)
            .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
            .map_err(Failure::Runtime)?;
    }
    summary.wall_time_s = wall0.elapsed().as_secs_f64();
    summary.recording = names.join(", ");
    console.say(&summary_text(&summary));
    if let Some(path) = &cfg.summary_json {
        let json = serde_json::to_string_pretty(&summary).expect("the summary serializes");
        std::fs::write(path, json + "\n")
            .with_context(|| format!("writing {}", path.display()))
            .map_err(Failure::Runtime)?;
    }
    if let Some(path) = &cfg.sinks.save {
        let mut text = format!("recording: {0}  (open it with: rerun {0})", path.display());
        if !cfg.sinks.spawn && cfg.sinks.connect.is_none() {
            text.push_str("\n  no viewer here? `pip install rerun-sdk==0.36.3` gives you `rerun`");
        }
        console.say(&text);
    }
    Ok(match summary.result {
        Outcome::Reached => ExitCode::SUCCESS,
        Outcome::Interrupted => ExitCode::from(130),
        Outcome::Unreachable | Outcome::Timeout => ExitCode::from(1),
    })
}

/// Prints what a user watching the run wants to know as it happens: every
/// failed matching check and every level-set update.
struct Console {
    to_stderr: bool,
}

impl Console {
    /// One message; a closed pipe is not worth a panic.
    fn say(&self, text: &str) {
        use std::io::Write;
        let _ = if self.to_stderr {
            writeln!(std::io::stderr(), "{text}")
        } else {
            writeln!(std::io::stdout(), "{text}")
        };
    }
}

impl Observer for Console {
    fn matching(&mut self, _sim: &Simulation, ev: &MatchingEvent) {
        if !ev.check.pass || ev.attempt > 0 {
            self.say(&format!("  t={:6.0}s {}", ev.t, ev.text()));
        }
    }
    fn level_set(&mut self, sim: &Simulation, reason: UpdateReason, ms: f64) {
        let p = sim.state().position();
        let what = if reason == UpdateReason::Initial {
            "computed"
        } else {
            "recomputed"
        };
        self.say(&format!(
            "  t={:6.0}s level set {what} at north {:.0} m, east {:.0} m ({ms:.0} ms)",
            sim.time(),
            p.x,
            p.y
        ));
    }
}

fn summary_text(s: &sim::Summary) -> String {
    format!(
        "{}: {:?} after {} steps ({:.0} s simulated, {:.1} s wall)\n  \
         path {:.0} m, min clearance {:.1} m, collisions {}, {:.1} m from the goal\n  \
         level-set updates {} (median {:.0} ms), matching failures {}, \
         replan median {:.1} ms / p99 {:.1} ms",
        s.scenario,
        s.result,
        s.steps,
        s.sim_time_s,
        s.wall_time_s,
        s.path_length_m,
        s.min_clearance_m,
        s.collisions,
        s.final_distance_to_goal_m,
        s.level_set_updates,
        s.level_set_ms_median,
        s.matching_failures,
        s.replan_ms_median,
        s.replan_ms_p99
    )
}
