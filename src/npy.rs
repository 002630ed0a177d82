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
    check_header(name, bytes)?;
    let file = npyz::NpyFile::new(bytes).with_context(|| format!("{}: not a .npy file", name))?;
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
    if (bytes.len() as u64) < (rows * cols) as u64 * item {
        bail!(
            "{name}: {} bytes cannot hold {rows} × {cols} values (truncated file?)",
            bytes.len()
        );
    }
    let fortran = file.order() == npyz::Order::Fortran;
    let short = || format!("{name}: cannot read the {rows} × {cols} values (truncated file?)");
    let data: Vec<f64> = if item == 8 {
        file.into_vec::<f64>().with_context(short)?
    } else {
        file.into_vec::<f32>()
            .with_context(short)?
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
/// is refused before it is parsed.
fn check_header(name: &str, bytes: &[u8]) -> anyhow::Result<()> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        bail!("{name}: not a .npy file (no \\x93NUMPY magic)");
    }
    let (len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10usize),
        2 | 3 if bytes.len() >= 12 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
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
    Ok(())
}

/// Checks a slowness grid: every value > 0 (`inf` = obstacle), no NaN.
pub fn check_slowness(path: &Path, g: &Grid<f64>) -> anyhow::Result<()> {
    for (k, &v) in g.data().iter().enumerate() {
        if v.is_nan() || v <= 0.0 {
            let (r, c) = g.rc(k);
            bail!(
                "{}: slowness at row {r}, column {c} is {v}; values must be > 0 (inf for obstacles), not NaN",
                path.display()
            );
        }
    }
    Ok(())
}

/// Writes a grid as a C-order f64 `.npy`; the file appears complete or
/// not at all (written under a temporary name, then renamed).
pub fn write_grid(path: &Path, g: &Grid<f64>) -> anyhow::Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".partial");
    let tmp = std::path::PathBuf::from(tmp);
    let write = || -> std::io::Result<()> {
        let file = std::io::BufWriter::new(std::fs::File::create(&tmp)?);
        let mut w = npyz::WriteOptions::new()
            .default_dtype()
            .shape(&[g.rows() as u64, g.cols() as u64])
            .writer(file)
            .begin_nd()?;
        w.extend(g.data().iter().copied())?;
        w.finish()
    };
    write().with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
