//! The `.npy` reader of `rhplan levelset`: any bytes are either a one-line
//! error naming the file or a grid whose size is its shape, which the
//! slowness check accepts or rejects without a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;
use rhplan::npy::{check_slowness, read_grid_bytes};

fuzz_target!(|data: &[u8]| {
    match read_grid_bytes("fuzz.npy", data, 1.0) {
        Ok(g) => {
            assert_eq!(g.data().len(), g.rows() * g.cols());
            let _ = check_slowness(std::path::Path::new("fuzz.npy"), &g);
        }
        Err(e) => {
            let e = format!("{e:#}");
            assert!(e.starts_with("fuzz.npy: ") && !e.contains('\n'), "{e}");
        }
    }
});
