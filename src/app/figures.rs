//! `rhplan figures`: the paper's Figures 2–6 as recordings.
//!
//! One run of the scenario is made without recording to find the moments
//! (the first failed matching check, the circumvention of a newly sensed
//! obstacle). A second, identical run (same scenario, same seed) is then
//! recorded into five streams at once. Each stream stops at its figure's
//! moment, so the viewer's latest time *is* the figure, and each carries a
//! blueprint that opens on that figure's view ([`crate::viz::figures`]).

use std::path::Path;
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::{bail, Context};

use super::Failure;
use crate::config::{Assets, Scenario};
use crate::grid::Pos;
use crate::map::near_land::NearLand;
use crate::paths;
use crate::sim::{
    self, Action, Each, MatchingEvent, Observer, Outcome, RunOptions, Simulation, StepReport,
    UpdateReason,
};
use crate::viz::figures::{Cut, Figure, Moments};
use crate::viz::layout::send_vertical;
use crate::viz::sinks::{self, RecordingStream};
use crate::viz::Scenery;
/// Newly sensed obstacle cells lie this far from any prior land, at least
/// (closer ones are bank corrections, not obstacles).
const OBSTACLE_MARGIN_M: f64 = 5.0;

/// Finds the figure moments (first pass).
struct MomentFinder {
    near_prior: NearLand,
    first_fail: Option<(u64, Pos)>,
    updates: u32,
    /// (step, global-path distance, clearance, range, position) of
    /// circumvention candidates.
    candidates: Vec<(u64, f64, f64, f64, Pos)>,
    step_failed: bool,
    range: f64,
}

impl MomentFinder {
    /// Newly sensed obstacle cells (belief land far from prior land) within
    /// the sensor range of `p`.
    fn new_obstacles(&self, sim: &Simulation, p: Pos) -> Vec<Pos> {
        let land = sim.belief().land().shape();
        let belief = sim.belief();
        let h = land.cell();
        let reach = (self.range / h).ceil() as isize;
        let mut out = Vec::new();
        let Some((r0, c0)) = land.cell_of(p) else {
            return out;
        };
        for dr in -reach..=reach {
            for dc in -reach..=reach {
                let (r, c) = (r0 as isize + dr, c0 as isize + dc);
                if !land.contains(r, c) {
                    continue;
                }
                let (r, c) = (r as usize, c as usize);
                if belief.is_land(r, c)
                    && self.near_prior.distance(r, c) as f64 > OBSTACLE_MARGIN_M
                    && (land.center(r, c) - p).norm() <= self.range
                {
                    out.push(land.center(r, c));
                }
            }
        }
        out
    }
}

impl Observer for MomentFinder {
    fn sensed(&mut self, _sim: &Simulation, _scan: &crate::sensor::Scan, _c: &[(usize, usize)]) {
        self.step_failed = false;
    }
    fn level_set(&mut self, _sim: &Simulation, reason: UpdateReason, _ms: f64) {
        if reason != UpdateReason::Initial {
            self.updates += 1;
        }
    }
    fn matching(&mut self, sim: &Simulation, ev: &MatchingEvent) {
        if !ev.check.pass {
            self.step_failed = true;
            if ev.action == Action::UpdateLevelSet && self.first_fail.is_none() {
                self.first_fail = Some((ev.step, sim.state().position()));
            }
        }
    }
    fn step(&mut self, sim: &Simulation, rep: &StepReport) {
        if self.updates > 0 || self.step_failed || !rep.check.pass {
            return;
        }
        let p = rep.start.position();
        let obstacles = self.new_obstacles(sim, p);
        if obstacles.is_empty() {
            return;
        }
        // The global path on the (old) Q, as far as the sensor reaches.
        let global = sim.level_set().descent_path(p, 1.0, self.range);
        let through = obstacles
            .iter()
            .flat_map(|&o| {
                global
                    .windows(2)
                    .map(move |w| segment_distance(o, w[0], w[1]))
            })
            .fold(f64::INFINITY, f64::min);
        let clearance = obstacles
            .iter()
            .flat_map(|&o| {
                rep.plan
                    .samples
                    .iter()
                    .map(move |s| (s.x.position() - o).norm())
            })
            .fold(f64::INFINITY, f64::min);
        let range = obstacles
            .iter()
            .map(|&o| (o - p).norm())
            .fold(f64::INFINITY, f64::min);
        self.candidates
            .push((rep.step, through, clearance, range, p));
    }
}

fn segment_distance(p: Pos, a: Pos, b: Pos) -> f64 {
    let ab = b - a;
    let t = if ab.norm_squared() > 0.0 {
        ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + ab * t - p).norm()
}

/// The scenario as the paper runs it: the matching policy, the paper's
/// condition (6) alone, since the figures mirror the paper's.
pub fn as_in_the_paper(scenario: &Scenario) -> Scenario {
    let mut s = scenario.clone();
    s.replanning.policy = crate::config::Policy::Matching;
    s
}

/// Runs the scenario once, unrecorded, and picks the moments (on the
/// scenario [`as_in_the_paper`]).
pub fn find_moments(scenario: &Scenario, assets: Assets) -> anyhow::Result<Moments> {
    let scenario = &as_in_the_paper(scenario);
    let near_prior = NearLand::new(&assets.prior, OBSTACLE_MARGIN_M + 1.0);
    let range = scenario.sensor.range;
    let mut sim = scenario.simulation(assets)?;
    let mut finder = MomentFinder {
        near_prior,
        first_fail: None,
        updates: 0,
        candidates: Vec::new(),
        step_failed: false,
        range,
    };
    let summary = sim::run(&mut sim, &mut finder, RunOptions::default());
    let Some((fail_step, fail_pos)) = finder.first_fail else {
        bail!(
            "scenario {}: the matching condition never failed on a stale level set, so there is no Fig. 3/4 moment",
            scenario.name
        );
    };
    // Circumvention: the global path on the old Q runs into a newly sensed
    // obstacle's near-land band (within 6 m of it) while the local trajectory
    // keeps clearly farther away. Of the first run of such steps, the one
    // whose global path comes closest.
    let through: Vec<_> = finder
        .candidates
        .iter()
        .filter(|c| c.1 <= 6.0 && c.1 + 2.0 < c.2)
        .collect();
    let first_run: Vec<_> = through
        .iter()
        .enumerate()
        .take_while(|(i, c)| *i == 0 || c.0 == through[i - 1].0 + 1)
        .map(|(_, c)| **c)
        .collect();
    let best = first_run
        .iter()
        .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))
        .with_context(|| {
            format!(
                "scenario {}: no newly sensed obstacle lay near the old global path before the first update, so there is no Fig. 5 moment",
                scenario.name
            )
        })?;
    Ok(Moments {
        fail_step,
        fail_pos,
        circumvent_step: best.0,
        circumvent_pos: best.4,
        circumvent_global_m: best.1,
        circumvent_clearance_m: best.2,
        circumvent_range_m: best.3,
        summary,
    })
}

/// What [`record_figures`] did.
#[derive(Clone, Debug)]
pub struct FiguresReport {
    /// The moments the figures end at.
    pub moments: Moments,
    /// Logging errors per figure (empty when all went well).
    pub errors: Vec<(Figure, String)>,
}

/// Records the five figures; `stream` opens each figure's recording, and
/// each gets its figure's blueprint. The run is the scenario
/// [`as_in_the_paper`].
pub fn record_figures(
    scenario: &Scenario,
    assets: Assets,
    mut stream: impl FnMut(Figure) -> anyhow::Result<RecordingStream>,
) -> anyhow::Result<FiguresReport> {
    let scenario = &as_in_the_paper(scenario);
    let extent = assets.truth.extent();
    let moments = find_moments(scenario, assets.clone())?;
    let (mut sim, scenery) = Scenery::simulation(scenario.clone(), assets)?;
    let mut cuts = Vec::new();
    for fig in Figure::ALL {
        let rec = stream(fig)?;
        let views = fig.views(&moments, extent);
        send_vertical(&rec, &views, &[4.0, 1.0], paths::STEP)?;
        cuts.push(Cut::new(fig, rec, Arc::clone(&scenery), moments.clone()));
    }
    scenery.release_imagery();
    let mut all = Each(cuts.iter_mut().map(|c| c as &mut dyn Observer).collect());
    let summary = sim::run(
        &mut sim,
        &mut all,
        RunOptions {
            stop: Some(super::signals::stop()),
            ..RunOptions::default()
        },
    );
    let stopped = summary.result == Outcome::Interrupted && super::signals::stopped();
    if !stopped
        && (summary.result != moments.summary.result || summary.steps != moments.summary.steps)
    {
        bail!("the recorded run differs from the first one: the planner is not deterministic");
    }
    let errors = cuts
        .iter()
        .filter_map(|c| c.error().map(|e| (c.figure(), e.to_owned())))
        .collect();
    Ok(FiguresReport { moments, errors })
}

/// True when the whole run behind the figures reached the goal.
pub fn reached(report: &FiguresReport) -> bool {
    report.moments.summary.result == Outcome::Reached
}

/// `rhplan figures`: the paper's Figures 2–6 as recordings in `out`.
pub fn figures(out: &Path, spec: &str, memory_limit: Option<&str>) -> Result<ExitCode, Failure> {
    let args = super::cli::ScenarioArgs {
        scenario: spec.to_owned(),
        sets: Vec::new(),
        seed: None,
        policy: None,
        level_set_update: None,
    };
    let (scenario, assets) = super::args::scenario_and_assets(&args).map_err(Failure::Input)?;
    super::args::check_budget(memory_limit, &scenario, assets.as_ref(), true, 1)
        .map_err(Failure::Input)?;
    let assets = match assets {
        Some(a) => a,
        None => scenario.load_assets().map_err(Failure::Input)?,
    };
    std::fs::create_dir_all(out)
        .with_context(|| format!("creating {}", out.display()))
        .map_err(Failure::Runtime)?;
    let path = |f: Figure| out.join(format!("{}.rrd", f.name()));
    let remove_partials = || {
        for f in Figure::ALL {
            let _ = std::fs::remove_file(sinks::partial_path(&path(f)));
        }
    };
    // A signal while the figures are written stops the run; the partial
    // files are then removed (figures of a run cut short would show other
    // moments than their captions say).
    let writing = super::signals::writing();
    let mut writes = Vec::new();
    let report = record_figures(&scenario, assets, |f| {
        let (rec, w) = sinks::file_stream(&sinks::partial_path(&path(f)))?;
        writes.push((f, w));
        Ok(rec)
    });
    if super::signals::stopped() {
        remove_partials();
        outln!(
            "interrupted ({}): no figures written",
            super::signals::name()
        );
        return Ok(ExitCode::from(super::signals::exit_code()));
    }
    drop(writing);
    let report = report.map_err(Failure::Runtime)?;
    if let Some((f, e)) = writes.iter().find_map(|(f, w)| w.error().map(|e| (f, e))) {
        remove_partials();
        return Err(Failure::Runtime(anyhow::anyhow!(
            "recording {} failed: {e}",
            f.name()
        )));
    }
    if let Some((f, e)) = report.errors.first() {
        return Err(Failure::Runtime(anyhow::anyhow!(
            "recording {} failed: {e}",
            f.name()
        )));
    }
    let m = &report.moments;
    for f in Figure::ALL {
        let final_path = path(f);
        sinks::publish(&final_path)
            .with_context(|| format!("writing {}", final_path.display()))
            .map_err(Failure::Runtime)?;
        let when = match f {
            Figure::Fig2 => "at the start".to_owned(),
            Figure::Fig3 => format!("step {}, first check", m.fail_step),
            Figure::Fig4 => format!("step {}, after the update", m.fail_step),
            Figure::Fig5 => format!("step {}", m.circumvent_step),
            Figure::Fig6 => format!("{} steps, {:?}", m.summary.steps, m.summary.result),
        };
        outln!("{}  ({when}): {}", final_path.display(), f.caption());
    }
    outln!("open one with: rerun {}", path(Figure::Fig3).display());
    Ok(ExitCode::SUCCESS)
}
