//! Reading recordings back: rows per entity path, texts, instance counts.

use std::collections::BTreeMap;

use rerun::log::{Chunk, LogMsg};

/// What a decoded recording holds.
#[derive(Default)]
pub struct Decoded {
    /// Rows per entity path (static rows included), without the leading `/`.
    pub rows: BTreeMap<String, usize>,
    /// Every TextLog text per entity path, in log order.
    pub texts: BTreeMap<String, Vec<String>>,
    /// Instance count of each Boxes2D row per entity path, in log order.
    pub boxes: BTreeMap<String, Vec<usize>>,
}

impl Decoded {
    /// Rows logged at `path` (0 when none).
    pub fn rows(&self, path: &str) -> usize {
        self.rows.get(path).copied().unwrap_or(0)
    }

    /// Texts logged at `path`.
    pub fn texts(&self, path: &str) -> &[String] {
        self.texts.get(path).map_or(&[], Vec::as_slice)
    }
}

/// Decodes the recording store's messages (the blueprint is skipped).
pub fn decode(msgs: Vec<LogMsg>) -> Decoded {
    let text = rerun::TextLog::descriptor_text().component;
    let centers = rerun::Boxes2D::descriptor_centers().component;
    let mut d = Decoded::default();
    for msg in msgs {
        let LogMsg::ArrowMsg(store, arrow) = msg else {
            continue;
        };
        if store.kind() != rerun::StoreKind::Recording {
            continue;
        }
        let chunk = Chunk::from_arrow_msg(&arrow).unwrap();
        let path = chunk.entity_path().to_string();
        let path = path.trim_start_matches('/').to_owned();
        *d.rows.entry(path.clone()).or_default() += chunk.num_rows();
        for batch in chunk.iter_slices::<String>(text) {
            d.texts
                .entry(path.clone())
                .or_default()
                .extend(batch.iter().map(|s| s.to_string()));
        }
        let spans: Vec<usize> = chunk
            .iter_component_offsets(centers)
            .map(|s| s.len)
            .collect();
        if !spans.is_empty() {
            d.boxes.entry(path.clone()).or_default().extend(spans);
        }
    }
    d
}

/// The number after `key` in an event line (`margin=-0.62 …` → -0.62).
pub fn number_after(text: &str, key: &str) -> Option<f64> {
    let rest = &text[text.find(key)? + key.len()..];
    let end = rest
        .find(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-' || c == 'e'))
        .unwrap_or(rest.len());
    rest[..end].parse().ok()
}
