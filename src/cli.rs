//! The command line, as clap parses it: raw values, no I/O. Validation
//! happens in [`crate::config`] and `main`.

use std::path::PathBuf;

use clap::{Parser, Subcommand};

/// Receding-horizon planning for a side-slipping USV, streamed to Rerun.
#[derive(Debug, Parser)]
#[command(name = "rhplan", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the planner on a scenario and record (or stream) everything.
    Run(RunArgs),
    /// Write the paper's Figures 2–6 as recordings fig2.rrd … fig6.rrd.
    Figures {
        /// Output directory.
        #[arg(long, default_value = "recordings/figures")]
        out: PathBuf,
        /// Built-in scenario name.
        #[arg(long, default_value = "riverine")]
        scenario: String,
    },
    /// Solve the Eikonal equation on a .npy slowness grid (numpy interop).
    Levelset(LevelsetArgs),
    /// List the built-in scenarios.
    Scenarios,
    /// Regenerate the built-in scenario pictures (assets/riverine/*.png).
    Generate {
        /// Output directory.
        #[arg(long, default_value = "assets/riverine")]
        out: PathBuf,
    },
}

/// `rhplan run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// Built-in scenario name.
    #[arg(long, default_value = "riverine")]
    pub scenario: String,
    /// Seed of the optimizer's random restarts (default: the scenario's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Run at this many times real time (default: as fast as possible).
    #[arg(long, value_name = "X")]
    pub pace: Option<f64>,
    /// Stop after N steps (result `interrupted`), to look at one moment.
    #[arg(long, value_name = "N")]
    pub max_steps: Option<u64>,
    /// Write the run summary as JSON to FILE.
    #[arg(long, value_name = "FILE")]
    pub summary_json: Option<PathBuf>,
    /// Where the recording goes.
    #[command(flatten)]
    pub sink: SinkArgs,
}

/// Rerun's own sink flags. (Ours, not `rerun::clap::RerunArgs`: that struct
/// keeps its fields private and defaults `--spawn` to true, so a program
/// cannot tell "no sink flag" from `--spawn`, which the default behaviour
/// needs.)
#[derive(Debug, Default, clap::Args)]
pub struct SinkArgs {
    /// Save the recording to FILE (.rrd).
    #[arg(long, value_name = "FILE")]
    pub save: Option<PathBuf>,
    /// Stream to a running viewer (default URL rerun+http://127.0.0.1:9876/proxy).
    #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = "rerun+http://127.0.0.1:9876/proxy")]
    pub connect: Option<String>,
    /// Start a viewer (the `rerun` binary on PATH) and stream to it.
    #[arg(long)]
    pub spawn: bool,
    /// Write the recording to standard output (pipe it into `rerun -`).
    #[arg(long, short = 'o', conflicts_with_all = ["save", "connect", "spawn"])]
    pub stdout: bool,
}

impl SinkArgs {
    /// True when no sink flag was given.
    pub fn is_default(&self) -> bool {
        self.save.is_none() && self.connect.is_none() && !self.spawn && !self.stdout
    }
}

/// `rhplan levelset`.
#[derive(Debug, clap::Args)]
pub struct LevelsetArgs {
    /// 2-D .npy (float32/float64) of cost per meter, > 0; inf = obstacle.
    #[arg(long, value_name = "IN.npy")]
    pub slowness: PathBuf,
    /// Cell size in meters.
    #[arg(long, value_name = "H")]
    pub cell_size: f64,
    /// Source cell ROW,COL (Q = 0 at its center).
    #[arg(long, value_name = "ROW,COL")]
    pub goal: String,
    /// Where Q goes (float64 .npy, inf where unreachable).
    #[arg(long, value_name = "Q.npy")]
    pub out: PathBuf,
    /// Finite-difference order.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(1..=2))]
    pub order: u8,
}
