//! `rhplan inspect`: what a recording holds, for triage.
//!
//! - the default: a compact overview (the scenario's header, the summary,
//!   then only the steps worth a look, one line each: failed checks,
//!   level-set updates, watchdog, global-path and Theorem 3.2 warnings;
//!   the plain passing steps are counted);
//! - `--failures`: only the failed matching attempts;
//! - `--step N`: everything recorded at step N;
//! - `--json`: the same content as JSON, with stable keys.
//!
//! A partial recording (a run that did not finish, a truncated file) is
//! still read: what is missing is said, and how far the recording goes.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::process::ExitCode;

use serde::Serialize;

use super::Failure;
use crate::paths;
use crate::rrd::Recording;

/// What `rhplan inspect` shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum View {
    /// The overview.
    Overview,
    /// The failed attempts.
    Failures,
    /// Everything at one step.
    Step(u64),
}

/// `rhplan inspect REC [--failures | --step N] [--json]`.
pub fn inspect(path: &Path, view: View, json: bool) -> Result<ExitCode, Failure> {
    let rec = crate::rrd::read(path).map_err(Failure::Input)?;
    let about = About::of(path, &rec);
    let out = match view {
        View::Overview => {
            let o = overview(about, &rec);
            if json {
                to_json(&o)
            } else {
                overview_text(&o)
            }
        }
        View::Failures => {
            let f = FailuresView {
                failures: attempts(&rec).into_iter().filter(|a| !a.pass).collect(),
                about,
            };
            if json {
                to_json(&f)
            } else {
                failures_text(&f)
            }
        }
        View::Step(n) => {
            let Some(last) = about.last_step else {
                return Err(Failure::Input(anyhow::anyhow!(
                    "{}: --step {n}: the recording holds no steps",
                    path.display()
                )));
            };
            if n as i64 > last {
                return Err(Failure::Input(anyhow::anyhow!(
                    "{}: --step {n}: beyond the recording, whose last step is {last}",
                    path.display()
                )));
            }
            let s = step_view(about, &rec, n as i64);
            if json {
                to_json(&s)
            } else {
                step_text(&s)
            }
        }
    };
    out!("{out}");
    Ok(ExitCode::SUCCESS)
}

fn to_json(v: &impl Serialize) -> String {
    serde_json::to_string_pretty(v).expect("the views serialize") + "\n"
}

/// Which recording, which run, and how complete it is.
#[derive(Clone, Debug, Serialize)]
pub struct About {
    /// The file.
    pub file: String,
    /// The scenario's name.
    pub scenario: Option<String>,
    /// The optimizer's seed.
    pub seed: Option<u64>,
    /// The replanning policy.
    pub policy: Option<String>,
    /// The rhplan version that recorded it.
    pub version: Option<String>,
    /// Its git commit.
    pub commit: Option<String>,
    /// The recording's last step (static data aside).
    pub last_step: Option<i64>,
    /// What a complete recording has and this one does not
    /// (`meta/scenario`, `meta/summary`, `meta/track`).
    pub missing: Vec<String>,
    /// Set when the file ends in the middle of a message: the decoder's error.
    pub truncated: Option<String>,
}

impl About {
    fn of(path: &Path, rec: &Recording) -> About {
        let doc = rec.scenario_doc.as_deref().unwrap_or("");
        // "seed S · policy P · rhplan V (commit C)"
        let header = doc.lines().find(|l| l.starts_with("seed ")).unwrap_or("");
        let part = |key: &str| {
            header
                .split(" · ")
                .find_map(|p| p.strip_prefix(key))
                .map(str::trim)
        };
        let version = part("rhplan ").map(|v| v.split(" (").next().unwrap_or(v).to_owned());
        let commit = header
            .split("(commit ")
            .nth(1)
            .and_then(|c| c.split(')').next())
            .map(str::to_owned);
        let name = doc
            .lines()
            .find_map(|l| l.strip_prefix("# "))
            .map(str::to_owned)
            .or_else(|| rec.property(paths::PROPERTY_SCENARIO).map(str::to_owned));
        let seed = part("seed ")
            .and_then(|s| s.parse().ok())
            .or_else(|| rec.property(paths::PROPERTY_SEED)?.parse().ok());
        let policy = part("policy ")
            .map(str::to_owned)
            .or_else(|| rec.property(paths::PROPERTY_POLICY).map(str::to_owned));
        let mut missing = Vec::new();
        for (path, have) in [
            (paths::META_SCENARIO, rec.scenario_toml().is_some()),
            (paths::META_SUMMARY, rec.summary().is_some()),
            (paths::META_TRACK, rec.track_csv.is_some()),
        ] {
            if !have {
                missing.push(path.to_owned());
            }
        }
        About {
            file: path.display().to_string(),
            scenario: name,
            seed,
            policy,
            version,
            commit,
            last_step: rec.last_step,
            missing,
            truncated: rec.truncated.clone(),
        }
    }

    fn header(&self) -> String {
        let or = |v: &Option<String>| v.clone().unwrap_or_else(|| "?".into());
        let mut s = format!(
            "{}  seed {}  policy {}",
            or(&self.scenario),
            self.seed.map_or("?".into(), |s| s.to_string()),
            or(&self.policy)
        );
        if self.version.is_some() || self.commit.is_some() {
            s.push_str(&format!(
                "  rhplan {} (commit {})",
                or(&self.version),
                or(&self.commit)
            ));
        }
        s.push_str(&format!("\nfile: {}", self.file));
        s
    }

    /// Lines on what is missing, empty for a complete recording.
    fn gaps(&self) -> String {
        let mut s = String::new();
        if let Some(e) = &self.truncated {
            s.push_str(&format!(
                "the file is truncated ({e}); what comes before the cut is shown\n"
            ));
        }
        if !self.missing.is_empty() {
            let reach = self.last_step.map_or("it holds no steps".into(), |l| {
                format!("it goes up to step {l}")
            });
            s.push_str(&format!(
                "partial recording: no {} (a run that did not finish, a cut file, or a figure, which ends at its moment); {reach}\n",
                self.missing.join(", ")
            ));
        }
        s
    }
}

/// The summary's fields a triage needs.
#[derive(Clone, Debug, Serialize)]
pub struct SummaryView {
    /// `reached`, `unreachable`, `timeout`, `interrupted`.
    pub result: String,
    /// Steps.
    pub steps: u64,
    /// Simulated time, s.
    pub sim_time_s: f64,
    /// Level-set updates after the initial computation.
    pub level_set_updates: u64,
    /// Failed matching checks.
    pub matching_failures: u64,
    /// Executed path, m.
    pub path_length_m: f64,
    /// Least distance to true land, m.
    pub min_clearance_m: f64,
    /// Steps that entered true land.
    pub collisions: u64,
    /// Distance from the end to the goal, m.
    pub final_distance_to_goal_m: f64,
    /// Steps the no-progress watchdog flagged.
    pub stuck_steps: u64,
    /// Where it last flagged (north, east, m).
    pub stuck_at: Option<[f64; 2]>,
}

impl SummaryView {
    fn of(v: &serde_json::Value) -> SummaryView {
        let n = |k: &str| v[k].as_u64().unwrap_or(0);
        let f = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
        let stuck_at = v["stuck_at"]
            .as_array()
            .and_then(|a| Some([a.first()?.as_f64()?, a.get(1)?.as_f64()?]));
        SummaryView {
            result: v["result"].as_str().unwrap_or("?").to_owned(),
            steps: n("steps"),
            sim_time_s: f("sim_time_s"),
            level_set_updates: n("level_set_updates"),
            matching_failures: n("matching_failures"),
            path_length_m: f("path_length_m"),
            min_clearance_m: f("min_clearance_m"),
            collisions: n("collisions"),
            final_distance_to_goal_m: f("final_distance_to_goal_m"),
            stuck_steps: n("stuck_steps"),
            stuck_at,
        }
    }
}

/// One matching check, read back from its `events/matching` line.
#[derive(Clone, Debug, Serialize)]
pub struct Attempt {
    /// The step.
    pub step: i64,
    /// Which check within the step (0 = first).
    pub attempt: u64,
    /// The check passed.
    pub pass: bool,
    /// Why it failed: `stall: …` (the stall rule) or `(6) does not hold`.
    pub reason: Option<String>,
    /// The margin of (6), m/s (`null` when the goal is within the horizon).
    pub margin: Option<f64>,
    /// The angle between −∇W and the velocity at T, degrees.
    pub angle_deg: Option<f64>,
    /// The horizon T, s.
    pub horizon_s: Option<f64>,
    /// What followed.
    pub action: String,
}

/// The value after `key=` in an event line, up to the next space.
fn field<'a>(text: &'a str, key: &str) -> Option<&'a str> {
    let pat = format!("{key}=");
    let at = text
        .match_indices(&pat)
        .find(|(k, _)| *k == 0 || text[..*k].ends_with([' ', '(']))?
        .0;
    text[at + pat.len()..].split([' ', ',', ')']).next()
}

fn number(text: &str, key: &str) -> Option<f64> {
    let v = field(text, key)?;
    v.trim_end_matches(['°', 's']).parse().ok()
}

/// Every matching check of the recording, in order.
fn attempts(rec: &Recording) -> Vec<Attempt> {
    let mut out: Vec<Attempt> = Vec::new();
    for ev in rec
        .events
        .iter()
        .filter(|e| e.path == paths::EVENTS_MATCHING)
    {
        let t = &ev.text;
        let pass = t.starts_with("PASS");
        let reason = (!pass).then(|| match t.strip_prefix("FAIL stall: ") {
            Some(rest) => format!("stall: {}", rest.split("; (6)").next().unwrap_or(rest)),
            None => "(6) does not hold".to_owned(),
        });
        let index = out.iter().filter(|a| a.step == ev.step).count() as u64;
        out.push(Attempt {
            step: ev.step,
            attempt: field(t, "attempt")
                .and_then(|a| a.parse().ok())
                .unwrap_or(index),
            pass,
            reason,
            margin: number(t, "margin"),
            angle_deg: number(t, "angle"),
            horizon_s: number(t, "T"),
            action: t
                .split_once("action: ")
                .map_or(String::new(), |(_, a)| a.to_owned()),
        });
    }
    out
}

/// One step worth a look.
#[derive(Clone, Debug, Serialize)]
pub struct Notable {
    /// The step.
    pub step: i64,
    /// `fail`, `update`, `watchdog`, `global_path`, `theorem`, `end`.
    pub kind: String,
    /// The line.
    pub text: String,
}

/// The default view.
#[derive(Clone, Debug, Serialize)]
pub struct Overview {
    /// The run and the file.
    #[serde(flatten)]
    pub about: About,
    /// The summary (`null` when the run did not finish).
    pub summary: Option<SummaryView>,
    /// Matching checks recorded.
    pub checks: usize,
    /// Of those, failed.
    pub failed_checks: usize,
    /// The notable steps' lines, by step.
    pub notable: Vec<Notable>,
    /// Steps whose checks all passed and that have no notable line.
    pub plain_pass_steps: usize,
}

fn overview(about: About, rec: &Recording) -> Overview {
    let all = attempts(rec);
    let mut notable = Vec::new();
    for ev in rec
        .events
        .iter()
        .filter(|e| e.path == paths::EVENTS_MATCHING && e.text.starts_with("FAIL"))
    {
        // The step is in the line's own column.
        let text = ev.text.replace(&format!(" step={}", ev.step), "");
        notable.push(Notable {
            step: ev.step,
            kind: "fail".into(),
            text,
        });
    }
    // Every level-set computation logs its time and the global path's
    // length in the band; the first is the initial one.
    let times = rec
        .scalars
        .get(paths::TIMING_LEVEL_SET)
        .map_or(&[][..], Vec::as_slice);
    let bands = rec
        .scalars
        .get(paths::GLOBAL_PATH_BAND)
        .map_or(&[][..], Vec::as_slice);
    for (k, &(step, ms)) in times.iter().enumerate().skip(1) {
        let band = bands.get(k).map_or(String::new(), |b| {
            format!(
                "; the new global path runs {:.0} m in the near-land band",
                b.1
            )
        });
        notable.push(Notable {
            step,
            kind: "update".into(),
            text: format!("level set recomputed ({ms:.0} ms{band})"),
        });
    }
    for (path, kind) in [
        (paths::EVENTS_WATCHDOG, "watchdog"),
        (paths::EVENTS_GLOBAL_PATH, "global_path"),
        (paths::EVENTS_THEOREM, "theorem"),
        (paths::EVENTS_RUN, "end"),
    ] {
        for ev in rec.events.iter().filter(|e| e.path == path) {
            notable.push(Notable {
                step: ev.step,
                kind: kind.into(),
                text: ev.text.replace(&format!(" step={}", ev.step), ""),
            });
        }
    }
    let rank = |k: &str| {
        [
            "fail",
            "update",
            "global_path",
            "watchdog",
            "theorem",
            "end",
        ]
        .iter()
        .position(|x| *x == k)
    };
    // Stable: by step, then kind, then log order.
    notable.sort_by_key(|n| (n.step, rank(&n.kind)));
    let listed: BTreeSet<i64> = notable.iter().map(|n| n.step).collect();
    let checked: BTreeMap<i64, bool> = all.iter().fold(BTreeMap::new(), |mut m, a| {
        *m.entry(a.step).or_insert(true) &= a.pass;
        m
    });
    let plain_pass_steps = checked
        .iter()
        .filter(|(s, &pass)| pass && !listed.contains(s))
        .count();
    Overview {
        about,
        summary: rec.summary().map(|v| SummaryView::of(&v)),
        checks: all.len(),
        failed_checks: all.iter().filter(|a| !a.pass).count(),
        notable,
        plain_pass_steps,
    }
}

fn summary_lines(s: &SummaryView) -> String {
    let plural = |n: u64, one: &str, many: &str| format!("{n} {}", if n == 1 { one } else { many });
    let mut out = format!(
        "{} after {} ({:.0} s simulated): {}, {}, {}\n  path {:.0} m, min clearance {:.1} m, {:.1} m from the goal",
        s.result,
        plural(s.steps, "step", "steps"),
        s.sim_time_s,
        plural(s.level_set_updates, "level-set update", "level-set updates"),
        plural(s.matching_failures, "matching failure", "matching failures"),
        plural(s.collisions, "collision", "collisions"),
        s.path_length_m,
        s.min_clearance_m,
        s.final_distance_to_goal_m,
    );
    if let Some([n, e]) = s.stuck_at {
        out.push_str(&format!(
            "\n  stuck at north {n:.0} m, east {e:.0} m ({})",
            plural(s.stuck_steps, "step flagged", "steps flagged")
        ));
    }
    out.push('\n');
    out
}

fn overview_text(o: &Overview) -> String {
    let mut s = o.about.header();
    s.push('\n');
    s.push_str(&o.about.gaps());
    match &o.summary {
        Some(sum) => s.push_str(&summary_lines(sum)),
        None => s.push_str("no summary (the run did not finish)\n"),
    }
    s.push_str(&format!(
        "\n{} checks, {} failed; {} steps passed every check and are not listed\n",
        o.checks, o.failed_checks, o.plain_pass_steps
    ));
    let width = o.notable.iter().map(|n| n.kind.len()).max().unwrap_or(0);
    for n in &o.notable {
        s.push_str(&format!(
            "step {:>4}  {:<width$}  {}\n",
            n.step, n.kind, n.text
        ));
    }
    s.push_str("\n(--step N: everything at step N; --failures: the failed checks; --json)\n");
    s
}

/// The `--failures` view.
#[derive(Clone, Debug, Serialize)]
pub struct FailuresView {
    /// The run and the file.
    #[serde(flatten)]
    pub about: About,
    /// The failed attempts, in order.
    pub failures: Vec<Attempt>,
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("n/a".into(), |x| format!("{x:.digits$}"))
}

fn failures_text(f: &FailuresView) -> String {
    let mut s = f.about.header();
    s.push('\n');
    s.push_str(&f.about.gaps());
    s.push_str(&format!("{} failed checks\n", f.failures.len()));
    if !f.failures.is_empty() {
        s.push_str(&format!(
            "{:>5} {:>7} {:>9} {:>7}  {:<40}  action\n",
            "step", "attempt", "margin", "angle", "reason"
        ));
    }
    for a in &f.failures {
        s.push_str(&format!(
            "{:>5} {:>7} {:>9} {:>7}  {:<40}  {}\n",
            a.step,
            a.attempt,
            opt(a.margin, 3),
            opt(a.angle_deg, 1),
            a.reason.as_deref().unwrap_or(""),
            a.action
        ));
    }
    s
}

/// One optimizer start's final trajectory at the step.
#[derive(Clone, Debug, Serialize)]
pub struct Candidate {
    /// The start (warm, straight, hard right, hard left, random k).
    pub start: String,
    /// It won.
    pub winner: bool,
    /// J = running + terminal.
    pub cost: Option<f64>,
    /// ∫q dt.
    pub running: Option<f64>,
    /// Q at the end.
    pub terminal: Option<f64>,
    /// Cost evaluations.
    pub evals: Option<u64>,
}

impl Candidate {
    /// From its label: `[WINNER ]START: J=… (running … + terminal …), N evals`.
    fn parse(label: &str) -> Candidate {
        let (winner, rest) = match label.strip_prefix("WINNER ") {
            Some(r) => (true, r),
            None => (false, label),
        };
        let (start, rest) = rest.split_once(": ").unwrap_or((rest, ""));
        let after = |key: &str| -> Option<f64> {
            let at = rest.find(key)? + key.len();
            rest[at..].split([' ', ')', ',']).next()?.parse().ok()
        };
        let evals = rest
            .rsplit_once(", ")
            .and_then(|(_, e)| e.strip_suffix(" evals")?.parse().ok());
        Candidate {
            start: start.to_owned(),
            winner,
            cost: after("J="),
            running: after("running "),
            terminal: after("terminal "),
            evals,
        }
    }
}

/// Where the vehicle was at the start of a step (from `meta/track`).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Pose {
    /// Simulated time, s.
    pub t: f64,
    /// North, m.
    pub north: f64,
    /// East, m.
    pub east: f64,
    /// Heading ψ, degrees clockwise from north.
    pub heading_deg: f64,
}

/// The vehicle at the start of `step`: the last track sample of the
/// steps before it (the start for step 0).
fn pose_at(track: &str, step: i64) -> Option<Pose> {
    let mut best = None;
    for line in track.lines().skip(1) {
        let v: Vec<f64> = line.split(',').filter_map(|x| x.parse().ok()).collect();
        if v.len() < 8 {
            continue;
        }
        let is_start = best.is_none();
        if v[7] < step as f64 || is_start {
            best = Some(Pose {
                t: v[0],
                north: v[1],
                east: v[2],
                heading_deg: v[4].to_degrees().rem_euclid(360.0),
            });
        } else {
            break;
        }
    }
    best
}

/// One text logged at the step.
#[derive(Clone, Debug, Serialize)]
pub struct Event {
    /// Its entity path.
    pub path: String,
    /// The text.
    pub text: String,
}

/// The `--step N` view.
#[derive(Clone, Debug, Serialize)]
pub struct StepView {
    /// The run and the file.
    #[serde(flatten)]
    pub about: About,
    /// The step.
    pub step: i64,
    /// The step's matching outcome (`state/matching`).
    pub state: Option<String>,
    /// The vehicle at the start of the step (when the track was recorded).
    pub vehicle: Option<Pose>,
    /// The step's checks.
    pub attempts: Vec<Attempt>,
    /// The applied plan's optimizer starts (`world/plan/candidates`).
    pub candidates: Vec<Candidate>,
    /// Every scalar logged at the step, per entity path (margin, cost
    /// terms, stall and watchdog quantities, timings, …).
    pub scalars: BTreeMap<String, Vec<f64>>,
    /// Every text logged at the step.
    pub events: Vec<Event>,
}

fn step_view(about: About, rec: &Recording, step: i64) -> StepView {
    let state = rec
        .states
        .get(paths::STATE_MATCHING)
        .and_then(|v| v.iter().rev().find(|(s, _)| *s == step))
        .map(|(_, v)| v.clone());
    let candidates = rec
        .labels
        .get(paths::PLAN_CANDIDATES)
        .and_then(|rows| rows.iter().rev().find(|(s, _)| *s == step))
        .map_or(Vec::new(), |(_, labels)| {
            labels.iter().map(|l| Candidate::parse(l)).collect()
        });
    let mut scalars = BTreeMap::new();
    for (path, values) in &rec.scalars {
        let at: Vec<f64> = values
            .iter()
            .filter(|(s, _)| *s == step)
            .map(|e| e.1)
            .collect();
        if !at.is_empty() {
            scalars.insert(path.clone(), at);
        }
    }
    StepView {
        step,
        state,
        vehicle: rec.track().and_then(|(t, _)| pose_at(&t, step)),
        attempts: attempts(rec)
            .into_iter()
            .filter(|a| a.step == step)
            .collect(),
        candidates,
        scalars,
        events: rec
            .events
            .iter()
            .filter(|e| e.step == step)
            .map(|e| Event {
                path: e.path.clone(),
                text: e.text.clone(),
            })
            .collect(),
        about,
    }
}

fn step_text(v: &StepView) -> String {
    let mut s = v.about.header();
    s.push('\n');
    s.push_str(&v.about.gaps());
    s.push_str(&format!(
        "\n== step {} (state: {})\n",
        v.step,
        v.state.as_deref().unwrap_or("none recorded")
    ));
    if let Some(p) = v.vehicle {
        s.push_str(&format!(
            "vehicle at the start of the step: t = {:.0} s, north {:.1} m, east {:.1} m, heading {:.1}°\n",
            p.t, p.north, p.east, p.heading_deg
        ));
    }
    s.push_str(&format!("\n== checks ({})\n", v.attempts.len()));
    for a in &v.attempts {
        s.push_str(&format!(
            "attempt {}  {}  margin={} angle={}° T={}s{}  → {}\n",
            a.attempt,
            if a.pass { "PASS" } else { "FAIL" },
            opt(a.margin, 3),
            opt(a.angle_deg, 1),
            opt(a.horizon_s, 0),
            a.reason
                .as_deref()
                .map_or(String::new(), |r| format!("  ({r})")),
            a.action
        ));
    }
    if !v.candidates.is_empty() {
        s.push_str(&format!(
            "\n== optimizer starts of the applied plan ({})\n",
            paths::PLAN_CANDIDATES
        ));
        for c in &v.candidates {
            s.push_str(&format!(
                "{:<7} {:<12} J={:>10}  running {:>10}  terminal {:>10}  {} evals\n",
                if c.winner { "WINNER" } else { "" },
                c.start,
                opt(c.cost, 1),
                opt(c.running, 1),
                opt(c.terminal, 1),
                c.evals.map_or("?".into(), |e| e.to_string())
            ));
        }
    }
    s.push_str("\n== scalars\n");
    let width = v.scalars.keys().map(String::len).max().unwrap_or(0);
    for (path, values) in &v.scalars {
        let vals: Vec<String> = values.iter().map(|x| format!("{x:.4}")).collect();
        s.push_str(&format!("{path:<width$}  {}\n", vals.join(", ")));
    }
    if !v.events.is_empty() {
        s.push_str("\n== events\n");
        for e in &v.events {
            s.push_str(&format!("{}: {}\n", e.path, e.text));
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn event_fields_and_candidate_labels_parse() {
        let t = "FAIL stall: Q at the trajectory end fell -2.1 in 6 steps (< 10.8) while the map changed; (6) margin=1.122 angle=22.1° T=60s step=62 attempt=0 action: update level set on current map, re-optimize";
        assert_eq!(number(t, "margin"), Some(1.122));
        assert_eq!(number(t, "angle"), Some(22.1));
        assert_eq!(number(t, "T"), Some(60.0));
        assert_eq!(field(t, "attempt"), Some("0"));
        let t = "PASS margin=1.469 angle=3.1° (max 4.8°, q_max=0) T=60s step=62 attempt=1 action: apply plan, keep level set";
        assert_eq!(number(t, "q_max"), Some(0.0));
        assert_eq!(number(t, "margin"), Some(1.469));
        let c = Candidate::parse("WINNER warm: J=123.4 (running 0.0 + terminal 123.4), 2792 evals");
        assert!(c.winner);
        assert_eq!(c.start, "warm");
        assert_eq!(
            (c.cost, c.running, c.terminal),
            (Some(123.4), Some(0.0), Some(123.4))
        );
        assert_eq!(c.evals, Some(2792));
        let c = Candidate::parse("random 2: J=9.5 (running 1.0 + terminal 8.5), 10 evals");
        assert_eq!(
            (c.winner, c.start.as_str(), c.evals),
            (false, "random 2", Some(10))
        );
    }

    #[test]
    fn the_pose_at_a_step_is_where_the_step_before_ended() {
        let track = "t,north,east,beta,psi,r,u,step\n0,1,2,0,0,0,0,0\n1,3,4,0,0,0,0,0\n2,5,6,0,1.5707963267948966,0,0,1\n3,7,8,0,0,0,0,1\n";
        let p = pose_at(track, 0).unwrap();
        assert_eq!((p.north, p.east), (1.0, 2.0));
        let p = pose_at(track, 1).unwrap();
        assert_eq!((p.t, p.north, p.east), (1.0, 3.0, 4.0));
        let p = pose_at(track, 2).unwrap();
        assert_eq!((p.north, p.east), (7.0, 8.0));
        assert!((pose_at(track, 2).unwrap().heading_deg - 0.0).abs() < 1e-9);
    }
}
