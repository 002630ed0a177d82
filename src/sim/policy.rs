//! The replanning policies: when Q is recomputed, and what the planner does
//! after a matching check. A new policy is a new variant here (its name in
//! `Display`/`FromStr`, its schedule in [`Policy::due`], its remedy in
//! [`Policy::on_check`]), plus its line in the scenario key docs.

use super::Action;

/// When to recompute the level set Q.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum Policy {
    /// The paper: only when the matching condition (6) fails on a stale Q.
    Matching,
    /// The paper's rule plus rhplan's no-progress ("stall") rule: a check
    /// that passes (6) also fails when Q at the end of the applied
    /// trajectories has not fallen enough over the last
    /// `replanning.stall_steps` steps while the map has changed near the
    /// vehicle since Q was computed (see [`Replanning::stall_steps`]).
    MatchingStall,
    /// At the start of every step.
    EveryStep,
    /// At the first step boundary at least this many seconds after the last
    /// computation (`periodic=1` is Nav2's default 1 Hz replanning; with
    /// δ = 6 s steps it recomputes every step).
    Periodic(f64),
    /// Never: keep the prior Q for the whole run.
    Never,
}

impl Policy {
    /// The policies `rhplan compare` runs.
    pub const COMPARED: [Policy; 5] = [
        Policy::Matching,
        Policy::MatchingStall,
        Policy::EveryStep,
        Policy::Periodic(1.0),
        Policy::Never,
    ];

    /// True for the policies that act on the matching condition.
    pub fn checks_matching(&self) -> bool {
        matches!(self, Policy::Matching | Policy::MatchingStall)
    }

    /// True when the policy's schedule recomputes Q at the start of a step
    /// that begins `since_last` seconds after the latest computation (the
    /// matching policies have no schedule).
    ///
    /// ```
    /// use rhplan::sim::policy::Policy;
    /// assert!(Policy::EveryStep.due(0.0));
    /// assert!(Policy::Periodic(6.0).due(6.0) && !Policy::Periodic(6.0).due(5.0));
    /// assert!(!Policy::Matching.due(1e9) && !Policy::Never.due(1e9));
    /// ```
    pub fn due(&self, since_last: f64) -> bool {
        match self {
            Policy::EveryStep => true,
            Policy::Periodic(p) => since_last >= p - 1e-9,
            Policy::Matching | Policy::MatchingStall | Policy::Never => false,
        }
    }

    /// True when the no-progress ("stall") rule applies on top of (6).
    pub fn has_stall_rule(&self) -> bool {
        matches!(self, Policy::MatchingStall)
    }

    /// What the planner does after a check (the paper's remedies, Section
    /// IV, in order): apply a plan that passed; when it failed, recompute Q
    /// if it is `stale`, else lengthen T while `can_lengthen`, else apply
    /// the best plan with a warning. A policy that ignores the matching
    /// condition applies every plan.
    ///
    /// ```
    /// use rhplan::sim::{policy::Policy, Action};
    /// let p = Policy::Matching;
    /// assert_eq!(p.on_check(true, true, true), Action::Apply);
    /// assert_eq!(p.on_check(false, true, true), Action::UpdateLevelSet);
    /// assert_eq!(p.on_check(false, false, true), Action::LengthenHorizon);
    /// assert_eq!(p.on_check(false, false, false), Action::ProceedWithWarning);
    /// assert_eq!(Policy::Never.on_check(false, true, true), Action::ApplyUnchecked);
    /// ```
    pub fn on_check(&self, pass: bool, stale: bool, can_lengthen: bool) -> Action {
        if pass {
            Action::Apply
        } else if !self.checks_matching() {
            Action::ApplyUnchecked
        } else if stale {
            Action::UpdateLevelSet
        } else if can_lengthen {
            Action::LengthenHorizon
        } else {
            Action::ProceedWithWarning
        }
    }
}

impl std::fmt::Display for Policy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Policy::Matching => f.write_str("matching"),
            Policy::MatchingStall => f.write_str("matching+stall"),
            Policy::EveryStep => f.write_str("every-step"),
            Policy::Periodic(s) => write!(f, "periodic={s}"),
            Policy::Never => f.write_str("never"),
        }
    }
}

impl std::str::FromStr for Policy {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "matching" => Ok(Policy::Matching),
            "matching+stall" => Ok(Policy::MatchingStall),
            "every-step" => Ok(Policy::EveryStep),
            "never" => Ok(Policy::Never),
            _ => {
                let Some(v) = s.strip_prefix("periodic=") else {
                    return Err(format!(
                        "unknown policy {s:?}: expected matching, matching+stall, every-step, periodic=SECONDS or never"
                    ));
                };
                match v.parse::<f64>() {
                    Ok(p) if p.is_finite() && p > 0.0 => Ok(Policy::Periodic(p)),
                    _ => Err(format!(
                        "policy {s:?}: the period must be a positive number of seconds"
                    )),
                }
            }
        }
    }
}

impl TryFrom<String> for Policy {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

impl From<Policy> for String {
    fn from(p: Policy) -> String {
        p.to_string()
    }
}

/// How a level-set recomputation is done.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LevelSetUpdate {
    /// Fast marching over the whole grid.
    Full,
    /// Repair only the cells whose Q changes (same result as `full`).
    Incremental,
}

impl std::str::FromStr for LevelSetUpdate {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "full" => Ok(LevelSetUpdate::Full),
            "incremental" => Ok(LevelSetUpdate::Incremental),
            _ => Err(format!(
                "unknown level-set update {s:?}: expected full or incremental"
            )),
        }
    }
}

/// The `[replanning]` section.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Replanning {
    /// When Q is recomputed.
    pub policy: Policy,
    /// How Q is recomputed.
    pub level_set_update: LevelSetUpdate,
    /// The no-progress ("stall") rule of the `matching+stall` policy, which
    /// is rhplan's, not the paper's (ignored by every other policy; 0 turns
    /// it off): a check that passes (6) also fails when Q at the end of the
    /// applied trajectories fell by less than `stall_fraction · ν · δ` per
    /// step over the last `stall_steps` steps while cells within the sensor
    /// range of the vehicle have changed since Q was computed — a vehicle
    /// loitering in front of shore that Q does not know, which (6) lets
    /// pass (with q = 0 on water, (6) only asks the trajectory's end to head
    /// downhill on Q).
    pub stall_steps: usize,
    /// See `stall_steps`.
    pub stall_fraction: f64,
}

impl Default for Replanning {
    fn default() -> Self {
        Self {
            // Measured (issue 10): on riverine the paper's rule alone makes
            // the path 17% longer than recomputing every step (the vessel
            // waits in front of shore Q does not know), and on a 90 m river
            // with an unmapped island it times out; with the stall rule:
            // +3% and reached. See the README.
            policy: Policy::MatchingStall,
            level_set_update: LevelSetUpdate::Incremental,
            stall_steps: 6,
            stall_fraction: 0.2,
        }
    }
}
