//! `.npy` reading and writing for the standalone level-set solver (numpy
//! interop), with the validation a command line needs: every problem is a
//! one-line error naming the file and what is wrong.

use std::path::Path;

use anyhow::{bail, Context};
use npyz::WriterBuilder;

use crate::grid::Grid;

/// The largest grid `read_grid` accepts, in cells (2 GiB of f64).
pub const MAX_CELLS: usize = 1 << 28;

/// Reads a 2-D `.npy` of f32 or f64 (C or Fortran order) into a grid of
/// cell size `cell`.
pub fn read_grid(path: &Path, cell: f64) -> anyhow::Result<Grid<f64>> {
    // The largest grid read, as f64, and a generous header.
    let max = (MAX_CELLS as u64) * 8 + (1 << 20);
    let bytes = crate::input::read_regular(path, "the .npy file", max)?;
    read_grid_bytes(&path.display().to_string(), &bytes, cell)
}

/// [`read_grid`] on the bytes of a file named `name` (in the errors).
pub fn read_grid_bytes(name: &str, bytes: &[u8], cell: f64) -> anyhow::Result<Grid<f64>> {
    let data_start = check_header(name, bytes)?;
    let file = npyz::NpyFile::new(bytes)
        .map_err(|e| anyhow::anyhow!("{name}: not a .npy file ({})", header_problem(&e)))?;
    let shape = file.shape().to_vec();
    if shape.len() != 2 {
        bail!(
            "{}: expected a 2-D array, found {} dimension(s) {:?}",
            name,
            shape.len(),
            shape
        );
    }
    let (rows, cols) = (shape[0] as usize, shape[1] as usize);
    if rows == 0 || cols == 0 {
        bail!("{}: the array is empty ({rows} × {cols})", name);
    }
    if rows.checked_mul(cols).is_none_or(|n| n > MAX_CELLS) {
        bail!(
            "{}: {rows} × {cols} cells is more than this solver takes ({MAX_CELLS})",
            name
        );
    }
    let descr = file.dtype().descr();
    let item: u64 = match descr.trim_matches('\'').trim_start_matches(['<', '=', '|']) {
        "f8" => 8,
        "f4" => 4,
        _ => bail!(
            "{}: dtype {descr} is not supported; use float32 or float64 (little-endian)",
            name
        ),
    };
    // A header may claim any shape: check that the file can hold it
    // before the reader allocates for it.
    let data_bytes = (bytes.len() - data_start) as u64;
    if data_bytes < (rows * cols) as u64 * item {
        bail!(
            "{name}: its {data_bytes} bytes of data cannot hold {rows} × {cols} values of {item} bytes (truncated file?)"
        );
    }
    let fortran = file.order() == npyz::Order::Fortran;
    let short = |e: std::io::Error| {
        anyhow::anyhow!(
            "{name}: cannot read the {rows} × {cols} values ({})",
            one_line(&e)
        )
    };
    let data: Vec<f64> = if item == 8 {
        file.into_vec::<f64>().map_err(short)?
    } else {
        file.into_vec::<f32>()
            .map_err(short)?
            .into_iter()
            .map(f64::from)
            .collect()
    };
    if data.len() != rows * cols {
        bail!(
            "{}: {} values for a {rows} × {cols} array",
            name,
            data.len()
        );
    }
    let data = if fortran {
        (0..rows * cols)
            .map(|k| data[(k % cols) * rows + k / cols])
            .collect()
    } else {
        data
    };
    Grid::from_vec(rows, cols, cell, data)
        .with_context(|| format!("{}: the data does not match its shape", name))
}

/// The header of a `.npy` is a Python dict literal such as
/// `{'descr': '<f8', 'fortran_order': False, 'shape': (600, 1700), }`. The
/// reader's literal parser backtracks exponentially on some deeply nested
/// inputs (the fuzzer found a 200-byte header it never finished), so a
/// header nested more than 3 deep — which no plain 2-D float array has —
/// is refused before it is parsed. A blank header (all spaces, which the
/// reader's parser reports in a multi-line diagram) is refused here too.
/// Returns where the data starts.
fn check_header(name: &str, bytes: &[u8]) -> anyhow::Result<usize> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        bail!("{name}: not a .npy file (no \\x93NUMPY magic)");
    }
    let (len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10usize),
        2 | 3 if bytes.len() >= 12 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
        2 | 3 => bail!("{name}: not a .npy file (truncated header)"),
        v => bail!("{name}: not a .npy file (format version {v})"),
    };
    let header = bytes
        .get(start..start.saturating_add(len))
        .with_context(|| format!("{name}: not a .npy file (truncated header)"))?;
    let (mut depth, mut deepest) = (0i32, 0i32);
    for &b in header {
        match b {
            b'(' | b'[' | b'{' => depth += 1,
            b')' | b']' | b'}' => depth -= 1,
            _ => {}
        }
        deepest = deepest.max(depth);
    }
    if deepest > 3 {
        bail!("{name}: not a plain 2-D float array (its header is nested {deepest} deep)");
    }
    if header.iter().all(u8::is_ascii_whitespace) {
        bail!(
            "{name}: not a .npy file (its {}-byte header is blank: no dict of descr, fortran_order and shape)",
            header.len()
        );
    }
    Ok(start + len)
}

/// What is wrong with a header the reader refused, on one line. The
/// reader's parse errors are multi-line diagrams (`--> 1:59`, the line,
/// a caret, `= expected value`); they become "the header is not a Python
/// dict literal: expected value at column 59".
fn header_problem(e: &std::io::Error) -> String {
    let text = e.to_string();
    if !text.contains("could not parse") {
        return one_line(&text);
    }
    let column = text
        .lines()
        .find_map(|l| l.split_once("--> "))
        .and_then(|(_, at)| at.trim().rsplit(':').next())
        .map(|c| format!(" at column {}", c.trim()))
        .unwrap_or_default();
    let expected = text
        .lines()
        .find_map(|l| l.trim().strip_prefix("= "))
        .map(|w| format!(": {}", w.trim()))
        .unwrap_or_default();
    format!("its header is not a Python dict literal{expected}{column}")
}

/// `e` on one line: its non-blank lines, trimmed, joined by "; ".
fn one_line(e: &dyn std::fmt::Display) -> String {
    let text = e.to_string();
    let lines: Vec<&str> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    lines.join("; ")
}

/// Checks a slowness grid: every value > 0 (`inf` = obstacle), no NaN.
pub fn check_slowness(path: &Path, g: &Grid<f64>) -> anyhow::Result<()> {
    for (k, &v) in g.data().iter().enumerate() {
        if v.is_nan() || v <= 0.0 {
            let (r, c) = g.rc(k);
            bail!(
                "{}: slowness at row {r}, column {c} is {}; values must be > 0 (inf for obstacles), not NaN",
                path.display(),
                crate::input::Num(v)
            );
        }
    }
    Ok(())
}

/// Writes a grid as a C-order f64 `.npy`; the file appears complete or
/// not at all. It is written beside its target (a symlink's, so that the
/// link stays and its file is replaced) under a name of this process's
/// alone, [`crate::output::partial_path`], created exclusively and synced, then renamed
/// into place atomically; on failure the partial file is removed.
pub fn write_grid(path: &Path, g: &Grid<f64>) -> anyhow::Result<()> {
    let target = crate::output::resolved(path);
    let tmp = crate::output::partial_path(&target);
    let write = || -> std::io::Result<()> {
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)?;
        let mut w = npyz::WriteOptions::new()
            .default_dtype()
            .shape(&[g.rows() as u64, g.cols() as u64])
            .writer(std::io::BufWriter::new(&file))
            .begin_nd()?;
        w.extend(g.data().iter().copied())?;
        w.finish()?;
        file.sync_all()
    };
    if let Err(e) = write() {
        // Created by this process alone (exclusively): ours to remove.
        if e.kind() != std::io::ErrorKind::AlreadyExists {
            std::fs::remove_file(&tmp).ok();
        }
        bail!("writing {}: {e}", tmp.display());
    }
    std::fs::rename(&tmp, &target).map_err(|e| {
        std::fs::remove_file(&tmp).ok();
        anyhow::anyhow!("writing {}: {e}", target.display())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::partial_path;

    #[test]
    fn round_trip_and_fortran_order() {
        let dir = std::env::temp_dir().join(format!("rhplan-npy-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let g = Grid::from_vec(2, 3, 1.0, vec![1.0, 2.0, 3.0, 4.0, 5.0, f64::INFINITY]).unwrap();
        let p = dir.join("g.npy");
        write_grid(&p, &g).unwrap();
        assert_eq!(read_grid(&p, 1.0).unwrap(), g);
        // The same array stored column-major as float32.
        let mut buf = vec![];
        let mut w = npyz::WriteOptions::new()
            .default_dtype()
            .shape(&[2, 3])
            .order(npyz::Order::Fortran)
            .writer(&mut buf)
            .begin_nd()
            .unwrap();
        w.extend([1.0f32, 4.0, 2.0, 5.0, 3.0, f32::INFINITY])
            .unwrap();
        w.finish().unwrap();
        let pf = dir.join("f.npy");
        std::fs::write(&pf, &buf).unwrap();
        assert_eq!(read_grid(&pf, 1.0).unwrap(), g);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn bad_files_name_the_problem() {
        let dir = std::env::temp_dir().join(format!("rhplan-npy-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("x.npy");
        std::fs::write(&p, b"not numpy").unwrap();
        assert!(format!("{:#}", read_grid(&p, 1.0).unwrap_err()).contains("not a .npy"));
        npyz::to_file_1d(&p, vec![1.0f64, 2.0]).unwrap();
        assert!(format!("{:#}", read_grid(&p, 1.0).unwrap_err()).contains("2-D"));
        let g = Grid::from_vec(1, 2, 1.0, vec![1.0, -1.0]).unwrap();
        assert!(format!("{:#}", check_slowness(&p, &g).unwrap_err()).contains("row 0, column 1"));
        let g = Grid::from_vec(1, 2, 1.0, vec![f64::NAN, 1.0]).unwrap();
        assert!(format!("{:#}", check_slowness(&p, &g).unwrap_err()).contains("NaN"));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn deeply_nested_headers_are_refused_before_parsing() {
        // The shape of the header the fuzzer found the parser stuck on.
        let hdr = format!(
            "{{'descr': '<f8', 'shape': {}{}, }}\n",
            "[".repeat(40),
            "]".repeat(40)
        );
        let mut b = b"\x93NUMPY\x01\x00".to_vec();
        b.extend((hdr.len() as u16).to_le_bytes());
        b.extend(hdr.as_bytes());
        let e = read_grid_bytes("deep.npy", &b, 1.0)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("deep.npy") && e.contains("nested 41 deep"),
            "{e}"
        );
        let e = read_grid_bytes("v9.npy", b"\x93NUMPY\x09\x00\x00\x00", 1.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("format version 9"), "{e}");
    }

    /// A `.npy` of version 1 with header text `hdr` and `data` after it.
    fn npy_v1(hdr: &str, data: &[u8]) -> Vec<u8> {
        let mut b = b"\x93NUMPY\x01\x00".to_vec();
        b.extend((hdr.len() as u16).to_le_bytes());
        b.extend(hdr.as_bytes());
        b.extend(data);
        b
    }

    #[test]
    fn every_header_problem_is_one_line() {
        let f8 = "{'descr': '<f8', 'fortran_order': False, 'shape': (2, 3), }\n";
        let v2_short = b"\x93NUMPY\x02\x00\x10\x00".to_vec();
        let cases: Vec<(&str, Vec<u8>, &str)> = vec![
            (
                "blank",
                npy_v1(&format!("{}\n", " ".repeat(117)), &[]),
                "its 118-byte header is blank",
            ),
            (
                "words",
                npy_v1("hello world\n", &[0; 48]),
                "not a Python dict literal: expected value at column 1",
            ),
            (
                "open",
                npy_v1(
                    "{'descr': '<f8', 'fortran_order': False, 'shape': (2, 3), \n",
                    &[0; 48],
                ),
                "not a Python dict literal: expected value at column 59",
            ),
            ("v2", v2_short, "truncated header"),
            (
                "i4",
                npy_v1(
                    "{'descr': '<i4', 'fortran_order': False, 'shape': (2, 3), }\n",
                    &[0; 24],
                ),
                "dtype '<i4' is not supported",
            ),
            (
                "cut",
                npy_v1(f8, &[0; 47]),
                "its 47 bytes of data cannot hold 2 × 3 values of 8 bytes",
            ),
            ("nodata", npy_v1(f8, &[]), "its 0 bytes of data"),
            (
                "neg",
                npy_v1(
                    "{'descr': '<f8', 'fortran_order': False, 'shape': (-2, 3), }\n",
                    &[0; 48],
                ),
                "dimension cannot be negative",
            ),
        ];
        for (name, bytes, needle) in cases {
            let e = format!("{:#}", read_grid_bytes(name, &bytes, 1.0).unwrap_err());
            assert!(
                e.starts_with(&format!("{name}: ")) && e.contains(needle),
                "{e}"
            );
            assert!(!e.contains('\n'), "{e}");
        }
        // A header that fits exactly, with its data, reads.
        let mut data = vec![];
        for v in [1.0f64, 2.0, 3.0, 4.0, 5.0, 6.0] {
            data.extend(v.to_le_bytes());
        }
        let g = read_grid_bytes("ok", &npy_v1(f8, &data), 1.0).unwrap();
        assert_eq!((g.rows(), g.cols(), *g.get(1, 2)), (2, 3, 6.0));
    }

    #[test]
    fn writes_go_through_a_partial_file_and_follow_links() {
        let dir = std::env::temp_dir().join(format!("rhplan-npy-w-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let g = Grid::from_vec(1, 2, 1.0, vec![0.0, 1.5]).unwrap();
        let real = dir.join("real.npy");
        let link = dir.join("link.npy");
        std::fs::write(&real, b"old").unwrap();
        std::os::unix::fs::symlink("real.npy", &link).unwrap();
        write_grid(&link, &g).unwrap();
        assert!(std::fs::symlink_metadata(&link).unwrap().is_symlink());
        assert_eq!(read_grid(&real, 1.0).unwrap(), g);
        assert_eq!(
            partial_path(&real).file_name().unwrap().to_str().unwrap(),
            format!("real.npy.{}.partial", std::process::id())
        );
        // A partial file that is not this write's (created exclusively)
        // stops the write and is left alone; the target is untouched.
        std::fs::write(partial_path(&real), b"another").unwrap();
        let e = write_grid(&real, &g).unwrap_err().to_string();
        assert!(e.contains(".partial") && e.contains("exists"), "{e}");
        assert_eq!(std::fs::read(partial_path(&real)).unwrap(), b"another");
        assert_eq!(read_grid(&real, 1.0).unwrap(), g);
        std::fs::remove_file(partial_path(&real)).unwrap();
        // Into a directory that is not there: an error, nothing left behind.
        let gone = dir.join("no-such-dir").join("q.npy");
        assert!(write_grid(&gone, &g).is_err());
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
        assert_eq!(left.len(), 2, "{left:?}");
        std::fs::remove_dir_all(&dir).ok();
    }

    /// Every one-byte change of a valid file's header (to a space, a
    /// bracket, a quote, a digit, a newline, a non-ASCII byte...) reads, or
    /// fails on one line naming the file: the reader's multi-line parse
    /// errors never get through.
    #[test]
    fn every_mangled_header_reads_or_fails_on_one_line() {
        let hdr = "{'descr': '<f8', 'fortran_order': False, 'shape': (2, 3), }          \n";
        let mut data = vec![];
        for v in [1.0f64, 2.0, 3.0, 4.0, 5.0, 6.0] {
            data.extend(v.to_le_bytes());
        }
        let good = npy_v1(hdr, &data);
        let mut failures = 0;
        for at in 0..10 + hdr.len() {
            for b in [
                b' ', b'(', b')', b'{', b'\'', b',', b':', b'9', b'\n', b'\0', 0xff,
            ] {
                let mut bytes = good.clone();
                bytes[at] = b;
                if let Err(e) = read_grid_bytes("m.npy", &bytes, 1.0) {
                    let e = format!("{e:#}");
                    assert!(
                        e.starts_with("m.npy: ") && !e.contains('\n'),
                        "byte {at} = {b}: {e}"
                    );
                    failures += 1;
                }
            }
        }
        assert!(failures > 500, "{failures}");
    }
}
