//! The command line, as clap parses it: raw values, no I/O. Validation
//! happens in [`crate::config`] and [`super::args`].

use std::path::PathBuf;

use clap::{Parser, Subcommand};

use crate::sim::policy::{LevelSetUpdate, Policy};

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
        /// Built-in scenario name, a scenario .toml file or a recording
        /// (.rrd: its scenario and pictures).
        #[arg(long, default_value = "riverine")]
        scenario: String,
        /// The memory limit.
        #[command(flatten)]
        budget: BudgetArgs,
    },
    /// Run the replanning policies (by default the five: matching,
    /// matching+stall, every-step, periodic=1, never) on one scenario: a
    /// table, one recording per policy, and one recording with them all
    /// side by side.
    Compare(CompareArgs),
    /// Run many scenarios in parallel — generated rivers (random-SEED), or
    /// one scenario with many seeds — one CSV row each, and the aggregate.
    Batch(BatchArgs),
    /// Re-run the scenario a recording holds and say whether the executed
    /// track matches the recorded one, bit for bit; or branch it: re-run up
    /// to `--from-step N`, check it retraced the recording, then apply
    /// `--set`/`--policy` changes and go on (a fork).
    Replay(ReplayArgs),
    /// Where two recorded runs differ: the first step where the tracks part,
    /// the summaries side by side, the scenario keys, the matching outcome
    /// per step (exit 0 identical, 1 different).
    Diff {
        /// The first recording (`a`).
        #[arg(value_name = "A.rrd")]
        a: PathBuf,
        /// The second recording (`b`).
        #[arg(value_name = "B.rrd")]
        b: PathBuf,
        /// Also write both runs into one recording, under `a/…` and `b/…`,
        /// side by side on one timeline.
        #[arg(long, value_name = "AB.rrd")]
        save: Option<PathBuf>,
    },
    /// Make a killed run's partial recording (FILE.rrd.<pid>.partial) whole:
    /// the steps that survived, the summary and the track rebuilt from
    /// them, the run blueprint; it then verifies, inspects and replays.
    Recover {
        /// The partial recording.
        #[arg(value_name = "FILE.partial")]
        partial: PathBuf,
        /// Where the recording goes (default: the name it was to have,
        /// FILE.rrd; never overwritten).
        #[arg(long, value_name = "FILE.rrd")]
        out: Option<PathBuf>,
    },
    /// Triage a recording: the run, its summary and only the steps worth a
    /// look (failed checks, level-set updates, warnings); or the failed
    /// checks; or everything at one step.
    Inspect {
        /// An .rrd written by rhplan (a partial one too).
        #[arg(value_name = "REC.rrd")]
        recording: PathBuf,
        /// Only the failed matching checks: step, attempt, reason, margin,
        /// angle, action.
        #[arg(long, conflicts_with = "step")]
        failures: bool,
        /// Everything recorded at step N: its checks, the optimizer's
        /// starts, every scalar, every event.
        #[arg(long, value_name = "N")]
        step: Option<u64>,
        /// The same content as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Render one step of a recording to a PNG in the real Rerun viewer,
    /// headless (needs `rerun` on PATH: pip install rerun-sdk==0.36.3).
    Snapshot {
        /// An .rrd written by rhplan.
        #[arg(value_name = "REC.rrd")]
        recording: PathBuf,
        /// The step to show.
        #[arg(long, value_name = "N")]
        step: u64,
        /// The PNG to write.
        #[arg(long, value_name = "PNG")]
        out: PathBuf,
        /// The viewer's window in logical points (the PNG has 2 pixels per
        /// point on the headless renderer).
        #[arg(long, value_name = "WxH", default_value = "1600x900")]
        size: String,
        /// Overwrite --out if it exists.
        #[arg(long)]
        force: bool,
    },
    /// Solve the Eikonal equation on a .npy slowness grid (numpy interop).
    Levelset(LevelsetArgs),
    /// List the built-in scenarios.
    Scenarios,
    /// Print a built-in scenario as annotated TOML, or the key reference.
    Scenario {
        /// What to print.
        #[command(subcommand)]
        what: ScenarioCommand,
    },
    /// Regenerate the built-in scenarios' pictures (assets/NAME/*.png), or
    /// write a generated river (`--scenario long-river`, `--river SEED`) as
    /// a scenario to start from.
    Generate {
        /// Output directory (default assets/NAME for the built-ins,
        /// long-river for `--scenario long-river`, random-SEED for
        /// `--river`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Only this built-in scenario (default: all but long-river, whose
        /// pictures are drawn at load time).
        #[arg(long, conflicts_with = "river")]
        scenario: Option<String>,
        /// Write the random river of this seed (pictures + scenario.toml).
        #[arg(long, value_name = "SEED")]
        river: Option<u64>,
    },
}

/// `rhplan scenario …`.
#[derive(Debug, Subcommand)]
pub enum ScenarioCommand {
    /// Print a built-in scenario (or a scenario file, resolved) as TOML with
    /// every key documented: a starting point for your own.
    Show {
        /// Built-in name or .toml path.
        name: String,
        /// Overrides, as for `run`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
    },
    /// Print the reference table of every scenario key (docs/scenario.md).
    Doc,
}

/// Which scenario, with overrides: shared by the commands that run one.
#[derive(Debug, Clone, clap::Args)]
pub struct ScenarioArgs {
    /// Built-in scenario name (see `rhplan scenarios`), a scenario .toml
    /// file, or a recording (.rrd: its scenario, as in force at its end,
    /// and its pictures; to re-run it exactly or branch it, use `replay`).
    #[arg(long, default_value = "riverine")]
    pub scenario: String,
    /// Override a scenario key, e.g. `--set horizon.t=48` (repeatable; TOML values).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Seed of the optimizer's random restarts (default: the scenario's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// When to recompute the level set: matching (the paper's condition (6)
    /// alone), matching+stall (plus rhplan's no-progress rule; the default),
    /// every-step, periodic=SECONDS, never (default: the scenario's).
    #[arg(long, value_name = "POLICY")]
    pub policy: Option<Policy>,
    /// How to recompute it: full or incremental (default: the scenario's).
    #[arg(long, value_name = "full|incremental")]
    pub level_set_update: Option<LevelSetUpdate>,
}

/// The memory limit a run's estimate is checked against before anything
/// is allocated: shared by the commands that run the planner.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct BudgetArgs {
    /// Refuse (exit 2) a run whose estimated peak memory exceeds SIZE
    /// (`8G`, `512M`, `75%` of the RAM; `batch`: all --jobs runs together).
    /// Default: $RHPLAN_MEMORY_LIMIT, else 50% of the RAM (MemTotal).
    #[arg(long, value_name = "SIZE")]
    pub memory_limit: Option<String>,
}

/// `rhplan replay`.
#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    /// An .rrd written by rhplan (a finished run, an interrupted one, or
    /// a fork).
    #[arg(value_name = "REC.rrd")]
    pub recording: PathBuf,
    /// Branch before step N: steps 0..N-1 are re-simulated and must
    /// retrace the recording bit for bit; the changes apply from step N
    /// (default 0 when there are changes). Needs --set or --policy.
    #[arg(long, value_name = "N")]
    pub from_step: Option<u64>,
    /// A change from the branch step on, e.g. `--set replanning.stall_steps=6`
    /// (repeatable; TOML values; map.* and mission.start* only at step 0).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Change the replanning policy from the branch step on.
    #[arg(long, value_name = "POLICY")]
    pub policy: Option<Policy>,
    /// Stop after N steps in all (counted from step 0).
    #[arg(long, value_name = "N")]
    pub max_steps: Option<u64>,
    /// Record the re-run (or fork) to FILE (.rrd): it holds steps 0..N
    /// again, its parent and changes at meta/fork, and where it first
    /// differs at events/fork.
    #[arg(long, value_name = "FILE")]
    pub save: Option<PathBuf>,
    /// The memory limit.
    #[command(flatten)]
    pub budget: BudgetArgs,
}

/// `rhplan batch`.
#[derive(Debug, clap::Args)]
pub struct BatchArgs {
    /// Number of runs.
    #[arg(long, value_name = "N")]
    pub count: usize,
    /// First seed: run k uses seed S + k (the river's and the optimizer's).
    #[arg(long, value_name = "S", default_value_t = 0)]
    pub seed: u64,
    /// Run this scenario (built-in name or .toml) with seeds S… instead of
    /// generated rivers.
    #[arg(long)]
    pub scenario: Option<String>,
    /// Override a scenario key in every run (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Replanning policy of every run (default: the scenario's).
    #[arg(long, value_name = "POLICY")]
    pub policy: Option<Policy>,
    /// How every run recomputes the level set: full or incremental
    /// (default: the scenario's).
    #[arg(long, value_name = "full|incremental")]
    pub level_set_update: Option<LevelSetUpdate>,
    /// Record every run and keep the recordings of those that did not
    /// reach the goal or collided in DIR (`SCENARIO-seedSEED.rrd`, also in
    /// the CSV's `recording` column); the others are deleted.
    #[arg(long, value_name = "DIR")]
    pub save_failures: Option<PathBuf>,
    /// Runs in parallel (default: the number of cores).
    #[arg(long, value_name = "J")]
    pub jobs: Option<usize>,
    /// Write one row per run to FILE.
    #[arg(long, value_name = "FILE")]
    pub csv: PathBuf,
    /// Also write the aggregate as JSON to FILE.
    #[arg(long, value_name = "FILE")]
    pub summary_json: Option<PathBuf>,
    /// The memory limit.
    #[command(flatten)]
    pub budget: BudgetArgs,
}

/// `rhplan compare`.
#[derive(Debug, clap::Args)]
pub struct CompareArgs {
    /// Built-in scenario name (see `rhplan scenarios`) or a scenario .toml file.
    #[arg(long, default_value = "riverine")]
    pub scenario: String,
    /// Override a scenario key, e.g. `--set horizon.t=48` (repeatable; TOML values).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Seed of the optimizer's random restarts (default: the scenario's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Run only these policies, in this order (repeatable, or a comma
    /// list: `--policy matching,never`); default the five: matching,
    /// matching+stall, every-step, periodic=1, never.
    #[arg(long = "policy", value_name = "POLICY", value_delimiter = ',')]
    pub policies: Vec<Policy>,
    /// How to recompute Q: full or incremental (default: the scenario's).
    #[arg(long, value_name = "full|incremental")]
    pub level_set_update: Option<LevelSetUpdate>,
    /// Directory for the recordings (`<scenario>-<policy>.rrd`, and
    /// `<scenario>-compare.rrd` with every policy under its own prefix).
    #[arg(long, default_value = "recordings/compare")]
    pub out: PathBuf,
    /// Write the summaries as a JSON array to FILE.
    #[arg(long, value_name = "FILE")]
    pub summary_json: Option<PathBuf>,
    /// The memory limit.
    #[command(flatten)]
    pub budget: BudgetArgs,
}

/// `rhplan run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// The scenario.
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Run at this many times real time (default: as fast as possible).
    #[arg(long, value_name = "X")]
    pub pace: Option<f64>,
    /// Stop after N steps (result `interrupted`), to look at one moment.
    #[arg(long, value_name = "N")]
    pub max_steps: Option<u64>,
    /// Record the whole Hooke–Jeeves search: the trajectory end of every
    /// cost evaluation, coloured by cost, at world/plan/search (about
    /// doubles the planning work; the plans do not change).
    #[arg(long)]
    pub debug_optimizer: bool,
    /// Write the run summary as JSON to FILE.
    #[arg(long, value_name = "FILE")]
    pub summary_json: Option<PathBuf>,
    /// Write the executed track as CSV to FILE (t, north, east, beta, psi,
    /// r, u, step; full precision).
    #[arg(long, value_name = "FILE")]
    pub track_csv: Option<PathBuf>,
    /// Write the executed track as GeoJSON to FILE (a LineString Feature
    /// in longitude/latitude, RFC 7946; the map must be a georeferenced
    /// GeoTIFF).
    #[arg(long, value_name = "FILE")]
    pub track_geojson: Option<PathBuf>,
    /// Where the recording goes.
    #[command(flatten)]
    pub sink: SinkArgs,
    /// The memory limit.
    #[command(flatten)]
    pub budget: BudgetArgs,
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
