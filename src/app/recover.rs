//! `rhplan recover FILE.partial [--out FILE.rrd]`: a killed run's partial
//! recording made whole ([`crate::viz::recover`]): the steps that survived,
//! the summary (`result = "interrupted"`, `recovered_from`) and the track
//! rebuilt from the rows logged step by step.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use super::args::check_output_file;
use super::Failure;
use crate::viz::recover::{self, Ending};

/// The file a partial recording was to become: `NAME.rrd.<pid>.partial` →
/// `NAME.rrd`; any other name gets `.recovered.rrd`.
pub fn default_out(input: &Path) -> PathBuf {
    let name = input.file_name().unwrap_or_default().to_string_lossy();
    let stem = name.strip_suffix(".partial").and_then(|s| {
        let (head, pid) = s.rsplit_once('.')?;
        pid.chars().all(|c| c.is_ascii_digit()).then_some(head)
    });
    match stem {
        Some(head) if head.ends_with(".rrd") => input.with_file_name(head),
        _ => input.with_file_name(format!(
            "{}.recovered.rrd",
            name.trim_end_matches(".partial").trim_end_matches(".rrd")
        )),
    }
}

/// `rhplan recover`: exit 0 with the recording written, 2 on bad input.
pub fn recover(input: &Path, out: Option<&Path>) -> Result<ExitCode, Failure> {
    let bad = |m: String| Failure::Input(anyhow::anyhow!(m));
    let out = out.map_or_else(|| default_out(input), Path::to_path_buf);
    check_output_file("--out", &out).map_err(Failure::Input)?;
    if out.exists() {
        return Err(bad(format!(
            "--out {}: exists; it is not overwritten (give another --out)",
            out.display()
        )));
    }
    let rec = crate::rrd::read(input).map_err(Failure::Input)?;
    let Some((track, complete)) = rec.track() else {
        return Err(bad(format!(
            "{}: holds no track rows (meta/track_rows): nothing to recover",
            input.display()
        )));
    };
    // A file cut inside a flush (a full disk) can hold a step's track rows
    // and not the rest of it: only the steps whose local plan (one a step)
    // is there count, and the track is cut to them.
    let planned = rec.rows.get(crate::paths::PLAN_LOCAL).copied().unwrap_or(0) as u64;
    let track = if complete {
        track
    } else {
        // Each sample's step is its row's last column.
        let whole = |line: &&str| {
            line.rsplit(',')
                .next()
                .and_then(|v| v.parse::<u64>().ok())
                .is_some_and(|step| step < planned)
        };
        let mut csv = format!("{}\n", crate::sim::TRACK_CSV_HEADER);
        for line in track.lines().skip(1).filter(whole) {
            csv.push_str(line);
            csv.push('\n');
        }
        csv
    };
    let scenario = rec
        .scenario()
        .map_err(|e| bad(format!("{}: {e}", input.display())))?;
    let last = track.lines().last().unwrap_or_default();
    let cols: Vec<&str> = last.split(',').collect();
    let t: f64 = cols.first().and_then(|v| v.parse().ok()).unwrap_or(0.0);
    let last_step: u64 = cols.last().and_then(|v| v.parse().ok()).unwrap_or(0);
    let samples = track.lines().count().saturating_sub(1);
    // Path length and the distance left, from the track (north, east).
    let points: Vec<(f64, f64)> = track
        .lines()
        .skip(1)
        .filter_map(|l| {
            let mut v = l.split(',').skip(1).map(|x| x.parse::<f64>().ok());
            Some((v.next()??, v.next()??))
        })
        .collect();
    // Folded from +0 (an empty f64 sum is -0).
    let path_m: f64 = points
        .windows(2)
        .map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1))
        .fold(0.0, |a, b| a + b);
    let to_goal = points.last().map(|&(n, e)| {
        let g = scenario.mission.goal;
        (n - g[0]).hypot(e - g[1])
    });
    let steps = if samples > 1 { last_step + 1 } else { 0 };
    let summary = match (&rec.summary_json, complete) {
        (Some(json), true) => json.clone(),
        _ => serde_json::to_string_pretty(&serde_json::json!({
            "scenario": scenario.name,
            "seed": scenario.seed,
            "policy": scenario.replanning.policy.to_string(),
            "result": "interrupted",
            "sim_time_s": t,
            "steps": steps,
            "path_length_m": path_m,
            "final_distance_to_goal_m": to_goal,
            "recording": out.display().to_string(),
            "recovered_from": input.display().to_string(),
        }))
        .expect("a summary serializes"),
    };
    let note = format!(
        "RECOVERED from {}: the run stopped without ending its recording; {steps} steps \
         (t = {t} s) survived, the summary and the track were rebuilt from them",
        input.display()
    );
    // A signal while it is written lets it finish (see main).
    let _writing = super::signals::writing();
    let chunks = recover::write(
        input,
        &out,
        &Ending {
            recording_id: rec.recording_id.as_deref().unwrap_or("rhplan-recovered"),
            step: steps as i64,
            t,
            summary_json: &summary,
            track_csv: &track,
            note: &note,
        },
    )
    .map_err(Failure::Runtime)?;
    outln!(
        "recovered {}: {steps} steps ({samples} track samples, t = {t} s), {chunks} chunks{}",
        out.display(),
        if rec.truncated.is_some() {
            "; the file ended in a broken message, left out"
        } else {
            ""
        }
    );
    outln!("check it: rhplan replay {}", out.display());
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_partial_name_recovers_to_the_name_it_was_to_have() {
        assert_eq!(
            default_out(Path::new("d/k.rrd.123.partial")),
            Path::new("d/k.rrd")
        );
        assert_eq!(
            default_out(Path::new("k.partial")),
            Path::new("k.recovered.rrd")
        );
        assert_eq!(
            default_out(Path::new("x.rrd")),
            Path::new("x.recovered.rrd")
        );
    }
}
