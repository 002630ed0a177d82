//! How the process's heap gives memory back (issue 15, item 1).
//!
//! glibc serves an allocation above its mmap threshold (128 KiB at start)
//! with its own mapping, returned to the system when freed. But each time
//! such a block is freed it raises the threshold to that block's size (up
//! to 32 MiB), so later blocks of that size come from the heap arenas, and
//! freed they stay there. A run allocates and frees many such blocks: the
//! tiles of every value layer and picture, each level-set update's
//! slowness grids and march arrays, Rerun's chunks. Measured on the
//! riverine map ×4 (16 M cells, `run --save`): RSS settled at 43 bytes a
//! cell and peaked at 69 with the dynamic threshold, at 30 and 55 with it
//! fixed (`MALLOC_MMAP_THRESHOLD_=131072 MALLOC_TRIM_THRESHOLD_=131072`).
//! [`release_large_blocks`] fixes it the same way at start.

/// Fixes glibc's mmap threshold at its initial 128 KiB and trims the heap
/// top above 128 KiB, so freed large blocks go back to the system. The
/// environment's `MALLOC_MMAP_THRESHOLD_` / `MALLOC_TRIM_THRESHOLD_`, when
/// set, are left to rule. No-op on other C libraries.
pub fn release_large_blocks() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        const BYTES: libc::c_int = 128 * 1024;
        if std::env::var_os("MALLOC_MMAP_THRESHOLD_").is_none() {
            // SAFETY: mallopt only sets allocator parameters; it is called
            // at start, before any other thread exists.
            unsafe { libc::mallopt(libc::M_MMAP_THRESHOLD, BYTES) };
        }
        if std::env::var_os("MALLOC_TRIM_THRESHOLD_").is_none() {
            // SAFETY: as above.
            unsafe { libc::mallopt(libc::M_TRIM_THRESHOLD, BYTES) };
        }
    }
}
