//! Where output files go: written under a name of this process's own
//! beside their target (`NAME.<pid>.partial`, through a symlink beside the
//! file it points to) and renamed into place once complete, so that a
//! crash, a kill or a race never leaves a half-written file under the real
//! name. Recordings ([`crate::viz::sinks`]), level sets ([`crate::npy`])
//! and the summaries all go this way.

use std::path::{Path, PathBuf};

use anyhow::Context;

/// Where a file saved as `p` really goes: a symlink's target (its
/// whole chain followed, a dangling link's target included), else `p`, so
/// that saving through a link replaces the file it points to, never the
/// link.
pub fn resolved(p: &Path) -> PathBuf {
    if let Ok(real) = std::fs::canonicalize(p) {
        return real;
    }
    let mut at = p.to_path_buf();
    for _ in 0..32 {
        match std::fs::read_link(&at) {
            Ok(t) if t.is_relative() => {
                at = at.parent().map_or(t.clone(), |d| d.join(&t));
            }
            Ok(t) => at = t,
            Err(_) => break,
        }
    }
    at
}

/// The temporary name a recording file is written under until complete:
/// beside its [`resolved`] target, unique to this process
/// (`NAME.<pid>.partial`), so two runs saving to one name never write the
/// same file; the last to finish renames its complete file into place.
pub fn partial_path(p: &Path) -> PathBuf {
    let target = resolved(p);
    let mut name = target.file_name().unwrap_or_default().to_owned();
    name.push(format!(".{}.partial", std::process::id()));
    target.with_file_name(name)
}

/// Renames the complete recording [`partial_path`]`(path)` to `path` (its
/// [`resolved`] target), atomically.
pub fn publish(path: &Path) -> std::io::Result<()> {
    std::fs::rename(partial_path(path), resolved(path))
}

/// True when `a` and `b` name the same existing file (an output that
/// would overwrite an input).
pub fn same_file(a: &Path, b: &Path) -> bool {
    match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}

/// Creates `path` for writing, failing if it exists (a partial file is
/// this process's alone).
pub fn create_exclusive(path: &Path) -> anyhow::Result<()> {
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
        .map(drop)
        .with_context(|| format!("creating {}", path.display()))
}
