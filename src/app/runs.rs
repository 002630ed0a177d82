//! The commands that run the planner: `run`, `compare`, `replay`.

use std::path::Path;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context;

use super::args::{CompareConfig, RunConfig};
use super::cli::{CompareArgs, RunArgs};
use super::console::{compare_table, summary_text, Console};
use super::{signals, Failure};
use crate::config::{self, Scenario};
use crate::sim::{self, Each, Observer, Outcome, RunOptions, Simulation};
use crate::viz::combined::{self, prefix_for, Part};
use crate::viz::sinks::{self, partial_path, Sinks};
use crate::viz::Scenery;

/// `rhplan run`: one run, recorded; exit 0 when it reached the goal, 1
/// when not, 128 + the signal when interrupted.
pub fn run(args: RunArgs) -> Result<ExitCode, Failure> {
    let mut cfg = RunConfig::from_cli(args).map_err(Failure::Input)?;
    let assets = match cfg.assets.take() {
        Some(a) => a,
        None => cfg.scenario.load_assets().map_err(Failure::Input)?,
    };
    let console = Console::new(cfg.sinks.stdout, true);
    let wall0 = Instant::now();
    let stop = signals::stop();
    let pace = cfg.pace;
    let fault = super::panics::fault_step();
    let after_step = move |sim: &Simulation| {
        if fault == Some(sim.steps()) {
            panic!(
                "injected fault after step {} ({})",
                sim.steps(),
                super::panics::FAULT_ENV
            );
        }
        if let Some(p) = pace {
            pace_until(wall0, sim.time() / p, stop);
        }
    };
    let hooked = pace.is_some() || fault.is_some();
    let name = cfg.scenario.name.clone();
    let (sim, scenery) =
        Scenery::simulation(cfg.scenario.clone(), assets).map_err(Failure::Input)?;
    let geo = scenery.geo.clone();
    let (summary, sim) = recorded_sim_run(
        sim,
        scenery,
        &cfg.sinks,
        RunOptions {
            after_step: hooked.then_some(&after_step as &dyn Fn(&Simulation)),
            stop: Some(signals::stop()),
            max_steps: cfg.max_steps,
            trace_search: cfg.debug_optimizer,
            ..RunOptions::default()
        },
        console,
        cfg.track_csv.as_deref(),
    )?;
    if let (Some(path), Some(geo)) = (&cfg.track_geojson, &geo) {
        let track: Vec<(f64, crate::grid::Pos)> =
            sim.track().iter().map(|s| (s.t, s.x.position())).collect();
        write_text(path, &crate::geo::track_geojson(geo, &name, &track))?;
    }
    if let Some(path) = &cfg.summary_json {
        write_json(path, &summary)?;
    }
    Ok(match summary.result {
        Outcome::Reached => ExitCode::SUCCESS,
        Outcome::Interrupted => ExitCode::from(signals::exit_code()),
        Outcome::Unreachable | Outcome::Timeout => ExitCode::from(1),
        Outcome::Crashed => ExitCode::from(101),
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

/// Writes `value` as pretty JSON, whole ([`write_text`]).
pub(super) fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<(), Failure> {
    let json = serde_json::to_string_pretty(value).expect("summaries serialize");
    write_text(path, &(json + "\n"))
}

/// Writes `text` whole: under a partial name renamed into place, so a
/// signal (which ends the process at once outside a run) never leaves half
/// a file.
pub(super) fn write_text(path: &Path, text: &str) -> Result<(), Failure> {
    let tmp = partial_path(path);
    std::fs::write(&tmp, text)
        .and_then(|()| sinks::publish(path))
        .inspect_err(|_| {
            let _ = std::fs::remove_file(&tmp);
        })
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
    console: Console,
    track_csv: Option<&Path>,
) -> Result<sim::Summary, Failure> {
    let (sim, scenery) = Scenery::simulation(scenario, assets).map_err(Failure::Input)?;
    recorded_sim_run(sim, scenery, sinks, opts, console, track_csv).map(|r| r.0)
}

/// [`recorded_run`] of a simulation already set up; returns the summary
/// and the simulation as it ended.
pub(super) fn recorded_sim_run(
    mut sim: Simulation,
    scenery: std::sync::Arc<Scenery>,
    sinks: &Sinks,
    opts: RunOptions,
    mut console: Console,
    track_csv: Option<&Path>,
) -> Result<(sim::Summary, Simulation), Failure> {
    let wall0 = Instant::now();
    // From here a signal stops the run at a step boundary, and the files
    // are completed; before, it ends the process at once.
    let _writing = signals::writing();
    let hurried = Sinks {
        hurry: Some(signals::stop()),
        ..sinks.clone()
    };
    let streams = sinks::open(&hurried, &scenery).map_err(Failure::Runtime)?;
    let names = streams.names;
    let written = streams.written;
    let recording = names.join(", ");
    let opts = RunOptions {
        recording: &recording,
        stop: opts.stop.or(Some(signals::stop())),
        ..opts
    };
    let mut primary = streams.primary;
    let mut live = streams.live;
    let ran = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let mut all: Vec<&mut dyn Observer> = Vec::new();
        if let Some(o) = primary.as_mut() {
            all.push(o);
        }
        if let Some(o) = live.as_mut() {
            all.push(o);
        }
        all.push(&mut console);
        sim::run(&mut sim, &mut Each(all), opts)
    }));
    let mut summary = match ran {
        Ok(summary) => summary,
        // A panic mid-run: end the recording with what happened, where.
        Err(_) => {
            let message = super::panics::last();
            sim.mark_crashed();
            let summary = sim.summary(wall0.elapsed(), &recording);
            let finished = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                for o in [primary.as_mut(), live.as_mut()].into_iter().flatten() {
                    o.crashed(&sim, &message);
                    o.finish(&sim, &summary);
                }
            }));
            console.say(&format!(
                "rhplan: error: the run crashed at step {}: {message}",
                sim.steps()
            ));
            if finished.is_err() {
                return Err(Failure::Runtime(anyhow::anyhow!(
                    "the run crashed at step {} and its recording could not be finished; \
                     the partial file holds the steps before it",
                    sim.steps()
                )));
            }
            summary
        }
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
                   // A failed write's cause (a full disk, a closed pipe) before the
                   // logging error it led to.
    let log_error = written.and_then(|w| w.error()).or(log_error);
    if sinks.stdout {
        if let Some(e) = &log_error {
            return Err(Failure::Runtime(anyhow::anyhow!(
                "the recording on standard output is incomplete: {e}"
            )));
        }
    }
    // The recording first: a CSV that cannot be written must not strand a
    // complete recording under its partial name.
    if let Some(path) = &sinks.save {
        let tmp = partial_path(path);
        if let Some(e) = &log_error {
            return Err(Failure::Runtime(anyhow::anyhow!(
                "the recording failed: {e}; {0} keeps the steps written before \
                 (`rhplan recover {0}` makes it a complete recording)",
                tmp.display()
            )));
        }
        sinks::publish(path)
            .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
            .map_err(Failure::Runtime)?;
    }
    if let Some(path) = track_csv {
        std::fs::write(path, sim.track_csv())
            .with_context(|| {
                format!(
                    "writing {}{}",
                    path.display(),
                    sinks.save.as_ref().map_or(String::new(), |r| format!(
                        " (the recording {} is complete)",
                        r.display()
                    ))
                )
            })
            .map_err(Failure::Runtime)?;
    }
    summary.wall_time_s = wall0.elapsed().as_secs_f64();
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
    Ok((summary, sim))
}

/// `rhplan compare`: the replanning policies (`--policy`, by default
/// [`crate::config::Policy::COMPARED`]) on one scenario, one recording each, one recording
/// with every policy under its own prefix (`<scenario>-compare.rrd`), and
/// the table.
pub fn compare(a: CompareArgs) -> Result<ExitCode, Failure> {
    let mut a = CompareConfig::from_cli(a).map_err(Failure::Input)?;
    let base = a.base.clone();
    let assets = match a.assets.take() {
        Some(assets) => assets,
        None => base.load_assets().map_err(Failure::Input)?,
    };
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
        outln!("\n== policy {policy}");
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
        if signals::stopped() {
            break;
        }
    }
    if signals::stopped() {
        // The finished policies' recordings are complete (the last one
        // `interrupted`); no merged file.
        out!("\n{}", compare_table(&rows));
        outln!(
            "interrupted ({}) during policy {}; {} left out, no side-by-side file",
            signals::name(),
            rows.len(),
            a.policies.len() - rows.len()
        );
        if let Some(path) = &a.summary_json {
            write_json(path, &rows)?;
        }
        return Ok(ExitCode::from(signals::exit_code()));
    }
    let all = a.out.join(format!("{}-compare.rrd", base.name));
    // The table and the summaries even when the merge fails (its error
    // then ends the command).
    let merged = combined::write(&all, &parts);
    if merged.is_ok() {
        let prefixes: Vec<String> = parts.iter().map(|p| format!("{}/", p.prefix)).collect();
        outln!(
            "\nside by side: {0}  ({1}; open it with: rerun {0})",
            all.display(),
            prefixes.join(", ")
        );
    }
    out!("\n{}", compare_table(&rows));
    if let Some(path) = &a.summary_json {
        write_json(path, &rows)?;
    }
    merged.map_err(Failure::Runtime)?;
    Ok(ExitCode::SUCCESS)
}
