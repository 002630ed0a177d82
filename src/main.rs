//! `rhplan`: parse the command line, run the subcommand, report.
//!
//! Everything but the parsing and the exit code lives in [`rhplan::app`].

use std::process::ExitCode;

use clap::Parser;

use rhplan::app::cli::{Cli, Command};
use rhplan::app::{self, Failure};

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(code) => code,
        Err(failure) => {
            eprintln!("rhplan: error: {}", chain(failure.error()));
            ExitCode::from(failure.exit_code())
        }
    }
}

/// The subcommand's app function.
fn run(cli: Cli) -> Result<ExitCode, Failure> {
    match cli.command {
        Command::Run(args) => app::run(args),
        Command::Figures { out, scenario } => app::figures(&out, &scenario),
        Command::Levelset(args) => app::levelset(args),
        Command::Compare(args) => app::compare(args),
        Command::Batch(args) => app::batch(args),
        Command::Replay { recording, save } => app::replay(&recording, save.as_deref()),
        Command::Inspect { recording } => app::inspect(&recording),
        Command::Scenarios => app::scenarios(),
        Command::Scenario { what } => app::scenario(what),
        Command::Generate {
            out,
            scenario,
            river,
        } => app::generate(out, scenario, river),
    }
}

/// The error and its causes on one line.
fn chain(e: &anyhow::Error) -> String {
    e.chain()
        .map(|c| c.to_string())
        .collect::<Vec<_>>()
        .join(": ")
}
