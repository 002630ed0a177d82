//! `rhplan`: parse the command line, build the run, report.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use clap::Parser;

use rhplan::cli::{
    BatchArgs, Cli, Command, CompareArgs, LevelsetArgs, RunArgs, ScenarioArgs, ScenarioCommand,
    SinkArgs,
};
use rhplan::config::{self, LevelSetUpdate, Policy, Scenario};
use rhplan::sim::{
    self, Action, Each, MatchingEvent, Observer, Outcome, RunOptions, Simulation, UpdateReason,
};
use rhplan::viz::{blueprint::blueprint, paths, RerunObserver};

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
        Command::Compare(args) => compare(args),
        Command::Batch(args) => batch(args),
        Command::Replay { recording, save } => replay(&recording, save.as_deref()),
        Command::Inspect { recording } => inspect(&recording),
        Command::Scenarios => {
            for name in config::builtin_names() {
                let s = Scenario::builtin(name).expect("built-in scenarios are valid");
                println!("{name}\t{}", s.description);
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Scenario { what } => match what {
            ScenarioCommand::Show { name, sets } => Scenario::resolve(&name, &sets)
                .map(|s| {
                    print!("{}", s.annotated_toml());
                    ExitCode::SUCCESS
                })
                .map_err(Failure::Input),
            ScenarioCommand::Doc => {
                print!("{}", Scenario::reference_markdown());
                Ok(ExitCode::SUCCESS)
            }
        },
        Command::Generate {
            out,
            scenario,
            river,
        } => generate(out, scenario, river),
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

/// `rhplan generate`.
fn generate(
    out: Option<PathBuf>,
    scenario: Option<String>,
    river: Option<u64>,
) -> Result<ExitCode, Failure> {
    use rhplan::generate;
    if let Some(seed) = river {
        let dir = out.unwrap_or_else(|| PathBuf::from(format!("random-{seed}")));
        let r = generate::random_river(&generate::RiverSpec::random(seed));
        r.write(&dir).map_err(Failure::Runtime)?;
        println!(
            "wrote {0}/imagery.png, truth.png and scenario.toml (run it: rhplan run --scenario {0}/scenario.toml)",
            dir.display()
        );
        return Ok(ExitCode::SUCCESS);
    }
    let names: Vec<&str> = match &scenario {
        Some(n) if generate::BUILTIN_PICTURES.contains(&n.as_str()) => vec![n.as_str()],
        Some(n) => {
            return Err(Failure::Input(anyhow::anyhow!(
                "--scenario {n}: no generator; built-in pictures: {}",
                generate::BUILTIN_PICTURES.join(", ")
            )))
        }
        None => generate::BUILTIN_PICTURES.to_vec(),
    };
    if out.is_some() && names.len() > 1 {
        return Err(Failure::Input(anyhow::anyhow!(
            "--out needs --scenario NAME (one scenario per directory)"
        )));
    }
    for name in names {
        let dir = out
            .clone()
            .unwrap_or_else(|| Path::new("assets").join(name));
        generate::write_builtin(name, &dir).map_err(Failure::Runtime)?;
        println!("wrote {}/imagery.png and truth.png", dir.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// The error and its causes on one line.
fn chain(e: &anyhow::Error) -> String {
    e.chain()
        .map(|c| c.to_string())
        .collect::<Vec<_>>()
        .join(": ")
}

/// The scenario the flags name, with `--set`, `--seed`, `--policy` and
/// `--level-set-update` applied and validated.
fn scenario_from(a: &ScenarioArgs) -> anyhow::Result<Scenario> {
    let mut s = Scenario::resolve(&a.scenario, &a.sets)?;
    if let Some(seed) = a.seed {
        s.seed = seed;
    }
    if let Some(p) = &a.policy {
        s.replanning.policy = p
            .parse::<Policy>()
            .map_err(|e| anyhow::anyhow!("--policy {p}: {e}"))?;
    }
    if let Some(u) = &a.level_set_update {
        s.replanning.level_set_update = u
            .parse::<LevelSetUpdate>()
            .map_err(|e| anyhow::anyhow!("--level-set-update {u}: {e}"))?;
    }
    Ok(s)
}

/// An output file can be written: not a directory, in a directory that exists.
fn check_output_file(flag: &str, path: &Path) -> anyhow::Result<()> {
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
    Ok(())
}

/// A validated `run`.
struct RunConfig {
    scenario: Scenario,
    pace: Option<f64>,
    max_steps: Option<u64>,
    summary_json: Option<PathBuf>,
    track_csv: Option<PathBuf>,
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
        let scenario = scenario_from(&args.scenario)?;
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
            ("--track-csv", &args.track_csv),
        ] {
            if let Some(path) = path {
                check_output_file(flag, path)?;
            }
        }
        let sinks = Sinks::resolve(&args.sink, &scenario.name);
        Ok(Self {
            scenario,
            pace: args.pace,
            max_steps: args.max_steps,
            summary_json: args.summary_json,
            track_csv: args.track_csv,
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

/// The recording streams of a run: the saved file (or stdout), whose
/// failure is the run's, and the live viewers, whose failure (a viewer
/// closed mid-run) is only a warning. Both carry the same recording id.
struct Streams {
    primary: Option<rerun::RecordingStream>,
    live: Option<rerun::RecordingStream>,
    names: Vec<String>,
}

fn open_stream(sinks: &Sinks) -> anyhow::Result<Streams> {
    use rerun::sink::{FileSink, GrpcSink, LogSink};
    let id = format!(
        "rhplan-{:x}",
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0)
    );
    let builder = || {
        rerun::RecordingStreamBuilder::new("rhplan")
            .recording_id(id.clone())
            .with_blueprint(blueprint())
    };
    if sinks.stdout {
        return Ok(Streams {
            primary: Some(builder().stdout()?),
            live: None,
            names: vec!["stdout".into()],
        });
    }
    let mut names = Vec::new();
    let mut primary = None;
    if let Some(path) = &sinks.save {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        let tmp = partial_path(path);
        let sink = FileSink::new(&tmp).with_context(|| format!("opening {}", tmp.display()))?;
        primary = Some(builder().set_sinks((sink,))?);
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
    let mut out: Vec<Box<dyn LogSink>> = Vec::new();
    for url in urls {
        out.push(Box::new(GrpcSink::new(proxy_uri(&url)?)));
        names.push(url);
    }
    let live = if out.is_empty() {
        None
    } else {
        Some(builder().set_sinks(out)?)
    };
    Ok(Streams {
        primary,
        live,
        names,
    })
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
        check_output_file("--out", &a.out)?;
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

fn run(args: RunArgs) -> Result<ExitCode, Failure> {
    let cfg = RunConfig::from_cli(args).map_err(Failure::Input)?;
    let assets = cfg.scenario.load_assets().map_err(Failure::Input)?;
    let signals = Signals::install()
        .context("installing the signal handlers")
        .map_err(Failure::Runtime)?;
    let console = Console::new(cfg.sinks.stdout, true);
    let summary = recorded_run(
        cfg.scenario.clone(),
        assets,
        &cfg.sinks,
        RunOptions {
            pace: cfg.pace,
            stop: Some(&signals.stop),
            max_steps: cfg.max_steps,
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

/// Writes `value` as pretty JSON.
fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<(), Failure> {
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
    let mut sim = Simulation::new(scenario, assets).map_err(Failure::Input)?;
    let streams = open_stream(sinks).map_err(Failure::Runtime)?;
    let names = streams.names;
    let mut primary = streams.primary.map(RerunObserver::new);
    let mut live = streams
        .live
        .map(|s| RerunObserver::new(s).with_flush_timeout(Duration::from_secs(2)));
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
        std::fs::rename(&tmp, path)
            .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
            .map_err(Failure::Runtime)?;
    }
    summary.wall_time_s = wall0.elapsed().as_secs_f64();
    summary.recording = names.join(", ");
    console.say(&summary_text(&summary));
    if let Some(path) = &sinks.save {
        let mut text = format!("recording: {0}  (open it with: rerun {0})", path.display());
        if !sinks.spawn && sinks.connect.is_none() {
            text.push_str("\n  no viewer here? `pip install rerun-sdk==0.36.3` gives you `rerun`");
        }
        console.say(&text);
    }
    Ok(summary)
}

/// `rhplan compare`: the replanning policies ([`Policy::COMPARED`]) on one
/// scenario, one recording each, and the table.
fn compare(a: CompareArgs) -> Result<ExitCode, Failure> {
    let base = scenario_from(&a.scenario).map_err(Failure::Input)?;
    if a.out.is_file() {
        return Err(Failure::Input(anyhow::anyhow!(
            "--out {}: is a file; give a directory",
            a.out.display()
        )));
    }
    if let Some(path) = &a.summary_json {
        check_output_file("--summary-json", path).map_err(Failure::Input)?;
    }
    let assets = base.load_assets().map_err(Failure::Input)?;
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("creating {}", a.out.display()))
        .map_err(Failure::Runtime)?;
    let mut rows = Vec::new();
    for policy in Policy::COMPARED {
        let mut s = base.clone();
        s.replanning.policy = policy;
        let file = format!("{}-{}.rrd", s.name, policy.to_string().replace('=', "-"));
        let sinks = Sinks {
            save: Some(a.out.join(file)),
            connect: None,
            spawn: false,
            stdout: false,
        };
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
    }
    print!("\n{}", compare_table(&rows));
    if let Some(path) = &a.summary_json {
        write_json(path, &rows)?;
    }
    Ok(ExitCode::SUCCESS)
}

/// `rhplan batch`.
fn batch(a: BatchArgs) -> Result<ExitCode, Failure> {
    use rhplan::batch::{self, Aggregate};
    let input = || -> anyhow::Result<Vec<anyhow::Result<Scenario>>> {
        if a.count == 0 || a.count > 100_000 {
            bail!("--count {}: must be between 1 and 100000", a.count);
        }
        if a.jobs == Some(0) {
            bail!("--jobs 0: must be at least 1");
        }
        check_output_file("--csv", &a.csv)?;
        if let Some(p) = &a.summary_json {
            check_output_file("--summary-json", p)?;
        }
        let policy = a
            .policy
            .as_deref()
            .map(|p| {
                p.parse::<Policy>()
                    .map_err(|e| anyhow::anyhow!("--policy {p}: {e}"))
            })
            .transpose()?;
        let make = |k: u64| -> anyhow::Result<Scenario> {
            let seed = a.seed.checked_add(k).context("--seed: seeds overflow")?;
            let mut s = match &a.scenario {
                Some(name) => Scenario::resolve(name, &a.sets)?,
                None => Scenario::resolve(&format!("random-{seed}"), &a.sets)?,
            };
            s.seed = seed;
            if let Some(p) = policy {
                s.replanning.policy = p;
            }
            Ok(s)
        };
        // Bad flags or a bad scenario file fail at once, not in every row.
        make(0)?;
        Ok((0..a.count as u64).map(make).collect())
    };
    let scenarios = input().map_err(Failure::Input)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.jobs.unwrap_or(0))
        .build()
        .context("starting the thread pool")
        .map_err(Failure::Runtime)?;
    let n = scenarios.len();
    let bar = {
        use std::io::IsTerminal;
        std::io::stderr().is_terminal().then(|| {
            let bar = indicatif::ProgressBar::new(n as u64);
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "[{elapsed_precise}] {bar:40} {pos}/{len} runs · eta {eta} · {msg}",
                )
                .expect("the template is valid"),
            );
            bar
        })
    };
    let finished = std::sync::atomic::AtomicUsize::new(0);
    let failures = std::sync::atomic::AtomicUsize::new(0);
    let done = |row: &batch::Row| {
        use std::sync::atomic::Ordering::Relaxed;
        let k = finished.fetch_add(1, Relaxed) + 1;
        let s = &row.summary;
        let bad = !row.error.is_empty() || s.collisions > 0 || s.result != Outcome::Reached;
        let fails = failures.fetch_add(usize::from(bad), Relaxed) + usize::from(bad);
        let line = if row.error.is_empty() {
            format!(
                "[{k}/{n}] {} seed {} {}: {:?} in {} steps, {} updates, {} collisions, path {:.0} m ({:.2}× shortest)",
                s.scenario, s.seed, s.policy, s.result, s.steps, s.level_set_updates,
                s.collisions, s.path_length_m, row.path_ratio
            )
        } else {
            format!("[{k}/{n}] run {}: error: {}", row.index, row.error)
        };
        match &bar {
            Some(b) => {
                if bad {
                    b.println(&line);
                }
                b.set_message(format!("{fails} not reached"));
                b.inc(1);
            }
            None => println!("{line}"),
        }
    };
    let rows = pool.install(|| batch::run_all(scenarios, &done));
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    std::fs::write(&a.csv, batch::csv(&rows))
        .with_context(|| format!("writing {}", a.csv.display()))
        .map_err(Failure::Runtime)?;
    let agg = Aggregate::of(&rows);
    println!("\n{}\nrows: {}", agg.table(), a.csv.display());
    if let Some(p) = &a.summary_json {
        write_json(p, &agg)?;
    }
    Ok(ExitCode::SUCCESS)
}

/// `rhplan replay`: re-runs the recorded scenario on the recorded maps and
/// compares the executed tracks (exit 0 when identical, 1 when not).
fn replay(path: &Path, save: Option<&Path>) -> Result<ExitCode, Failure> {
    if let Some(out) = save {
        check_output_file("--save", out).map_err(Failure::Input)?;
    }
    let rec = rhplan::rrd::read(path).map_err(Failure::Input)?;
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
        pace: None,
        stop: None,
        max_steps,
    };
    let dir = std::env::temp_dir().join(format!("rhplan-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir)
        .with_context(|| format!("creating {}", dir.display()))
        .map_err(Failure::Runtime)?;
    let track = dir.join("track.csv");
    let sinks = Sinks {
        save: save.map(Path::to_path_buf),
        connect: None,
        spawn: false,
        stdout: false,
    };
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
fn inspect(path: &Path) -> Result<ExitCode, Failure> {
    let rec = rhplan::rrd::read(path).map_err(Failure::Input)?;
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

/// The `rhplan compare` table.
fn compare_table(rows: &[sim::Summary]) -> String {
    let mut out = format!(
        "{:<15} {:>11} {:>8} {:>9} {:>11} {:>9} {:>14} {:>10} {:>6}\n",
        "policy",
        "result",
        "updates",
        "failures",
        "update time",
        "path",
        "min clearance",
        "collisions",
        "steps"
    );
    for s in rows {
        out.push_str(&format!(
            "{:<15} {:>11} {:>8} {:>9} {:>9.2} s {:>7.0} m {:>12.1} m {:>10} {:>6}\n",
            s.policy,
            format!("{:?}", s.result).to_lowercase(),
            s.level_set_updates,
            s.matching_failures,
            s.level_set_update_ms_total / 1e3,
            s.path_length_m,
            s.min_clearance_m,
            s.collisions,
            s.steps
        ));
    }
    out
}

/// Prints what a user watching the run wants to know as it happens: every
/// failed matching check and every level-set update.
struct Console {
    to_stderr: bool,
    /// The progress bar, on a terminal (stderr) only.
    progress: Option<indicatif::ProgressBar>,
}

impl Console {
    /// A console on stdout (or stderr), with a progress bar when stderr is
    /// a terminal and `progress` is asked for.
    fn new(to_stderr: bool, progress: bool) -> Self {
        use std::io::IsTerminal;
        let progress = (progress && std::io::stderr().is_terminal()).then(|| {
            let bar = indicatif::ProgressBar::new(1000);
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "{spinner} [{elapsed_precise}] {bar:30} {percent:>3}% to the goal · {msg}",
                )
                .expect("the template is valid"),
            );
            bar
        });
        Self {
            to_stderr,
            progress,
        }
    }

    /// One message; a closed pipe is not worth a panic.
    fn say(&self, text: &str) {
        use std::io::Write;
        let write = || {
            let _ = if self.to_stderr {
                writeln!(std::io::stderr(), "{text}")
            } else {
                writeln!(std::io::stdout(), "{text}")
            };
        };
        match &self.progress {
            Some(bar) => bar.suspend(write),
            None => write(),
        }
    }
}

impl Observer for Console {
    fn matching(&mut self, _sim: &Simulation, ev: &MatchingEvent) {
        // Checks the policy ignores (every step under `never`) are counted
        // in the summary, not printed.
        if ev.action == Action::ApplyUnchecked {
            return;
        }
        if !ev.check.pass || ev.attempt > 0 {
            self.say(&format!("  t={:6.0}s {}", ev.t, ev.text()));
        }
    }
    fn level_set(&mut self, sim: &Simulation, reason: UpdateReason, ms: f64) {
        // Scheduled updates (`every-step`, `periodic`) are counted, not printed.
        if reason == UpdateReason::Scheduled {
            return;
        }
        let p = sim.state().position();
        let what = if reason == UpdateReason::Initial {
            "computed"
        } else {
            "recomputed"
        };
        let how = match (reason, sim.last_update()) {
            (UpdateReason::Initial, _) | (_, None) => String::new(),
            (_, Some(u)) => match u.full_recompute {
                None => format!(
                    ", repaired {} of {} cells",
                    u.recomputed_cells,
                    sim.level_set().q().len()
                ),
                Some(why) => format!(", full: {why}"),
            },
        };
        self.say(&format!(
            "  t={:6.0}s level set {what} at north {:.0} m, east {:.0} m ({ms:.0} ms{how})",
            sim.time(),
            p.x,
            p.y
        ));
    }
    fn step(&mut self, sim: &Simulation, rep: &sim::StepReport) {
        let Some(bar) = &self.progress else { return };
        let goal = sim.scenario().goal();
        let total = (sim.scenario().start() - goal).norm().max(1e-9);
        let left = (sim.state().position() - goal).norm();
        bar.set_position((1000.0 * (1.0 - left / total)).clamp(0.0, 1000.0) as u64);
        let st = sim.stats();
        bar.set_message(format!(
            "step {} · t {:.0} s · {:.0} m left · {} updates · {} failed checks · replan {:.1} ms",
            rep.step,
            sim.time(),
            left,
            st.level_set_updates,
            st.matching_failures,
            rep.times.replan_ms
        ));
    }
    fn finish(&mut self, _sim: &Simulation, _summary: &sim::Summary) {
        if let Some(bar) = &self.progress {
            bar.finish_and_clear();
        }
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
