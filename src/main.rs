//! `rhplan`: parse the command line, run the subcommand, report.
//!
//! Everything but the parsing and the exit code lives in [`rhplan::app`].

use std::process::ExitCode;

use clap::Parser;

use rhplan::app::cli::{Cli, Command};
use rhplan::app::{self, Failure};

fn main() -> ExitCode {
    app::memory::release_large_blocks();
    // The limit in force until a command resolves its --memory-limit (a
    // bad RHPLAN_MEMORY_LIMIT is reported by the commands that use it).
    let _ = rhplan::budget::Limit::resolve(None);
    app::panics::install();
    if let Err(e) = app::signals::install() {
        eprintln!("rhplan: error: installing the signal handlers: {e}");
        return ExitCode::from(1);
    }
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        // --help and --version: clap prints them, exit 0.
        Err(e) if !e.use_stderr() => {
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
        // No subcommand: the help, as clap prints it, exit 2.
        Err(e) if e.kind() == clap::error::ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
            let _ = e.print();
            return ExitCode::from(2);
        }
        Err(e) => {
            eprintln!("rhplan: error: {}", one_line(&e));
            return ExitCode::from(2);
        }
    };
    match run(cli) {
        // A signal that came while the command wrote its files, and that
        // it let them finish: the signal's code, as it would have been.
        Ok(_) if app::signals::stopped() => ExitCode::from(app::signals::exit_code()),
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
        Command::Figures {
            out,
            scenario,
            budget,
        } => app::figures(&out, &scenario, budget.memory_limit.as_deref()),
        Command::Levelset(args) => app::levelset(args),
        Command::Compare(args) => app::compare(args),
        Command::Batch(args) => app::batch(args),
        Command::Replay(a) => app::replay(app::replay::ReplayRequest {
            recording: a.recording,
            from_step: a.from_step,
            sets: a.sets,
            policy: a.policy,
            max_steps: a.max_steps,
            save: a.save,
            memory_limit: a.budget.memory_limit,
        }),
        Command::Inspect {
            recording,
            failures,
            step,
            json,
        } => {
            let view = match (failures, step) {
                (_, Some(n)) => app::inspect::View::Step(n),
                (true, None) => app::inspect::View::Failures,
                (false, None) => app::inspect::View::Overview,
            };
            app::inspect(&recording, view, json)
        }
        Command::Snapshot {
            recording,
            step,
            out,
            size,
            force,
        } => {
            let size = app::snapshot::parse_size(&size).map_err(Failure::Input)?;
            app::snapshot(app::snapshot::SnapshotConfig {
                recording,
                step,
                out,
                size,
                force,
            })
        }
        Command::Diff { a, b, save } => app::diff(&a, &b, save.as_deref()),
        Command::Recover { partial, out } => app::recover(&partial, out.as_deref()),
        Command::Scenarios => app::scenarios(),
        Command::Scenario { what } => app::scenario(what),
        Command::Generate {
            out,
            scenario,
            river,
        } => app::generate(out, scenario, river),
    }
}

/// A clap error on one line: its message and tips, without the usage.
fn one_line(e: &clap::Error) -> String {
    let mut out = String::new();
    let text = e.to_string();
    let lines = text
        .lines()
        .map(str::trim)
        .take_while(|l| !l.starts_with("Usage:") && !l.starts_with("For more information"))
        .filter(|l| !l.is_empty());
    for l in lines {
        if !out.is_empty() {
            out.push_str(if out.ends_with(':') { " " } else { "; " });
        }
        out.push_str(l);
    }
    out.trim_start_matches("error: ").to_owned()
}

/// The error and its causes on one line.
fn chain(e: &anyhow::Error) -> String {
    e.chain()
        .map(|c| c.to_string())
        .collect::<Vec<_>>()
        .join(": ")
}
