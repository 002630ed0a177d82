//! What the user reads: the [`Console`] observer that reports a run as it
//! happens, the end-of-run summary line and the `compare` table.

use crate::sim::{self, Action, MatchingEvent, Observer, Simulation, UpdateReason};

/// The `rhplan compare` table.
pub fn compare_table(rows: &[sim::Summary]) -> String {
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
pub struct Console {
    to_stderr: bool,
    /// The progress bar, on a terminal (stderr) only.
    progress: Option<indicatif::ProgressBar>,
}

impl Console {
    /// A console on stdout (or stderr), with a progress bar when stderr is
    /// a terminal and `progress` is asked for.
    pub fn new(to_stderr: bool, progress: bool) -> Self {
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
    pub fn say(&self, text: &str) {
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
        let risk = sim.global_path_risk();
        if risk.warns() {
            self.say(&format!("  t={:6.0}s WARN {}", sim.time(), risk.text()));
        }
    }
    fn step(&mut self, sim: &Simulation, rep: &sim::StepReport) {
        if let Some(w) = rep.watchdog.filter(|w| w.warn) {
            self.say(&format!(
                "  t={:6.0}s WARN {}",
                sim.time(),
                w.text(rep.step, sim.state().position())
            ));
        }
        let Some(bar) = &self.progress else { return };
        let goal = sim.setup().mission.goal;
        let total = (sim.setup().mission.start - goal).norm().max(1e-9);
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

/// The end-of-run summary, three lines.
pub fn summary_text(s: &sim::Summary) -> String {
    let stuck = match s.stuck_at {
        Some([n, e]) => format!(
            "\n  no progress on {} steps (watchdog); last stuck at north {n:.0} m, east {e:.0} m",
            s.stuck_steps
        ),
        None => String::new(),
    };
    let text = format!(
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
    );
    text + &stuck
}
