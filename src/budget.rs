//! What a run will cost, estimated before anything is allocated (issue 14,
//! item 7): the peak memory from the map size and the parameters, checked
//! against a limit, and the work, warned about when it is absurd.
//!
//! **Memory.** Every per-cell layer the code allocates is counted below with
//! the size of its element type ([`LAYERS`]); the estimate is the cells times
//! the bytes a cell holds at the run's peak, plus the optimizer's per-start
//! buffers and a fixed overhead (the binary, Rerun's SDK, and per core a
//! thread's stack and allocator arena).
//! The peak is the resident layers of a running simulation
//! ([`crate::sim::Simulation::new`]) plus the largest transient on top of
//! them: a level-set recomputation that falls back to a full march holds a
//! new slowness palette, a whole new level set next to the old one, and the
//! march's narrow band (an allowance: the code does not bound it tightly)
//! (the initial classification and march peak lower; see [`Estimate::of`]). A
//! recorded run holds the imagery the recording shows until the start has
//! logged it: through the first march, which lacks the old Q, so it does
//! not raise that peak (the value layers and pictures are logged one tile
//! at a time and keep a hash or a PNG per tile). BENCHMARKS.md compares the
//! estimate with the measured peak RSS.
//!
//! **The limit** is by default half of the machine's physical memory
//! (`MemTotal` in `/proc/meminfo`, not `MemAvailable`: the answer must not
//! depend on what else happens to run or on the page cache), overridable with
//! `--memory-limit SIZE` or the environment variable `RHPLAN_MEMORY_LIMIT`
//! (`8G`, `512M`, `75%` of the RAM). `batch` runs `--jobs` runs at once, so
//! it checks `jobs × estimate` against the limit.
//!
//! **Pictures** have no fixed pixel cap (issue 15): a run's map is limited
//! by this estimate alone, checked from the picture's header
//! ([`Scenario::map_dimensions`]) before anything is decoded. A picture
//! decoded outside a run's check (`levelset`, a recording's tiles) is
//! refused when decoding it alone would need more than the limit in force
//! ([`crate::input::check_picture_pixels`]).
//!
//! **Work.** The initial layers cost the cells times the near-land window
//! (the distance transform looks `2R + 1` cells along each row, `R` the
//! near-land / inflation cap in cells) and one march; each step at most
//! `starts × max_evals` trajectory evaluations of `segments × substeps`
//! samples, for at most `max_sim_time / delta` steps. From rates measured on
//! a 2-core machine this gives an estimated wall time; above an hour rhplan
//! warns (one line on stderr) and runs anyway: a long run is slow, not
//! dangerous, and the first Ctrl-C ends it with a complete recording,
//! whereas a run past the memory limit would be killed by the system with
//! nothing saved, so that one is refused.

use anyhow::{bail, Context};

use crate::config::Scenario;
use crate::map::belief::Mass;

/// One per-cell layer of a run: what holds it, its size per cell, and
/// when it is alive.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Layer {
    /// Where the code allocates it.
    pub name: &'static str,
    /// Bits per cell (a packed mask is 1).
    pub bits: u64,
    /// When it is alive.
    pub phase: Phase,
}

/// When a layer is alive.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// While the prior is classified from the imagery (`map::classify`),
    /// before the simulation exists.
    Classify,
    /// For the whole run (the simulation's state).
    Resident,
    /// While the level set is recomputed in full (`update_level_set`, or an
    /// incremental update that falls back), on top of the resident layers.
    Recompute,
    /// For the whole run, when it is recorded.
    Recorded,
}

const F64: u64 = 64;
const BOOL: u64 = 8;
const U8: u64 = 8;
const BIT: u64 = 1;
const RGB: u64 = 3 * U8;
/// `levelset::band::BandKey`, a `u128`.
const BAND_KEY: u64 = 128;

/// Every per-cell layer, from the code that allocates it. The belief's
/// fused masses are not among them: they are kept only for the tiles the
/// sensor has swept ([`Estimate::of`] counts those).
pub const LAYERS: &[Layer] = &[
    // config::Scenario::load_assets and map::classify, at its peak (the
    // blur is streamed over a few rows, so the pictures and the masks).
    layer(
        "imagery picture, RGB (Assets::imagery)",
        RGB,
        Phase::Classify,
    ),
    layer("prior mask (classify's output)", BOOL, Phase::Classify),
    layer(
        "truth mask and its decoded picture",
        2 * BOOL,
        Phase::Classify,
    ),
    // sim::Simulation::new: what a running simulation holds.
    layer(
        "truth map, packed (SimMaps::truth, grid::LandMask)",
        BIT,
        Phase::Resident,
    ),
    layer(
        "belief's prior classes, packed (Belief::prior)",
        BIT,
        Phase::Resident,
    ),
    layer(
        "belief land mask, packed (Belief::land, grid::LandMask)",
        BIT,
        Phase::Resident,
    ),
    // Two bytes a cell (squared cells) unless the cap passes ~255 cells.
    layer(
        "distance to land, u16 squares (Layers::near)",
        16,
        Phase::Resident,
    ),
    layer(
        "running cost q, u8 palette (Layers::q)",
        U8,
        Phase::Resident,
    ),
    layer("level set Q, f64", F64, Phase::Resident),
    layer(
        "the level set's record of its slowness, u8 (levelset::Classes)",
        U8,
        Phase::Resident,
    ),
    // Simulation::update_level_set at its peak, an incremental update that
    // falls back to a full march: the new slowness as a palette, one byte a
    // cell (Layers::slowness_classes; it becomes the level set's record,
    // the old record is dropped), and the march's padded f64 value array
    // (unpadded in place, it becomes the new Q) and u8 state array, next to
    // the old Q. (A repair holds less: a u8 flag a cell, and an f64
    // tentative value and a u32 index a repaired cell, at most half of
    // them.)
    layer(
        "new slowness, u8 palette (Layers::slowness_classes)",
        U8,
        Phase::Recompute,
    ),
    layer(
        "fast march's padded value (the new Q) and state",
        F64 + U8,
        Phase::Recompute,
    ),
    // The march's narrow band (levelset::band) holds 16-byte BandKey
    // entries for the cells queued and not yet accepted. The code does not
    // bound it below 4 entries a cell; land is passable at a high
    // slowness, so much of the grid can wait in its far list at once. One
    // entry per cell is allowed: the riverine maps' measured peaks with
    // full recomputations need more than the layers above (BENCHMARKS.md).
    layer(
        "fast march's narrow band, one BandKey per cell",
        BAND_KEY,
        Phase::Recompute,
    ),
    // viz: the imagery the recording shows (Scenery::imagery), alive until
    // the start has logged it, so through the first march but not at a
    // later recomputation ([`Estimate::of`]). The value layers and pictures
    // keep a hash or a PNG per tile, not per cell, and are logged one tile
    // at a time (`viz::grids::Tracker::for_each_changed`, the pictures from
    // their masks and Q), and the start's first logging of them is flushed
    // before the first step, so no whole layer waits in Rerun's queue.
    layer(
        "imagery picture, RGB (Scenery::imagery)",
        RGB,
        Phase::Recorded,
    ),
];

/// The resident layers that do not exist yet during the first march: the
/// old level set Q and its record of the slowness.
const FIRST_MARCH_ABSENT: u64 = F64 + U8;

const fn layer(name: &'static str, bits: u64, phase: Phase) -> Layer {
    Layer { name, bits, phase }
}

/// Bits per cell of the layers of `phase`.
pub fn bits_per_cell(phase: Phase) -> u64 {
    LAYERS
        .iter()
        .filter(|l| l.phase == phase)
        .map(|l| l.bits)
        .sum()
}

/// Side of the belief's mass tiles, cells (`map::belief`).
const MASS_TILE: f64 = 64.0;

/// Cells whose fused masses the belief may hold: the tiles within sensor
/// range of a track as long as the run can be (speed × `max_sim_time`),
/// at most the whole map.
fn swept_cells(scenario: &Scenario, cells: u64) -> u64 {
    let h = scenario.map.cell_size;
    let length = scenario.vehicle.speed * scenario.mission.max_sim_time / h;
    let width = 2.0 * scenario.sensor.range / h + 2.0 * MASS_TILE;
    ((length * width).ceil() as u64).min(cells)
}

/// Fixed memory of any run, whatever the map: the binary, Rerun's SDK and
/// its threads ([`FIXED_BYTES`]), and per thread of the pool (one a core)
/// its stack and its allocator arena ([`BYTES_PER_THREAD`]). Measured: a
/// recorded run of the 480 × 300 test scenario (`tests/data/small`) peaks
/// at 33 MB on 2 cores (`/usr/bin/time -v`, 2026-12-15; 36 MB before the
/// pictures were streamed and the start's layers flushed, 58 MB when this
/// was first set), of which its 144,000 cells account for a few MB: the
/// rest, under 30 MB, is what this covers, with room to spare.
pub fn fixed_bytes() -> u64 {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()) as u64;
    FIXED_BYTES + threads * BYTES_PER_THREAD
}

/// The part of [`fixed_bytes`] that does not depend on the cores.
pub const FIXED_BYTES: u64 = 24 << 20;
/// The part of [`fixed_bytes`] per thread of the pool.
pub const BYTES_PER_THREAD: u64 = 4 << 20;

/// The optimizer's memory per start: its controls, its trajectory samples
/// and its candidate (each a few copies of `segments × (substeps + 1)`
/// samples of 7 f64), with room for the search's own vectors.
fn bytes_per_start(segments: u64, substeps: u64) -> u64 {
    const SAMPLE: u64 = 7 * F64;
    4 * segments * (substeps + 1) * SAMPLE + 64 * segments * F64
}

/// Throughputs for the work estimate, set below what BENCHMARKS.md
/// measures on the 2-core machine (so the time is an upper bound there).
mod rate {
    /// Near-land distance transform: window cells looked at per second.
    pub const WINDOW_CELLS_PER_S: f64 = 2.0e8;
    /// Fast marching with gradients, cells per second (measured 5–12 M/s).
    pub const MARCH_CELLS_PER_S: f64 = 4.0e6;
    /// Trajectory sub-steps integrated and costed per second, per core
    /// (measured ≈ 2.5e7 in full rollouts: 3000 evaluations of 60
    /// sub-steps in 4 ms at 54% of the sub-steps integrated).
    pub const SAMPLES_PER_S: f64 = 2.0e7;
}

/// Above this estimated wall time a run is warned about.
pub const WARN_SECONDS: f64 = 3600.0;

/// A run's estimated peak memory and work.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    /// Grid cells (picture pixels).
    pub cells: u64,
    /// Bytes a cell holds at the peak.
    pub bytes_per_cell: u64,
    /// The belief's fused masses: the tiles the sensor can sweep.
    pub mass_bytes: u64,
    /// The optimizer's buffers, all starts.
    pub optimizer_bytes: u64,
    /// The peak: cells × bytes per cell + masses + optimizer + fixed
    /// overhead.
    pub bytes: u64,
    /// Cells the initial near-land transform looks at (cells × (2R + 1)).
    pub window_cells: u64,
    /// Trajectory samples integrated in one step, at most
    /// (starts × max_evals × segments × substeps).
    pub step_samples: u64,
    /// Steps, at most (max_sim_time / delta).
    pub max_steps: u64,
    /// Estimated wall time of the whole run, s (no level-set
    /// recomputations counted: the initial one only).
    pub seconds: f64,
}

impl Estimate {
    /// The estimate for `scenario` on a map of `cells` cells; `recorded`
    /// when the run is recorded.
    ///
    /// ```
    /// use rhplan::budget::Estimate;
    /// use rhplan::config::Scenario;
    /// let s = Scenario::builtin("riverine").unwrap();
    /// // Past the area its sensor can sweep, a larger map costs its layers.
    /// let small = Estimate::of(&s, 10_000_000, true);
    /// let large = Estimate::of(&s, 40_000_000, true);
    /// assert_eq!(large.bytes - small.bytes, 30_000_000 * small.bytes_per_cell);
    /// ```
    pub fn of(scenario: &Scenario, cells: u64, recorded: bool) -> Estimate {
        let classify = bits_per_cell(Phase::Classify);
        let running = bits_per_cell(Phase::Resident) + bits_per_cell(Phase::Recompute);
        // The first march (Simulation::new) has no old Q nor its slowness
        // record beside the new ones, but a recorded run's imagery, which
        // the start logs and drops.
        let shown = if recorded {
            bits_per_cell(Phase::Recorded)
        } else {
            0
        };
        let first = running - FIRST_MARCH_ABSENT + shown;
        let bits = classify.max(running).max(first);
        let per_cell = bits.div_ceil(8);
        let masses = swept_cells(scenario, cells) * std::mem::size_of::<Mass>() as u64;
        let h = &scenario.horizon;
        let segments = (h.t_max / h.delta).ceil().max(1.0) as u64;
        let substeps = h.substeps as u64;
        let starts = scenario.optimizer.starts as u64;
        let optimizer_bytes = starts * bytes_per_start(segments, substeps);
        let bytes = cells
            .saturating_mul(per_cell)
            .saturating_add(masses)
            .saturating_add(optimizer_bytes)
            .saturating_add(fixed_bytes());
        // The near-land cap of map::Layers::new, in cells, as
        // near_land::radius_cells counts it.
        let cell = scenario.map.cell_size;
        let cap = scenario.cost.near_land_distance.max(scenario.cost.inflate) + 2.0 * cell;
        let radius = ((cap / cell).floor() as u64).saturating_add(1);
        let window_cells = cells.saturating_mul(2 * radius + 1);
        let step_samples = starts
            .saturating_mul(scenario.optimizer.max_evals as u64)
            .saturating_mul(segments)
            .saturating_mul(substeps);
        let max_steps = (scenario.mission.max_sim_time / h.delta).ceil().max(1.0) as u64;
        let seconds = window_cells as f64 / rate::WINDOW_CELLS_PER_S
            + cells as f64 / rate::MARCH_CELLS_PER_S
            + max_steps as f64 * step_samples as f64 / rate::SAMPLES_PER_S;
        Estimate {
            cells,
            bytes_per_cell: per_cell,
            mass_bytes: masses,
            optimizer_bytes,
            bytes,
            window_cells,
            step_samples,
            max_steps,
            seconds,
        }
    }

    /// The estimate of `scenario` on its map, whose size is read from the
    /// picture headers (nothing is decoded), or from `assets` when they are
    /// already loaded; `None` when the header cannot be read (loading the
    /// picture then fails with the reason, before decoding it).
    pub fn of_scenario(
        scenario: &Scenario,
        assets: Option<&crate::config::Assets>,
        recorded: bool,
    ) -> anyhow::Result<Option<Estimate>> {
        let dims = match assets {
            Some(a) => Some((a.truth.cols() as u64, a.truth.rows() as u64)),
            None => scenario
                .map_dimensions()?
                .map(|(w, h)| (u64::from(w), u64::from(h))),
        };
        Ok(dims.map(|(w, h)| Estimate::of(scenario, w * h, recorded)))
    }

    /// The estimate when the loaded maps (imagery, prior, truth) are kept
    /// while each run uses its own copy (`compare`, one run per policy).
    pub fn holding_assets(mut self) -> Estimate {
        let held = (RGB + 2 * BOOL) / 8;
        self.bytes_per_cell += held;
        self.bytes = self.bytes.saturating_add(self.cells.saturating_mul(held));
        self
    }

    /// Refuses the run when `parallel` runs of this estimate exceed `limit`.
    pub fn check(&self, limit: &Limit, parallel: usize) -> anyhow::Result<()> {
        let parallel = parallel.max(1) as u64;
        let total = self.bytes.saturating_mul(parallel);
        if total > limit.bytes {
            let runs = if parallel > 1 {
                format!(
                    "{parallel} runs in parallel (--jobs) need {} × {} = {}",
                    parallel,
                    size(self.bytes),
                    size(total)
                )
            } else {
                format!("the run needs {}", size(total))
            };
            bail!(
                "estimated memory: {runs} ({} cells × {} bytes + {} for the sensed masses, the optimizer and the program), more than the memory \
                 limit {} ({}); use a coarser map, {}or raise --memory-limit",
                self.cells,
                self.bytes_per_cell,
                size(self.bytes - self.cells * self.bytes_per_cell),
                size(limit.bytes),
                limit.source,
                if parallel > 1 { "fewer --jobs, " } else { "" }
            );
        }
        Ok(())
    }

    /// A one-line warning when the run is estimated to take longer than
    /// [`WARN_SECONDS`].
    pub fn warning(&self) -> Option<String> {
        (self.seconds > WARN_SECONDS).then(|| {
            format!(
                "rhplan: warning: this run could take up to {:.1} hours by its estimate ({} cells, \
                 up to {} steps of up to {:.2e} trajectory sub-steps each); Ctrl-C ends it at a step boundary",
                self.seconds / 3600.0,
                self.cells,
                self.max_steps,
                self.step_samples as f64
            )
        })
    }
}

/// A memory limit and where it came from.
#[derive(Clone, Debug, PartialEq)]
pub struct Limit {
    /// Bytes.
    pub bytes: u64,
    /// How it was set, for the message (`--memory-limit 8G`, `50% of 23.4 GiB RAM`).
    pub source: String,
}

/// The environment variable that sets the memory limit when no
/// `--memory-limit` is given.
pub const LIMIT_ENV: &str = "RHPLAN_MEMORY_LIMIT";

/// The default limit's share of the machine's RAM, percent.
pub const DEFAULT_PERCENT: u64 = 50;

impl Limit {
    /// The limit `--memory-limit` (`flag`), else `RHPLAN_MEMORY_LIMIT`,
    /// else [`DEFAULT_PERCENT`] of the RAM; it becomes the limit in force
    /// ([`crate::input::memory_limit`], which caps the pictures decoded;
    /// `main` resolves the one without a flag at start).
    pub fn resolve(flag: Option<&str>) -> anyhow::Result<Limit> {
        let limit = Self::resolved(flag)?;
        crate::input::set_memory_limit(limit.bytes, &limit.source);
        Ok(limit)
    }

    fn resolved(flag: Option<&str>) -> anyhow::Result<Limit> {
        let env = std::env::var(LIMIT_ENV)
            .ok()
            .filter(|v| !v.trim().is_empty());
        let (text, name) = match (flag, &env) {
            (Some(f), _) => (f.to_owned(), "--memory-limit".to_owned()),
            (None, Some(e)) => (e.clone(), LIMIT_ENV.to_owned()),
            (None, None) => {
                let ram = ram_bytes()?;
                return Ok(Limit {
                    bytes: ram / 100 * DEFAULT_PERCENT,
                    source: format!("the default, {DEFAULT_PERCENT}% of {} RAM", size(ram)),
                });
            }
        };
        let shown = text.trim();
        let bytes = parse_size(shown, ram_bytes).with_context(|| format!("{name} {shown:?}"))?;
        Ok(Limit {
            bytes,
            source: format!("{name} {shown}"),
        })
    }
}

/// The machine's physical memory: `MemTotal` of `/proc/meminfo`.
pub fn ram_bytes() -> anyhow::Result<u64> {
    let text = std::fs::read_to_string("/proc/meminfo")
        .context("reading /proc/meminfo for the default memory limit (give --memory-limit)")?;
    meminfo_total(&text).context("no MemTotal in /proc/meminfo (give --memory-limit)")
}

/// `MemTotal` of a `/proc/meminfo` text, bytes.
fn meminfo_total(text: &str) -> Option<u64> {
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let mut parts = line["MemTotal:".len()..].split_whitespace();
    let kb: u64 = parts.next()?.parse().ok()?;
    (parts.next() == Some("kB")).then_some(kb * 1024)
}

/// A size: bytes, or with a binary suffix `K`, `M`, `G`, `T` (optionally
/// followed by `B` or `iB`: `8G` = `8GiB` = 8 × 2³⁰ bytes; fractions
/// allowed, `1.5G`), or a percentage of the RAM (`75%`, `ram` giving it).
pub fn parse_size(text: &str, ram: impl FnOnce() -> anyhow::Result<u64>) -> anyhow::Result<u64> {
    let bad = || anyhow::anyhow!("expected a size like 8G, 512M, 2048K or 75% (of the RAM)");
    let t = text.trim();
    if let Some(p) = t.strip_suffix('%') {
        let p: f64 = p.trim().parse().map_err(|_| bad())?;
        if !(p > 0.0 && p <= 100.0) {
            bail!("a percentage of the RAM must be in (0, 100]");
        }
        return Ok((ram()? as f64 * p / 100.0) as u64);
    }
    let upper = t.to_ascii_uppercase();
    let num = upper
        .trim_end_matches("IB")
        .trim_end_matches('B')
        .trim_end();
    let (digits, shift) = match num.chars().last() {
        Some('K') => (&num[..num.len() - 1], 10),
        Some('M') => (&num[..num.len() - 1], 20),
        Some('G') => (&num[..num.len() - 1], 30),
        Some('T') => (&num[..num.len() - 1], 40),
        _ => (num, 0),
    };
    if digits.is_empty() || !digits.chars().all(|c| c.is_ascii_digit() || c == '.') {
        return Err(bad());
    }
    let v: f64 = digits.parse().map_err(|_| bad())?;
    let bytes = v * (1u64 << shift) as f64;
    if !(bytes.is_finite() && bytes >= 1.0 && bytes < 2f64.powi(63)) {
        bail!("must be at least 1 byte and below 8 EiB");
    }
    Ok(bytes as u64)
}

pub use crate::input::size;

#[cfg(test)]
mod tests {
    use super::*;

    fn riverine() -> Scenario {
        Scenario::builtin("riverine").unwrap()
    }

    #[test]
    fn the_estimate_grows_linearly_with_the_cells() {
        let s = riverine();
        let e = |cells| Estimate::of(&s, cells, true).bytes;
        let (a, b, c) = (e(10_000_000), e(20_000_000), e(30_000_000));
        assert_eq!(b - a, c - b);
        assert_eq!(b - a, 10_000_000 * Estimate::of(&s, 1, true).bytes_per_cell);
        // The masses: 12 bytes a cell of the swept band, at most the map.
        // Riverine: 1.5 m/s for at most 1200 s is 1800 cells of 1 m long,
        // 2 × 50 m of sensor range and 2 tiles of 64 cells wide.
        let m = |cells| Estimate::of(&s, cells, true).mass_bytes;
        let swept = (s.vehicle.speed * s.mission.max_sim_time) * (2.0 * s.sensor.range + 128.0);
        assert_eq!(m(100_000_000), 12 * swept.ceil() as u64);
        assert_eq!(m(1000), 12 * 1000);
        // No cells: the fixed overhead and the optimizer alone.
        assert_eq!(
            e(0),
            fixed_bytes() + Estimate::of(&s, 0, true).optimizer_bytes
        );
    }

    #[test]
    fn the_peak_is_the_resident_layers_plus_a_full_recomputation() {
        // The counts, by hand from the types, in bits: the packed truth,
        // belief land and prior 1 each; near's squares 16; q's palette 8;
        // Q 64; the slowness record 8.
        assert_eq!(bits_per_cell(Phase::Resident), 1 + 1 + 1 + 16 + 8 + 64 + 8);
        // The new slowness's palette, the march's value (the new Q) and
        // state, and the band.
        assert_eq!(bits_per_cell(Phase::Recompute), 8 + 72 + 128);
        let s = riverine();
        let plain = Estimate::of(&s, 1, false).bytes_per_cell;
        assert_eq!(plain, (99 + 208_u64).div_ceil(8));
        // Recorded: the imagery (3), dropped once the start logged it, so
        // alive at the first march (no old Q and record then: 72 fewer),
        // not at the peak of a later recomputation.
        assert_eq!(Estimate::of(&s, 1, true).bytes_per_cell, plain);
        let first = 99 + 208 - 72 + 24_u64;
        assert!(first < 99 + 208);
    }

    #[test]
    fn the_optimizer_and_the_work_scale_with_their_parameters() {
        let mut s = riverine();
        let one = Estimate::of(&s, 1_000_000, false);
        s.optimizer.starts *= 2;
        let two = Estimate::of(&s, 1_000_000, false);
        assert_eq!(two.optimizer_bytes, 2 * one.optimizer_bytes);
        assert_eq!(two.step_samples, 2 * one.step_samples);
        // The near-land window grows with the inflation, in cells.
        let mut wide = riverine();
        wide.cost.inflate = 50.0;
        let w = Estimate::of(&wide, 1_000_000, false);
        // cap = max(10, 50) + 2 = 52 m at 1 m: R = 53, 2R + 1 = 107 cells.
        assert_eq!(w.window_cells, 107 * 1_000_000);
        assert!(w.seconds > one.seconds);
    }

    #[test]
    fn parallel_runs_multiply_the_estimate_against_the_limit() {
        let e = Estimate::of(&riverine(), 1_000_000, false);
        let limit = Limit {
            bytes: 2 * e.bytes + 1,
            source: "--memory-limit test".into(),
        };
        e.check(&limit, 1).unwrap();
        e.check(&limit, 2).unwrap();
        let err = e.check(&limit, 3).unwrap_err().to_string();
        assert!(err.contains("3 runs in parallel"), "{err}");
        assert!(err.contains("--memory-limit test"), "{err}");
        assert!(!err.contains('\n'), "{err}");
    }

    #[test]
    fn sizes_parse_with_binary_suffixes_and_percentages() {
        let ram = || Ok(1000u64);
        assert_eq!(parse_size("8G", ram).unwrap(), 8 << 30);
        assert_eq!(parse_size("8GiB", ram).unwrap(), 8 << 30);
        assert_eq!(parse_size("512m", ram).unwrap(), 512 << 20);
        assert_eq!(parse_size("1.5K", ram).unwrap(), 1536);
        assert_eq!(parse_size("4096", ram).unwrap(), 4096);
        assert_eq!(parse_size("75%", ram).unwrap(), 750);
        for bad in [
            "", "G", "8X", "-1G", "1e3", "0", "0.1", "150%", "0%", "nan%", "1..2G",
        ] {
            assert!(parse_size(bad, ram).is_err(), "{bad}");
        }
    }

    #[test]
    fn mem_total_is_read_in_kilobytes() {
        let text = "MemTotal:       24523456 kB\nMemFree:  1000 kB\n";
        assert_eq!(meminfo_total(text), Some(24_523_456 * 1024));
        assert_eq!(meminfo_total("MemFree: 1 kB\n"), None);
    }
}
