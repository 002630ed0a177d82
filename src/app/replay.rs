//! `rhplan replay`: re-run what a recording holds and check it bit for bit,
//! or branch it: re-simulate up to step N, check that the run retraces the
//! recording there, change parameters and go on (a fork).
//!
//! A fork's recording carries, at [`paths::META_FORK`], what reproduces it:
//! the root scenario and every branch (step and `--set` changes), so that
//! `replay FORK.rrd` checks the fork too, and a fork of a fork keeps the
//! branches before its own step.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context};

use super::args::check_output_file;
use super::console::Console;
use super::runs::recorded_sim_run;
use super::Failure;
use crate::config::{Assets, Policy, Scenario};
use crate::planner::Sample;
use crate::rrd::Recording;
use crate::sim::{self, Fork, RunOptions};
use crate::vehicle::State;
use crate::viz::sinks::{same_file, Sinks};
use crate::viz::{ForkMeta, Scenery};

/// `rhplan replay`'s flags.
#[derive(Debug, Clone, Default)]
pub struct ReplayRequest {
    /// The recording.
    pub recording: PathBuf,
    /// Branch before this step (default 0 when there are changes).
    pub from_step: Option<u64>,
    /// `--set` changes.
    pub sets: Vec<String>,
    /// `--policy`.
    pub policy: Option<Policy>,
    /// Stop after this many steps in all.
    pub max_steps: Option<u64>,
    /// Record the re-run.
    pub save: Option<PathBuf>,
    /// `--memory-limit`.
    pub memory_limit: Option<String>,
}

/// What reproduces a branched run (the JSON block of `meta/fork`).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Lineage {
    /// The root run's scenario (TOML).
    pub base_scenario: String,
    /// The branches, by step; a branch at step 0 changes the start.
    pub branches: Vec<LineageBranch>,
    /// The recording this run branched from.
    pub parent_file: String,
    /// Its recording id.
    pub parent_recording_id: String,
}

/// One branch of a [`Lineage`].
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LineageBranch {
    /// The changes apply before this step.
    pub step: u64,
    /// `KEY=VALUE` changes, as `--set` takes them.
    pub sets: Vec<String>,
}

/// The scenario keys whose values differ between two scenarios (dotted,
/// sorted).
fn changed_keys(a: &Scenario, b: &Scenario) -> Vec<String> {
    super::diff::scenario_differences(&a.to_toml(), &b.to_toml())
        .into_iter()
        .map(|(k, _, _)| k)
        .collect()
}

/// The samples of a track CSV ([`crate::sim::Simulation::track_csv`]).
fn parse_track(csv: &str) -> anyhow::Result<Vec<Sample>> {
    let mut out = Vec::new();
    for (i, line) in csv.lines().enumerate().skip(1) {
        let v: Vec<f64> = line
            .split(',')
            .map(str::parse)
            .collect::<Result<_, _>>()
            .with_context(|| format!("the recorded track, line {}: not numbers", i + 1))?;
        if v.len() != 8 {
            bail!(
                "the recorded track, line {}: {} columns, not 8",
                i + 1,
                v.len()
            );
        }
        out.push(Sample {
            t: v[0],
            x: State {
                s: v[1],
                e: v[2],
                beta: v[3],
                psi: v[4],
                r: v[5],
            },
            u: v[6],
        });
    }
    Ok(out)
}

/// Steps a track CSV's samples were executed by: the last sample's step + 1
/// (0 for a track that is only the start).
fn steps_of_track(csv: &str) -> u64 {
    let rows = csv.lines().count().saturating_sub(1);
    if rows <= 1 {
        return 0;
    }
    csv.lines()
        .last()
        .and_then(|l| l.rsplit(',').next())
        .and_then(|s| s.parse::<u64>().ok())
        .map_or(0, |s| s + 1)
}

/// The root scenario and branches a recording was made with.
fn lineage_of(rec: &Recording) -> anyhow::Result<(Scenario, Vec<LineageBranch>)> {
    match rec.fork_json() {
        Some(json) => {
            let l: Lineage = serde_json::from_str(json).context("the recorded meta/fork")?;
            let base =
                Scenario::from_toml(&l.base_scenario).context("the recorded root scenario")?;
            Ok((base, l.branches))
        }
        None => Ok((rec.scenario()?, Vec::new())),
    }
}

/// The scenario in force after `branches` (applied in order) on `base`.
fn apply(base: &Scenario, branches: &[LineageBranch]) -> anyhow::Result<Scenario> {
    let mut s = base.clone();
    for b in branches {
        for set in &b.sets {
            s = s.with_set(set)?;
        }
    }
    Ok(s)
}

/// `rhplan replay`: exit 0 when the re-run retraces the recording (a
/// plain replay) or when the fork retraced its parent up to the branch
/// step; 1 when not.
pub fn replay(req: ReplayRequest) -> Result<ExitCode, Failure> {
    let path = req.recording.as_path();
    if let Some(out) = &req.save {
        check_output_file("--save", out).map_err(Failure::Input)?;
        if same_file(out, path) {
            return Err(Failure::Input(anyhow::anyhow!(
                "--save {}: is the recording being replayed",
                out.display()
            )));
        }
    }
    let rec = crate::rrd::read(path).map_err(Failure::Input)?;
    let ctx = |e: anyhow::Error| Failure::Input(e.context(path.display().to_string()));
    let (base, recorded_branches) = lineage_of(&rec).map_err(ctx)?;
    let Some((recorded_csv, complete)) = rec.track() else {
        return Err(ctx(anyhow::anyhow!(
            "the recording holds no track (neither meta/track nor meta/track_rows)"
        )));
    };
    let recorded = parse_track(&recorded_csv).map_err(ctx)?;
    let recorded_steps = steps_of_track(&recorded_csv);
    let mut changes = req.sets.clone();
    if let Some(p) = req.policy {
        changes.push(format!("replanning.policy=\"{p}\""));
    }
    if req.from_step.is_some() && changes.is_empty() {
        return Err(Failure::Input(anyhow::anyhow!(
            "--from-step without --set or --policy changes nothing; to check the recording, replay it without --from-step"
        )));
    }
    let new_branch = (!changes.is_empty()).then(|| LineageBranch {
        step: req.from_step.unwrap_or(0),
        sets: changes.clone(),
    });
    if let Some(b) = &new_branch {
        if b.step > recorded_steps {
            return Err(Failure::Input(anyhow::anyhow!(
                "--from-step {}: {} holds {} steps{}",
                b.step,
                path.display(),
                recorded_steps,
                if complete { "" } else { " (it did not finish)" }
            )));
        }
    }
    // The branches of this run: the recorded ones before the new branch's
    // step, then the new one.
    let mut branches: Vec<LineageBranch> = match &new_branch {
        Some(b) => recorded_branches
            .iter()
            .filter(|r| r.step < b.step)
            .cloned()
            .collect(),
        None => recorded_branches.clone(),
    };
    branches.extend(new_branch.clone());
    let (start, setups) = plan_branches(&base, &branches).map_err(Failure::Input)?;
    let assets = rec.assets(&start).map_err(ctx)?;
    super::args::check_budget(
        req.memory_limit.as_deref(),
        &start,
        Some(&assets),
        req.save.is_some(),
        1,
    )
    .map_err(Failure::Input)?;
    let last = match setups.last() {
        Some((_, s, _)) => s.clone(),
        None => start.clone(),
    };
    let from_step = branches.last().map_or(0, |b| b.step);
    let fork = Fork {
        branches: setups
            .iter()
            .map(|(at, s, label)| {
                Ok(sim::Branch {
                    at: *at,
                    setup: s.setup()?,
                    label: label.clone(),
                })
            })
            .collect::<anyhow::Result<_>>()
            .map_err(Failure::Input)?,
        parent: recorded.clone(),
        from_step,
    };
    // A plain replay stops where the recording stopped.
    let summary = rec.summary().unwrap_or_default();
    let max_steps = match &new_branch {
        Some(_) => req.max_steps,
        None => {
            // Stopped from outside, by a panic, or cut short: as far as it went.
            let stopped =
                !complete || summary["result"] == "interrupted" || summary["result"] == "crashed";
            req.max_steps.or(stopped.then_some(recorded_steps))
        }
    };
    let parent_id = rec.recording_id.clone().unwrap_or_default();
    let lineage = (!branches.is_empty()).then(|| {
        let (parent_file, parent_recording_id) = match (&new_branch, rec.fork_json()) {
            // Replaying a fork: its own parent.
            (None, Some(json)) => serde_json::from_str::<Lineage>(json)
                .map(|l| (l.parent_file, l.parent_recording_id))
                .unwrap_or_default(),
            _ => (path.display().to_string(), parent_id.clone()),
        };
        Lineage {
            base_scenario: base.to_toml(),
            branches: branches.clone(),
            parent_file,
            parent_recording_id,
        }
    });
    outln!(
        "replaying {} (scenario {}, seed {}, policy {}, {} steps{}{})",
        path.display(),
        base.name,
        base.seed,
        base.replanning.policy,
        recorded_steps,
        if complete { "" } else { ", did not finish" },
        if recorded_branches.is_empty() {
            String::new()
        } else {
            format!(
                ", a fork branched at step {}",
                recorded_branches.last().map_or(0, |b| b.step)
            )
        }
    );
    if let Some(b) = &new_branch {
        outln!("branching at step {}: {}", b.step, b.sets.join(", "));
    }
    let (sim0, scenery) = match &lineage {
        Some(l) => {
            let meta = ForkMeta {
                parent_file: l.parent_file.clone(),
                parent_recording_id: l.parent_recording_id.clone(),
                from_step,
                changes: l
                    .branches
                    .iter()
                    .map(|b| format!("step {}: {}", b.step, b.sets.join(", ")))
                    .collect(),
                json: serde_json::to_string_pretty(l).expect("a lineage serializes"),
            };
            Scenery::fork_simulation(&start, last, assets, meta)
        }
        None => Scenery::simulation(start, assets),
    }
    .map_err(Failure::Input)?;
    let sinks = Sinks::file(req.save.clone());
    let opts = RunOptions {
        max_steps,
        fork: lineage.is_some().then_some(&fork),
        ..RunOptions::default()
    };
    let (summary, sim) =
        recorded_sim_run(sim0, scenery, &sinks, opts, Console::new(false, true), None)?;
    if super::signals::stopped() {
        outln!(
            "interrupted ({}) at step {}: nothing compared{}",
            super::signals::name(),
            sim.steps(),
            req.save.as_ref().map_or(String::new(), |p| format!(
                "; {} holds the steps so far",
                p.display()
            ))
        );
        return Ok(ExitCode::from(super::signals::exit_code()));
    }
    let report = summary.fork.unwrap_or_default();
    if summary.fork.is_some_and(|r| !r.retraced_parent) {
        if let Some(out) = &req.save {
            let _ = std::fs::remove_file(out);
        }
        return Err(Failure::Runtime(anyhow::anyhow!(
            "the re-run left the recorded track at step {} (sample {}), before the branch step {from_step}: \
             this build does not reproduce the recording{}",
            report.first_difference_step.unwrap_or(0),
            report.first_difference_sample.unwrap_or(0),
            if req.save.is_some() { "; nothing was saved" } else { "" }
        )));
    }
    let replayed = sim.track_csv();
    match &new_branch {
        None => match first_difference(&recorded_csv, &replayed) {
            None => {
                outln!(
                    "track matches the recording: {} samples, bit for bit{}",
                    recorded.len(),
                    if complete {
                        ""
                    } else {
                        " (as far as the recording goes)"
                    }
                );
                Ok(ExitCode::SUCCESS)
            }
            Some(text) => {
                outln!("track DIFFERS from the recording: {text}");
                Ok(ExitCode::from(1))
            }
        },
        Some(b) => {
            if b.step > 0 {
                outln!(
                    "steps 0–{} retraced the recording bit for bit ({} samples)",
                    b.step - 1,
                    sim.track_steps().iter().filter(|&&s| s < b.step).count()
                );
            }
            match (report.first_difference_step, report.first_difference_sample) {
                (Some(step), Some(k)) => {
                    let gap = match (recorded.get(k), sim.track().get(k)) {
                        (Some(a), Some(b)) => {
                            format!(", {:.3} m apart", (a.x.position() - b.x.position()).norm())
                        }
                        _ => " (one of the two tracks ends there)".into(),
                    };
                    outln!("the fork first differs from the recording at step {step} (sample {k}{gap})");
                }
                _ => {
                    outln!("the fork's track equals the recording's: the changes did not alter it")
                }
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// A branch step, the scenario in force from it on, and its label.
type PlannedBranch = (u64, Scenario, String);

/// The scenario a run starts with (the root with the step-0 branch) and,
/// for each later branch, its step, the scenario in force from then on and
/// a label; refuses changes a run cannot take at that point.
fn plan_branches(
    base: &Scenario,
    branches: &[LineageBranch],
) -> anyhow::Result<(Scenario, Vec<PlannedBranch>)> {
    let start_branches: Vec<LineageBranch> =
        branches.iter().filter(|b| b.step == 0).cloned().collect();
    let start = apply(base, &start_branches)?;
    for key in changed_keys(base, &start) {
        if key == "map.imagery" || key == "map.truth" {
            bail!("{key} cannot change in a replay: the pictures are the recording's");
        }
    }
    let mut current = start.clone();
    let mut out = Vec::new();
    for b in branches.iter().filter(|b| b.step > 0) {
        let next = apply(&current, std::slice::from_ref(b))?;
        for key in changed_keys(&current, &next) {
            if key.starts_with("map.") || key.starts_with("mission.start") {
                bail!(
                    "{key} cannot change at step {} (only at step 0: --from-step 0)",
                    b.step
                );
            }
        }
        sim::check_branch(&current.setup()?, &next.setup()?)?;
        out.push((b.step, next.clone(), b.sets.join(", ")));
        current = next;
    }
    Ok((start, out))
}

/// Where two track CSVs first differ, and by how much they drift apart
/// ([`super::diff::track_diff`]), in words.
pub fn first_difference(recorded: &str, replayed: &str) -> Option<String> {
    let d = super::diff::track_diff(recorded, replayed);
    let f = d.first?;
    let row = |csv: &str| csv.lines().nth(f.sample + 1).unwrap_or("(none)").to_owned();
    Some(format!(
        "{} recorded samples, {} replayed; first difference at sample {} \
         (recorded `{}`, replayed `{}`); largest position difference {:.3} m",
        d.samples.0,
        d.samples.1,
        f.sample,
        row(recorded),
        row(replayed),
        d.max_gap.0
    ))
}

/// Reads a recording for `run --scenario X.rrd`: its scenario (as in force
/// at its end) and its pictures.
pub fn scenario_of_recording(path: &Path) -> anyhow::Result<(Scenario, Assets)> {
    let rec = crate::rrd::read(path)?;
    let ctx = |e: anyhow::Error| e.context(path.display().to_string());
    let scenario = rec.scenario().map_err(ctx)?;
    let assets = rec.assets(&scenario).map_err(ctx)?;
    Ok((scenario, assets))
}
