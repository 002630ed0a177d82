//! `rhplan batch`: many runs in parallel on [`crate::batch`], reported
//! row by row (or on a progress bar), then the CSV and the aggregate.

use std::process::ExitCode;

use anyhow::Context;

use super::args::BatchConfig;
use super::cli::BatchArgs;
use super::runs::write_json;
use super::Failure;
use crate::batch::{self, Aggregate};
use crate::sim::Outcome;

/// `rhplan batch`.
pub fn batch(a: BatchArgs) -> Result<ExitCode, Failure> {
    let a = BatchConfig::from_cli(a).map_err(Failure::Input)?;
    let scenarios = a.scenarios;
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
