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
    for p in [
        ".git/HEAD",
        ".git/index",
        ".git/refs/heads",
        "src",
        "Cargo.toml",
    ] {
        println!("cargo:rerun-if-changed={p}");
    }
}
