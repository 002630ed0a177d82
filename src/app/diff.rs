//! `rhplan diff A.rrd B.rrd [--save AB.rrd]`: where two recorded runs part
//! ways. It compares the executed tracks (`meta/track`), the summaries
//! (`meta/summary`), the resolved scenarios (`meta/scenario`, as dotted
//! keys) and the matching outcome of every step (`events/matching`, the
//! `state/matching` lane), and can write both runs into one recording, side
//! by side on one timeline ([`crate::viz::combined`]).
//!
//! Exit 0 when the runs are identical (tracks bit for bit, the same summary
//! outcome), 1 when they are not, 2 on bad input.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::ExitCode;

use anyhow::anyhow;

use super::args::check_output_file;
use super::Failure;
use crate::paths;
use crate::rrd::{self, Recording};
use crate::viz::combined::{self, Part};
use crate::viz::sinks::same_file;

/// How many differing steps are listed.
const LISTED: usize = 5;

/// `rhplan diff`.
pub fn diff(a_path: &Path, b_path: &Path, save: Option<&Path>) -> Result<ExitCode, Failure> {
    if let Some(out) = save {
        check_output_file("--save", out).map_err(Failure::Input)?;
        for input in [a_path, b_path] {
            if same_file(out, input) {
                return Err(Failure::Input(anyhow!(
                    "--save {}: is an input recording; give another file name",
                    out.display()
                )));
            }
        }
    }
    let read = |p: &Path| -> Result<Recording, Failure> {
        let rec = rrd::read(p).map_err(Failure::Input)?;
        if rec.scenario_toml().is_none() {
            return Err(Failure::Input(anyhow!(
                "{}: no {} document: not an rhplan recording",
                p.display(),
                paths::META_SCENARIO
            )));
        }
        Ok(rec)
    };
    let a = read(a_path)?;
    let b = read(b_path)?;
    outln!("a: {}  ({})", a_path.display(), describe(&a));
    outln!("b: {}  ({})", b_path.display(), describe(&b));

    let tracks_same = print_tracks(&a, &b);
    let outcome_same = print_summaries(&a, &b);
    let keys = print_scenarios(&a, &b);
    let checks_same = print_matching(&a, &b);
    let lanes_same = print_states(&a, &b);

    let identical = match tracks_same {
        Some(same) => same && outcome_same,
        // Neither run finished: as far as they go.
        None => outcome_same && checks_same && lanes_same,
    };
    outln!();
    if identical {
        let scenarios = match keys {
            0 => String::new(),
            1 => " (from scenarios that differ in 1 key)".into(),
            n => format!(" (from scenarios that differ in {n} keys)"),
        };
        outln!(
            "the runs are identical{}{scenarios}",
            if tracks_same.is_none() {
                " as far as the recordings go (neither holds a track); the matching outcomes and the state lane agree"
            } else if a.track_csv.is_none() || b.track_csv.is_none() {
                " as far as the recordings go: tracks bit for bit, the matching outcomes and the state lane agree"
            } else {
                ": tracks bit for bit, the same summary outcome"
            }
        );
    } else {
        outln!("the runs DIFFER");
    }

    if let Some(out) = save {
        let parts = [("a", a_path), ("b", b_path)].map(|(p, file)| Part {
            prefix: p.to_owned(),
            label: p.to_owned(),
            file: file.to_path_buf(),
        });
        // A signal while it is written lets it finish (see main).
        let _writing = super::signals::writing();
        combined::write(out, &parts).map_err(Failure::Runtime)?;
        outln!(
            "combined recording: {0}  (a/… and b/… side by side; open it with: rerun {0})",
            out.display()
        );
    }
    Ok(if identical {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// Scenario, seed, policy and how the run ended, in a few words.
fn describe(r: &Recording) -> String {
    let keys = r.scenario_toml().map(flatten_toml).unwrap_or_default();
    let get = |k: &str| keys.get(k).map_or("?", |v| v.trim_matches('"')).to_owned();
    let end = match r.summary() {
        Some(s) => format!("{} after {} steps", plain(&s["result"]), plain(&s["steps"])),
        None => "no meta/summary: the run did not finish".into(),
    };
    format!(
        "scenario {}, seed {}, policy {}; {end}",
        get("name"),
        get("seed"),
        get("replanning.policy")
    )
}

/// A JSON value as text, strings without their quotes.
fn plain(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::String(s) => s.clone(),
        serde_json::Value::Null => "-".into(),
        v => v.to_string(),
    }
}

/// Where two track CSVs differ.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackDiff {
    /// Samples (rows after the header) in each.
    pub samples: (usize, usize),
    /// The first differing sample: its index (0 = the start), its `step`
    /// and `t`, and the position gap there (`None` when only one track has
    /// that sample). `None` when the tracks are identical.
    pub first: Option<FirstDifference>,
    /// The largest position gap over the samples both have, m, and the
    /// step where it is.
    pub max_gap: (f64, i64),
}

/// The first differing sample of two tracks.
#[derive(Clone, Debug, PartialEq)]
pub struct FirstDifference {
    /// Its index among the samples (0 = the start).
    pub sample: usize,
    /// Its `step` column.
    pub step: i64,
    /// Its `t` column, s.
    pub t: f64,
    /// The distance between the two positions, m.
    pub gap: Option<f64>,
}

/// Compares two track CSVs (`t,north,east,…,step`, as
/// [`crate::sim::Simulation::track_csv`] writes them), row by row.
pub fn track_diff(a: &str, b: &str) -> TrackDiff {
    let (ra, rb): (Vec<&str>, Vec<&str>) = (a.lines().collect(), b.lines().collect());
    let header: Vec<&str> = ra.first().map_or(Vec::new(), |h| h.split(',').collect());
    let col =
        |name: &str, default: usize| header.iter().position(|h| *h == name).unwrap_or(default);
    let (ct, cn, ce) = (col("t", 0), col("north", 1), col("east", 2));
    let cs = col("step", header.len().saturating_sub(1));
    let parse = |l: &str| -> Vec<f64> {
        l.split(',')
            .map(|v| v.parse().unwrap_or(f64::NAN))
            .collect()
    };
    let at = |v: &[f64], c: usize| v.get(c).copied().unwrap_or(f64::NAN);
    let (sa, sb) = (&ra[ra.len().min(1)..], &rb[rb.len().min(1)..]);
    let gap = |x: &[f64], y: &[f64]| (at(x, cn) - at(y, cn)).hypot(at(x, ce) - at(y, ce));
    let mut max_gap = (0.0, 0);
    for (x, y) in sa.iter().zip(sb) {
        let (p, q) = (parse(x), parse(y));
        let g = gap(&p, &q);
        if g > max_gap.0 {
            max_gap = (g, at(&p, cs) as i64);
        }
    }
    let k = sa.iter().zip(sb).position(|(x, y)| x != y);
    let k = k.or((sa.len() != sb.len()).then(|| sa.len().min(sb.len())));
    let first = k.map(|k| {
        let (p, q) = (sa.get(k).map(|l| parse(l)), sb.get(k).map(|l| parse(l)));
        let row = p.as_ref().or(q.as_ref()).cloned().unwrap_or_default();
        FirstDifference {
            sample: k,
            step: at(&row, cs) as i64,
            t: at(&row, ct),
            gap: p.zip(q).map(|(p, q)| gap(&p, &q)),
        }
    });
    TrackDiff {
        samples: (sa.len(), sb.len()),
        first,
        max_gap,
    }
}

/// The tracks: `Some(identical)` when both recordings have one, `None`
/// when neither has. A run that did not finish (no `meta/track`) is
/// compared on the rows it logged step by step (`meta/track_rows`).
fn print_tracks(a: &Recording, b: &Recording) -> Option<bool> {
    outln!("\n== track");
    let (ta, tb) = (a.track(), b.track());
    for (name, t) in [("a", &ta), ("b", &tb)] {
        match t {
            Some((_, false)) => outln!(
                "{name} has no {}: the run did not finish; it is compared as far as it goes (its {})",
                paths::META_TRACK,
                paths::META_TRACK_ROWS
            ),
            None => outln!("{name} holds no track at all"),
            Some((_, true)) => {}
        }
    }
    let (ta, tb) = match (ta, tb) {
        (Some((x, _)), Some((y, _))) => (x, y),
        (None, None) => {
            outln!("tracks not compared");
            return None;
        }
        _ => {
            outln!("tracks not compared: only one recording has one");
            return Some(false);
        }
    };
    let (ta, tb) = (ta.as_str(), tb.as_str());
    let d = track_diff(ta, tb);
    match &d.first {
        None => {
            outln!("identical: {} samples, bit for bit", d.samples.0);
            Some(true)
        }
        Some(f) => {
            let gap = f.gap.map_or_else(
                || "only one track has it".to_owned(),
                |g| format!("position gap {g:.3} m"),
            );
            outln!(
                "a {} samples, b {}; first difference at step {} (sample {}, t = {} s): {gap}",
                d.samples.0,
                d.samples.1,
                f.step,
                f.sample,
                f.t
            );
            outln!(
                "largest position gap {:.3} m (step {}) over the {} samples both have",
                d.max_gap.0,
                d.max_gap.1,
                d.samples.0.min(d.samples.1)
            );
            Some(false)
        }
    }
}

/// The summary fields shown side by side: (key, label, part of the
/// outcome). Wall-clock timings differ between any two runs and are shown
/// only.
const SUMMARY: [(&str, &str, bool); 10] = [
    ("result", "result", true),
    ("steps", "steps", true),
    ("level_set_updates", "level-set updates", true),
    ("matching_failures", "matching failures", true),
    ("path_length_m", "path length (m)", true),
    ("min_clearance_m", "min clearance (m)", true),
    ("collisions", "collisions", true),
    ("final_distance_to_goal_m", "to the goal (m)", true),
    ("replan_ms_median", "replan median (ms)", false),
    ("replan_ms_p99", "replan p99 (ms)", false),
];

/// The summaries side by side; true when their outcome (every field but
/// the timings) is the same, or neither has one.
fn print_summaries(a: &Recording, b: &Recording) -> bool {
    outln!("\n== summary");
    let (sa, sb) = (a.summary(), b.summary());
    let none = "-";
    for (name, s) in [("a", &sa), ("b", &sb)] {
        if s.is_none() {
            outln!(
                "{name} has no {}: the run did not finish",
                paths::META_SUMMARY
            );
        }
    }
    outln!("{:<22}{:<32}b", "", "a");
    let mut same = sa.is_some() == sb.is_some();
    for (key, label, outcome) in SUMMARY {
        let va = sa.as_ref().map(|s| s[key].clone());
        let vb = sb.as_ref().map(|s| s[key].clone());
        let differs = va != vb;
        // Rounded, unless that would hide the difference.
        let rounded = |v: &Option<serde_json::Value>| match v {
            None => none.to_owned(),
            Some(serde_json::Value::Number(n)) if n.is_f64() => {
                format!("{:.3}", n.as_f64().unwrap_or(f64::NAN))
            }
            Some(v) => plain(v),
        };
        let text = |v: &Option<serde_json::Value>| {
            if differs && outcome && rounded(&va) == rounded(&vb) {
                v.as_ref().map_or(none.into(), plain)
            } else {
                rounded(v)
            }
        };
        if outcome && differs {
            same = false;
        }
        let mark = match (differs, outcome) {
            (false, _) => "",
            (true, true) => "  ≠",
            (true, false) => "  (timing, not compared)",
        };
        outln!("{label:<22}{:<32}{}{mark}", text(&va), text(&vb));
    }
    same
}

/// A scenario TOML as dotted keys (`horizon.t`) and their values.
pub fn flatten_toml(text: &str) -> BTreeMap<String, String> {
    let mut flat = Vec::new();
    if let Ok(t) = text.parse::<toml::Table>() {
        crate::config::flat_keys("", &t, &mut flat);
    }
    flat.into_iter().map(|(k, v)| (k, v.to_string())).collect()
}

/// The scenario keys whose values differ: (key, a's value, b's value),
/// `None` where a recording lacks the key.
pub fn scenario_differences(a: &str, b: &str) -> Vec<(String, Option<String>, Option<String>)> {
    let (fa, fb) = (flatten_toml(a), flatten_toml(b));
    let mut keys: Vec<&String> = fa.keys().chain(fb.keys()).collect();
    keys.sort();
    keys.dedup();
    keys.into_iter()
        .filter(|k| fa.get(*k) != fb.get(*k))
        .map(|k| (k.clone(), fa.get(k).cloned(), fb.get(k).cloned()))
        .collect()
}

/// The rhplan version and commit line of a `meta/scenario` document.
fn build_line(r: &Recording) -> Option<String> {
    let doc = r.scenario_doc.as_deref()?;
    let line = doc.lines().find(|l| l.contains("(commit "))?;
    let at = line.find("rhplan ")?;
    Some(line[at..].to_owned())
}

/// The differing scenario keys (the version and commit are not compared);
/// how many.
fn print_scenarios(a: &Recording, b: &Recording) -> usize {
    let (ta, tb) = (
        a.scenario_toml().unwrap_or(""),
        b.scenario_toml().unwrap_or(""),
    );
    let diffs = scenario_differences(ta, tb);
    let n = flatten_toml(ta).len();
    if diffs.is_empty() {
        outln!("\n== scenario: the same ({n} keys)");
    } else {
        outln!(
            "\n== scenario: {} key{} differ{}",
            diffs.len(),
            if diffs.len() == 1 { "" } else { "s" },
            if diffs.len() == 1 { "s" } else { "" }
        );
        let shown = |v: &Option<String>| v.clone().unwrap_or_else(|| "(absent)".into());
        for (k, va, vb) in &diffs {
            outln!("  {k:<30} a {}  |  b {}", shown(va), shown(vb));
        }
    }
    let (ba, bb) = (build_line(a), build_line(b));
    if ba != bb {
        outln!(
            "  (built by {} and {}; not compared)",
            ba.unwrap_or_else(|| "?".into()),
            bb.unwrap_or_else(|| "?".into())
        );
    }
    diffs.len()
}

/// The outcome of one matching check, from its event text: `PASS`,
/// `FAIL` or `FAIL stall`.
fn verdict(text: &str) -> String {
    if text.starts_with("FAIL stall") {
        "FAIL stall".into()
    } else {
        text.split_whitespace().next().unwrap_or("").to_owned()
    }
}

/// The matching outcomes per step: step → the verdicts of its attempts,
/// in attempt order.
pub fn matching_outcomes(r: &Recording) -> BTreeMap<i64, Vec<String>> {
    let mut by: BTreeMap<i64, BTreeMap<u64, String>> = BTreeMap::new();
    for ev in r.events.iter().filter(|e| e.path == paths::EVENTS_MATCHING) {
        let n = by.entry(ev.step).or_default().len() as u64;
        let attempt = ev
            .text
            .split_whitespace()
            .find_map(|w| w.strip_prefix("attempt=")?.parse().ok())
            .unwrap_or(n);
        by.entry(ev.step)
            .or_default()
            .insert(attempt, verdict(&ev.text));
    }
    by.into_iter()
        .map(|(s, m)| (s, m.into_values().collect()))
        .collect()
}

/// Steps where two per-step maps differ, among the steps both have, and
/// the steps only one has.
fn step_differences<V: PartialEq>(
    a: &BTreeMap<i64, V>,
    b: &BTreeMap<i64, V>,
) -> (Vec<i64>, usize, usize, usize) {
    let common: Vec<i64> = a.keys().filter(|s| b.contains_key(s)).copied().collect();
    let differ = common.iter().filter(|s| a[s] != b[s]).copied().collect();
    let only_a = a.keys().filter(|s| !b.contains_key(s)).count();
    let only_b = b.keys().filter(|s| !a.contains_key(s)).count();
    (differ, common.len(), only_a, only_b)
}

/// Where only one run has steps.
fn only_text(only_a: usize, only_b: usize) -> String {
    match (only_a, only_b) {
        (0, 0) => String::new(),
        (n, 0) => format!("; a has {n} more step{}", if n == 1 { "" } else { "s" }),
        (0, n) => format!("; b has {n} more step{}", if n == 1 { "" } else { "s" }),
        (x, y) => format!("; {x} steps only in a, {y} only in b"),
    }
}

/// The matching outcomes by step; true when they agree on every step.
fn print_matching(a: &Recording, b: &Recording) -> bool {
    let (ma, mb) = (matching_outcomes(a), matching_outcomes(b));
    let (differ, common, only_a, only_b) = step_differences(&ma, &mb);
    let rest = only_text(only_a, only_b);
    if differ.is_empty() {
        outln!("\n== matching outcome: the same on the {common} steps both have{rest}");
    } else {
        outln!(
            "\n== matching outcome: differs at {} of the {common} steps both have{rest}",
            differ.len()
        );
        for s in differ.iter().take(LISTED) {
            outln!(
                "  step {s:>4}  a {}  |  b {}",
                ma[s].join(", "),
                mb[s].join(", ")
            );
        }
        if differ.len() > LISTED {
            outln!("  … and {} more", differ.len() - LISTED);
        }
    }
    differ.is_empty() && only_a == 0 && only_b == 0
}

/// The `state/matching` lane by step; true when it agrees on every step.
fn print_states(a: &Recording, b: &Recording) -> bool {
    let lane = |r: &Recording| -> BTreeMap<i64, String> {
        r.states
            .get(paths::STATE_MATCHING)
            .map(|v| v.iter().cloned().collect())
            .unwrap_or_default()
    };
    let (la, lb) = (lane(a), lane(b));
    let (differ, common, only_a, only_b) = step_differences(&la, &lb);
    let rest = only_text(only_a, only_b);
    match differ.first() {
        None => outln!("== state lane: the same on the {common} steps both have{rest}"),
        Some(s) => outln!(
            "== state lane: differs at {} of the {common} steps both have{rest}; first at step {s}: a `{}`, b `{}`",
            differ.len(),
            la[s],
            lb[s]
        ),
    }
    differ.is_empty() && only_a == 0 && only_b == 0
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEAD: &str = "t,north,east,beta,psi,r,u,step\n";

    #[test]
    fn the_first_differing_sample_and_the_gaps() {
        let a =
            format!("{HEAD}0,0,0,0,0,0,0,0\n1,1,0,0,0,0,0,0\n2,2,0,0,0,0,0,1\n3,3,0,0,0,0,0,1\n");
        let b =
            format!("{HEAD}0,0,0,0,0,0,0,0\n1,1,0,0,0,0,0,0\n2,2,0.5,0,0,0,0,1\n3,3,4,0,0,0,0,1\n");
        let d = track_diff(&a, &b);
        assert_eq!(d.samples, (4, 4));
        let f = d.first.unwrap();
        assert_eq!((f.sample, f.step, f.t), (2, 1, 2.0));
        assert_eq!(f.gap, Some(0.5));
        assert_eq!(d.max_gap, (4.0, 1));
        assert_eq!(track_diff(&a, &a).first, None);
        // One track a prefix of the other: the first extra sample.
        let short: String = a.lines().take(3).map(|l| format!("{l}\n")).collect();
        let f = track_diff(&short, &a).first.unwrap();
        assert_eq!((f.sample, f.step, f.gap), (2, 1, None));
    }

    #[test]
    fn scenario_keys_are_compared_dotted() {
        let a = "name = \"x\"\nseed = 3\n[horizon]\nt = 60.0\ndelta = 6.0\n[fusion]\nhit = [0.8, 0.0]\n";
        let b = "name = \"x\"\nseed = 3\n[horizon]\nt = 48.0\ndelta = 6.0\n[fusion]\nhit = [0.8, 0.1]\n";
        let d = scenario_differences(a, b);
        let keys: Vec<&str> = d.iter().map(|x| x.0.as_str()).collect();
        assert_eq!(keys, ["fusion.hit", "horizon.t"]);
        assert_eq!(d[1].1.as_deref(), Some("60.0"));
        assert!(scenario_differences(a, a).is_empty());
    }

    #[test]
    fn verdicts() {
        assert_eq!(verdict("FAIL stall: Q at …"), "FAIL stall");
        assert_eq!(verdict("FAIL margin=-1 …"), "FAIL");
        assert_eq!(verdict("PASS margin=1 …"), "PASS");
    }
}
