//! The application layer behind the `rhplan` binary: one function per
//! subcommand, each taking the raw flags of [`cli`] and returning
//! the process's exit code, or a [`Failure`] that says whether the input
//! was bad (exit 2) or something failed while running (exit 1).
//!
//! - [`args`]: the flags, validated into configurations;
//! - [`runs`]: `run`, `compare`, `replay`, `inspect`;
//! - [`diff`](mod@diff): `diff`, two recorded runs compared;
//! - [`batch`](mod@batch): `batch`, on [`crate::batch`];
//! - [`figures`](mod@figures): `figures`, the paper's Figures 2–6;
//! - [`tools`]: `levelset`, `generate`, `scenarios`, `scenario`;
//! - [`console`]: what is printed while and after a run.
//!
//! Recordings are opened through [`crate::viz::sinks`]: this layer does not
//! talk to Rerun itself.

pub mod args;
pub mod batch;
pub mod cli;
pub mod console;
pub mod diff;
pub mod figures;
pub mod runs;
pub mod tools;

pub use batch::batch;
pub use diff::diff;
pub use figures::figures;
pub use runs::{compare, inspect, replay, run};
pub use tools::{generate, levelset, scenario, scenarios};

/// Why a command failed.
#[derive(Debug)]
pub enum Failure {
    /// Bad input: flags, scenario files, recordings (exit 2).
    Input(anyhow::Error),
    /// A failure while running: writing files, recording (exit 1).
    Runtime(anyhow::Error),
}

impl Failure {
    /// The process exit code: 2 for bad input, 1 otherwise.
    pub fn exit_code(&self) -> u8 {
        match self {
            Failure::Input(_) => 2,
            Failure::Runtime(_) => 1,
        }
    }

    /// The error.
    pub fn error(&self) -> &anyhow::Error {
        match self {
            Failure::Input(e) | Failure::Runtime(e) => e,
        }
    }
}
