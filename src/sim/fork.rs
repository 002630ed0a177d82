//! Branching a run: re-simulate a recorded run up to step N, check that it
//! retraces the recording bit for bit, then change parameters and go on
//! (`rhplan replay REC --from-step N --set …`).
//!
//! The core knows nothing of recordings: it gets the parent's executed
//! track and the parameters in force from each branch step on.

use crate::planner::Sample;

use super::{Observer, Simulation, UpdateReason};

/// Parameters that change at a step.
#[derive(Clone, Debug)]
pub struct Branch {
    /// The step the change applies before (≥ 1; a change at step 0 is a
    /// different start, built as such).
    pub at: u64,
    /// Every parameter from then on.
    pub setup: super::Setup,
    /// What changed, in words (`replanning.stall_steps=6`), for the record.
    pub label: String,
}

/// A run that branches from a parent's track.
#[derive(Clone, Debug, Default)]
pub struct Fork {
    /// The changes, by step.
    pub branches: Vec<Branch>,
    /// The parent's executed track, sample by sample (the start included).
    pub parent: Vec<Sample>,
    /// The step the fork leaves the parent at (the last branch's): up to
    /// it the run must retrace `parent` exactly.
    pub from_step: u64,
}

/// How a fork went, for the summary.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct ForkReport {
    /// The step the changes applied before.
    pub from_step: u64,
    /// False when the run did not retrace the parent's track up to
    /// `from_step` (then it stopped there, unchanged).
    pub retraced_parent: bool,
    /// The first step whose executed samples differ from the parent's
    /// (`None`: the fork's track equals the parent's, as far as both go).
    pub first_difference_step: Option<u64>,
    /// The track sample where they first differ.
    pub first_difference_sample: Option<usize>,
}

/// Why a parameter cannot change mid-run.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CannotBranch(pub String);

impl std::fmt::Display for CannotBranch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for CannotBranch {}

/// Checks that `new` can replace `old` in the middle of a run: the start
/// is history by then.
pub fn check_branch(old: &super::Setup, new: &super::Setup) -> Result<(), CannotBranch> {
    if old.mission.start != new.mission.start || old.mission.heading != new.mission.heading {
        return Err(CannotBranch(
            "mission.start and mission.start_heading_deg cannot change after step 0 \
             (branch at step 0 instead)"
                .into(),
        ));
    }
    Ok(())
}

impl Simulation {
    /// Goes on with the parameters `setup` from the current step. What
    /// depends on a changed parameter is rebuilt: the optimizer (vehicle,
    /// search, starts, seed); the risk map and Q, recomputed in full on the
    /// current belief, when the cost, the speed or the goal changed (logged
    /// as a level-set update, [`UpdateReason::Branched`]). The belief, the
    /// warm start and the policies' memories carry over.
    pub fn branch(
        &mut self,
        setup: super::Setup,
        obs: &mut dyn Observer,
    ) -> Result<(), CannotBranch> {
        check_branch(&self.setup, &setup)?;
        let risk_changed = setup.cost != self.setup.cost
            || setup.vehicle.speed != self.setup.vehicle.speed
            || setup.mission.goal != self.setup.mission.goal;
        self.planner.vehicle = setup.vehicle;
        self.planner.search = setup.search;
        self.planner.starts = setup.starts;
        self.planner.seed = setup.seed;
        self.setup = setup;
        if risk_changed {
            self.layers = crate::map::Layers::new(
                self.belief.land(),
                self.setup.cost,
                self.setup.vehicle.speed,
            )
            .with_goal(self.setup.mission.goal);
            let t0 = std::time::Instant::now();
            self.level_set = super::level_set_of(&self.layers, self.setup.mission.goal);
            self.last_update = None;
            let took = super::ms(t0.elapsed());
            self.level_set_version = self.map_version;
            self.level_set_t = self.t;
            self.terminal_history.clear();
            self.changed_since_q.clear();
            self.stats.level_set_ms.push(took);
            self.stats.level_set_updates += 1;
            self.path_risk = self.compute_path_risk();
            obs.level_set(self, UpdateReason::Branched, took);
        }
        Ok(())
    }

    /// The first track sample (index, from `from` on) where this run and
    /// `parent` differ, looking only at samples both have; `None` when they
    /// agree so far.
    pub fn first_difference(&self, parent: &[Sample], from: usize) -> Option<usize> {
        self.track
            .iter()
            .zip(parent)
            .skip(from)
            .position(|(a, b)| !same_sample(a, b))
            .map(|k| k + from)
    }
}

/// Bit-for-bit equality of two samples (NaN equals itself, −0 ≠ +0).
fn same_sample(a: &Sample, b: &Sample) -> bool {
    let bits = |s: &Sample| [s.t, s.x.s, s.x.e, s.x.beta, s.x.psi, s.x.r, s.u].map(f64::to_bits);
    bits(a) == bits(b)
}
