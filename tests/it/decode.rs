//! Reading recordings back: the tests use the library's decoder
//! ([`rhplan::rrd::decode`]: rows, texts and Boxes2D instance counts per
//! entity path), plus a helper to read numbers out of event lines.

pub use rhplan::rrd::{decode, Recording as Decoded};

/// The number after `key` in an event line (`margin=-0.62 …` → -0.62).
pub fn number_after(text: &str, key: &str) -> Option<f64> {
    let rest = &text[text.find(key)? + key.len()..];
    let end = rest
        .find(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-' || c == 'e'))
        .unwrap_or(rest.len());
    rest[..end].parse().ok()
}
