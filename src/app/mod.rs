//! The application layer behind the `rhplan` binary: one function per
//! subcommand, each taking the raw flags of [`cli`] and returning
//! the process's exit code, or a [`Failure`] that says whether the input
//! was bad (exit 2) or something failed while running (exit 1).
//!
//! - [`args`]: the flags, validated into configurations;
//! - [`runs`]: `run`, `compare`;
//! - [`replay`](mod@replay): `replay`, and branching a recorded run;
//! - [`inspect`](mod@inspect): `inspect`, a recording read back for triage;
//! - [`snapshot`](mod@snapshot): `snapshot`, one step of a recording rendered
//!   by the real viewer;
//! - [`diff`](mod@diff): `diff`, two recorded runs compared;
//! - [`recover`](mod@recover): `recover`, a killed run's partial recording made whole;
//! - [`batch`](mod@batch): `batch`, on [`crate::batch`];
//! - [`figures`](mod@figures): `figures`, the paper's Figures 2–6;
//! - [`tools`]: `levelset`, `generate`, `scenarios`, `scenario`;
//! - [`console`]: what is printed while and after a run;
//! - [`signals`]: SIGINT, SIGTERM and SIGHUP for every command.
//!
//! Recordings are opened through [`crate::viz::sinks`]: this layer does not
//! talk to Rerun itself.

/// `println!` for the commands' output: a closed standard output
/// (`rhplan inspect REC | head`) is not an error — the command goes on and
/// exits with its own code, as Unix tools do — where `println!` panics.
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

/// `print!` likewise ([`outln!`]).
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = write!(std::io::stdout(), $($arg)*);
    }};
}

pub mod args;
pub mod batch;
pub mod cli;
pub mod console;
pub mod diff;
pub mod figures;
pub mod inspect;
pub mod memory;
pub mod panics;
pub mod recover;
pub mod replay;
pub mod runs;
pub mod signals;
pub mod snapshot;
pub mod tools;

pub use batch::batch;
pub use diff::diff;
pub use figures::figures;
pub use inspect::inspect;
pub use recover::recover;
pub use replay::replay;
pub use runs::{compare, run};
pub use snapshot::snapshot;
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
