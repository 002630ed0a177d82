//! A recording that never reached its end (a killed run's `.partial`),
//! made whole (`rhplan recover`): every chunk that survived, copied under
//! the same recording id without its rows of the steps from
//! [`Ending::step`] on (a file cut inside a flush, a full disk, can hold
//! one entity's rows of steps whose other rows were lost), then what the
//! end of a run would have
//! logged — `meta/summary`, `meta/track` and a line in `events/run` — and
//! the run blueprint, written under a partial name and renamed when
//! complete, so the result verifies.

use std::path::Path;

use anyhow::Context;
use rerun::external::arrow::array::BooleanArray;
use rerun::external::re_log_encoding::DecoderApp;
use rerun::log::{Chunk, LogMsg};

use super::blueprint::blueprint;
use super::sinks::{create_exclusive, partial_path, publish};
use crate::paths;

/// What [`write`] adds at the end.
pub struct Ending<'a> {
    /// The recording id to keep.
    pub recording_id: &'a str,
    /// The step the added rows are logged at: the number of steps that
    /// survived whole; the copied rows of this step and later are left out.
    pub step: i64,
    /// Simulated time there, s.
    pub t: f64,
    /// `meta/summary` (JSON).
    pub summary_json: &'a str,
    /// `meta/track` (CSV).
    pub track_csv: &'a str,
    /// The `events/run` line.
    pub note: &'a str,
}

/// Copies the recording store of `input` into `out`, up to the step
/// before `end.step`, and ends it with `end`; returns the number of chunks
/// copied (whole or in part).
pub fn write(input: &Path, out: &Path, end: &Ending) -> anyhow::Result<usize> {
    let tmp = partial_path(out);
    create_exclusive(&tmp)?;
    let (rec, writes) = super::sinks::save_to(
        rerun::RecordingStreamBuilder::new("rhplan")
            .recording_id(end.recording_id)
            .with_blueprint(blueprint()),
        &tmp,
    )?;
    rec.disable_timeline("log_time");
    rec.disable_timeline("log_tick");
    let copied = (|| -> anyhow::Result<usize> {
        let file =
            std::fs::File::open(input).with_context(|| format!("opening {}", input.display()))?;
        let mut n = 0;
        for msg in DecoderApp::decode_lazy(std::io::BufReader::new(file)) {
            // The first broken message is where the writer was killed.
            let Ok(LogMsg::ArrowMsg(store, arrow)) = msg else {
                if msg.is_err() {
                    break;
                }
                continue;
            };
            if store.kind() != rerun::StoreKind::Recording {
                continue;
            }
            if let Some(chunk) = Chunk::from_arrow_msg(&arrow)
                .ok()
                .and_then(|c| before_step(c, end.step))
            {
                rec.send_chunk(chunk);
                n += 1;
            }
        }
        rec.set_time_sequence(paths::STEP, end.step);
        rec.set_duration_secs(paths::SIM_TIME, end.t);
        rec.log(
            paths::EVENTS_RUN,
            &rerun::TextLog::new(end.note).with_level(rerun::TextLogLevel::WARN),
        )?;
        rec.log_static(
            paths::META_SUMMARY,
            &rerun::TextDocument::new(end.summary_json),
        )?;
        rec.log_static(paths::META_TRACK, &rerun::TextDocument::new(end.track_csv))?;
        rec.flush_blocking()
            .with_context(|| format!("writing {}", tmp.display()))?;
        Ok(n)
    })();
    drop(rec); // closes the file and writes its footer
               // A failed write (a full disk), with its cause, fails the copy.
    let copied = copied.and_then(|n| writes.check().map(|()| n));
    match copied {
        Ok(n) => {
            publish(out)
                .with_context(|| format!("renaming {} to {}", tmp.display(), out.display()))?;
            Ok(n)
        }
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

/// `chunk` without its rows at `step` and after on the `step` timeline
/// (static chunks and chunks off that timeline whole); `None` if no row
/// is left.
fn before_step(chunk: Chunk, step: i64) -> Option<Chunk> {
    let timeline = rerun::TimelineName::from_static_str(paths::STEP);
    let keep: Vec<bool> = match chunk.timelines().get(&timeline) {
        Some(col) if !chunk.is_static() => col.times_raw().iter().map(|&t| t < step).collect(),
        _ => return Some(chunk),
    };
    if keep.iter().all(|&k| k) {
        return Some(chunk);
    }
    if !keep.iter().any(|&k| k) {
        return None;
    }
    chunk.filtered(&BooleanArray::from(keep))
}
