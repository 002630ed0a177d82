//! A recording cut at one step (`rhplan snapshot`): the messages of a
//! decoded recording with only the rows logged at `step` ≤ N kept, the
//! static data and the blueprint whole. A viewer opening the cut follows
//! its latest data, so it shows step N.

use std::collections::HashMap;
use std::path::Path;

use rerun::external::arrow::array::{Array, BooleanArray};
use rerun::log::{Chunk, LogMsg};

use crate::paths;

/// What a cut kept.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CutStats {
    /// The source's last step (static rows aside).
    pub last_step: Option<i64>,
    /// Rows kept (static ones included).
    pub rows_kept: usize,
    /// Rows dropped (logged after the cut, or under `world/` and
    /// superseded by a later row at or before it).
    pub rows_dropped: usize,
}

/// A recording cut at a step, ready to be written.
pub struct Cut {
    msgs: Vec<LogMsg>,
    /// What it kept.
    pub stats: CutStats,
}

impl Cut {
    /// Writes the cut recording to the file `path`.
    pub fn write(self, path: &Path) -> anyhow::Result<()> {
        write(self.msgs, path)
    }
}

/// `msgs` (a recording's messages, as [`crate::rrd::messages`] reads
/// them) cut at step `step`: see [`cut_messages`].
pub fn cut(msgs: Vec<LogMsg>, step: i64) -> Cut {
    let (msgs, stats) = cut_messages(msgs, step);
    Cut { msgs, stats }
}

/// `msgs` cut at step `step`: the recording's rows logged at a later step
/// are left out; static rows, rows not on the step timeline, the store
/// infos and the blueprint are kept as they are. Under `world/` (the map
/// views, which show each component's latest value) only the rows holding
/// a component's latest value at `step` are kept: the vehicle's track,
/// say, is logged whole at every step, and the viewer, which takes its
/// screenshot while it is still loading, needs the cut small.
pub fn cut_messages(msgs: Vec<LogMsg>, step: i64) -> (Vec<LogMsg>, CutStats) {
    let timeline = rerun::TimelineName::from_static_str(paths::STEP);
    let mut stats = CutStats::default();
    /// A message, its chunk decoded when it is a recording's timed rows.
    enum Item {
        Keep(LogMsg),
        Timed(LogMsg, Box<Chunk>, Vec<i64>),
    }
    let mut items = Vec::with_capacity(msgs.len());
    // Per (entity, component) under world/, the latest step ≤ `step` it
    // was logged at.
    let mut latest: HashMap<(String, String), i64> = HashMap::new();
    for msg in msgs {
        let LogMsg::ArrowMsg(store, arrow) = &msg else {
            items.push(Item::Keep(msg));
            continue;
        };
        if store.kind() != rerun::StoreKind::Recording {
            items.push(Item::Keep(msg));
            continue;
        }
        let Ok(chunk) = Chunk::from_arrow_msg(arrow) else {
            items.push(Item::Keep(msg));
            continue;
        };
        let times = match chunk.timelines().get(&timeline) {
            Some(col) if !chunk.is_static() => col.times_raw().to_vec(),
            _ => {
                stats.rows_kept += chunk.num_rows();
                items.push(Item::Keep(msg));
                continue;
            }
        };
        if let Some(&last) = times.iter().max() {
            stats.last_step = Some(stats.last_step.map_or(last, |l| l.max(last)));
        }
        let entity = chunk.entity_path().to_string();
        if is_map(&entity) {
            for (component, column) in chunk.components().iter() {
                for (row, &t) in times.iter().enumerate() {
                    if t <= step && column.list_array.is_valid(row) {
                        let e = latest
                            .entry((entity.clone(), component.to_string()))
                            .or_insert(t);
                        *e = (*e).max(t);
                    }
                }
            }
        }
        items.push(Item::Timed(msg, Box::new(chunk), times));
    }
    let mut out = Vec::with_capacity(items.len());
    for item in items {
        let (msg, chunk, times) = match item {
            Item::Keep(msg) => {
                out.push(msg);
                continue;
            }
            Item::Timed(msg, chunk, times) => (msg, chunk, times),
        };
        let entity = chunk.entity_path().to_string();
        let map = is_map(&entity);
        let keep: Vec<bool> = times
            .iter()
            .enumerate()
            .map(|(row, &t)| {
                t <= step
                    && (!map
                        || chunk.components().iter().any(|(component, column)| {
                            column.list_array.is_valid(row)
                                && latest.get(&(entity.clone(), component.to_string())) == Some(&t)
                        }))
            })
            .collect();
        let kept = keep.iter().filter(|&&k| k).count();
        stats.rows_kept += kept;
        stats.rows_dropped += keep.len() - kept;
        if kept == keep.len() {
            out.push(msg);
            continue;
        }
        if kept == 0 {
            continue;
        }
        let LogMsg::ArrowMsg(store, _) = &msg else {
            continue;
        };
        let filtered = chunk
            .filtered(&BooleanArray::from(keep))
            .and_then(|c| c.to_arrow_msg().ok());
        if let Some(arrow) = filtered {
            out.push(LogMsg::ArrowMsg(store.clone(), arrow));
        }
    }
    (out, stats)
}

/// An entity of the map views (`world/…`), whose latest value is all a
/// picture shows.
fn is_map(entity: &str) -> bool {
    entity.trim_start_matches('/').starts_with("world/")
}

/// Writes `msgs` to the recording file `path` as they are.
pub fn write(msgs: Vec<LogMsg>, path: &Path) -> anyhow::Result<()> {
    super::sinks::write_messages(msgs, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cut_keeps_static_rows_and_the_steps_up_to_n() {
        let (rec, storage) = rerun::RecordingStreamBuilder::new("rhplan-cut-test")
            .memory()
            .unwrap();
        rec.log_static("meta/x", &rerun::TextDocument::new("static"))
            .unwrap();
        for s in 0..10 {
            rec.set_time_sequence(paths::STEP, s);
            rec.log("plots/y", &rerun::Scalars::single(s as f64))
                .unwrap();
        }
        rec.flush_blocking().unwrap();
        let msgs = storage.take();
        let (cut_msgs, stats) = cut_messages(msgs, 4);
        assert_eq!(stats.last_step, Some(9));
        assert_eq!(stats.rows_dropped, 5);
        let r = crate::rrd::decode(cut_msgs);
        let steps: Vec<i64> = r.scalars["plots/y"].iter().map(|e| e.0).collect();
        assert_eq!(steps, [0, 1, 2, 3, 4]);
        assert_eq!(r.rows("meta/x"), 1);
        // Under world/: only each component's latest row at the cut.
        let (rec, storage) = rerun::RecordingStreamBuilder::new("rhplan-cut-test")
            .memory()
            .unwrap();
        for s in 0..10 {
            rec.set_time_sequence(paths::STEP, s);
            let label = format!("at {s}");
            rec.log(
                "world/p",
                &rerun::Points2D::new([(s as f32, 0.0)]).with_labels([label]),
            )
            .unwrap();
            if s == 2 {
                rec.log("world/q", &rerun::Points2D::new([(0.0, 0.0)]))
                    .unwrap();
            }
        }
        rec.flush_blocking().unwrap();
        let (cut_msgs, stats) = cut_messages(storage.take(), 6);
        assert_eq!(stats.last_step, Some(9));
        let r = crate::rrd::decode(cut_msgs);
        assert_eq!(r.labels["world/p"], [(6, vec!["at 6".to_owned()])]);
        assert_eq!(r.rows("world/q"), 1);
    }
}
