//! The paper's Figures 2–6 as recordings.
//!
//! One run of the scenario is made without recording to find the moments
//! (the first failed matching check, the circumvention of a newly sensed
//! obstacle). A second, identical run (same scenario, same seed) is then
//! recorded into five streams at once. Each stream stops at its figure's
//! moment, so the viewer's latest time *is* the figure, and each carries a
//! blueprint that opens on that figure's view.

use anyhow::{bail, Context};
use rerun::RecordingStream;

use super::layout::{send_vertical, ViewSpec};
use super::{paths, RerunObserver, Style};
use crate::config::{Assets, Scenario};
use crate::grid::Pos;
use crate::map::near_land::NearLand;
use crate::sim::{
    self, Action, Each, MatchingEvent, Observer, Outcome, RunOptions, Simulation, StepReport,
    Summary, UpdateReason,
};

/// The reproduced figures.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Figure {
    /// Level set on the wrong map, global path, −∇Q arrows.
    Fig2,
    /// Matching fails at newly sensed shore on the old Q.
    Fig3,
    /// The same step after the level set update: matching passes.
    Fig4,
    /// A newly sensed obstacle circumvented with the old Q: passes, no update.
    Fig5,
    /// The whole run.
    Fig6,
}

impl Figure {
    /// All of them, in order.
    pub const ALL: [Figure; 5] = [
        Figure::Fig2,
        Figure::Fig3,
        Figure::Fig4,
        Figure::Fig5,
        Figure::Fig6,
    ];

    /// File stem: `fig2` … `fig6`.
    pub fn name(self) -> &'static str {
        match self {
            Figure::Fig2 => "fig2",
            Figure::Fig3 => "fig3",
            Figure::Fig4 => "fig4",
            Figure::Fig5 => "fig5",
            Figure::Fig6 => "fig6",
        }
    }

    /// One line on what the figure shows.
    pub fn caption(self) -> &'static str {
        match self {
            Figure::Fig2 => "Level set Q on the wrong (prior) map: lighter = smaller cost-to-go, -grad Q arrows, global path from the start",
            Figure::Fig3 => "Failed matching condition: newly sensed shore across the route; the trajectory on the old Q ends diverging from -grad Q",
            Figure::Fig4 => "The same step after the level set is recomputed on the current map: trajectory and -grad Q aligned, PASS",
            Figure::Fig5 => "Newly sensed obstacle circumvented with the old level set: PASS, no update",
            Figure::Fig6 => "The whole run: start triangle, obstacles absent from the prior in gray, the track, red squares where Q was recomputed",
        }
    }

    /// Line styles: Fig. 3 draws the failing trajectory itself thick red.
    pub fn style(self) -> Style {
        let base = Style {
            local_radius: 2.6,
            global_radius: 1.1,
            terminal_radius: 1.8,
            track_radius: 1.6,
            ..Style::default()
        };
        match self {
            Figure::Fig3 => Style {
                rejected_color: [220, 25, 25],
                rejected_radius: 2.6,
                ..base
            },
            _ => base,
        }
    }

    /// Entities shown in the figure's map view.
    fn contents(self) -> Vec<String> {
        let on = |ps: &[&str]| ps.iter().map(|p| format!("+ /{p}")).collect::<Vec<_>>();
        use paths::*;
        match self {
            Figure::Fig2 => on(&[
                IMAGERY,
                LEVEL_SET,
                LEVEL_SET_GRADIENT,
                PLAN_GLOBAL,
                START,
                GOAL,
            ]),
            Figure::Fig3 => on(&[
                IMAGERY,
                LEVEL_SET,
                MAP_BELIEF,
                PLAN_GLOBAL,
                PLAN_REJECTED,
                PLAN_TERMINAL_GRADIENT,
                VEHICLE,
                VEHICLE_TRACK,
                SENSOR_HITS,
                GOAL,
            ]),
            Figure::Fig4 | Figure::Fig5 => on(&[
                IMAGERY,
                LEVEL_SET,
                MAP_BELIEF,
                PLAN_GLOBAL,
                PLAN_LOCAL,
                PLAN_TERMINAL_GRADIENT,
                VEHICLE,
                VEHICLE_TRACK,
                SENSOR_HITS,
                LEVEL_SET_UPDATES,
                GOAL,
            ]),
            Figure::Fig6 => on(&[
                IMAGERY,
                MAP_PRIOR,
                MAP_UNSEEN,
                VEHICLE_TRACK,
                LEVEL_SET_UPDATES,
                START,
                GOAL,
            ]),
        }
    }

    /// The figure's views: its map view, zoomed onto the moment, over the
    /// event log. `extent` is the map's (north, east) extent (view y = north − s).
    pub fn views(self, m: &Moments, extent: Pos) -> Vec<ViewSpec> {
        // A window of `w` meters east around `c`, as wide as the view is
        // (about 2.4 : 1 at 1600 × 900 with the log below), kept on the map.
        let north = extent.x;
        let around = |c: Pos, w: f64| {
            let hgt = w / 2.4;
            let x0 = (c.y - w / 2.0).clamp(0.0, (extent.y - w).max(0.0));
            let y0 = (north - c.x - hgt / 2.0).clamp(0.0, (north - hgt).max(0.0));
            Some(([x0, x0 + w], [y0, y0 + hgt]))
        };
        let bounds = match self {
            Figure::Fig2 | Figure::Fig6 => None,
            Figure::Fig3 | Figure::Fig4 => around(m.fail_pos, 1100.0),
            Figure::Fig5 => around(m.circumvent_pos, 700.0),
        };
        vec![
            ViewSpec {
                class: "2D",
                name: format!("{} — {}", self.name(), self.caption()),
                origin: "/".into(),
                contents: self.contents(),
                bounds,
            },
            ViewSpec {
                class: "TextLog",
                name: "Events".into(),
                origin: "/events".into(),
                contents: vec!["+ /events/**".into()],
                bounds: None,
            },
        ]
    }
}

/// When each figure ends, found by a first, unrecorded run.
#[derive(Clone, Debug)]
pub struct Moments {
    /// The step whose first check failed and triggered the first update.
    pub fail_step: u64,
    /// Where the vehicle was at that step.
    pub fail_pos: Pos,
    /// The step at which a newly sensed obstacle is circumvented.
    pub circumvent_step: u64,
    /// Where the vehicle was at that step.
    pub circumvent_pos: Pos,
    /// At that step: distance from the global path on the old Q to the
    /// nearest newly sensed obstacle cell, m (≈ 0: the path runs through it).
    pub circumvent_global_m: f64,
    /// At that step: clearance of the trajectory from that obstacle, m.
    pub circumvent_clearance_m: f64,
    /// At that step: distance from the vehicle to the obstacle, m.
    pub circumvent_range_m: f64,
    /// The whole run's summary.
    pub summary: Summary,
}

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
        let land = sim.belief().land();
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
                if *land.get(r, c)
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
    let mut sim = Simulation::new(scenario.clone(), assets)?;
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

/// A figure's stream, forwarding events until its moment.
struct Cut {
    figure: Figure,
    obs: RerunObserver,
    done: bool,
    /// Fig. 4: the failed check of the moment's step has been seen.
    after_fail: bool,
    moments: Moments,
}

impl Cut {
    /// Ends the figure at step `step`, simulated time `t`.
    fn close(&mut self, sim: &Simulation, step: u64, t: f64) {
        if !self.done {
            self.done = true;
            let note = format!(
                "FIGURE {}: {} (step {step}, t = {t:.0} s)",
                self.figure.name(),
                self.figure.caption(),
            );
            self.obs.close_at(sim, step, t, &note);
        }
    }
}

impl Observer for Cut {
    fn start(&mut self, sim: &Simulation) {
        self.obs.start(sim);
    }
    fn level_set(&mut self, sim: &Simulation, reason: UpdateReason, ms: f64) {
        if self.done {
            return;
        }
        self.obs.level_set(sim, reason, ms);
        if self.figure == Figure::Fig2 {
            self.close(sim, 0, 0.0);
        }
    }
    fn sensed(&mut self, sim: &Simulation, scan: &crate::sensor::Scan, c: &[(usize, usize)]) {
        if !self.done {
            self.obs.sensed(sim, scan, c);
        }
    }
    fn matching(&mut self, sim: &Simulation, ev: &MatchingEvent) {
        if self.done {
            return;
        }
        self.obs.matching(sim, ev);
        let at_fail = ev.step == self.moments.fail_step && !ev.check.pass && ev.attempt == 0;
        if at_fail && self.figure == Figure::Fig3 {
            self.close(sim, ev.step, ev.t);
        }
        if at_fail {
            self.after_fail = true;
        }
    }
    fn step(&mut self, sim: &Simulation, rep: &StepReport) {
        if self.done {
            return;
        }
        self.obs.step(sim, rep);
        let stop = match self.figure {
            Figure::Fig4 => self.after_fail && rep.step == self.moments.fail_step,
            Figure::Fig5 => rep.step == self.moments.circumvent_step,
            _ => false,
        };
        if stop {
            self.close(sim, rep.step, rep.t);
        }
    }
    fn finish(&mut self, sim: &Simulation, summary: &Summary) {
        if !self.done {
            self.done = true;
            self.obs.finish(sim, summary);
        }
    }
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
    let mut cuts = Vec::new();
    for fig in Figure::ALL {
        let rec = stream(fig)?;
        let views = fig.views(&moments, extent);
        send_vertical(&rec, &views, &[4.0, 1.0], paths::STEP)?;
        cuts.push(Cut {
            figure: fig,
            obs: RerunObserver::new(rec).with_style(fig.style()),
            done: false,
            after_fail: false,
            moments: moments.clone(),
        });
    }
    let mut sim = Simulation::new(scenario.clone(), assets)?;
    let mut all = Each(cuts.iter_mut().map(|c| c as &mut dyn Observer).collect());
    let summary = sim::run(&mut sim, &mut all, RunOptions::default());
    if summary.result != moments.summary.result || summary.steps != moments.summary.steps {
        bail!("the recorded run differs from the first one: the planner is not deterministic");
    }
    let errors = cuts
        .iter()
        .filter_map(|c| c.obs.error().map(|e| (c.figure, e.to_owned())))
        .collect();
    Ok(FiguresReport { moments, errors })
}

/// True when the whole run behind the figures reached the goal.
pub fn reached(report: &FiguresReport) -> bool {
    report.moments.summary.result == Outcome::Reached
}
