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
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    read_grid_bytes(&path.display().to_string(), &bytes, cell)
}

/// [`read_grid`] on the bytes of a file named `name` (in the errors).
pub fn read_grid_bytes(name: &str, bytes: &[u8], cell: f64) -> anyhow::Result<Grid<f64>> {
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
    let fortran = file.order() == npyz::Order::Fortran;
    let short = || format!("{name}: cannot read the {rows} × {cols} values (truncated file?)");
    let descr = file.dtype().descr();
    let data: Vec<f64> = match descr.trim_matches('\'').trim_start_matches(['<', '=', '|']) {
        "f8" => file.into_vec::<f64>().with_context(short)?,
        "f4" => file
            .into_vec::<f32>()
            .with_context(short)?
            .into_iter()
            .map(f64::from)
            .collect(),
        _ => bail!(
            "{}: dtype {descr} is not supported; use float32 or float64 (little-endian)",
            name
        ),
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
}
