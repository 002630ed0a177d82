//! The Rerun observer: the only module that imports `rerun`.
//!
//! The map view shows north up and east right, in meters: a world position
//! (north s, east e) is drawn at view coordinates (x, y) = (e, N − s), N the
//! map's north extent (2-D views have y pointing down), so a north-up
//! picture of the grid lies at the origin, one pixel per cell. The picture
//! layers are logged as tiles ([`pictures`]), each placed there by a static
//! transform (translation to its first pixel, scale = the cell size).
//!
//! Entity paths and timelines follow the recording contract in
//! `ARCHITECTURE.md`; see [`crate::paths`].

pub mod blueprint;
pub mod combined;
pub mod cut;
pub mod figures;
mod geo;
pub mod grids;
pub mod layout;
pub mod pictures;
pub mod recover;
pub mod sinks;
pub mod weigh;

use std::sync::Arc;

use image::RgbImage;
#[cfg(test)]
use image::{Rgba, RgbaImage};
use rerun::RecordingStream;

use crate::config::{Assets, Scenario};
use crate::paths;

use crate::grid::{Grid, Land, Pos};
use crate::planner::matching;
use crate::planner::Sample;
use crate::sensor::Scan;
use crate::sim::{
    Action, Maps, MatchingEvent, Observer, Simulation, StepReport, Summary, UpdateReason,
};

/// The belief map is logged at most every this many steps (and always at
/// failed checks, updates and the end).
const BELIEF_EVERY: u64 = 3;

/// The value layers of the belief (the masses, the risk q) are logged at
/// most every this many steps (and always at failed checks, updates and
/// the end). They are numbers to hover, drawn under the pictures; a sensed
/// tile is re-logged whole, and on a 50 M-cell map the masses re-logged
/// every [`BELIEF_EVERY`] steps were 70 MB of a 130 MB recording.
const VALUES_EVERY: u64 = 30;

/// Paper colors.
mod color {
    pub const LOCAL: [u8; 3] = [220, 25, 25];
    pub const REJECTED: [u8; 3] = [255, 150, 20];
    pub const GLOBAL: [u8; 3] = [30, 90, 235];
    pub const GRADIENT: [u8; 3] = [40, 80, 200];
    pub const TERMINAL: [u8; 3] = [0, 60, 255];
    pub const UPDATE: [u8; 3] = [230, 0, 0];
    pub const TRACK: [u8; 3] = [20, 20, 20];
    pub const VEHICLE: [u8; 3] = [255, 220, 0];
    pub const SCAN: [u8; 3] = [250, 235, 120];
    pub const GOAL: [u8; 3] = [0, 170, 60];
    pub const START: [u8; 3] = [220, 0, 0];
    pub const CANDIDATE: [u8; 3] = [235, 120, 190];
}

/// Draw orders of the layers (higher is on top).
mod order {
    pub const IMAGERY: f32 = 0.0;
    pub const LEVEL_SET: f32 = 1.0;
    pub const PRIOR: f32 = 2.0;
    pub const BELIEF: f32 = 3.0;
    pub const TRUTH: f32 = 4.0;
    pub const GRADIENT: f32 = 10.0;
    pub const SCAN: f32 = 11.0;
    pub const TRACK: f32 = 12.0;
    pub const GLOBAL: f32 = 13.0;
    pub const CANDIDATES: f32 = 13.5;
    pub const REJECTED: f32 = 14.0;
    pub const LOCAL: f32 = 15.0;
    pub const TERMINAL: f32 = 16.0;
    pub const MARKERS: f32 = 17.0;
    pub const VEHICLE: f32 = 18.0;
}

/// The map view's frame: x = east, y = meters south of the map's north
/// edge, so north is up (2-D views have y pointing down) and a north-up
/// picture of the grid lies at (0, 0) with one pixel per cell.
#[derive(Clone, Copy, Debug)]
struct Frame {
    /// The map's north extent, m.
    north: f64,
}

impl Frame {
    /// A world position in view coordinates.
    #[inline]
    fn p(&self, p: Pos) -> [f32; 2] {
        [p.y as f32, (self.north - p.x) as f32]
    }

    /// A world displacement in view coordinates.
    #[inline]
    fn d(&self, d: Pos) -> [f32; 2] {
        [d.y as f32, -d.x as f32]
    }
}

/// Line widths and the rejected trajectory's color. The main recording
/// draws a rejected trajectory in orange beside the applied one; the paper's
/// Fig. 3 draws the failing trajectory itself thick red.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Style {
    /// Color of `world/plan/rejected`.
    pub rejected_color: [u8; 3],
    /// Radius of `world/plan/rejected`, m.
    pub rejected_radius: f32,
    /// Radius of the thick red local trajectory, m.
    pub local_radius: f32,
    /// Radius of the thin blue global path, m.
    pub global_radius: f32,
    /// Radius of the terminal −∇Q arrow, m.
    pub terminal_radius: f32,
    /// Radius of the executed track, m.
    pub track_radius: f32,
    /// Colour the track by time (dark purple at the start, through teal,
    /// to yellow at 1.5× the time Q(start)/ν the prior promises), one
    /// strip per step labelled with its step and time; `false` draws it
    /// black, as the paper's figures do.
    pub track_by_time: bool,
    /// Draw newly sensed shore in magenta, 2 cells thick, so it stands out
    /// from prior shore; `false` draws it one cell gray, as the paper does.
    pub new_shore_magenta: bool,
    /// Record the value layers (`world/values/**`).
    pub values: bool,
}

impl Default for Style {
    fn default() -> Self {
        Self {
            rejected_color: color::REJECTED,
            rejected_radius: 1.6,
            local_radius: 2.2,
            global_radius: 0.8,
            terminal_radius: 1.4,
            track_radius: 1.0,
            track_by_time: true,
            new_shore_magenta: true,
            values: true,
        }
    }
}

/// A perceptual purple → teal → yellow ramp (viridis' end and middle
/// stops) at `x` ∈ [0, 1].
fn time_color(x: f64) -> [u8; 3] {
    const STOPS: [[f64; 3]; 5] = [
        [68.0, 1.0, 84.0],
        [59.0, 82.0, 139.0],
        [33.0, 145.0, 140.0],
        [94.0, 201.0, 98.0],
        [253.0, 231.0, 37.0],
    ];
    let x = x.clamp(0.0, 1.0) * 4.0;
    let i = (x.floor() as usize).min(3);
    let f = x - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    [0, 1, 2].map(|k| (a[k] + (b[k] - a[k]) * f).round() as u8)
}

/// What a recording shows that the simulation does not hold: the scenario
/// as resolved (logged as `meta/scenario`, so `rhplan replay` can re-run
/// it) and the picture the prior map was classified from.
pub struct Scenery {
    /// The scenario (a branched run's: as in force at its end).
    pub scenario: Scenario,
    /// Its imagery, north up, until [`Scenery::release_imagery`]: each
    /// observer takes its own handle when it is made and lets it go once it
    /// logged it, so nothing keeps the picture (3 bytes a cell) for the run.
    imagery: std::sync::Mutex<Option<Arc<RgbImage>>>,
    /// A branched run's parent and changes.
    pub fork: Option<ForkMeta>,
    /// Where the map is on the Earth: the run is also logged under `geo/`.
    pub geo: Option<crate::geo::GeoRef>,
}

/// What a branched run's recording says of its origin, at
/// [`paths::META_FORK`].
#[derive(Clone, Debug)]
pub struct ForkMeta {
    /// The parent recording's file, as given.
    pub parent_file: String,
    /// The parent's recording id.
    pub parent_recording_id: String,
    /// The step the changes apply before.
    pub from_step: u64,
    /// The changes, one per line (`replanning.stall_steps=6`).
    pub changes: Vec<String>,
    /// What reproduces the run (the base scenario and every branch), JSON.
    pub json: String,
}

impl Scenery {
    /// The scenery of `scenario` showing `imagery`.
    pub fn new(
        scenario: Scenario,
        imagery: RgbImage,
        fork: Option<ForkMeta>,
        geo: Option<crate::geo::GeoRef>,
    ) -> Self {
        Self {
            scenario,
            imagery: std::sync::Mutex::new(Some(Arc::new(imagery))),
            fork,
            geo,
        }
    }

    /// A handle on the imagery, `None` once released.
    pub fn imagery(&self) -> Option<Arc<RgbImage>> {
        self.imagery.lock().map_or(None, |i| i.clone())
    }

    /// Lets the scenery's own handle on the imagery go: call it once the
    /// observers that show it are made (they hold theirs until they have
    /// logged it). An observer made after this logs no imagery.
    pub fn release_imagery(&self) {
        if let Ok(mut i) = self.imagery.lock() {
            *i = None;
        }
    }

    /// A scenario's simulation, and the scenery its recordings show.
    pub fn simulation(
        scenario: Scenario,
        assets: Assets,
    ) -> anyhow::Result<(Simulation, Arc<Scenery>)> {
        let setup = scenario.setup()?;
        Ok(Self::built(setup, scenario, assets, None))
    }

    /// A branched run's simulation, started with `start`'s parameters,
    /// and the scenery its recording shows: the scenario `last` (in force
    /// at the end) and the fork's origin.
    pub fn fork_simulation(
        start: &Scenario,
        last: Scenario,
        assets: Assets,
        fork: ForkMeta,
    ) -> anyhow::Result<(Simulation, Arc<Scenery>)> {
        let setup = start.setup()?;
        Ok(Self::built(setup, last, assets, Some(fork)))
    }

    /// The simulation of `setup` on `assets`' maps, and the scenery that
    /// shows `scenario` (and the fork's origin, if any).
    fn built(
        setup: crate::sim::Setup,
        scenario: Scenario,
        assets: Assets,
        fork: Option<ForkMeta>,
    ) -> (Simulation, Arc<Scenery>) {
        let Assets {
            imagery,
            prior,
            truth,
            geo,
        } = assets;
        let scenery = Arc::new(Scenery::new(scenario, imagery, fork, geo));
        (Simulation::new(setup, Maps { prior, truth }), scenery)
    }
}

/// A branched run's lane at [`paths::STATE_FORK`]: (value, colour).
pub const FORK_STATES: [(&str, u32); 3] = [
    ("parent, re-simulated", 0x90A4AEFF),
    ("fork: changes applied", 0x42A5F5FF),
    ("fork: track differs from the parent", 0xFFA726FF),
];

/// The time series drawn as lines: (path, legend, colour).
const SERIES_LINES: [(&str, &str, [u8; 3]); 8] = [
    (
        paths::MATCHING_MARGIN,
        "margin: min over [T-δ, T] of -grad Q · velocity - q",
        [200, 30, 30],
    ),
    (
        paths::MATCHING_SYMLOG_MARGIN,
        "applied plan: sign·log10(1+|margin|)",
        [200, 30, 30],
    ),
    (
        paths::MATCHING_ZERO,
        "0: (6) holds on or above",
        [110, 110, 110],
    ),
    (
        paths::STALL_FELL,
        "Q at the trajectory end: fall over the last stall_steps steps",
        [120, 60, 200],
    ),
    (
        paths::STALL_NEED,
        "stall threshold (a smaller fall fails, once armed)",
        [110, 110, 110],
    ),
    (
        paths::WATCHDOG_FELL,
        "Q at the vehicle: fall over the last 10 steps (every policy)",
        [20, 140, 160],
    ),
    (
        paths::WATCHDOG_NEED,
        "no-progress threshold",
        [150, 150, 150],
    ),
    (
        paths::MATCHING_ANGLE,
        "angle(-grad Q, velocity) at T, deg",
        [30, 90, 235],
    ),
];

/// The time series drawn as dots: (path, legend, colour).
const SERIES_POINTS: [(&str, &str, [u8; 3]); 2] = [
    (
        paths::MATCHING_ATTEMPTS,
        "every attempt's margin (FAIL below 0)",
        [120, 20, 20],
    ),
    (
        paths::MATCHING_SYMLOG_ATTEMPTS,
        "every attempt: sign·log10(1+|margin|) (FAIL below 0)",
        [120, 20, 20],
    ),
];

/// The matching outcomes of a step, least severe first, as logged at
/// [`paths::STATE_MATCHING`]: (value, colour).
pub const STATES: [(&str, u32); 7] = [
    ("pass", 0x4CAF50FF),
    ("pass (unchecked)", 0x90A4AEFF),
    ("fail (ignored by the policy)", 0xB0BEC5FF),
    ("fail → Q updated", 0xFFA726FF),
    ("stall → Q updated", 0xAB47BCFF),
    ("fail → T lengthened", 0xEF5350FF),
    ("fail → proceeding with warning", 0xB71C1CFF),
];

/// sign(m)·log10(1 + |m|): the margin plots' scale (0 stays 0, the sign
/// is kept, ±1.5 reads ±0.40 and −1000 reads −3.0).
pub fn symlog(m: f64) -> f64 {
    m.signum() * m.abs().ln_1p() / std::f64::consts::LN_10
}

/// The state a check puts its step in.
fn check_state(ev: &MatchingEvent) -> usize {
    match ev.action {
        Action::Apply => 0,
        Action::ApplyUnchecked if ev.check.pass => 1,
        Action::ApplyUnchecked => 2,
        Action::UpdateLevelSet if ev.failed_on_stall => 4,
        Action::UpdateLevelSet => 3,
        Action::LengthenHorizon => 5,
        Action::ProceedWithWarning => 6,
    }
}

/// Streams a simulation to a recording.
pub struct RerunObserver {
    scenery: Arc<Scenery>,
    /// The imagery until it is logged (then dropped: nothing else needs it).
    imagery: Option<Arc<RgbImage>>,
    style: Style,
    rec: RecordingStream,
    f: Frame,
    /// Where Q was recomputed (red squares).
    updates: Vec<Pos>,
    rejected_shown: bool,
    rejected_this_step: bool,
    /// The latest applied plans, newest last, as view points (the trail).
    trail: std::collections::VecDeque<(u64, Vec<[f32; 2]>)>,
    /// The time the track's colour ramp spans, s (1.5 × Q(start)/ν).
    t_ref: f64,
    /// The most severe matching outcome of the current step (its index in
    /// [`STATES`]).
    step_state: usize,
    /// The belief changed since it was last logged.
    belief_dirty: bool,
    /// The picture pixels `[x0, y0, x1, y1)` whose belief colour may have
    /// changed since it was last logged (the changed cells, widened by q's
    /// reach and the new-shore dilation).
    belief_window: Option<[usize; 4]>,
    /// The step it was last logged at.
    belief_logged: Option<u64>,
    /// The step the belief's overview was last logged at.
    belief_overview_logged: Option<u64>,
    /// Q, q and the belief masses as numbers (set up at the start).
    values: Option<grids::Values>,
    /// The picture layers' tiles as last logged, by path.
    pictures: std::collections::HashMap<&'static str, pictures::Picture>,
    /// Track samples logged at [`paths::META_TRACK_ROWS`] so far.
    track_rows: usize,
    /// Logging failures are reported once, not per call.
    error: Option<String>,
    /// How long the final flush may wait (a live viewer that went away
    /// must not hold the run up); `None` waits until done (files).
    flush_timeout: Option<std::time::Duration>,
    /// Flush at a step boundary once this long has passed since the last
    /// flush ([`sinks::FILE_FLUSH_EVERY`] for saved files).
    step_flushes: Option<(std::time::Duration, std::time::Instant)>,
}

impl RerunObserver {
    /// Wraps a recording stream; disables the wall-clock timelines so the
    /// recording only depends on the scenario and seed.
    pub fn new(rec: RecordingStream, scenery: Arc<Scenery>) -> Self {
        rec.disable_timeline("log_time");
        rec.disable_timeline("log_tick");
        Self {
            imagery: scenery.imagery(),
            scenery,
            rec,
            style: Style::default(),
            f: Frame { north: 0.0 },
            updates: Vec::new(),
            rejected_shown: false,
            rejected_this_step: false,
            step_state: 0,
            t_ref: 600.0,
            trail: std::collections::VecDeque::new(),
            track_rows: 0,
            belief_dirty: false,
            belief_window: None,
            belief_logged: None,
            belief_overview_logged: None,
            values: None,
            pictures: std::collections::HashMap::new(),
            error: None,
            flush_timeout: None,
            step_flushes: None,
        }
    }

    /// The same, flushed at the first step boundary `every` after the
    /// previous flush (a saved file: see [`sinks::FILE_FLUSH_EVERY`]).
    pub fn with_step_flushes(mut self, every: std::time::Duration) -> Self {
        self.step_flushes = Some((every, std::time::Instant::now()));
        self
    }

    /// Bounds the final flush by `timeout` (a live viewer).
    pub fn with_flush_timeout(mut self, timeout: std::time::Duration) -> Self {
        self.flush_timeout = Some(timeout);
        self
    }

    /// The same, drawn with `style`.
    pub fn with_style(mut self, style: Style) -> Self {
        self.style = style;
        self
    }

    /// The first logging error, if any.
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    /// The stream.
    pub fn stream(&self) -> &RecordingStream {
        &self.rec
    }

    fn ok(&mut self, r: rerun::RecordingStreamResult<()>) {
        if let Err(e) = r {
            self.error.get_or_insert(e.to_string());
        }
    }

    fn set_time(&self, step: u64, t: f64) {
        self.rec.set_time_sequence(paths::STEP, step as i64);
        self.rec.set_duration_secs(paths::SIM_TIME, t);
    }

    fn log<A: rerun::AsComponents + ?Sized>(&mut self, path: &str, a: &A) {
        let r = self.rec.log(path, a);
        self.ok(r);
    }

    fn log_static<A: rerun::AsComponents + ?Sized>(&mut self, path: &str, a: &A) {
        let r = self.rec.log_static(path, a);
        self.ok(r);
    }

    /// A north-up picture of the grid (RGB or RGBA by `color`, `w` × `h`
    /// px of `cell` m), logged as tiles placed in meters, each only when it
    /// changed ([`pictures`]).
    #[allow(clippy::too_many_arguments)]
    fn log_grid_image(
        &mut self,
        path: &'static str,
        raw: &[u8],
        [w, h]: [u32; 2],
        color: image::ExtendedColorType,
        draw: f32,
        cell: f64,
        static_: bool,
    ) {
        self.with_picture(path, [w as usize, h as usize], cell, draw, |pic, rec| {
            pic.log(rec, raw, color, static_)
        });
    }

    /// Logs the picture layer `path` of `[cols, rows]` cells of `cell` m
    /// drawn at `draw` with `log` (made the first time: it remembers the
    /// tiles it logged).
    fn with_picture(
        &mut self,
        path: &'static str,
        [cols, rows]: [usize; 2],
        cell: f64,
        draw: f32,
        log: impl FnOnce(
            &mut pictures::Picture,
            &RecordingStream,
        ) -> rerun::RecordingStreamResult<usize>,
    ) {
        let pic = self
            .pictures
            .entry(path)
            .or_insert_with(|| pictures::Picture::new(path, cols, rows, cell, draw));
        let r = log(pic, &self.rec).map(|_| ());
        self.ok(r);
    }

    fn log_rgb(&mut self, path: &'static str, img: &RgbImage, draw: f32, cell: f64, static_: bool) {
        let size = [img.width(), img.height()];
        let color = image::ExtendedColorType::Rgb8;
        self.log_grid_image(path, img.as_raw(), size, color, draw, cell, static_);
    }

    fn log_scenery(&mut self, sim: &Simulation) {
        self.log_geo_scenery(sim);
        let scenery = std::sync::Arc::clone(&self.scenery);
        let a = sim.maps();
        let belief = sim.belief();
        let h = a.truth.cell();
        self.f = Frame {
            north: a.truth.shape().extent().x,
        };
        let f = self.f;
        if let Some(imagery) = self.imagery.take() {
            self.log_rgb(paths::IMAGERY, &imagery, order::IMAGERY, h, true);
        }
        // Each mask picture is made tile by tile from the masks (no
        // whole-map picture: 4 bytes a cell each).
        let (rows, cols) = (a.truth.rows(), a.truth.cols());
        let prior = |r: usize, c: usize| belief.prior_land(r, c);
        let mask = MaskPicture {
            rows,
            cols,
            cell: h,
        };
        self.log_mask(
            paths::MAP_PRIOR,
            mask,
            [70, 50, 30, 150],
            order::PRIOR,
            &prior,
        );
        let truth = |r: usize, c: usize| a.truth.is_land(r, c);
        self.log_mask(
            paths::MAP_TRUTH,
            mask,
            [120, 120, 120, 255],
            order::TRUTH,
            &truth,
        );
        let unseen = crate::map::unseen_land_bits(prior, &a.truth, 3.0, UNSEEN_WINDOW);
        let unseen = |r: usize, c: usize| unseen.get(r, c);
        self.log_mask(
            paths::MAP_UNSEEN,
            mask,
            [125, 125, 125, 255],
            order::TRUTH,
            &unseen,
        );
        let sc = &scenery.scenario;
        let start = sim.setup().mission.start;
        let s = 14.0;
        let tri = [
            start + Pos::new(s, 0.0),
            start + Pos::new(-0.6 * s, 0.8 * s),
            start + Pos::new(-0.6 * s, -0.8 * s),
            start + Pos::new(s, 0.0),
        ];
        self.log_static(
            paths::START,
            &rerun::LineStrips2D::new([tri.map(|p| f.p(p))])
                .with_colors([color::START])
                .with_radii([1.5])
                .with_labels(["start"])
                .with_draw_order(order::MARKERS),
        );
        let g = sim.setup().mission.goal;
        let r = sim.setup().mission.goal_radius;
        let circle: Vec<[f32; 2]> = (0..=48)
            .map(|k| {
                let a = k as f64 / 48.0 * std::f64::consts::TAU;
                f.p(g + Pos::new(r * a.cos(), r * a.sin()))
            })
            .collect();
        self.log_static(
            paths::GOAL,
            &rerun::LineStrips2D::new([circle])
                .with_colors([color::GOAL])
                .with_radii([1.5])
                .with_labels(["goal"])
                .with_draw_order(order::MARKERS),
        );
        for (path, name, rgb) in SERIES_LINES {
            self.log_static(
                path,
                &rerun::SeriesLines::new()
                    .with_names([name])
                    .with_colors([rgb]),
            );
        }
        for (path, name, rgb) in SERIES_POINTS {
            self.log_static(
                path,
                &rerun::SeriesPoints::new()
                    .with_names([name])
                    .with_colors([rgb])
                    .with_marker_sizes([4.0]),
            );
        }
        self.log_static(
            paths::STATE_MATCHING,
            &rerun::StateConfiguration::new()
                .with_values(STATES.map(|s| s.0))
                .with_colors(STATES.map(|s| s.1)),
        );
        let text = format!(
            "# {}\n\n{}\n\nseed {} · policy {} · rhplan {} (commit {})\n\n\
             Reproduce this run: `rhplan replay THIS.rrd`. The scenario, resolved:\n\n\
             ```toml\n{}```\n",
            sc.name,
            sc.description,
            sc.seed,
            sc.replanning.policy,
            env!("CARGO_PKG_VERSION"),
            env!("RHPLAN_GIT_COMMIT"),
            sc.to_toml()
        );
        self.log_static(
            paths::META_SCENARIO,
            &rerun::TextDocument::from_markdown(text),
        );
        let policy = sc.replanning.policy.to_string();
        let name = format!("{} seed {} {}", sc.name, sc.seed, policy);
        let props = Properties::default()
            .text(paths::PROPERTY_SCENARIO, &sc.name)
            .count(paths::PROPERTY_SEED, sc.seed)
            .text(paths::PROPERTY_POLICY, &policy);
        self.send_properties(props);
        let r = self.rec.send_recording_name(name);
        self.ok(r);
    }

    /// Logs the static mask picture `path` of a `mask`-sized map: cells
    /// where `land(r, c)` in `rgba`, the rest transparent, north up
    /// ([`mask_pixel`]), one tile at a time.
    fn log_mask(
        &mut self,
        path: &'static str,
        mask: MaskPicture,
        rgba: [u8; 4],
        draw: f32,
        land: &(dyn Fn(usize, usize) -> bool + Sync),
    ) {
        let MaskPicture { rows, cols, cell } = mask;
        let pixel = |x: usize, y: usize| mask_pixel(land, rows, rgba, x, y);
        let tile = |t: &grids::Tile, raw: &mut Vec<u8>| tile_pixels(t, &pixel, raw);
        self.with_picture(path, [cols, rows], cell, draw, |pic, rec| {
            pic.log_tiles(rec, tile, &pixel, None, true, true)
        });
    }

    /// A saved recording's flush, waited for, after the first logging of
    /// every tile of the value layers and pictures (at the start and after
    /// the first level set, both before the first step, so the chunks
    /// still end with whole steps). Its batcher holds rows until a flush
    /// ([`sinks::open`]): without this, the first step's flush found the
    /// whole of the value layers waiting there uncompressed, about 11
    /// bytes a cell on top of the simulation (540 MB of a 50 M-cell run's
    /// 1.6 GB peak).
    fn flush_first_layers(&mut self) {
        if let Some((every, _)) = self.step_flushes {
            let r = self.rec.flush_blocking();
            if let Err(e) = r {
                self.error.get_or_insert(e.to_string());
            }
            self.step_flushes = Some((every, std::time::Instant::now()));
        }
    }

    /// Logs `props` as the recording's [`paths::PROPERTIES`] property
    /// (Rerun's `__properties/…` entity), static.
    fn send_properties(&mut self, props: Properties) {
        let r = self.rec.send_property(paths::PROPERTIES, &props.0);
        self.ok(r);
    }

    /// Logs the belief map if it changed, at most every [`BELIEF_EVERY`]
    /// steps unless `force` (a failed check, a level-set update, the end):
    /// re-encoding the whole map is most of the cost of logging.
    fn belief_if_changed(&mut self, sim: &Simulation, force: bool) {
        self.log_values(|v, rec| v.belief(rec, sim, force));
        let step = sim.steps();
        let due = self
            .belief_logged
            .is_none_or(|last| step >= last + BELIEF_EVERY);
        let pending = self
            .pictures
            .get(paths::MAP_BELIEF)
            .is_some_and(|p| p.overview_pending());
        if (self.belief_dirty && (force || due)) || (force && pending) {
            self.log_belief(sim, force);
            self.belief_dirty = false;
            self.belief_logged = Some(step);
        }
    }

    /// Logs the belief picture's tiles that may have changed since it was
    /// last logged (all of them the first time): each pixel's colour is
    /// computed where it is drawn, not in a whole-map picture.
    /// The overview (a map larger than a tile) is logged at most every
    /// [`VALUES_EVERY`] steps unless `force`.
    fn log_belief(&mut self, sim: &Simulation, force: bool) {
        let belief = sim.belief();
        let b = belief.land();
        let q = &sim.layers().q;
        let near = sim.setup().cost.near_land as f32;
        let (rows, cols) = (b.rows(), b.cols());
        let magenta = self.style.new_shore_magenta;
        let new_land = |i: usize, j: usize| b.is_land(i, j) && !belief.prior_land(i, j);
        // Newly found shore, dilated by 2 cells onto water when it is to
        // stand out (drawn magenta): `fresh(i, j)`. New land lies only
        // where evidence fell (Belief::sensed_near), so elsewhere the
        // 5 × 5 look is skipped.
        let fresh = |i: usize, j: usize| {
            belief.sensed_near(i, j, 2)
                && (i.saturating_sub(2)..=(i + 2).min(rows - 1))
                    .any(|r| (j.saturating_sub(2)..=(j + 2).min(cols - 1)).any(|c| new_land(r, c)))
        };
        let colour = |i: usize, j: usize, fresh: &dyn Fn(usize, usize) -> bool| {
            let land = b.is_land(i, j);
            let new = land && !belief.prior_land(i, j);
            if magenta && (new || !land) && fresh(i, j) {
                [225, 0, 150, 255] // newly sensed shore (magenta)
            } else if new {
                [110, 110, 110, 255] // newly found shore (gray, as in the paper)
            } else if land {
                [60, 45, 30, 90]
            } else if q.at(i, j) as f32 >= near {
                [255, 140, 0, 70] // within 10 m of land: q = 1e3
            } else if belief.prior_land(i, j) {
                [120, 220, 255, 160] // prior land found to be water
            } else {
                [0, 0, 0, 0]
            }
        };
        let pixel = |x: usize, y: usize| colour(rows - 1 - y, x, &fresh);
        // A tile's fresh mask by a separable dilation of its new land (the
        // tile and 2 cells around it), as `fresh` reads it cell by cell.
        let tile = |t: &grids::Tile, raw: &mut Vec<u8>| {
            let (i0, i1) = (
                (rows - t.y0 - t.h).saturating_sub(2),
                (rows - 1 - t.y0 + 2).min(rows - 1),
            );
            let (j0, j1) = (t.x0.saturating_sub(2), (t.x0 + t.w - 1 + 2).min(cols - 1));
            let (h, w) = (i1 - i0 + 1, j1 - j0 + 1);
            let mut mask = vec![false; h * w];
            if magenta {
                let mut along = vec![false; h * w];
                for i in 0..h {
                    for j in 0..w {
                        if new_land(i0 + i, j0 + j) {
                            for d in j.saturating_sub(2)..=(j + 2).min(w - 1) {
                                along[i * w + d] = true;
                            }
                        }
                    }
                }
                for i in 0..h {
                    for j in 0..w {
                        if along[i * w + j] {
                            for d in i.saturating_sub(2)..=(i + 2).min(h - 1) {
                                mask[d * w + j] = true;
                            }
                        }
                    }
                }
            }
            let local = |i: usize, j: usize| mask[(i - i0) * w + (j - j0)];
            for y in t.y0..t.y0 + t.h {
                for x in t.x0..t.x0 + t.w {
                    raw.extend_from_slice(&colour(rows - 1 - y, x, &local));
                }
            }
        };
        // No window: nothing changed (all tiles are looked at the first time).
        let within = Some(self.belief_window.take().unwrap_or([0; 4]));
        let step = sim.steps();
        let due = force
            || self
                .belief_overview_logged
                .is_none_or(|last| step >= last + VALUES_EVERY);
        let size = [cols, rows];
        self.with_picture(
            paths::MAP_BELIEF,
            size,
            b.cell(),
            order::BELIEF,
            |pic, rec| pic.log_tiles(rec, tile, &pixel, within, false, due),
        );
        if due {
            self.belief_overview_logged = Some(step);
        }
    }

    /// Logs into the value layers, if set up.
    fn log_values(
        &mut self,
        f: impl FnOnce(&mut grids::Values, &RecordingStream) -> rerun::RecordingStreamResult<()>,
    ) {
        if let Some(mut v) = self.values.take() {
            let r = f(&mut v, &self.rec);
            self.values = Some(v);
            self.ok(r);
        }
    }

    fn log_level_set(&mut self, sim: &Simulation) {
        let ls = sim.level_set();
        let q = ls.q();
        let layers = sim.layers();
        let water = |r: usize, c: usize| layers.is_level_set_water(r, c);
        let qmax = water_qmax(q, &water);
        self.log_values(|v, rec| v.level_set(rec, sim, qmax));
        // Tile by tile, as the masks (no whole-map picture).
        let pixel = |x: usize, y: usize| level_set_pixel(q, &water, qmax, x, y);
        let tile = |t: &grids::Tile, raw: &mut Vec<u8>| tile_pixels(t, &pixel, raw);
        let size = [q.cols(), q.rows()];
        self.with_picture(
            paths::LEVEL_SET,
            size,
            q.cell(),
            order::LEVEL_SET,
            |pic, rec| pic.log_tiles(rec, tile, &pixel, None, false, true),
        );
        let spacing = 40.0;
        let step = (spacing / q.cell()).round().max(1.0) as usize;
        let mut origins = Vec::new();
        let mut vectors = Vec::new();
        for i in (step / 2..q.rows()).step_by(step) {
            for j in (step / 2..q.cols()).step_by(step) {
                if !water(i, j) {
                    continue;
                }
                let p = q.center(i, j);
                let g = ls.upwind_gradient(p);
                if g.norm() < 1e-9 {
                    continue;
                }
                let d = -g / g.norm() * 0.45 * spacing;
                origins.push(self.f.p(p));
                vectors.push(self.f.d(d));
            }
        }
        self.log(
            paths::LEVEL_SET_GRADIENT,
            &rerun::Arrows2D::from_vectors(vectors)
                .with_origins(origins)
                .with_colors([color::GRADIENT])
                .with_radii([0.9])
                .with_draw_order(order::GRADIENT),
        );
    }

    fn log_plan(
        &mut self,
        path: &str,
        from: Pos,
        samples: &[Sample],
        rgb: [u8; 3],
        radius: f32,
        draw: f32,
    ) {
        let f = self.f;
        let pts: Vec<[f32; 2]> = std::iter::once(f.p(from))
            .chain(samples.iter().map(|s| f.p(s.x.position())))
            .collect();
        self.log(
            path,
            &rerun::LineStrips2D::new([pts])
                .with_colors([rgb])
                .with_radii([radius])
                .with_draw_order(draw),
        );
    }
}

impl RerunObserver {
    fn log_vehicle(&mut self, sim: &Simulation) {
        self.log_geo_vehicle(sim);
        let x = sim.state();
        let fwd = Pos::new(x.psi.cos(), x.psi.sin());
        let left = Pos::new(-fwd.y, fwd.x);
        let p = x.position();
        let hull = [
            p + fwd * 9.0,
            p - fwd * 6.0 + left * 4.0,
            p - fwd * 6.0 - left * 4.0,
            p + fwd * 9.0,
        ];
        let f = self.f;
        self.log(
            paths::VEHICLE,
            &rerun::LineStrips2D::new([hull.map(|q| f.p(q))])
                .with_colors([color::VEHICLE])
                .with_radii([1.2])
                .with_draw_order(order::VEHICLE),
        );
        let track = sim.track();
        if !self.style.track_by_time {
            let pts: Vec<[f32; 2]> = track.iter().map(|s| f.p(s.x.position())).collect();
            self.log(
                paths::VEHICLE_TRACK,
                &rerun::LineStrips2D::new([pts])
                    .with_colors([color::TRACK])
                    .with_radii([self.style.track_radius])
                    .with_draw_order(order::TRACK),
            );
            return;
        }
        // One strip per step (each starting where the previous ended).
        let steps = sim.track_steps();
        let mut strips: Vec<Vec<[f32; 2]>> = Vec::new();
        let mut colors = Vec::new();
        let mut labels = Vec::new();
        let mut i = 0;
        while i + 1 < track.len() {
            let step = steps[i + 1];
            let mut j = i + 1;
            while j + 1 < track.len() && steps[j + 1] == step {
                j += 1;
            }
            strips.push(track[i..=j].iter().map(|s| f.p(s.x.position())).collect());
            colors.push(time_color(track[i].t / self.t_ref));
            labels.push(format!("step {step}, t = {:.0} s", track[i].t));
            i = j;
        }
        self.log(
            paths::VEHICLE_TRACK,
            &rerun::LineStrips2D::new(strips)
                .with_colors(colors)
                .with_labels(labels)
                .with_show_labels(false)
                .with_radii([self.style.track_radius])
                .with_draw_order(order::TRACK),
        );
    }

    /// Every start's final trajectory of the applied plan, the winner thick;
    /// with `--debug-optimizer`, every evaluation's trajectory end.
    fn log_candidates(&mut self, rep: &StepReport) {
        let f = self.f;
        let plan = &rep.plan;
        let from = f.p(rep.start.position());
        let strips: Vec<Vec<[f32; 2]>> = plan
            .candidates
            .iter()
            .map(|c| {
                std::iter::once(from)
                    .chain(c.samples.iter().map(|s| f.p(s.x.position())))
                    .collect()
            })
            .collect();
        let labels: Vec<String> = plan
            .candidates
            .iter()
            .enumerate()
            .map(|(i, c)| {
                format!(
                    "{}{}: J={:.1} (running {:.1} + terminal {:.1}), {} evals",
                    if i == plan.start_index { "WINNER " } else { "" },
                    c.start,
                    c.cost.total(),
                    c.cost.running,
                    c.cost.terminal,
                    c.evals
                )
            })
            .collect();
        let n = plan.candidates.len();
        let colors: Vec<[u8; 3]> = (0..n)
            .map(|i| {
                if i == plan.start_index {
                    color::LOCAL
                } else {
                    color::CANDIDATE
                }
            })
            .collect();
        let radii: Vec<f32> = (0..n)
            .map(|i| if i == plan.start_index { 1.2 } else { 0.6 })
            .collect();
        self.log(
            paths::PLAN_CANDIDATES,
            &rerun::LineStrips2D::new(strips)
                .with_labels(labels)
                .with_colors(colors)
                .with_radii(radii)
                .with_show_labels(false)
                .with_draw_order(order::CANDIDATES),
        );
        self.log(
            paths::OPTIMIZER_WINNER,
            &rerun::Scalars::single(plan.start_index as f64),
        );
        let traced: Vec<_> = plan.candidates.iter().flat_map(|c| &c.trace).collect();
        if !traced.is_empty() {
            // Colour by rank: cheapest yellow, dearest dark purple.
            let mut order: Vec<usize> = (0..traced.len()).collect();
            order.sort_by(|&a, &b| traced[a].cost.total_cmp(&traced[b].cost));
            let mut rank = vec![0.0f32; traced.len()];
            for (r, &i) in order.iter().enumerate() {
                rank[i] = r as f32 / (traced.len().max(2) - 1) as f32;
            }
            let colors: Vec<[u8; 3]> = rank
                .iter()
                .map(|&r| {
                    let t = 1.0 - r;
                    [
                        (60.0 + 195.0 * t) as u8,
                        (20.0 + 200.0 * t * t) as u8,
                        (90.0 * (1.0 - t)) as u8,
                    ]
                })
                .collect();
            self.log(
                paths::PLAN_SEARCH,
                &rerun::Points2D::new(traced.iter().map(|e| f.p(e.end)))
                    .with_colors(colors)
                    .with_radii([0.5])
                    .with_labels(traced.iter().map(|e| format!("J={:.1}", e.cost)))
                    .with_show_labels(false)
                    .with_draw_order(order::CANDIDATES),
            );
        }
    }

    /// The previous steps' applied plans, fading with age; this step's is
    /// `world/plan/local`.
    fn log_trail(&mut self, rep: &StepReport) {
        if !self.trail.is_empty() {
            let n = self.trail.len();
            let strips: Vec<Vec<[f32; 2]>> = self.trail.iter().map(|t| t.1.clone()).collect();
            let colors: Vec<rerun::Color> = (0..n)
                .map(|i| {
                    // Oldest first: alpha from 40 up to 170 for the newest.
                    let a = 40 + (130 * (i + 1) / n) as u8;
                    let [r, g, b] = color::LOCAL;
                    rerun::Color::from_unmultiplied_rgba(r, g, b, a)
                })
                .collect();
            let labels: Vec<String> = self
                .trail
                .iter()
                .map(|t| format!("applied plan of step {}", t.0))
                .collect();
            self.log(
                paths::PLAN_TRAIL,
                &rerun::LineStrips2D::new(strips)
                    .with_colors(colors)
                    .with_labels(labels)
                    .with_show_labels(false)
                    .with_radii([0.8])
                    .with_draw_order(order::CANDIDATES - 0.1),
            );
        }
        let f = self.f;
        let pts = std::iter::once(f.p(rep.start.position()))
            .chain(rep.plan.samples.iter().map(|s| f.p(s.x.position())))
            .collect();
        self.trail.push_back((rep.step, pts));
        if self.trail.len() > paths::TRAIL_STEPS {
            self.trail.pop_front();
        }
    }

    /// Both sides of (6) over the applied plan's window, and q along it.
    fn log_inequality(&mut self, sim: &Simulation, rep: &StepReport) {
        let inputs = sim.cost_inputs();
        let plan = &rep.plan;
        let w: Vec<_> = matching::window(plan, &inputs, sim.vehicle()).collect();
        let t: Vec<f64> = w.iter().map(|s| s.t).collect();
        for (path, values) in [
            (
                paths::INEQUALITY_MARGIN,
                w.iter().map(|s| s.rate() - s.q).collect::<Vec<f64>>(),
            ),
            (paths::INEQUALITY_RATE, w.iter().map(|s| s.rate()).collect()),
            (paths::INEQUALITY_Q, w.iter().map(|s| s.q).collect()),
        ] {
            self.log(
                path,
                &rerun::BarChart::new(values.as_slice()).with_abscissa(t.as_slice()),
            );
        }
        let t: Vec<f64> = plan.samples.iter().map(|s| s.t).collect();
        let q: Vec<f64> = plan
            .samples
            .iter()
            .map(|s| inputs.q_at(s.x.position()))
            .collect();
        self.log(
            paths::INEQUALITY_Q_PLAN,
            &rerun::BarChart::new(q.as_slice()).with_abscissa(t.as_slice()),
        );
    }

    /// The global path: gradient descent on the current Q from `from`.
    fn log_global_path(&mut self, sim: &Simulation, from: Pos) {
        let f = self.f;
        let global = sim.level_set().descent_path(from, 2.0, 4000.0);
        self.log(
            paths::PLAN_GLOBAL,
            &rerun::LineStrips2D::new([global.iter().map(|&p| f.p(p)).collect::<Vec<_>>()])
                .with_colors([color::GLOBAL])
                .with_radii([self.style.global_radius])
                .with_draw_order(order::GLOBAL),
        );
    }
}

impl RerunObserver {
    /// The track samples executed since the last call, as CSV rows.
    fn log_track_rows(&mut self, sim: &Simulation) {
        let rows = sim.track_csv_rows(self.track_rows);
        self.track_rows = sim.track().len();
        self.log(paths::META_TRACK_ROWS, &rerun::TextLog::new(rows));
    }

    /// A branched run's origin, and its lane from step 0.
    fn log_fork(&mut self, fork: &ForkMeta) {
        let doc = format!(
            "# Branched run\n\nParent: `{}` (recording {}), re-simulated up to step {} \
             and checked against its track bit for bit; then:\n\n{}\n\n\
             Reproduce it: `rhplan replay THIS.rrd`.\n\n```json\n{}\n```\n",
            fork.parent_file,
            fork.parent_recording_id,
            fork.from_step,
            fork.changes
                .iter()
                .map(|c| format!("- `{c}`"))
                .collect::<Vec<_>>()
                .join("\n"),
            fork.json
        );
        self.log_static(paths::META_FORK, &rerun::TextDocument::from_markdown(doc));
        self.log_static(
            paths::STATE_FORK,
            &rerun::StateConfiguration::new()
                .with_values(FORK_STATES.map(|s| s.0))
                .with_colors(FORK_STATES.map(|s| s.1)),
        );
        self.log(
            paths::STATE_FORK,
            &rerun::StateChange::single(FORK_STATES[0].0),
        );
    }
}

impl Observer for RerunObserver {
    fn start(&mut self, sim: &Simulation) {
        self.set_time(0, 0.0);
        let promised = sim.level_set().value(sim.state().position()) / sim.vehicle().speed;
        if promised.is_finite() {
            self.t_ref = (1.5 * promised).max(60.0);
        }
        self.log_scenery(sim);
        if self.style.values {
            self.values = Some(grids::Values::new(sim, VALUES_EVERY));
        }
        self.log_values(|v, rec| v.belief(rec, sim, true));
        self.log_belief(sim, true);
        self.log_track_rows(sim);
        if let Some(fork) = self.scenery.fork.clone() {
            self.log_fork(&fork);
        }
        self.flush_first_layers();
    }

    fn branched(&mut self, sim: &Simulation, label: &str) {
        self.set_time(sim.steps(), sim.time());
        self.log(
            paths::STATE_FORK,
            &rerun::StateChange::single(FORK_STATES[1].0),
        );
        self.log(
            paths::EVENTS_FORK,
            &rerun::TextLog::new(format!(
                "BRANCH at step {}: from here on {label}",
                sim.steps()
            ))
            .with_level(rerun::TextLogLevel::INFO),
        );
    }

    fn diverged(&mut self, sim: &Simulation, step: u64, sample: usize) {
        let t = sim.track().get(sample).map_or(sim.time(), |s| s.t);
        self.set_time(step, t);
        self.log(
            paths::STATE_FORK,
            &rerun::StateChange::single(FORK_STATES[2].0),
        );
        self.log(
            paths::EVENTS_FORK,
            &rerun::TextLog::new(format!(
                "DIFFERS: the track first leaves the parent's at step {step} (sample {sample}, t = {t} s)"
            ))
            .with_level(rerun::TextLogLevel::WARN),
        );
    }

    fn level_set(&mut self, sim: &Simulation, reason: UpdateReason, ms: f64) {
        self.set_time(sim.steps(), sim.time());
        self.log_level_set(sim);
        if reason == UpdateReason::Initial {
            self.log_vehicle(sim);
            self.log_global_path(sim, sim.state().position());
            self.flush_first_layers();
        } else {
            self.belief_if_changed(sim, true);
            self.updates.push(sim.state().position());
            let f = self.f;
            let centers: Vec<[f32; 2]> = self.updates.iter().map(|&p| f.p(p)).collect();
            let n = centers.len();
            self.log(
                paths::LEVEL_SET_UPDATES,
                &rerun::Boxes2D::from_centers_and_half_sizes(centers, vec![[9.0f32, 9.0]; n])
                    .with_colors([color::UPDATE])
                    .with_radii([2.0])
                    .with_draw_order(order::MARKERS),
            );
        }
        self.log(paths::TIMING_LEVEL_SET, &rerun::Scalars::single(ms));
        let risk = sim.global_path_risk();
        self.log(
            paths::GLOBAL_PATH_BAND,
            &rerun::Scalars::single(risk.band_m),
        );
        if risk.warns() {
            self.log(
                paths::EVENTS_GLOBAL_PATH,
                &rerun::TextLog::new(risk.text()).with_level(rerun::TextLogLevel::WARN),
            );
        }
    }

    /// The first event of a step: the vehicle where the step starts, the
    /// track so far, the scan.
    fn sensed(&mut self, sim: &Simulation, scan: &Scan, changed: &[(usize, usize)]) {
        self.set_time(sim.steps(), sim.time());
        self.log_vehicle(sim);
        let f = self.f;
        let mut outline: Vec<[f32; 2]> = vec![f.p(scan.origin)];
        outline.extend(scan.endpoints.iter().map(|&p| f.p(p)));
        outline.push(f.p(scan.origin));
        self.log(
            paths::SENSOR_SCAN,
            &rerun::LineStrips2D::new([outline])
                .with_colors([color::SCAN])
                .with_radii([0.4])
                .with_draw_order(order::SCAN),
        );
        let hits: Vec<[f32; 2]> = scan
            .endpoints
            .iter()
            .zip(&scan.hit)
            .filter(|(_, &h)| h)
            .map(|(&p, _)| f.p(p))
            .collect();
        self.log(
            paths::SENSOR_HITS,
            &rerun::Points2D::new(hits)
                .with_colors([[255, 60, 200]])
                .with_radii([0.8])
                .with_draw_order(order::SCAN),
        );
        if let Some(v) = self.values.as_mut() {
            v.sensed(scan);
        }
        self.belief_dirty |= !changed.is_empty();
        if !changed.is_empty() {
            let rows = sim.belief().land().rows();
            let cell = sim.belief().land().cell();
            // q changes within the near-land cap of a changed cell; the
            // magenta dilation reaches 2 cells further.
            let m = (sim.layers().near.cap() / cell).ceil() as usize + 3;
            for &(r, c) in changed {
                let (x, y) = (c, rows - 1 - r);
                let rect = [
                    x.saturating_sub(m),
                    y.saturating_sub(m),
                    x + m + 1,
                    y + m + 1,
                ];
                grids::widen(&mut self.belief_window, rect);
            }
        }
        self.belief_if_changed(sim, false);
    }

    /// Every check: its event line, −∇Q at the checked trajectory's end and
    /// the global path on the Q it was checked against; a failed trajectory
    /// as `world/plan/rejected`.
    fn matching(&mut self, sim: &Simulation, ev: &MatchingEvent) {
        self.set_time(ev.step, ev.t);
        self.step_state = self.step_state.max(check_state(ev));
        if ev.check.margin.is_finite() {
            self.log(
                paths::MATCHING_ATTEMPTS,
                &rerun::Scalars::single(ev.check.margin),
            );
            self.log(
                paths::MATCHING_SYMLOG_ATTEMPTS,
                &rerun::Scalars::single(symlog(ev.check.margin)),
            );
        }
        if let Some(st) = ev.stall {
            self.log(paths::STALL_FELL, &rerun::Scalars::single(st.fell));
            self.log(paths::STALL_NEED, &rerun::Scalars::single(st.need));
        }
        let level = if ev.check.pass {
            rerun::TextLogLevel::INFO
        } else {
            rerun::TextLogLevel::WARN
        };
        self.log(
            paths::EVENTS_MATCHING,
            &rerun::TextLog::new(ev.text()).with_level(level),
        );
        let f = self.f;
        let d = ev.check.descent_at_end;
        if d.norm() > 1e-12 {
            let a = d / d.norm() * 30.0;
            self.log(
                paths::PLAN_TERMINAL_GRADIENT,
                &rerun::Arrows2D::from_vectors([f.d(a)])
                    .with_origins([f.p(ev.check.end)])
                    .with_colors([color::TERMINAL])
                    .with_radii([self.style.terminal_radius])
                    .with_draw_order(order::TERMINAL),
            );
        } else {
            // At the goal −∇Q vanishes: no arrow (not a stale one).
            self.log(paths::PLAN_TERMINAL_GRADIENT, &rerun::Clear::flat());
        }
        let from = sim.state().position();
        self.log_global_path(sim, from);
        if !ev.check.pass {
            self.belief_if_changed(sim, true);
            let (rgb, radius) = (self.style.rejected_color, self.style.rejected_radius);
            self.log_plan(
                paths::PLAN_REJECTED,
                from,
                &ev.plan.samples,
                rgb,
                radius,
                order::REJECTED,
            );
            self.log_geo_plan(paths::GEO_PLAN_REJECTED, from, &ev.plan.samples, rgb);
            self.rejected_shown = true;
            self.rejected_this_step = true;
        }
    }

    fn step(&mut self, sim: &Simulation, rep: &StepReport) {
        self.set_time(rep.step, rep.t);
        self.log_track_rows(sim);
        self.log(
            paths::STATE_MATCHING,
            &rerun::StateChange::single(STATES[self.step_state].0),
        );
        self.step_state = 0;
        self.log(paths::MATCHING_ZERO, &rerun::Scalars::single(0.0));
        self.log_candidates(rep);
        self.log_trail(rep);
        if let Some(w) = &rep.watchdog {
            self.log(paths::WATCHDOG_FELL, &rerun::Scalars::single(w.fell));
            self.log(paths::WATCHDOG_NEED, &rerun::Scalars::single(w.need));
            if w.warn {
                self.log(
                    paths::EVENTS_WATCHDOG,
                    &rerun::TextLog::new(w.text(rep.step, sim.state().position()))
                        .with_level(rerun::TextLogLevel::WARN),
                );
            }
        }
        self.log_inequality(sim, rep);
        let radius = self.style.local_radius;
        self.log_plan(
            paths::PLAN_LOCAL,
            rep.start.position(),
            &rep.plan.samples,
            color::LOCAL,
            radius,
            order::LOCAL,
        );
        self.log_geo_plan(
            paths::GEO_PLAN_LOCAL,
            rep.start.position(),
            &rep.plan.samples,
            color::LOCAL,
        );
        // The rejected trajectory is shown at the step that rejected it only.
        if self.rejected_shown && !self.rejected_this_step {
            self.log(paths::PLAN_REJECTED, &rerun::Clear::flat());
            if self.scenery.geo.is_some() {
                self.log(paths::GEO_PLAN_REJECTED, &rerun::Clear::flat());
            }
            self.rejected_shown = false;
        }
        self.rejected_this_step = false;
        if rep.check.margin.is_finite() {
            self.log(
                paths::MATCHING_MARGIN,
                &rerun::Scalars::single(rep.check.margin),
            );
            self.log(
                paths::MATCHING_SYMLOG_MARGIN,
                &rerun::Scalars::single(symlog(rep.check.margin)),
            );
            self.log(
                paths::MATCHING_ANGLE,
                &rerun::Scalars::single(rep.check.angle_deg),
            );
        }
        let t = &rep.times;
        for (path, val) in [
            (paths::TIMING_REPLAN, t.replan_ms),
            (paths::TIMING_SENSE, t.sense_ms),
            (paths::TIMING_FUSE, t.fuse_ms),
            (paths::TIMING_STEP, t.step_ms),
            (paths::COST_RUNNING, rep.plan.cost.running),
            (paths::COST_TERMINAL, rep.plan.cost.terminal),
            (paths::COST_TOTAL, rep.plan.cost.total()),
        ] {
            self.log(path, &rerun::Scalars::single(val));
        }
        self.log(
            paths::PLAN_EVALS,
            &rerun::Scalars::single(rep.plan.evals as f64),
        );
        if let Some(th) = &rep.theorem {
            self.log(paths::THEOREM_EXCESS, &rerun::Scalars::single(th.excess));
            self.log(
                paths::THEOREM_BOUND,
                &rerun::Scalars::single(th.j_prev - th.running_applied),
            );
            if let Some(cause) = th.rise {
                let text = format!(
                    "J* rose by {:.3} above J*_prev - int q = {:.3} - {:.3} (J(warm start) = {:.3}, J* = {:.3}) step={}: {}",
                    th.excess,
                    th.j_prev,
                    th.running_applied,
                    th.j_warm,
                    th.j_now,
                    rep.step,
                    cause.describe()
                );
                self.log(
                    paths::EVENTS_THEOREM,
                    &rerun::TextLog::new(text).with_level(rerun::TextLogLevel::WARN),
                );
            }
        }
        if let Some((every, last)) = self.step_flushes {
            if last.elapsed() >= every {
                if let Err(e) = self.rec.flush_async() {
                    self.error.get_or_insert(e.to_string());
                }
                self.step_flushes = Some((every, std::time::Instant::now()));
            }
        }
    }

    fn finish(&mut self, sim: &Simulation, summary: &Summary) {
        let json = serde_json::to_string_pretty(summary).expect("summaries serialize");
        self.log_static(paths::META_SUMMARY, &rerun::TextDocument::new(json));
        self.log_static(
            paths::META_TRACK,
            &rerun::TextDocument::new(sim.track_csv()),
        );
        let result = serde_json::to_value(summary.result).expect("outcomes serialize");
        let props = Properties::default()
            .text(paths::PROPERTY_RESULT, result.as_str().unwrap_or_default())
            .count(paths::PROPERTY_STEPS, summary.steps)
            .count(
                paths::PROPERTY_UPDATES,
                u64::from(summary.level_set_updates),
            )
            .count(
                paths::PROPERTY_FAILURES,
                u64::from(summary.matching_failures),
            )
            .count(paths::PROPERTY_COLLISIONS, u64::from(summary.collisions));
        self.send_properties(props);
        let text = format!(
            "END {:?}: {} steps, {:.0} s simulated, {} level-set updates, {} matching failures, {} collisions",
            summary.result,
            summary.steps,
            summary.sim_time_s,
            summary.level_set_updates,
            summary.matching_failures,
            summary.collisions
        );
        self.close(sim, &text);
    }
}

impl RerunObserver {
    /// Ends the recording at the simulation's current moment: the vehicle
    /// where it is, `note` in `events/run`, and a flush.
    pub fn close(&mut self, sim: &Simulation, note: &str) {
        self.set_time(sim.steps(), sim.time());
        self.log_vehicle(sim);
        self.close_at(sim, sim.steps(), sim.time(), note);
    }

    /// A panic ended the run at its current step: `message` (with where)
    /// as an ERROR line in `events/run`; [`Observer::finish`] follows.
    pub fn crashed(&mut self, sim: &Simulation, message: &str) {
        self.set_time(sim.steps(), sim.time());
        self.log(
            paths::EVENTS_RUN,
            &rerun::TextLog::new(format!("CRASH at step {}: {message}", sim.steps()))
                .with_level(rerun::TextLogLevel::ERROR),
        );
    }

    /// Ends the recording at step `step`, time `t` (an earlier moment than
    /// the simulation's own, for figures): `note` in `events/run`, a flush.
    pub fn close_at(&mut self, sim: &Simulation, step: u64, t: f64, note: &str) {
        self.set_time(step, t);
        self.belief_if_changed(sim, true);
        self.log(
            paths::EVENTS_RUN,
            &rerun::TextLog::new(note).with_level(rerun::TextLogLevel::INFO),
        );
        let flushed = match self.flush_timeout {
            Some(t) => self.rec.flush_with_timeout(t),
            None => self.rec.flush_blocking(),
        };
        if let Err(e) = flushed {
            self.error.get_or_insert(e.to_string());
        }
    }
}

/// Recording properties being put together: named text and count fields
/// (Arrow `Utf8` and `UInt64`, so a catalog can filter on them).
#[derive(Default)]
struct Properties(rerun::AnyValues);

impl Properties {
    fn text(self, field: &'static str, value: &str) -> Self {
        use rerun::external::arrow::array::StringArray;
        let array = Arc::new(StringArray::from(vec![value.to_owned()]));
        Self(self.0.with_component_from_data(field, array))
    }

    fn count(self, field: &'static str, value: u64) -> Self {
        use rerun::external::arrow::array::UInt64Array;
        let array = Arc::new(UInt64Array::from(vec![value]));
        Self(self.0.with_component_from_data(field, array))
    }
}

/// The size of a mask picture: `rows × cols` cells of `cell` m.
#[derive(Clone, Copy)]
struct MaskPicture {
    rows: usize,
    cols: usize,
    cell: f64,
}

/// The window the unseen land is computed in, cells a side (its distances
/// need a few MB per window, not two bytes a cell of the whole map).
const UNSEEN_WINDOW: usize = 2048;

/// Appends the pixels of `t` to `raw`, row by row, `pixel(x, y)` each
/// (RGBA).
fn tile_pixels(
    t: &grids::Tile,
    pixel: &(dyn Fn(usize, usize) -> [u8; 4] + Sync),
    raw: &mut Vec<u8>,
) {
    for y in t.y0..t.y0 + t.h {
        for x in t.x0..t.x0 + t.w {
            raw.extend_from_slice(&pixel(x, y));
        }
    }
}

/// Pixel `(x, y)` (from the north-west corner) of the picture of a
/// `rows`-row mask: `rgba` where `land`, transparent elsewhere.
fn mask_pixel(
    land: &(dyn Fn(usize, usize) -> bool + Sync),
    rows: usize,
    rgba: [u8; 4],
    x: usize,
    y: usize,
) -> [u8; 4] {
    if land(rows - 1 - y, x) {
        rgba
    } else {
        [0, 0, 0, 0]
    }
}

/// Land cells in `rgba`, the rest transparent; north-up picture (the whole
/// picture at once, as the masks were logged before [`mask_pixel`]).
#[cfg(test)]
fn mask_picture(land: &Grid<bool>, rgba: [u8; 4]) -> RgbaImage {
    let rows = land.rows();
    let is_land = |r: usize, c: usize| *land.get(r, c);
    RgbaImage::from_fn(land.cols() as u32, rows as u32, |x, y| {
        Rgba(mask_pixel(&is_land, rows, rgba, x as usize, y as usize))
    })
}

/// Q at or above this is water cut off from the goal.
const Q_CUT_OFF: f64 = 1e5;

/// The largest cost-to-go over water that a route reaches without crossing
/// land (pockets behind new shore are left out), at least 1.
fn water_qmax(q: &Grid<f64>, water: &(dyn Fn(usize, usize) -> bool + Sync)) -> f64 {
    use rayon::prelude::*;
    // The maximum of the same values in any order: the same bits.
    (0..q.len())
        .into_par_iter()
        .filter(|&k| {
            let (r, c) = q.rc(k);
            water(r, c) && q.data()[k] < Q_CUT_OFF
        })
        .map(|k| q.data()[k])
        .reduce(|| 1.0f64, f64::max)
}

/// Q shaded as in the paper (lighter = smaller cost-to-go, up to `qmax`),
/// iso-lines every 100 m; land is left transparent so the imagery shows;
/// north-up picture (whole, as it was logged before [`level_set_pixel`]).
#[cfg(test)]
fn level_set_picture(
    q: &Grid<f64>,
    water: &(dyn Fn(usize, usize) -> bool + Sync),
    qmax: f64,
) -> RgbaImage {
    RgbaImage::from_fn(q.cols() as u32, q.rows() as u32, |x, y| {
        Rgba(level_set_pixel(q, water, qmax, x as usize, y as usize))
    })
}

/// Pixel `(x, y)` (from the north-west corner) of Q's picture: shaded as
/// in the paper (lighter = smaller cost-to-go, up to `qmax`), iso-lines
/// every 100 m; land is left transparent so the imagery shows.
fn level_set_pixel(
    q: &Grid<f64>,
    water: &(dyn Fn(usize, usize) -> bool + Sync),
    qmax: f64,
    x: usize,
    y: usize,
) -> [u8; 4] {
    let (r, c) = (q.rows() - 1 - y, x);
    let val = *q.get(r, c);
    if !water(r, c) {
        return [0, 0, 0, 0];
    }
    if val >= Q_CUT_OFF {
        return [150, 60, 60, 200]; // water cut off from the goal
    }
    let t = (val / qmax).clamp(0.0, 1.0);
    let light = [255.0, 252.0, 235.0];
    let dark = [45.0, 55.0, 100.0];
    let mut c = [0u8, 0, 0, 255];
    for k in 0..3 {
        c[k] = (light[k] + (dark[k] - light[k]) * t) as u8;
    }
    if (val / 100.0).fract() < 0.015 {
        for ch in c.iter_mut().take(3) {
            *ch = (*ch as f64 * 0.75) as u8;
        }
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The tiles (and overview) streamed from [`mask_pixel`] and
    /// [`level_set_pixel`] are the very PNGs (and pixels) the whole-map
    /// pictures gave, cut by [`pictures::Picture::log`].
    #[test]
    fn pictures_streamed_by_tile_equal_the_whole_map_pictures() {
        let (rows, cols) = (700usize, 4200usize);
        let land = Grid::from_vec(
            rows,
            cols,
            0.5,
            (0..rows * cols)
                .map(|k| (k / cols + 3 * (k % cols)) % 31 < 9 || k % 101 == 0)
                .collect(),
        )
        .unwrap();
        let q = land.map(|&l| if l { 2e5 } else { 0.0 });
        let q = Grid::from_vec(
            rows,
            cols,
            0.5,
            q.data()
                .iter()
                .enumerate()
                .map(|(k, &v)| v + (k % cols) as f64 * 0.37 + (k / cols) as f64 * 1.1)
                .collect(),
        )
        .unwrap();
        let water = |r: usize, c: usize| !*land.get(r, c) || (r + c).is_multiple_of(17);
        let qmax = water_qmax(&q, &water);
        let rec = rerun::RecordingStreamBuilder::new("test")
            .memory()
            .unwrap()
            .0;
        let rgba = [70, 50, 30, 150];
        let is_land = |r: usize, c: usize| *land.get(r, c);
        type Pixel<'a> = Box<dyn Fn(usize, usize) -> [u8; 4] + Sync + 'a>;
        let masks: [(RgbaImage, Pixel<'_>); 2] = [
            (
                mask_picture(&land, rgba),
                Box::new(|x, y| mask_pixel(&is_land, rows, rgba, x, y)),
            ),
            (
                level_set_picture(&q, &water, qmax),
                Box::new(|x, y| level_set_pixel(&q, &water, qmax, x, y)),
            ),
        ];
        for (whole, pixel) in masks {
            let mut a = pictures::Picture::new("a", cols, rows, 0.5, 0.0);
            a.log(&rec, whole.as_raw(), image::ExtendedColorType::Rgba8, true)
                .unwrap();
            let mut b = pictures::Picture::new("b", cols, rows, 0.5, 0.0);
            let tile = |t: &grids::Tile, raw: &mut Vec<u8>| tile_pixels(t, &pixel, raw);
            b.log_tiles(&rec, tile, &pixel, None, true, true).unwrap();
            assert!(a.tiles().len() > 1);
            assert_eq!(a.last_logged(), b.last_logged());
            let o = a.overview().unwrap();
            let small = o.downsample(whole.as_raw(), cols, rows, 4);
            let mut blocks = vec![0u8; small.len()];
            for (k, out) in blocks.chunks_exact_mut(4).enumerate() {
                o.block(k % o.width, k / o.width, cols, rows, 4, &pixel, out);
            }
            assert_eq!(small, blocks);
        }
    }
}
