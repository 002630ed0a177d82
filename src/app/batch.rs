//! `rhplan batch`: many runs in parallel on [`crate::batch`], reported
//! row by row (or on a progress bar), then the CSV and the aggregate.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::Context;

use super::args::BatchConfig;
use super::cli::BatchArgs;
use super::runs::write_json;
use super::Failure;
use crate::batch::{self, plural, Aggregate, RunRecording};
use crate::config::{Assets, Scenario};
use crate::sim::{MatchingEvent, Observer, Simulation, StepReport, Summary, UpdateReason};
use crate::viz::sinks::{self, partial_path, Sinks};
use crate::viz::{RerunObserver, Scenery};

/// The file a run's recording is kept under in `--save-failures DIR`:
/// `SCENARIO-seedSEED.rrd` (characters other than letters, digits, `-`,
/// `_` and `.` in the name replaced by `_`).
pub fn failure_file(dir: &Path, scenario: &Scenario) -> PathBuf {
    let name: String = scenario
        .name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "-_.".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    dir.join(format!("{name}-seed{}.rrd", scenario.seed))
}

/// `--save-failures DIR`: every run is recorded to its
/// [`failure_file`]'s `.partial`, kept (renamed into place) when the run
/// failed ([`batch::failed`]), deleted when not.
struct SaveFailures {
    dir: PathBuf,
}

impl batch::Recorder for SaveFailures {
    fn open(
        &self,
        _index: usize,
        scenario: &Scenario,
        assets: &Assets,
    ) -> anyhow::Result<Box<dyn RunRecording>> {
        let path = failure_file(&self.dir, scenario);
        let scenery = Arc::new(Scenery::new(
            scenario.clone(),
            assets.imagery.clone(),
            None,
            assets.geo.clone(),
        ));
        let streams = sinks::open(&Sinks::file(Some(path.clone())), &scenery)?;
        let obs = streams.primary.context("the file stream did not open")?;
        Ok(Box::new(Kept { obs, path }))
    }
}

/// One run's recording under `--save-failures`.
struct Kept {
    obs: RerunObserver,
    path: PathBuf,
}

impl Observer for Kept {
    fn start(&mut self, sim: &Simulation) {
        self.obs.start(sim);
    }
    fn level_set(&mut self, sim: &Simulation, reason: UpdateReason, ms: f64) {
        self.obs.level_set(sim, reason, ms);
    }
    fn sensed(&mut self, sim: &Simulation, scan: &crate::sensor::Scan, changed: &[(usize, usize)]) {
        self.obs.sensed(sim, scan, changed);
    }
    fn matching(&mut self, sim: &Simulation, event: &MatchingEvent) {
        self.obs.matching(sim, event);
    }
    fn step(&mut self, sim: &Simulation, report: &StepReport) {
        self.obs.step(sim, report);
    }
    fn finish(&mut self, sim: &Simulation, summary: &Summary) {
        self.obs.finish(sim, summary);
    }
}

impl RunRecording for Kept {
    fn close(self: Box<Self>, summary: &Summary) -> anyhow::Result<String> {
        let Kept { obs, path } = *self;
        let error = obs.error().map(str::to_owned);
        drop(obs); // closes the file sink and writes its footer
        let tmp = partial_path(&path);
        if let Some(e) = error {
            anyhow::bail!("{e}; the partial file is {}", tmp.display());
        }
        // An interrupted run is no finding: its row and file are left out.
        if batch::failed(summary) && summary.result != crate::sim::Outcome::Interrupted {
            sinks::publish(&path)
                .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))?;
            Ok(path.display().to_string())
        } else {
            std::fs::remove_file(&tmp).with_context(|| format!("removing {}", tmp.display()))?;
            Ok(String::new())
        }
    }
}

/// `rhplan batch`.
pub fn batch(a: BatchArgs) -> Result<ExitCode, Failure> {
    let a = BatchConfig::from_cli(a).map_err(Failure::Input)?;
    let scenarios = a.scenarios;
    let recorder = match &a.save_failures {
        Some(dir) => {
            // Never overwrite a recording already there.
            for s in scenarios.iter().flatten() {
                let file = failure_file(dir, s);
                if file.exists() {
                    return Err(Failure::Input(anyhow::anyhow!(
                        "--save-failures {}: {} exists; move it away or choose another directory",
                        dir.display(),
                        file.display()
                    )));
                }
            }
            std::fs::create_dir_all(dir)
                .with_context(|| format!("creating {}", dir.display()))
                .map_err(Failure::Runtime)?;
            Some(SaveFailures { dir: dir.clone() })
        }
        None => None,
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.jobs)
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
    // Each row is appended and flushed as its run finishes, so an
    // interrupted batch keeps the rows it finished; the file is rewritten
    // in run order at the end. A signal from here on stops the runs at
    // their next step boundary (the unfinished ones are left out).
    let _writing = super::signals::writing();
    let stream = std::fs::File::create(&a.csv)
        .with_context(|| format!("writing {}", a.csv.display()))
        .map_err(Failure::Runtime)?;
    let stream = std::sync::Mutex::new((stream, false, None::<String>));
    let finished = std::sync::atomic::AtomicUsize::new(0);
    let failures = std::sync::atomic::AtomicUsize::new(0);
    let done = |row: &batch::Row| {
        use std::sync::atomic::Ordering::Relaxed;
        if let Ok(mut guard) = stream.lock() {
            let (file, started, error) = &mut *guard;
            let text = batch::csv(std::slice::from_ref(row));
            let text = if *started {
                text.split_once('\n')
                    .map_or("", |(_, rest)| rest)
                    .to_owned()
            } else {
                text
            };
            *started = true;
            use std::io::Write as _;
            if let Err(e) = file.write_all(text.as_bytes()).and_then(|()| file.flush()) {
                error.get_or_insert(e.to_string());
            }
        }
        let k = finished.fetch_add(1, Relaxed) + 1;
        let s = &row.summary;
        let bad = !row.error.is_empty() || batch::failed(s);
        let fails = failures.fetch_add(usize::from(bad), Relaxed) + usize::from(bad);
        let line = if row.error.is_empty() {
            let ratio = if row.path_ratio.is_finite() {
                format!(" ({:.2}× shortest)", row.path_ratio)
            } else {
                " (no true path)".into()
            };
            let kept = if s.recording.is_empty() {
                String::new()
            } else {
                format!(", recording {}", s.recording)
            };
            format!(
                "[{k}/{n}] {} seed {} {}: {:?} in {}, {}, {}, path {:.0} m{ratio}{kept}",
                s.scenario,
                s.seed,
                s.policy,
                s.result,
                plural(s.steps, "step", "steps"),
                plural(u64::from(s.level_set_updates), "update", "updates"),
                plural(u64::from(s.collisions), "collision", "collisions"),
                s.path_length_m,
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
            None => outln!("{line}"),
        }
    };
    let rec = recorder.as_ref().map(|r| r as &dyn batch::Recorder);
    let rows = pool
        .install(|| batch::run_all_recorded(scenarios, rec, Some(super::signals::stop()), &done));
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let (file, _, stream_error) = stream
        .into_inner()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    drop(file);
    if let Some(e) = stream_error {
        return Err(Failure::Runtime(anyhow::anyhow!(
            "writing {}: {e}",
            a.csv.display()
        )));
    }
    // In run order, replacing the streamed file in one rename.
    super::runs::write_text(&a.csv, &batch::csv(&rows))?;
    let agg = Aggregate::of(&rows);
    outln!("\n{}\nrows: {}", agg.table(), a.csv.display());
    if let Some(dir) = &a.save_failures {
        let kept = rows
            .iter()
            .filter(|r| !r.summary.recording.is_empty())
            .count();
        outln!(
            "recordings of the failed runs: {} in {}",
            kept,
            dir.display()
        );
    }
    if let Some(p) = &a.summary_json {
        write_json(p, &agg)?;
    }
    if super::signals::stopped() {
        outln!(
            "interrupted ({}): {} of {n} runs finished; the others are left out",
            super::signals::name(),
            rows.len()
        );
        return Ok(ExitCode::from(super::signals::exit_code()));
    }
    Ok(ExitCode::SUCCESS)
}
