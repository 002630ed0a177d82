//! Records the git commit the binary is built from (`RHPLAN_GIT_COMMIT`,
//! "unknown" outside a git checkout; "-dirty" with uncommitted changes to
//! tracked files), for the recordings' `meta/scenario`.

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_owned())
}

fn main() {
    let commit = git(&["rev-parse", "--short=12", "HEAD"]).unwrap_or_else(|| "unknown".into());
    let dirty =
        git(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
    let suffix = if dirty { "-dirty" } else { "" };
    println!("cargo:rustc-env=RHPLAN_GIT_COMMIT={commit}{suffix}");
    // Where git keeps them: in a worktree `.git` is a file, and a watched
    // path that does not exist makes cargo rerun this script (and rebuild
    // the crate) at every build.
    let git_path = |p: &str| git(&["rev-parse", "--git-path", p]);
    let watched = ["HEAD", "index", "refs/heads"]
        .iter()
        .filter_map(|p| git_path(p))
        .filter(|p| std::path::Path::new(p).exists());
    for p in watched.chain(["src".into(), "Cargo.toml".into()]) {
        println!("cargo:rerun-if-changed={p}");
    }
}
