//! What a recording's entities weigh in the file: per entity path, its
//! chunks and their LZ4-compressed Arrow payloads (schema and data, as the
//! file sink writes them), summed by layer (a tile's and an overview's
//! bytes count towards the layer above them).
//!
//! `rerun rrd stats` gives the total only; this is what tells the value
//! layers from the pictures and from the rest.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{bail, Context};
use rerun::external::re_log_encoding::{Compression, DecoderApp, ToTransport};
use rerun::log::{Chunk, LogMsg};

/// The chunks of one entity path (or layer) and their compressed bytes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Weight {
    /// Chunks.
    pub chunks: usize,
    /// Compressed payload bytes (schema and data).
    pub bytes: u64,
}

impl std::ops::AddAssign for Weight {
    fn add_assign(&mut self, o: Self) {
        self.chunks += o.chunks;
        self.bytes += o.bytes;
    }
}

/// Per entity path (without the leading `/`) of the recording store (the
/// blueprint is left out), what its chunks weigh. Reads the file message by
/// message, so a large recording is never held whole.
pub fn weigh(path: &Path) -> anyhow::Result<BTreeMap<String, Weight>> {
    let shown = path.display();
    let file = std::fs::File::open(path).with_context(|| format!("opening {shown}"))?;
    let mut out: BTreeMap<String, Weight> = BTreeMap::new();
    let mut any = false;
    for msg in DecoderApp::decode_lazy(std::io::BufReader::new(file)) {
        let msg = msg.with_context(|| format!("{shown}: not a readable Rerun recording"))?;
        any = true;
        let LogMsg::ArrowMsg(store, arrow) = &msg else {
            continue;
        };
        if store.kind() != rerun::StoreKind::Recording {
            continue;
        }
        let chunk = Chunk::from_arrow_msg(arrow)
            .with_context(|| format!("{shown}: a chunk does not decode"))?;
        let sent = arrow
            .to_transport((store.clone(), Compression::LZ4))
            .with_context(|| format!("{shown}: a chunk does not encode"))?;
        let path = chunk.entity_path().to_string();
        *out.entry(path.trim_start_matches('/').to_owned())
            .or_default() += Weight {
            chunks: 1,
            bytes: sent.payload.len() as u64,
        };
    }
    if !any {
        bail!("{shown}: not a Rerun recording (no messages)");
    }
    Ok(out)
}

/// The layer an entity path belongs to: the path above a `tile_R_C` or an
/// `overview`, the path itself otherwise.
pub fn layer_of(path: &str) -> &str {
    match path.rsplit_once('/') {
        Some((layer, leaf))
            if leaf == super::pictures::OVERVIEW || super::pictures::parse_tile(leaf).is_some() =>
        {
            layer
        }
        _ => path,
    }
}

/// [`weigh`]'s weights summed by [`layer_of`].
pub fn by_layer(weights: &BTreeMap<String, Weight>) -> BTreeMap<String, Weight> {
    let mut out: BTreeMap<String, Weight> = BTreeMap::new();
    for (path, &w) in weights {
        *out.entry(layer_of(path).to_owned()).or_default() += w;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiles_and_overviews_count_towards_their_layer() {
        assert_eq!(layer_of("world/values/risk/tile_3_12"), "world/values/risk");
        assert_eq!(layer_of("world/imagery/overview"), "world/imagery");
        assert_eq!(
            layer_of("world/level_set/gradient"),
            "world/level_set/gradient"
        );
        assert_eq!(layer_of("world/level_set/tile_x"), "world/level_set/tile_x");
        assert_eq!(layer_of("meta"), "meta");
        let w = |chunks, bytes| Weight { chunks, bytes };
        let ws: BTreeMap<String, Weight> = [
            ("world/imagery/tile_0_0", w(1, 10)),
            ("world/imagery/tile_0_1", w(2, 5)),
            ("world/imagery/overview", w(1, 1)),
            ("world/vehicle", w(4, 100)),
        ]
        .into_iter()
        .map(|(p, w)| (p.to_owned(), w))
        .collect();
        let l = by_layer(&ws);
        assert_eq!(l.len(), 2);
        assert_eq!(l["world/imagery"], w(4, 16));
        assert_eq!(l["world/vehicle"], w(4, 100));
    }
}
