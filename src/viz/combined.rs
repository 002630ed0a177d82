//! Several runs in one recording, side by side on one timeline: what
//! `rhplan diff --save` and `rhplan compare` write.
//!
//! The viewer does not synchronize the timelines of two recordings (rerun
//! issue 9766), so the runs are copied into one: every chunk of each input's
//! recording store is sent again with its entity path under the run's prefix
//! (`a/world/…`, `matching_stall/plots/…`), its timelines (`step`,
//! `sim_time`) and its static-ness unchanged, so scrubbing `step` moves
//! every run. The inputs' blueprints are dropped; the new one puts a map
//! view per run side by side (a grid for more than three), a state lane per
//! run, and plots where every run's matching margin, cost and watchdog
//! share one plot, a colour per run.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use rerun::blueprint::{
    Blueprint, ContainerLike, Grid, Horizontal, Spatial2DView, StateTimelineView, TextLogView,
    TimeSeriesView, Vertical,
};
use rerun::external::re_log_encoding::DecoderApp;
use rerun::log::{Chunk, ChunkId, LogMsg, RowId};
use rerun::EntityPath;

use super::sinks::{partial_path, publish, same_file};
use crate::paths;

/// One run to copy in.
#[derive(Clone, Debug)]
pub struct Part {
    /// Its entity-path prefix: one path part, letters, digits and `_`
    /// (see [`prefix_for`]).
    pub prefix: String,
    /// What the views and the plot legends call it (`a`, `matching+stall`).
    pub label: String,
    /// Its recording file.
    pub file: PathBuf,
}

/// The series every run contributes to the shared plots, restyled in the
/// combined recording with the run's label and colour (a static
/// `SeriesLines` with a newer row id than the run's own): (path, legend
/// after the label).
pub const SHARED_SERIES: [(&str, &str); 3] = [
    (
        paths::MATCHING_SYMLOG_MARGIN,
        "applied plan's margin, sign·log10(1+|m|)",
    ),
    (paths::COST_TOTAL, "cost of the applied plan"),
    (
        paths::WATCHDOG_FELL,
        "fall of Q at the vehicle over 10 steps",
    ),
];

/// A colour per run, in order (distinct on the viewer's dark background).
const PALETTE: [[u8; 3]; 8] = [
    [230, 60, 60],
    [60, 140, 240],
    [60, 190, 90],
    [250, 160, 30],
    [170, 110, 230],
    [230, 110, 190],
    [40, 200, 210],
    [200, 200, 80],
];

/// An entity-path-safe prefix for a name: letters and digits kept, every
/// other run of characters one `_` (`matching+stall` → `matching_stall`,
/// `periodic=1.5` → `periodic_1_5`).
pub fn prefix_for(name: &str) -> String {
    let mut out = String::new();
    for c in name.chars() {
        if c.is_ascii_alphanumeric() {
            out.push(c.to_ascii_lowercase());
        } else if !out.ends_with('_') {
            out.push('_');
        }
    }
    let out = out.trim_matches('_').to_owned();
    if out.is_empty() {
        "run".to_owned()
    } else {
        out
    }
}

/// What was copied.
#[derive(Clone, Debug, Default)]
pub struct Written {
    /// Chunks copied per part, in the parts' order.
    pub chunks: Vec<usize>,
    /// Rows copied per part.
    pub rows: Vec<usize>,
}

/// Writes the recording `out` holding every part under its prefix, with
/// the side-by-side blueprint. It is written as [`partial_path`]`(out)` and
/// renamed to `out` once complete. Fails (and writes nothing under `out`)
/// when `out` is one of the inputs, two parts share a prefix, or an input
/// cannot be decoded.
pub fn write(out: &Path, parts: &[Part]) -> anyhow::Result<Written> {
    if parts.is_empty() {
        bail!("no recordings to combine");
    }
    for (k, p) in parts.iter().enumerate() {
        if p.prefix.is_empty()
            || !p
                .prefix
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_')
        {
            bail!("prefix {:?}: not one entity-path part", p.prefix);
        }
        if parts[..k].iter().any(|q| q.prefix == p.prefix) {
            bail!("two runs share the prefix {:?}", p.prefix);
        }
        if same_file(out, &p.file) {
            bail!(
                "{}: is an input; the combined recording would overwrite it",
                out.display()
            );
        }
    }
    let tmp = partial_path(out);
    let (rec, writes) = super::sinks::save_to(
        rerun::RecordingStreamBuilder::new("rhplan").with_blueprint(blueprint(parts)),
        &tmp,
    )?;
    let copied = (|| -> anyhow::Result<Written> {
        // The shared plots' styles first, so that a viewer still loading
        // the file already shows them; they win over the copies' own
        // because static data resolves to the newest row id, and theirs
        // are newer than any row of the inputs.
        for (k, p) in parts.iter().enumerate() {
            let rgb = PALETTE[k % PALETTE.len()];
            for (path, legend) in SHARED_SERIES {
                rec.log_static(
                    format!("{}/{path}", p.prefix),
                    &rerun::SeriesLines::new()
                        .with_names([format!("{}: {legend}", p.label)])
                        .with_colors([rgb])
                        .with_widths([1.5]),
                )?;
            }
        }
        rec.flush_blocking()
            .with_context(|| format!("writing {}", tmp.display()))?;
        let written = copy_all(&rec, parts)?;
        rec.flush_blocking()
            .with_context(|| format!("writing {}", tmp.display()))?;
        Ok(written)
    })();
    drop(rec); // closes the file and writes its footer
               // A failed write (a full disk), with its cause, fails the copy.
    let copied = copied.and_then(|n| writes.check().map(|()| n));
    let written = match copied {
        Ok(w) => w,
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
    };
    publish(out).with_context(|| format!("renaming {} to {}", tmp.display(), out.display()))?;
    Ok(written)
}

/// The recording store of one part's file, its chunks moved under the
/// part's prefix, one at a time.
struct Source {
    shown: String,
    prefix: EntityPath,
    /// Added to every row id: the part's index in its high (nanosecond)
    /// half, so that the same file given twice does not repeat ids (the
    /// order within a part is kept, so the latest static value stays the
    /// latest).
    shift: u128,
    /// Only the static chunks (the first pass), or only the others.
    statics: bool,
    msgs: Box<dyn Iterator<Item = anyhow::Result<LogMsg>>>,
}

impl Source {
    fn open(part: &Part, k: u64, statics: bool) -> anyhow::Result<Self> {
        let shown = part.file.display().to_string();
        let file = std::fs::File::open(&part.file).with_context(|| format!("opening {shown}"))?;
        let name = shown.clone();
        let msgs = DecoderApp::decode_lazy(std::io::BufReader::new(file)).map(move |m| {
            m.map_err(|e| anyhow::anyhow!("{name}: not a readable Rerun recording ({e})"))
        });
        Ok(Self {
            shown,
            prefix: EntityPath::from_single_string(part.prefix.as_str()),
            shift: u128::from(k) << 64,
            statics,
            msgs: Box::new(msgs),
        })
    }

    /// The next chunk of the recording store, moved; `None` at the end.
    fn next_chunk(&mut self) -> anyhow::Result<Option<Chunk>> {
        for msg in self.msgs.by_ref() {
            let LogMsg::ArrowMsg(store, arrow) = msg? else {
                continue;
            };
            if store.kind() != rerun::StoreKind::Recording {
                continue; // the input's blueprint
            }
            let chunk = Chunk::from_arrow_msg(&arrow).map_err(|e| {
                anyhow::anyhow!("{}: a chunk that does not decode ({e})", self.shown)
            })?;
            if chunk.entity_path().is_reserved() {
                continue; // `__properties`: the new recording has its own
            }
            if chunk.is_static() != self.statics {
                continue;
            }
            let ids: Vec<RowId> = chunk
                .row_ids()
                .map(|id| RowId::from_u128(id.as_u128().wrapping_add(self.shift)))
                .collect();
            let moved = Chunk::new(
                ChunkId::new(),
                self.prefix.join(chunk.entity_path()),
                None,
                RowId::arrow_from_slice(&ids),
                chunk.timelines().clone(),
                chunk.components().clone(),
            )
            .map_err(|e| {
                anyhow::anyhow!("{}: re-chunking {} ({e})", self.shown, chunk.entity_path())
            })?;
            return Ok(Some(moved));
        }
        Ok(None)
    }
}

/// Copies every part's recording store into `rec`: first the static
/// chunks (the pictures, the styles), then the others, a chunk of each part
/// in turn, so that a viewer still loading the file already shows every
/// run on its pictures, up to some step. Chunks and rows per part.
fn copy_all(rec: &rerun::RecordingStream, parts: &[Part]) -> anyhow::Result<Written> {
    let mut written = Written {
        chunks: vec![0; parts.len()],
        rows: vec![0; parts.len()],
    };
    for statics in [true, false] {
        let mut sources = parts
            .iter()
            .enumerate()
            .map(|(k, p)| Source::open(p, k as u64, statics))
            .collect::<anyhow::Result<Vec<_>>>()?;
        let mut live: Vec<usize> = (0..parts.len()).collect();
        while !live.is_empty() {
            let mut still = Vec::new();
            for &k in &live {
                if let Some(chunk) = sources[k].next_chunk()? {
                    written.chunks[k] += 1;
                    written.rows[k] += chunk.num_rows();
                    rec.send_chunk(chunk);
                    still.push(k);
                }
            }
            live = still;
        }
        if statics {
            // The pictures ahead of the steps in the file.
            rec.flush_blocking()?;
        }
    }
    for (k, p) in parts.iter().enumerate() {
        if written.chunks[k] == 0 {
            bail!("{}: no recording data", p.file.display());
        }
    }
    Ok(written)
}

/// The side-by-side blueprint: a map per run on top (in a row for up to
/// three, else a grid), the state lanes, then the shared plots and the
/// event log.
pub fn blueprint(parts: &[Part]) -> Blueprint {
    let under = |p: &Part, path: &str| format!("+ /{}/{path}", p.prefix);
    let maps: Vec<ContainerLike> = parts
        .iter()
        .map(|p| {
            let file = p
                .file
                .file_name()
                .map_or(String::new(), |f| f.to_string_lossy().into_owned());
            Spatial2DView::new(format!("{}: {file}", p.label))
                .with_origin(format!("/{}", p.prefix))
                .with_contents([
                    format!("+ /{}/world/**", p.prefix),
                    format!("- /{}/{}/**", p.prefix, paths::MAP_TRUTH),
                    format!("- /{}/{}/**", p.prefix, paths::MAP_UNSEEN),
                    format!("- /{}/{}/**", p.prefix, paths::MAP_PRIOR),
                ])
                .into()
        })
        .collect();
    let n = maps.len();
    let top: ContainerLike = if n <= 3 {
        Horizontal::new(maps).into()
    } else {
        Grid::new(maps)
            .with_grid_columns(n.div_ceil(2) as u32)
            .into()
    };
    let shared = |title: &str, path: &str, extra: Option<&str>| -> ContainerLike {
        let mut contents: Vec<String> = parts.iter().map(|p| under(p, path)).collect();
        if let Some(extra) = extra {
            contents.push(under(&parts[0], extra));
        }
        TimeSeriesView::new(title)
            .with_origin("/")
            .with_contents(contents)
            .into()
    };
    let margin = shared(
        "Matching margin, signed log (≥ 0 passes), per run",
        paths::MATCHING_SYMLOG_MARGIN,
        Some(paths::MATCHING_ZERO),
    );
    let watchdog = shared(
        "No progress? Fall of Q at the vehicle over 10 steps, per run",
        paths::WATCHDOG_FELL,
        Some(paths::WATCHDOG_NEED),
    );
    let cost = shared("Cost of the applied plan, per run", paths::COST_TOTAL, None);
    let state = StateTimelineView::new("Matching outcome per step, per run")
        .with_origin("/")
        .with_contents(
            parts
                .iter()
                .map(|p| under(p, paths::STATE_MATCHING))
                .collect::<Vec<_>>(),
        );
    let log = TextLogView::new("Events, per run")
        .with_origin("/")
        .with_contents(
            parts
                .iter()
                .map(|p| under(p, "events/**"))
                .collect::<Vec<_>>(),
        );
    let bottom = Horizontal::new([margin, watchdog, cost, log.into()])
        .with_column_shares([1.0, 1.0, 1.0, 1.4]);
    // The maps are the most of it; every lane gets its row.
    let map_share = if n <= 3 { 2.0 } else { 3.0 };
    let lanes = 0.3 + 0.22 * n as f32;
    super::blueprint::with_run_panels(Blueprint::new(
        Vertical::new([top, state.into(), bottom.into()]).with_row_shares([map_share, lanes, 1.0]),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prefixes_are_one_safe_path_part() {
        assert_eq!(prefix_for("matching+stall"), "matching_stall");
        assert_eq!(prefix_for("every-step"), "every_step");
        assert_eq!(prefix_for("periodic=1"), "periodic_1");
        assert_eq!(prefix_for("periodic=1.5"), "periodic_1_5");
        assert_eq!(prefix_for("never"), "never");
        assert_eq!(prefix_for("+++"), "run");
    }
}
