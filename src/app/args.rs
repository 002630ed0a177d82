//! Validated configurations from the raw flags of [`super::cli`]: every
//! check of a flag's value happens here, before anything runs, and fails
//! as bad input (exit 2).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};

use super::cli::{BatchArgs, CompareArgs, LevelsetArgs, RunArgs, ScenarioArgs, SinkArgs};
use crate::config::{Policy, Scenario};
use crate::grid::Grid;
use crate::input::Num;
use crate::viz::sinks::{proxy_uri, Sinks};

/// The scenario the flags name, with `--set`, `--seed`, `--policy` and
/// `--level-set-update` applied and validated.
pub fn scenario_from(a: &ScenarioArgs) -> anyhow::Result<Scenario> {
    scenario_and_assets(a).map(|(s, _)| s)
}

/// True when `spec` names a Rerun recording (by its name or its first
/// bytes), not a scenario.
pub fn is_recording(spec: &str) -> bool {
    spec.ends_with(".rrd") || crate::config::is_recording_file(Path::new(spec))
}

/// [`scenario_from`], and the pictures when the scenario comes from a
/// recording (`--scenario X.rrd`: its scenario, as in force at its end,
/// and its pictures; overrides apply on top).
pub fn scenario_and_assets(
    a: &ScenarioArgs,
) -> anyhow::Result<(Scenario, Option<crate::config::Assets>)> {
    let (mut s, assets) = if is_recording(&a.scenario) {
        let (s, assets) = super::replay::scenario_of_recording(Path::new(&a.scenario))?;
        let mut s = s;
        for set in &a.sets {
            s = s.with_set(set)?;
        }
        (s, Some(assets))
    } else {
        (Scenario::resolve(&a.scenario, &a.sets)?, None)
    };
    if let Some(seed) = a.seed {
        s.seed = seed;
    }
    if let Some(p) = a.policy {
        s.replanning.policy = p;
    }
    if let Some(u) = a.level_set_update {
        s.replanning.level_set_update = u;
    }
    Ok((s, assets))
}

/// Refuses (as bad input) a run of `scenario` whose estimated peak memory
/// ([`crate::budget::Estimate`]), `parallel` runs at once, exceeds the limit
/// (`--memory-limit`, else `RHPLAN_MEMORY_LIMIT`, else half the RAM), before
/// anything is allocated: the map's size comes from the picture headers, or
/// from `assets` when a recording supplied them. Warns on stderr when the
/// run is estimated to take more than an hour.
pub fn check_budget(
    memory_limit: Option<&str>,
    scenario: &Scenario,
    assets: Option<&crate::config::Assets>,
    recorded: bool,
    parallel: usize,
) -> anyhow::Result<()> {
    let limit = crate::budget::Limit::resolve(memory_limit)?;
    let estimate = crate::budget::Estimate::of_scenario(scenario, assets, recorded)?;
    check_estimate(estimate.as_ref(), &limit, parallel)
}

/// [`check_budget`] of an estimate already made (none: the picture is
/// refused when it is loaded).
fn check_estimate(
    estimate: Option<&crate::budget::Estimate>,
    limit: &crate::budget::Limit,
    parallel: usize,
) -> anyhow::Result<()> {
    if let Some(e) = estimate {
        e.check(limit, parallel)?;
        if let Some(w) = e.warning() {
            eprintln!("{w}");
        }
    }
    Ok(())
}

/// An output file can be written: not a directory, in a directory that exists.
pub fn check_output_file(flag: &str, path: &Path) -> anyhow::Result<()> {
    if path.is_dir() {
        bail!(
            "{flag} {}: is a directory; give a file name",
            path.display()
        );
    }
    if path.as_os_str().to_string_lossy().ends_with('/') {
        bail!(
            "{flag} {}: names a directory (it ends in /); give a file name",
            path.display()
        );
    }
    // Following a symlink: what is there must be a regular file, never a
    // device or a FIFO (a rename would replace the node itself).
    if let Ok(meta) = std::fs::metadata(path) {
        if !meta.is_file() {
            bail!(
                "{flag} {}: is not a regular file (a device, FIFO or socket); give a file name",
                path.display()
            );
        }
    }
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        if parent.exists() && !parent.is_dir() {
            bail!(
                "{flag} {}: {} is a file, not a directory",
                path.display(),
                parent.display()
            );
        }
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
pub struct RunConfig {
    /// The scenario, overrides applied.
    pub scenario: Scenario,
    /// Its pictures, when they came from a recording.
    pub assets: Option<crate::config::Assets>,
    /// `--pace`.
    pub pace: Option<f64>,
    /// `--max-steps`.
    pub max_steps: Option<u64>,
    /// `--debug-optimizer`.
    pub debug_optimizer: bool,
    /// `--summary-json`.
    pub summary_json: Option<PathBuf>,
    /// `--track-csv`.
    pub track_csv: Option<PathBuf>,
    /// `--track-geojson`.
    pub track_geojson: Option<PathBuf>,
    /// Where the recording goes.
    pub sinks: Sinks,
}

impl RunConfig {
    /// Checks the flags of `run`.
    pub fn from_cli(args: RunArgs) -> anyhow::Result<Self> {
        let (scenario, assets) = scenario_and_assets(&args.scenario)?;
        if let Some(p) = args.pace {
            if !(p.is_finite() && (1e-3..=1e6).contains(&p)) {
                bail!(
                    "--pace {}: must be a number of times real time between 0.001 and 1e6",
                    Num(p)
                );
            }
        }
        if let Some(url) = &args.sink.connect {
            proxy_uri(url)?;
        }
        for (flag, path) in [
            ("--save", &args.sink.save),
            ("--summary-json", &args.summary_json),
            ("--track-csv", &args.track_csv),
            ("--track-geojson", &args.track_geojson),
        ] {
            if let Some(path) = path {
                check_output_file(flag, path)?;
            }
        }
        if let Some(path) = &args.track_geojson {
            let geo = match &assets {
                Some(a) => a.geo.is_some(),
                None => scenario.georef()?.is_some(),
            };
            if !geo {
                bail!(
                    "--track-geojson {}: the scenario's map has no georeference (map.imagery = {:?}; a GeoTIFF in EPSG:4326 or a UTM zone has one{})",
                    path.display(),
                    scenario.map.imagery,
                    if assets.is_some() { "; a recording keeps none" } else { "" }
                );
            }
        }
        let sinks = resolve_sinks(&args.sink, &scenario.name);
        check_budget(
            args.budget.memory_limit.as_deref(),
            &scenario,
            assets.as_ref(),
            true,
            1,
        )?;
        Ok(Self {
            scenario,
            assets,
            pace: args.pace,
            max_steps: args.max_steps,
            debug_optimizer: args.debug_optimizer,
            summary_json: args.summary_json,
            track_csv: args.track_csv,
            track_geojson: args.track_geojson,
            sinks,
        })
    }
}

/// The sinks the flags ask for. With no sink flag: always save
/// `recordings/<scenario>.rrd`, and also stream to a viewer when there is a
/// screen and `rerun` on PATH.
pub fn resolve_sinks(a: &SinkArgs, scenario: &str) -> Sinks {
    if !a.is_default() {
        return Sinks {
            save: a.save.clone(),
            connect: a.connect.clone(),
            spawn: a.spawn,
            stdout: a.stdout,
            ..Sinks::default()
        };
    }
    Sinks {
        save: Some(Path::new("recordings").join(format!("{scenario}.rrd"))),
        connect: None,
        spawn: has_screen() && on_path("rerun"),
        ..Sinks::default()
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

/// A validated `compare`.
pub struct CompareConfig {
    /// The scenario (its policy is replaced by each compared one).
    pub base: Scenario,
    /// Its pictures, when they came from a recording.
    pub assets: Option<crate::config::Assets>,
    /// The policies to run, in order, each once.
    pub policies: Vec<Policy>,
    /// The recordings' directory.
    pub out: PathBuf,
    /// `--summary-json`.
    pub summary_json: Option<PathBuf>,
}

impl CompareConfig {
    /// Checks the flags of `compare`.
    pub fn from_cli(a: CompareArgs) -> anyhow::Result<Self> {
        let (base, assets) = scenario_and_assets(&ScenarioArgs {
            scenario: a.scenario,
            sets: a.sets,
            seed: a.seed,
            policy: None,
            level_set_update: a.level_set_update,
        })?;
        if a.out.is_file() {
            bail!("--out {}: is a file; give a directory", a.out.display());
        }
        if let Some(path) = &a.summary_json {
            check_output_file("--summary-json", path)?;
        }
        // One run at a time, each on a copy of the maps kept for the next.
        let limit = crate::budget::Limit::resolve(a.budget.memory_limit.as_deref())?;
        let estimate = crate::budget::Estimate::of_scenario(&base, assets.as_ref(), true)?
            .map(crate::budget::Estimate::holding_assets);
        check_estimate(estimate.as_ref(), &limit, 1)?;
        let mut policies: Vec<Policy> = Vec::new();
        for p in if a.policies.is_empty() {
            Policy::COMPARED.to_vec()
        } else {
            a.policies
        } {
            if !policies.contains(&p) {
                policies.push(p);
            }
        }
        Ok(Self {
            base,
            assets,
            policies,
            out: a.out,
            summary_json: a.summary_json,
        })
    }
}

/// A validated `batch`.
pub struct BatchConfig {
    /// One scenario per run (a row's error when it cannot be built).
    pub scenarios: Vec<anyhow::Result<Scenario>>,
    /// `--jobs` (0: the number of cores).
    pub jobs: usize,
    /// `--csv`.
    pub csv: PathBuf,
    /// `--summary-json`.
    pub summary_json: Option<PathBuf>,
    /// `--save-failures`.
    pub save_failures: Option<PathBuf>,
}

impl BatchConfig {
    /// Checks the flags of `batch` and builds its scenarios.
    pub fn from_cli(a: BatchArgs) -> anyhow::Result<Self> {
        if a.count == 0 || a.count > 100_000 {
            bail!("--count {}: must be between 1 and 100000", a.count);
        }
        if a.jobs.is_some_and(|j| j > 256) {
            bail!(
                "--jobs {}: at most 256 (each job holds a whole run's maps)",
                a.jobs.unwrap_or(0)
            );
        }
        if a.jobs == Some(0) {
            bail!("--jobs 0: must be at least 1");
        }
        check_output_file("--csv", &a.csv)?;
        if let Some(p) = &a.summary_json {
            check_output_file("--summary-json", p)?;
        }
        if let Some(dir) = &a.save_failures {
            if dir.exists() && !dir.is_dir() {
                bail!("--save-failures {}: is not a directory", dir.display());
            }
        }
        let policy = a.policy;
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
            if let Some(u) = a.level_set_update {
                s.replanning.level_set_update = u;
            }
            Ok(s)
        };
        // Bad flags or a bad scenario file fail at once, not in every row.
        make(0)?;
        let scenarios: Vec<anyhow::Result<Scenario>> = (0..a.count as u64).map(make).collect();
        // `jobs` runs at once, each as large as the largest map (one
        // scenario's seeds share a map; generated rivers differ in size).
        let parallel = a
            .jobs
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
            .min(a.count);
        let limit = crate::budget::Limit::resolve(a.budget.memory_limit.as_deref())?;
        let recorded = a.save_failures.is_some();
        let sample = if a.scenario.is_some() {
            1
        } else {
            scenarios.len()
        };
        let largest = scenarios
            .iter()
            .take(sample)
            .flatten()
            .filter_map(|s| {
                crate::budget::Estimate::of_scenario(s, None, recorded)
                    .ok()
                    .flatten()
            })
            .max_by_key(|e| e.bytes);
        check_estimate(largest.as_ref(), &limit, parallel)?;
        Ok(Self {
            scenarios,
            jobs: a.jobs.unwrap_or(0),
            csv: a.csv,
            summary_json: a.summary_json,
            save_failures: a.save_failures,
        })
    }
}

/// A validated `levelset`: the slowness grid read and checked.
pub struct LevelsetConfig {
    /// The slowness grid.
    pub slowness: Grid<f64>,
    /// The source cell (row, column).
    pub source: (usize, usize),
    /// Where Q goes.
    pub out: PathBuf,
    /// Finite-difference order (1 or 2).
    pub order: u8,
}

impl LevelsetConfig {
    /// Checks the flags of `levelset` and reads the grid.
    pub fn from_cli(a: LevelsetArgs) -> anyhow::Result<Self> {
        if !(a.cell_size.is_finite() && a.cell_size > 0.0) {
            bail!(
                "--cell-size {}: must be a positive number of meters",
                Num(a.cell_size)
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
        let g = crate::npy::read_grid(&a.slowness, a.cell_size)?;
        crate::npy::check_slowness(&a.slowness, &g)?;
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
        check_step_cost(&a.slowness, &g)?;
        check_output_file("--out", &a.out)?;
        Ok(Self {
            slowness: g,
            source: (r, c),
            out: a.out,
            order: a.order,
        })
    }
}

/// Refuses a slowness grid whose step cost `F·h` lies outside
/// [`crate::levelset::STEP_COST_RANGE`], where Q would overflow (and
/// reachable cells be written as unreachable) or underflow.
fn check_step_cost(path: &Path, g: &Grid<f64>) -> anyhow::Result<()> {
    let range = crate::levelset::STEP_COST_RANGE;
    let Some(f) = crate::levelset::max_passable_slowness(g) else {
        return Ok(());
    };
    let fh = f * g.cell();
    if range.contains(&fh) {
        return Ok(());
    }
    let (side, limit, what, fix) = if fh > *range.end() {
        ("above", *range.end(), "overflow", "down")
    } else {
        ("below", *range.start(), "underflow", "up")
    };
    bail!(
        "{}: its largest finite slowness {} × --cell-size {} is a step cost of {} per cell, {side} {}, where Q would {what}; scale the slowness or the cell size {fix}",
        path.display(),
        Num(f),
        Num(g.cell()),
        Num(fh),
        Num(limit)
    )
}
