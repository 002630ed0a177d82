//! Reading the files a user names (scenarios, pictures, `.npy` grids):
//! regular files only, never more than their format can need, so that
//! `/dev/zero` or a FIFO is an error at once, not a hang or a 6 GB read.

use std::io::Read;
use std::path::Path;

use anyhow::{bail, Context};

/// The bytes of the regular file `path` (`what` names it in the errors),
/// refusing devices, FIFOs, sockets and directories, and files over `max`
/// bytes (checked before reading, and again while reading, for a file that
/// grows).
pub fn read_regular(path: &Path, what: &str, max: u64) -> anyhow::Result<Vec<u8>> {
    let shown = path.display();
    let meta = std::fs::metadata(path).with_context(|| format!("{what} {shown}"))?;
    if meta.is_dir() {
        bail!("{what} {shown}: is a directory, not a file");
    }
    if !meta.is_file() {
        bail!("{what} {shown}: is not a regular file (a device, FIFO or socket)");
    }
    if meta.len() > max {
        bail!(
            "{what} {shown}: is {} bytes; at most {max} are read",
            meta.len()
        );
    }
    let file = std::fs::File::open(path).with_context(|| format!("{what} {shown}"))?;
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    file.take(max + 1)
        .read_to_end(&mut bytes)
        .with_context(|| format!("reading {what} {shown}"))?;
    if bytes.len() as u64 > max {
        bail!("{what} {shown}: grew past {max} bytes while being read");
    }
    Ok(bytes)
}

/// A number a user gave, as an error message shows it: the shortest form
/// that reads back as the same `f64`, in plain digits when that is short
/// (`0.001`, `1000000`, `-6`) and in exponent form otherwise (`1e300`,
/// `5e-324`, `1.2345678901234567e-10`), never the hundreds of digits that
/// `{}` gives a huge or subnormal value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Num(pub f64);

impl std::fmt::Display for Num {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let plain = self.0.to_string();
        if plain.len() <= 16 {
            f.write_str(&plain)
        } else {
            write!(f, "{:e}", self.0)
        }
    }
}

/// `[a, b]` of [`Num`]s: a position or a pair of masses a user gave.
pub fn nums(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|&x| Num(x).to_string()).collect();
    format!("[{}]", parts.join(", "))
}

/// The memory limit in force, bytes and where it came from (set by
/// `budget::Limit::resolve`; this layer only holds it, for the picture
/// decoders below the budget).
static MEMORY_LIMIT: std::sync::Mutex<Option<(u64, String)>> = std::sync::Mutex::new(None);

/// The memory limit assumed when none was resolved (library use).
const UNRESOLVED_LIMIT: u64 = 4 << 30;

/// Sets the memory limit in force.
pub fn set_memory_limit(bytes: u64, source: &str) {
    if let Ok(mut g) = MEMORY_LIMIT.lock() {
        *g = Some((bytes, source.to_owned()));
    }
}

/// The memory limit in force, bytes and its source; 4 GiB when none was
/// resolved.
pub fn memory_limit() -> (u64, String) {
    MEMORY_LIMIT
        .lock()
        .ok()
        .and_then(|g| g.clone())
        .unwrap_or_else(|| (UNRESOLVED_LIMIT, "4 GiB (no limit resolved)".into()))
}

/// Bytes a pixel takes while a picture is decoded: the decoder's RGBA
/// buffer and the RGB copy made from it, with room for the decoder's rows.
pub const DECODE_BYTES_PER_PIXEL: u64 = 8;

/// The most pixels a picture may have: decoding it, at
/// [`DECODE_BYTES_PER_PIXEL`], must fit the memory limit in force.
pub fn picture_pixel_cap() -> u64 {
    memory_limit().0 / DECODE_BYTES_PER_PIXEL
}

/// The error for a `w` × `h` picture (named `src`) too large to decode
/// within the memory limit in force, if it is.
pub fn check_picture_pixels(src: &str, w: u32, h: u32) -> anyhow::Result<()> {
    let (bytes, source) = memory_limit();
    let pixels = u64::from(w) * u64::from(h);
    if pixels > bytes / DECODE_BYTES_PER_PIXEL {
        anyhow::bail!(
            "{src}: the picture is {w}×{h} pixels; decoding it needs {}, more than the memory limit {} ({source}); raise --memory-limit",
            size(pixels.saturating_mul(DECODE_BYTES_PER_PIXEL)),
            size(bytes),
        );
    }
    Ok(())
}

/// `bytes` in binary units, e.g. `190 MiB`, `1.4 GiB`.
pub fn size(bytes: u64) -> String {
    let b = bytes as f64;
    if b >= (1u64 << 30) as f64 {
        format!("{:.1} GiB", b / (1u64 << 30) as f64)
    } else if b >= (1u64 << 20) as f64 {
        format!("{:.0} MiB", b / (1u64 << 20) as f64)
    } else {
        format!("{:.0} KiB", b / 1024.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn devices_fifos_and_oversized_files_are_refused_before_reading() {
        let e = read_regular(Path::new("/dev/zero"), "scenario", 1 << 20).unwrap_err();
        assert!(e.to_string().contains("not a regular file"), "{e}");
        let e = read_regular(Path::new("/tmp"), "scenario", 1 << 20).unwrap_err();
        assert!(e.to_string().contains("is a directory"), "{e}");
        let p = std::env::temp_dir().join(format!("rhplan-input-{}", std::process::id()));
        std::fs::write(&p, vec![b'x'; 100]).unwrap();
        let e = read_regular(&p, "scenario", 99).unwrap_err();
        assert!(e.to_string().contains("is 100 bytes; at most 99"), "{e}");
        assert_eq!(read_regular(&p, "scenario", 100).unwrap().len(), 100);
        std::fs::remove_file(&p).ok();
    }

    #[test]
    fn numbers_are_shown_compactly_and_read_back_exactly() {
        for (v, want) in [
            (0.001, "0.001"),
            (1e6, "1000000"),
            (-6.0, "-6"),
            (1.44, "1.44"),
            (1e300, "1e300"),
            (-1e300, "-1e300"),
            (5e-324, "5e-324"),
            (f64::MIN_POSITIVE / 3.0, "7.41691286169067e-309"),
            (f64::MAX, "1.7976931348623157e308"),
            (f64::NAN, "NaN"),
            (f64::INFINITY, "inf"),
        ] {
            let shown = Num(v).to_string();
            assert_eq!(shown, want);
            assert!(shown.len() <= 24, "{shown}");
            if v.is_finite() {
                assert_eq!(shown.parse::<f64>().unwrap(), v, "{shown}");
            }
        }
        assert_eq!(nums(&[150.0, 9e300]), "[150, 9e300]");
    }
}
