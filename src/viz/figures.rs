//! The paper's Figures 2–6 as recordings: what each figure shows (its
//! views, zoom and line styles) and [`Cut`], the observer that records a
//! run until the figure's moment. Finding the moments and running the
//! simulations is the application's ([`crate::app::figures`](mod@crate::app::figures)).

use std::sync::Arc;

use super::layout::ViewSpec;
use super::{RerunObserver, Scenery, Style};
use crate::grid::Pos;
use crate::paths;
use crate::sim::{MatchingEvent, Observer, Simulation, StepReport, Summary, UpdateReason};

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
    /// The figures carry no value layers: they would double the recordings,
    /// and the headless viewer that renders the figures (after a fixed
    /// number of frames) would catch them half loaded.
    pub fn style(self) -> Style {
        let base = Style {
            values: false,
            local_radius: 2.6,
            global_radius: 1.1,
            terminal_radius: 1.8,
            track_radius: 1.6,
            // The paper draws the track black.
            track_by_time: false,
            new_shore_magenta: false,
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
        // The picture layers are tiles (and an overview) below their paths.
        let on = |ps: &[&str]| {
            let mut out: Vec<String> = ps
                .iter()
                .map(|p| match paths::PICTURES.contains(p) {
                    true => format!("+ /{p}/**"),
                    false => format!("+ /{p}"),
                })
                .collect();
            if ps.contains(&paths::LEVEL_SET) && !ps.contains(&paths::LEVEL_SET_GRADIENT) {
                out.push(format!("- /{}", paths::LEVEL_SET_GRADIENT));
            }
            out
        };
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

/// A figure's stream, forwarding events until its moment.
pub struct Cut {
    figure: Figure,
    obs: RerunObserver,
    done: bool,
    /// Fig. 4: the failed check of the moment's step has been seen.
    after_fail: bool,
    moments: Moments,
}

impl Cut {
    /// Records `figure` into `rec`, drawn in its style, until its moment.
    pub fn new(
        figure: Figure,
        rec: rerun::RecordingStream,
        scenery: Arc<Scenery>,
        moments: Moments,
    ) -> Self {
        Self {
            figure,
            obs: RerunObserver::new(rec, scenery).with_style(figure.style()),
            done: false,
            after_fail: false,
            moments,
        }
    }

    /// Its figure.
    pub fn figure(&self) -> Figure {
        self.figure
    }

    /// The first logging error, if any.
    pub fn error(&self) -> Option<&str> {
        self.obs.error()
    }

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
