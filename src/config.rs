//! Scenarios: every parameter of a run, their defaults, validation, and the
//! built-in scenarios with their embedded pictures.
//!
//! A scenario is TOML. The built-in `riverine` scenario is
//! `assets/riverine/scenario.toml`; its pictures are embedded in the binary so
//! `rhplan run` works from any directory.

use anyhow::{bail, Context};
use image::RgbImage;

use std::path::Path;

use crate::generate::GeneratedRiver;
use crate::grid::{Grid, Pos};
use crate::input::{nums, Num};
use crate::map::belief::{FusionParams, Mass};
use crate::map::{Classifier, CostParams};
use crate::planner::hooke_jeeves::HookeJeeves;
use crate::sensor::LaserScanner;
use crate::vehicle::VehicleParams;

pub use crate::sim::policy::{LevelSetUpdate, Policy, Replanning};
pub use crate::sim::Horizon;

/// The built-in scenarios: (name, TOML, imagery PNG, truth PNG).
const BUILTIN: &[(&str, &str, &[u8], &[u8])] = &[
    (
        "riverine",
        include_str!("../assets/riverine/scenario.toml"),
        include_bytes!("../assets/riverine/imagery.png"),
        include_bytes!("../assets/riverine/truth.png"),
    ),
    (
        "braided",
        include_str!("../assets/braided/scenario.toml"),
        include_bytes!("../assets/braided/imagery.png"),
        include_bytes!("../assets/braided/truth.png"),
    ),
    (
        "narrow",
        include_str!("../assets/narrow/scenario.toml"),
        include_bytes!("../assets/narrow/imagery.png"),
        include_bytes!("../assets/narrow/truth.png"),
    ),
];

/// The built-in scenarios whose pictures are drawn when the scenario is
/// loaded, too large to commit: (name, TOML). Their sources are
/// `generated:NAME/imagery.png` and `generated:NAME/truth.png`, drawn at
/// the scenario's `map.cell_size` ([`crate::generate::long_river`]).
const GENERATED_BUILTIN: &[(&str, &str)] = &[(
    "long-river",
    include_str!("../assets/long-river/scenario.toml"),
)];

/// The seed of a generated river's name, `random-SEED`.
pub fn random_river_seed(name: &str) -> Option<u64> {
    name.strip_prefix("random-")?.parse().ok()
}

/// Names of the built-in scenarios.
pub fn builtin_names() -> Vec<&'static str> {
    BUILTIN
        .iter()
        .map(|b| b.0)
        .chain(GENERATED_BUILTIN.iter().map(|b| b.0))
        .collect()
}

/// The TOML of the built-in scenario `name`.
fn builtin_toml(name: &str) -> Option<&'static str> {
    BUILTIN
        .iter()
        .map(|b| (b.0, b.1))
        .chain(GENERATED_BUILTIN.iter().copied())
        .find(|b| b.0 == name)
        .map(|b| b.1)
}

/// Draws the generated pictures `generated:NAME/…` at `cell` meters a
/// pixel: the built-in `long-river` (at any cell size whose picture can be
/// drawn within the memory limit, [`check_picture_pixels`]) or the random
/// river `random-SEED` (its own cell size).
fn draw_generated(name: &str, cell: f64) -> anyhow::Result<(RgbImage, image::GrayImage)> {
    if name == "long-river" {
        let (rows, cols) = crate::generate::long::dimensions(cell);
        let (w, h) = (u32::try_from(cols), u32::try_from(rows));
        let (Ok(w), Ok(h)) = (w, h) else {
            bail!(
                "generated:long-river at map.cell_size = {} is {cols}×{rows} pixels, too large a picture",
                Num(cell)
            );
        };
        check_picture_pixels(
            &format!("generated:long-river at map.cell_size = {}", Num(cell)),
            w,
            h,
        )?;
        let river = crate::generate::long_river(cell);
        return Ok((river.imagery, river.truth));
    }
    let seed = random_river_seed(name).with_context(|| {
        format!(
            "no generated pictures {name:?}: expected generated:random-SEED/imagery.png or generated:long-river/imagery.png"
        )
    })?;
    let river = crate::generate::random_river(&crate::generate::RiverSpec::random(seed));
    Ok((river.imagery, river.truth))
}

/// A complete, validated scenario.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Scenario name (recordings are named after it).
    pub name: String,
    /// One line on what the scenario shows.
    #[serde(default)]
    pub description: String,
    /// Seed of the optimizer's random restarts.
    #[serde(default)]
    pub seed: u64,
    /// Map sources.
    pub map: MapSpec,
    /// Start, goal and ending conditions.
    pub mission: Mission,
    /// The USV model (paper, eq. 7–8, 1.5 m/s).
    #[serde(default)]
    pub vehicle: VehicleParams,
    /// Horizons.
    #[serde(default)]
    pub horizon: Horizon,
    /// Running cost and level-set risk.
    #[serde(default)]
    pub cost: CostSpec,
    /// The local trajectory optimizer.
    #[serde(default)]
    pub optimizer: OptimizerSpec,
    /// The laser line scanner.
    #[serde(default)]
    pub sensor: SensorSpec,
    /// Dempster–Shafer masses.
    #[serde(default)]
    pub fusion: FusionSpec,
    /// When the level set is recomputed, and how.
    #[serde(default)]
    pub replanning: Replanning,
    /// Directory that relative picture paths are resolved against (the
    /// scenario file's directory; none for built-ins and strings).
    #[serde(skip)]
    pub base_dir: Option<std::path::PathBuf>,
}

/// Where the maps come from.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapSpec {
    /// The satellite-like picture (north up, PNG or JPEG) the prior is
    /// classified from: a file path (relative to the scenario file) or
    /// `builtin:NAME/imagery.png`.
    pub imagery: String,
    /// The ground-truth land mask (north up, PNG or JPEG, luma ≥ 128 = land)
    /// the sensor sees, or `"prior"`: the world is as the prior map says.
    #[serde(default = "default_truth")]
    pub truth: String,
    /// Meters per pixel (= grid cell size).
    pub cell_size: f64,
    /// The water classifier.
    #[serde(default)]
    pub classifier: Classifier,
}

/// True when `path` is a regular file that starts like a Rerun recording
/// (`RRF`); only regular files are opened (a FIFO would block).
pub fn is_recording_file(path: &std::path::Path) -> bool {
    let magic = || -> Option<[u8; 3]> {
        let mut m = [0u8; 3];
        std::io::Read::read_exact(&mut std::fs::File::open(path).ok()?, &mut m).ok()?;
        Some(m)
    };
    path.is_file() && magic().is_some_and(|m| &m == b"RRF")
}

/// A `[a, b]` pair, exactly two numbers: a third is an error, not dropped.
fn exact_pair<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[f64; 2], D::Error> {
    let v: Vec<f64> = serde::Deserialize::deserialize(d)?;
    <[f64; 2]>::try_from(v.as_slice()).map_err(|_| {
        serde::de::Error::custom(format!("expected exactly 2 numbers, found {}", v.len()))
    })
}

/// `Some` pair, exactly two numbers.
fn exact_pair_opt<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<[f64; 2]>, D::Error> {
    exact_pair(d).map(Some)
}

/// Start, goal and how a run ends.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "MissionToml", into = "MissionToml")]
pub struct Mission {
    /// Start (north, east), meters (from `start_latlon` when given so).
    pub start: [f64; 2],
    /// Initial heading ψ, degrees from north toward east.
    pub start_heading_deg: f64,
    /// Goal ξ (north, east), meters (from `goal_latlon` when given so).
    pub goal: [f64; 2],
    /// The goal counts as reached within this distance, meters.
    pub goal_radius: f64,
    /// The run stops with `timeout` after this much simulated time, seconds.
    pub max_sim_time: f64,
    /// The start as `[latitude, longitude]`, degrees, as the scenario gave
    /// it; `start` is then its position on the georeferenced map (resolved
    /// when the scenario is read, and what the scenario is written with).
    pub start_latlon: Option<[f64; 2]>,
    /// The goal as `[latitude, longitude]`, degrees, as given.
    pub goal_latlon: Option<[f64; 2]>,
}

/// [`Mission`] as a scenario file spells it: the start and the goal each
/// in meters or as latitude/longitude, not both.
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct MissionToml {
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "exact_pair_opt"
    )]
    start: Option<[f64; 2]>,
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "exact_pair_opt"
    )]
    start_latlon: Option<[f64; 2]>,
    start_heading_deg: f64,
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "exact_pair_opt"
    )]
    goal: Option<[f64; 2]>,
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "exact_pair_opt"
    )]
    goal_latlon: Option<[f64; 2]>,
    #[serde(default = "default_goal_radius")]
    goal_radius: f64,
    #[serde(default = "default_max_sim_time")]
    max_sim_time: f64,
}

impl TryFrom<MissionToml> for Mission {
    type Error = String;
    fn try_from(m: MissionToml) -> Result<Self, String> {
        let pick = |what: &str, meters: Option<[f64; 2]>, latlon: Option<[f64; 2]>| {
            match (meters, latlon) {
            (Some(_), Some(_)) => Err(format!(
                "mission.{what} and mission.{what}_latlon are both given: give one (meters [north, east] or [latitude, longitude])"
            )),
            (None, None) => Err(format!("missing field `{what}` (or `{what}_latlon`)")),
            (Some(p), None) => Ok(p),
            // Resolved against the map's georeference: Scenario::resolve_latlon.
            (None, Some(_)) => Ok([f64::NAN, f64::NAN]),
        }
        };
        Ok(Mission {
            start: pick("start", m.start, m.start_latlon)?,
            goal: pick("goal", m.goal, m.goal_latlon)?,
            start_heading_deg: m.start_heading_deg,
            goal_radius: m.goal_radius,
            max_sim_time: m.max_sim_time,
            start_latlon: m.start_latlon,
            goal_latlon: m.goal_latlon,
        })
    }
}

impl From<Mission> for MissionToml {
    /// Meters, resolved: a recording's scenario replays without the
    /// GeoTIFF (its maps come from the recording).
    fn from(m: Mission) -> Self {
        let resolved = |p: [f64; 2], ll: Option<[f64; 2]>| match ll {
            Some(ll) if p.iter().any(|x| x.is_nan()) => (None, Some(ll)),
            _ => (Some(p), None),
        };
        let (start, start_latlon) = resolved(m.start, m.start_latlon);
        let (goal, goal_latlon) = resolved(m.goal, m.goal_latlon);
        MissionToml {
            start,
            start_latlon,
            start_heading_deg: m.start_heading_deg,
            goal,
            goal_latlon,
            goal_radius: m.goal_radius,
            max_sim_time: m.max_sim_time,
        }
    }
}

fn default_truth() -> String {
    "prior".to_owned()
}

fn default_goal_radius() -> f64 {
    10.0
}
fn default_max_sim_time() -> f64 {
    3000.0
}

/// Alias kept for scenario files: the cost section is [`CostParams`].
pub type CostSpec = CostParams;

/// The Hooke–Jeeves optimizer and its restarts.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OptimizerSpec {
    /// Initial pattern step, in units of u.
    pub initial_step: f64,
    /// Step reduction factor.
    pub shrink: f64,
    /// Stop when the step falls below this.
    pub min_step: f64,
    /// Evaluation budget per start.
    pub max_evals: usize,
    /// Starts solved in parallel: the warm start, straight, hard left/right
    /// turns, then seeded random sequences.
    pub starts: usize,
}

impl Default for OptimizerSpec {
    fn default() -> Self {
        let hj = HookeJeeves::default();
        Self {
            initial_step: hj.initial_step,
            shrink: hj.shrink,
            min_step: hj.min_step,
            max_evals: hj.max_evals,
            starts: 6,
        }
    }
}

impl OptimizerSpec {
    /// As the optimizer struct.
    pub fn hooke_jeeves(&self) -> HookeJeeves {
        HookeJeeves {
            initial_step: self.initial_step,
            shrink: self.shrink,
            min_step: self.min_step,
            max_evals: self.max_evals,
        }
    }
}

/// The laser line scanner.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorSpec {
    /// Maximum range, meters.
    pub range: f64,
    /// Field of view, degrees, centered on the heading.
    pub fov_deg: f64,
    /// Number of beams.
    pub beams: usize,
}

impl Default for SensorSpec {
    fn default() -> Self {
        let s = LaserScanner::default();
        Self {
            range: s.range,
            fov_deg: s.fov.to_degrees(),
            beams: s.beams,
        }
    }
}

impl SensorSpec {
    /// As the scanner struct.
    pub fn scanner(&self) -> LaserScanner {
        LaserScanner {
            range: self.range,
            fov: self.fov_deg.to_radians(),
            beams: self.beams,
        }
    }
}

/// Dempster–Shafer masses as `[m(land), m(water)]`; the rest is m(unknown).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FusionSpec {
    /// Prior mass of a cell the imagery calls land.
    #[serde(deserialize_with = "exact_pair")]
    pub prior_land: [f64; 2],
    /// Prior mass of a cell the imagery calls water.
    #[serde(deserialize_with = "exact_pair")]
    pub prior_water: [f64; 2],
    /// Evidence of a laser return in a cell.
    #[serde(deserialize_with = "exact_pair")]
    pub hit: [f64; 2],
    /// Evidence of a beam passing through a cell.
    #[serde(deserialize_with = "exact_pair")]
    pub free: [f64; 2],
}

impl Default for FusionSpec {
    fn default() -> Self {
        let f = FusionParams::default();
        // Masses are f32; round to 4 decimals so the TOML reads as written.
        let r = |x: f32| (x as f64 * 1e4).round() / 1e4;
        let pair = |m: Mass| [r(m.land), r(m.water)];
        Self {
            prior_land: pair(f.prior_land),
            prior_water: pair(f.prior_water),
            hit: pair(f.hit),
            free: pair(f.free),
        }
    }
}

impl FusionSpec {
    /// As validated masses.
    pub fn params(&self) -> anyhow::Result<FusionParams> {
        let m = |name: &str, v: [f64; 2]| {
            Mass::new(v[0] as f32, v[1] as f32).with_context(|| {
                format!(
                    "fusion.{name} = {}: masses must be in [0, 1] and sum to at most 1",
                    nums(&v)
                )
            })
        };
        Ok(FusionParams {
            prior_land: m("prior_land", self.prior_land)?,
            prior_water: m("prior_water", self.prior_water)?,
            hit: m("hit", self.hit)?,
            free: m("free", self.free)?,
        })
    }
}

/// The maps a scenario loads.
#[derive(Clone)]
pub struct Assets {
    /// The satellite-like picture, north up.
    pub imagery: RgbImage,
    /// The prior map classified from the picture (true = land).
    pub prior: Grid<bool>,
    /// The ground truth (true = land).
    pub truth: Grid<bool>,
    /// Where the map is on the Earth (a GeoTIFF's georeference).
    pub geo: Option<crate::geo::GeoRef>,
}

impl Assets {
    /// The prior (classified from the picture with `classifier`) and the truth.
    pub fn of_river(river: &GeneratedRiver, classifier: &Classifier) -> Assets {
        Assets {
            imagery: river.imagery.clone(),
            prior: crate::map::classify(&river.imagery, river.cell_size, classifier),
            truth: crate::map::mask_from_image(&river.truth, river.cell_size),
            geo: None,
        }
    }

    /// The prior and the truth, without the imagery.
    pub fn into_maps(self) -> crate::sim::Maps {
        crate::sim::Maps {
            prior: self.prior,
            truth: self.truth,
        }
    }

    /// The same maps on a grid of cell size `cell` (nearest-neighbour
    /// resampling; the picture keeps its pixels). Used to measure how the
    /// cost grows with the number of cells for the same river.
    pub fn resampled(&self, cell: f64) -> Assets {
        let resample = |g: &Grid<bool>| {
            let ext = g.extent();
            let (rows, cols) = (
                (ext.x / cell).round() as usize,
                (ext.y / cell).round() as usize,
            );
            let mut out = Grid::new(rows, cols, cell, false);
            for r in 0..rows {
                for c in 0..cols {
                    let p = out.center(r, c);
                    let (sr, sc) = g.cell_of(p).unwrap_or((g.rows() - 1, g.cols() - 1));
                    out.set(r, c, *g.get(sr, sc));
                }
            }
            out
        };
        Assets {
            imagery: self.imagery.clone(),
            prior: resample(&self.prior),
            truth: resample(&self.truth),
            geo: None,
        }
    }
}

impl Scenario {
    /// A built-in scenario by name.
    pub fn builtin(name: &str) -> anyhow::Result<Self> {
        let Some(toml) = builtin_toml(name) else {
            bail!(
                "unknown scenario {name:?}; built-in scenarios: {}",
                builtin_names().join(", ")
            );
        };
        Self::from_toml(toml).with_context(|| format!("built-in scenario {name}"))
    }

    /// The scenario `spec` names — a built-in name or a path to a TOML file
    /// (its relative picture paths are then relative to the file) — with
    /// `key=value` overrides applied in order, validated.
    ///
    /// ```
    /// use rhplan::config::Scenario;
    /// let s = Scenario::resolve("riverine", &["horizon.t=48".into(), "seed=7".into()]).unwrap();
    /// assert_eq!((s.horizon.t, s.seed), (48.0, 7));
    /// let e = Scenario::resolve("riverine", &["horizon.tt=48".into()]).unwrap_err();
    /// assert!(e.to_string().contains("--set horizon.tt=48"), "{e}");
    /// ```
    pub fn resolve(spec: &str, sets: &[String]) -> anyhow::Result<Self> {
        let mut s = if builtin_toml(spec).is_some() {
            Self::builtin(spec)?
        } else if let Some(seed) = random_river_seed(spec) {
            Self::random_river(seed)?
        } else {
            let path = std::path::Path::new(spec);
            let is_path = spec.ends_with(".toml") || spec.contains(std::path::MAIN_SEPARATOR);
            if !is_path && !path.is_file() {
                bail!(
                    "unknown scenario {spec:?}: not a built-in ({}) nor a .toml file",
                    builtin_names().join(", ")
                );
            }
            Self::from_file(path)?
        };
        for set in sets {
            s = s.with_set(set)?;
        }
        Ok(s)
    }

    /// The generated river `random-SEED` ([`crate::generate::random_river`]):
    /// its pictures are `generated:random-SEED/…` sources, drawn again
    /// whenever the scenario is loaded.
    pub fn random_river(seed: u64) -> anyhow::Result<Self> {
        let river = crate::generate::random_river(&crate::generate::RiverSpec::random(seed));
        let (mut s, _) = Scenario::of_river(&river)?;
        s.seed = seed;
        s.validate()?;
        Ok(s)
    }

    /// Reads, parses and validates a scenario file.
    pub fn from_file(path: &std::path::Path) -> anyhow::Result<Self> {
        let shown = path.display();
        if path.is_dir() {
            bail!("scenario {shown}: is a directory, not a TOML file");
        }
        if is_recording_file(path) {
            bail!(
                "scenario {shown}: is a Rerun recording, not a TOML file; `run`, `compare` and \
                 `figures` take a recording as --scenario, `rhplan replay` re-runs or branches one, \
                 and `rhplan inspect` shows its scenario"
            );
        }
        let bytes = crate::input::read_regular(path, "scenario", MAX_SCENARIO_BYTES)?;
        let text = String::from_utf8(bytes)
            .map_err(|_| anyhow::anyhow!("scenario {shown}: not UTF-8 text"))?;
        if text.trim().is_empty() {
            bail!("scenario {shown}: the file is empty");
        }
        let mut s = Self::parse(&text).with_context(|| format!("scenario {shown}"))?;
        s.base_dir = Some(
            path.parent()
                .filter(|p| !p.as_os_str().is_empty())
                .unwrap_or(std::path::Path::new("."))
                .to_path_buf(),
        );
        s.resolve_latlon()
            .with_context(|| format!("scenario {shown}"))?;
        s.validate().with_context(|| format!("scenario {shown}"))?;
        Ok(s)
    }

    /// This scenario with one `key=value` override (`horizon.t=48`,
    /// `mission.start=[300, 40]`, `replanning.policy=never`): the value is
    /// read as TOML, or as a string when it is not valid TOML.
    pub fn with_set(&self, set: &str) -> anyhow::Result<Self> {
        let ctx = || format!("--set {set}");
        let Some((key, value)) = set.split_once('=') else {
            bail!("--set {set}: expected KEY=VALUE, e.g. horizon.t=48");
        };
        let key = key.trim();
        let parts: Vec<&str> = key.split('.').collect();
        if parts.iter().any(|p| p.is_empty()) {
            bail!("--set {set}: {key:?} is not a key like horizon.t");
        }
        let value = value.trim();
        let parsed = toml::from_str::<toml::Table>(&format!("v = {value}"))
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| toml::Value::String(value.to_owned()));
        let mut root = toml::Table::try_from(self).with_context(ctx)?;
        let mut table = &mut root;
        for part in &parts[..parts.len() - 1] {
            let entry = table
                .entry(part.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            table = match entry {
                toml::Value::Table(t) => t,
                _ => bail!("--set {set}: {part} is a value, not a section"),
            };
        }
        // The start (goal) in meters or as latitude/longitude: setting one
        // replaces the other.
        if parts[0] == "mission" && parts.len() == 2 {
            let other = match parts[1] {
                "start" => Some("start_latlon"),
                "start_latlon" => Some("start"),
                "goal" => Some("goal_latlon"),
                "goal_latlon" => Some("goal"),
                _ => None,
            };
            if let Some(o) = other {
                table.remove(o);
            }
        }
        table.insert(parts[parts.len() - 1].to_owned(), parsed);
        let text = toml::to_string(&root).with_context(ctx)?;
        let mut s = Self::parse_generated(&text).with_context(ctx)?;
        s.base_dir = self.base_dir.clone();
        s.resolve_latlon().with_context(ctx)?;
        s.validate().with_context(ctx)?;
        Ok(s)
    }

    /// Parses a scenario without validating it; errors quote the line.
    fn parse(text: &str) -> anyhow::Result<Self> {
        toml::from_str(text).map_err(|e| {
            let msg = e.message().trim_end().replace('\n', " ");
            match e.span() {
                Some(span) => {
                    let at = span.start.min(text.len());
                    let line = text[..at].matches('\n').count() + 1;
                    let shown = text.lines().nth(line - 1).unwrap_or("").trim();
                    anyhow::anyhow!("line {line} `{shown}`: {msg}")
                }
                None => anyhow::anyhow!("{msg}"),
            }
        })
    }

    /// Parses text this program wrote (no line numbers: they mean nothing
    /// to the user).
    fn parse_generated(text: &str) -> anyhow::Result<Self> {
        toml::from_str(text).map_err(|e| anyhow::anyhow!("{}", e.message().trim_end()))
    }

    /// Parses and validates a scenario.
    pub fn from_toml(text: &str) -> anyhow::Result<Self> {
        let mut s = Self::parse(text)?;
        s.resolve_latlon()?;
        s.validate()?;
        Ok(s)
    }

    /// The scenario as TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a scenario always serializes")
    }

    /// Checks every bound; the error names the offending key.
    pub fn validate(&self) -> anyhow::Result<()> {
        let pos = |name: &str, v: f64| -> anyhow::Result<()> {
            if !(v.is_finite() && v > 0.0) {
                bail!("{name} = {} must be a positive number", Num(v));
            }
            Ok(())
        };
        check_name(&self.name)?;
        pos("map.cell_size", self.map.cell_size)?;
        pos("mission.goal_radius", self.mission.goal_radius)?;
        pos("mission.max_sim_time", self.mission.max_sim_time)?;
        let v = &self.vehicle;
        for (n, x) in [
            ("vehicle.k_beta", v.k_beta),
            ("vehicle.k_r", v.k_r),
            ("vehicle.tau_beta", v.tau_beta),
            ("vehicle.tau_r", v.tau_r),
            ("vehicle.speed", v.speed),
            ("vehicle.u_max", v.u_max),
            ("horizon.t", self.horizon.t),
            ("horizon.delta", self.horizon.delta),
            ("horizon.t_max", self.horizon.t_max),
            ("sensor.range", self.sensor.range),
            ("sensor.fov_deg", self.sensor.fov_deg),
            ("optimizer.initial_step", self.optimizer.initial_step),
            ("optimizer.min_step", self.optimizer.min_step),
            ("cost.land", self.cost.land),
            ("cost.near_land", self.cost.near_land),
            ("cost.near_land_distance", self.cost.near_land_distance),
        ] {
            pos(n, x)?;
        }
        // Ranges past which a run is meaningless or its work explodes
        // (docs/scenario.md lists them with the keys).
        for (key, v, lo, hi) in [
            ("map.cell_size", self.map.cell_size, 0.05, 100.0),
            ("vehicle.speed", self.vehicle.speed, 0.01, 50.0),
            (
                "mission.start_heading_deg",
                self.mission.start_heading_deg,
                -360.0,
                360.0,
            ),
            ("cost.inflate", self.cost.inflate, 0.0, 50.0),
            (
                "cost.near_land_distance",
                self.cost.near_land_distance,
                0.0,
                200.0,
            ),
            ("sensor.range", self.sensor.range, 0.0, 2000.0),
            ("mission.max_sim_time", self.mission.max_sim_time, 0.0, 1e6),
        ] {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                bail!("{key} = {} is outside its range {lo}..={hi}", Num(v));
            }
        }
        if !(1..=64).contains(&self.optimizer.starts) {
            bail!(
                "optimizer.starts = {} is outside its range 1..=64",
                self.optimizer.starts
            );
        }
        if !(self.cost.risk_scale.is_finite() && self.cost.risk_scale >= 1.0) {
            bail!(
                "cost.risk_scale = {} must be ≥ 1 (below 1 the level set no longer dominates q near land, and (6) cannot hold there)",
                Num(self.cost.risk_scale)
            );
        }
        self.check_level_set_step_cost()?;
        if !(self.cost.inflate.is_finite() && self.cost.inflate >= 0.0) {
            bail!("cost.inflate = {} must be ≥ 0", Num(self.cost.inflate));
        }
        let h = &self.horizon;
        let segs = h.t / h.delta;
        if (segs - segs.round()).abs() > 1e-9 || segs < 1.0 {
            bail!(
                "horizon.t = {} must be a whole number (≥ 1) of horizon.delta = {}",
                Num(h.t),
                Num(h.delta)
            );
        }
        if h.t_max < h.t {
            bail!(
                "horizon.t_max = {} must be ≥ horizon.t = {}",
                Num(h.t_max),
                Num(h.t)
            );
        }
        if h.substeps == 0 || h.substeps > 1000 {
            bail!("horizon.substeps = {} must be in 1..=1000", h.substeps);
        }
        if h.t_max / h.delta > 1000.0 {
            bail!("horizon.t_max / horizon.delta must be at most 1000 segments");
        }
        if !(2..=100_000).contains(&self.sensor.beams) || self.sensor.fov_deg > 360.0 {
            bail!("sensor: need 2 ≤ beams ≤ 100000 and fov_deg ≤ 360");
        }
        if !self.mission.start_heading_deg.is_finite() {
            bail!(
                "mission.start_heading_deg = {} must be finite",
                Num(self.mission.start_heading_deg)
            );
        }
        let cl = &self.map.classifier;
        if !cl.threshold.is_finite() || cl.blur_radius > 64 {
            bail!("map.classifier: threshold must be finite and blur_radius at most 64");
        }
        let o = &self.optimizer;
        if !(o.shrink > 0.0 && o.shrink < 1.0) {
            bail!("optimizer.shrink = {} must be in (0, 1)", Num(o.shrink));
        }
        if o.starts == 0 || o.max_evals == 0 {
            bail!("optimizer.starts and optimizer.max_evals must be ≥ 1");
        }
        self.fusion.params()?;
        let r = &self.replanning;
        if !(r.stall_fraction.is_finite() && (0.0..=1.0).contains(&r.stall_fraction)) {
            bail!(
                "replanning.stall_fraction = {} must be in [0, 1]",
                Num(r.stall_fraction)
            );
        }
        if r.stall_steps > 1000 {
            bail!(
                "replanning.stall_steps = {} must be at most 1000",
                r.stall_steps
            );
        }
        for (n, p) in [
            ("mission.start", self.mission.start),
            ("mission.goal", self.mission.goal),
        ] {
            if !p.iter().all(|x| x.is_finite()) {
                if p.iter().all(|x| x.is_nan()) {
                    bail!("{n}_latlon needs a georeferenced map.imagery (a GeoTIFF)");
                }
                bail!("{n} = {} must be finite", nums(&p));
            }
        }
        Ok(())
    }

    /// Refuses costs the level set cannot price: its costliest slowness,
    /// F = 1 + κ·q/ν on land (and the inflation ring) or in the near-land
    /// band, times the cell size must stay within
    /// [`crate::levelset::STEP_COST_RANGE`], or Q overflows and reachable
    /// cells come out wrong or unreachable. The lower end needs no check:
    /// F ≥ 1 and `map.cell_size` ≥ 0.05. The running costs themselves are
    /// kept as f32 ([`crate::map::Layers`]), so each is at most
    /// `f32::MAX`, past which it would turn into +∞ (and the near-land
    /// band into an obstacle).
    fn check_level_set_step_cost(&self) -> anyhow::Result<()> {
        let c = &self.cost;
        for (key, q) in [("cost.land", c.land), ("cost.near_land", c.near_land)] {
            if q > f64::from(f32::MAX) {
                bail!(
                    "{key} = {} is above 3.4e38, the largest running cost (it is kept as a 32-bit float)",
                    Num(q)
                );
            }
        }
        let (key, q) = if c.land >= c.near_land {
            ("cost.land", c.land)
        } else {
            ("cost.near_land", c.near_land)
        };
        let f = 1.0 + c.risk_scale * q / self.vehicle.speed;
        let step = f * self.map.cell_size;
        let max = *crate::levelset::STEP_COST_RANGE.end();
        // Every term is positive and finite (validated above), so `step` is
        // a positive number or +∞ (κ·q overflowing), never NaN.
        if step > max {
            bail!(
                "{key} = {}, cost.risk_scale = {} and vehicle.speed = {} give the level set a slowness of 1 + risk_scale × q / speed = {} s/m; times map.cell_size = {} m, a step cost of {} per cell, above {}, where Q would overflow",
                Num(q),
                Num(c.risk_scale),
                Num(self.vehicle.speed),
                Num(f),
                Num(self.map.cell_size),
                Num(step),
                Num(max)
            );
        }
        Ok(())
    }

    /// Start position.
    pub fn start(&self) -> Pos {
        Pos::new(self.mission.start[0], self.mission.start[1])
    }

    /// Goal position.
    pub fn goal(&self) -> Pos {
        Pos::new(self.mission.goal[0], self.mission.goal[1])
    }

    /// The run's parameters in the core's types (the masses validated).
    pub fn setup(&self) -> anyhow::Result<crate::sim::Setup> {
        Ok(crate::sim::Setup {
            name: self.name.clone(),
            seed: self.seed,
            mission: crate::sim::Mission {
                start: self.start(),
                heading: self.mission.start_heading_deg.to_radians(),
                goal: self.goal(),
                goal_radius: self.mission.goal_radius,
                max_sim_time: self.mission.max_sim_time,
            },
            vehicle: self.vehicle,
            horizon: self.horizon,
            cost: self.cost,
            search: self.optimizer.hooke_jeeves(),
            starts: self.optimizer.starts,
            scanner: self.sensor.scanner(),
            fusion: self.fusion.params()?,
            replanning: self.replanning,
        })
    }

    /// A simulation of this scenario on its loaded maps (the imagery is
    /// left out: only a recording shows it).
    pub fn simulation(&self, assets: Assets) -> anyhow::Result<crate::sim::Simulation> {
        Ok(crate::sim::Simulation::new(
            self.setup()?,
            assets.into_maps(),
        ))
    }

    /// Loads the pictures (embedded `builtin:` ones or files), classifies the
    /// prior, and checks that start and goal lie on the maps.
    pub fn load_assets(&self) -> anyhow::Result<Assets> {
        // The georeference first: a wrong map.cell_size or a mismatched
        // truth is the reason, not where the positions fall.
        let geo = self.georef()?;
        // A generated river's two pictures come from one drawing of it.
        let generated = self.generated_pair()?;
        let h = self.map.cell_size;
        // The two pictures are read, decoded and made into masks side by
        // side (on two cores: the imagery's decode and classification, the
        // truth's decode and mask); an imagery error is still the one told
        // when both fail.
        let truth_is_prior = self.map.truth == "prior";
        let (imagery, truth_img): (anyhow::Result<RgbImage>, anyhow::Result<_>) = match generated {
            Some((imagery, truth)) => (Ok(imagery), Ok((!truth_is_prior).then_some(truth))),
            // `into_*`: a picture already in the wanted layout is moved, not copied.
            None => rayon::join(
                || {
                    Ok(self
                        .load_image("map.imagery", &self.map.imagery)?
                        .into_rgb8())
                },
                || -> anyhow::Result<_> {
                    if truth_is_prior {
                        return Ok(None);
                    }
                    Ok(Some(
                        self.load_image("map.truth", &self.map.truth)?.into_luma8(),
                    ))
                },
            ),
        };
        let imagery = imagery?;
        let truth_img = truth_img?;
        if let Some(truth_img) = &truth_img {
            if imagery.dimensions() != truth_img.dimensions() {
                bail!(
                    "map.imagery is {}×{} pixels but map.truth is {}×{}: they must match",
                    imagery.width(),
                    imagery.height(),
                    truth_img.width(),
                    truth_img.height()
                );
            }
        }
        let (prior, truth) = rayon::join(
            || crate::map::classify(&imagery, h, &self.map.classifier),
            || truth_img.map(|t| crate::map::mask_from_image(&t, h)),
        );
        let truth = truth.unwrap_or_else(|| prior.clone());
        if prior.data().iter().all(|&land| land) {
            bail!(
                "map.imagery = {:?}: the prior map has no water (no pixel's blurred blue minus green exceeds map.classifier.threshold = {}): is the picture in colour?",
                self.map.imagery,
                Num(self.map.classifier.threshold)
            );
        }
        let truth_name = if self.map.truth == "prior" {
            "map.truth (= the prior map)"
        } else {
            "map.truth"
        };
        for (n, p) in [
            ("mission.start", self.start()),
            ("mission.goal", self.goal()),
        ] {
            check_position(n, p, &truth, truth_name)?;
        }
        Ok(Assets {
            imagery,
            prior,
            truth,
            geo,
        })
    }
}

/// Checks that the position `p` given as `key` lies on water in `truth`
/// (named `truth_name`). The error says, on its one line, what most likely
/// went wrong: a mask that is mostly land (inverted: land is luma ≥ 128),
/// or positions given in pixels rather than meters (pixels ×
/// `cell_size` would put them on the map, on water).
fn check_position(key: &str, p: Pos, truth: &Grid<bool>, truth_name: &str) -> anyhow::Result<()> {
    let h = truth.cell();
    let ext = truth.extent();
    let at = nums(&[p.x, p.y]);
    // Read as pixel indices [row, column], p would be at p × h meters.
    let as_pixels = Pos::new(p.x * h, p.y * h);
    let pixel_cell = (h != 1.0).then(|| truth.cell_of(as_pixels)).flatten();
    let in_pixels = |on: &str| {
        format!(
            "; read as pixels it would be {} m, {on}: positions are meters [north, east], pixels × map.cell_size ({})",
            nums(&[as_pixels.x, as_pixels.y]),
            Num(h)
        )
    };
    let Some((r, c)) = truth.cell_of(p) else {
        let hint = match pixel_cell {
            Some((r, c)) if !*truth.get(r, c) => in_pixels("on water"),
            Some(_) => in_pixels("on the map"),
            None => String::new(),
        };
        bail!(
            "{key} = {at} lies outside the map (0..{} north, 0..{} east){hint}",
            Num(ext.x),
            Num(ext.y)
        );
    };
    if !*truth.get(r, c) {
        return Ok(());
    }
    let mut hint = String::new();
    if pixel_cell.is_some_and(|(r, c)| !*truth.get(r, c)) {
        hint += &in_pixels("on water");
    }
    let land = truth.data().iter().filter(|&&l| l).count();
    let percent = 100.0 * land as f64 / truth.data().len() as f64;
    if percent > 90.0 {
        let percent = percent.floor();
        hint += &if truth_name == "map.truth" {
            format!("; most of map.truth is land ({percent}%): is the mask inverted? land is luma >= 128")
        } else {
            format!(
                "; most of the prior map is land ({percent}%): it is water only where map.imagery is blue enough (map.classifier.threshold)"
            )
        };
    }
    bail!("{key} = {at} is on land in {truth_name}{hint}");
}

/// A scenario name becomes a file name (`recordings/<name>.rrd`,
/// `<name>-<policy>.rrd`): letters, digits, `.`, `_`, `+`, `-`, at most 64,
/// not starting with `.` or `-`, so it can never leave its directory.
fn check_name(name: &str) -> anyhow::Result<()> {
    let shown: String = name
        .chars()
        .take(40)
        .collect::<String>()
        .escape_debug()
        .to_string();
    if name.is_empty() {
        bail!("name is empty: recordings are named after it");
    }
    if name.chars().count() > 64 {
        bail!("name \"{shown}…\" is longer than 64 characters");
    }
    if let Some(c) = name
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '+' | '-')))
    {
        bail!(
            "name \"{shown}\": {:?} is not allowed (letters, digits, . _ + - only: recordings are named after it)",
            c
        );
    }
    if name.starts_with('.') || name.starts_with('-') {
        bail!("name \"{shown}\" must not start with '.' or '-'");
    }
    Ok(())
}

/// Every scenario key with what it means: the one place the parameters are
/// documented. `rhplan scenario show` prints them as comments and
/// `rhplan scenario doc` as the table in `docs/scenario.md`; a test checks
/// that this list and the [`Scenario`] struct have the same keys.
pub const FIELDS: &[(&str, &str)] = &[
    ("name", "scenario name; recordings are named after it (letters, digits, . _ + -; at most 64; not starting with . or -)"),
    ("description", "one line on what the scenario shows"),
    ("seed", "seed of the optimizer's random restarts (same scenario and seed, same track)"),
    ("map.imagery", "satellite-like picture, north up, PNG, JPEG or 8-bit (Geo)TIFF: a path relative to this file, or builtin:NAME/imagery.png; the prior map is classified from it. A GeoTIFF in EPSG:4326 or a WGS84 UTM zone (EPSG:326zz/327zz) georeferences the map"),
    ("map.truth", "ground-truth land mask the sensor sees (PNG, JPEG or TIFF, north up, luma >= 128 = land, same size as the imagery; a GeoTIFF must have the imagery's georeference), or \"prior\": the world is as the prior says"),
    ("map.cell_size", "meters per pixel = grid cell size, m (0.05 to 100); for a GeoTIFF, its pixel size (UTM: exactly; EPSG:4326: within 1% of the center pixel's mean side in meters)"),
    ("map.classifier.threshold", "water classifier: a pixel is water when its box-blurred blue minus green (0-255 scale) exceeds this"),
    ("map.classifier.blur_radius", "water classifier: box-blur radius in pixels applied to blue minus green before thresholding (0 = none)"),
    ("mission.start", "start position [north, east], m (row 0 / north 0 is the picture's bottom edge)"),
    ("mission.start_heading_deg", "initial heading psi, degrees clockwise from north (90 = east; -360 to 360)"),
    ("mission.goal", "goal xi [north, east], m"),
    ("mission.goal_radius", "the goal counts as reached within this distance, m"),
    ("mission.max_sim_time", "the run ends as `timeout` after this much simulated time, s (at most 1e6)"),
    ("vehicle.k_beta", "side-slip gain K_beta of eq. (7), rad per unit control"),
    ("vehicle.k_r", "yaw-rate gain K_r of eq. (7), rad/s per unit control"),
    ("vehicle.tau_beta", "side-slip time constant tau_beta of eq. (7), s"),
    ("vehicle.tau_r", "yaw-rate time constant tau_r of eq. (7), s"),
    ("vehicle.speed", "constant forward speed nu of eq. (8), m/s (0.01 to 50)"),
    ("vehicle.u_max", "control bound |u| <= u_max (an assumption: the paper gives none)"),
    ("horizon.t", "optimization horizon T, s; a whole number of segments delta"),
    ("horizon.delta", "implementation horizon delta = length of one control segment, s"),
    ("horizon.t_max", "T is lengthened by delta up to this when matching fails on a current level set, s"),
    ("horizon.substeps", "integration sub-steps per segment; cost and matching are sampled there"),
    ("cost.land", "running cost q on land (fused map), per second (at most 3.4e38; and the level set's step cost (1 + risk_scale * land / speed) * cell_size at most 1e150)"),
    ("cost.near_land", "running cost q within near_land_distance of land, per second (at most 3.4e38, and as cost.land for the step cost)"),
    ("cost.near_land_distance", "width of the near-land band, m (at most 200)"),
    ("cost.risk_scale", "kappa >= 1: the level set's slowness is 1 + kappa * q / speed, so along -grad Q the right-hand side of (6) is speed + kappa * q >= q + speed; kappa = 3 leaves (6) an angle slack of 70.5 degrees in the near-land band (kappa = 1: 3.1 degrees), and covers the grid cells at the band's edge, where |grad W| is only about half of the slowness (kappa >= 2.1 needed)"),
    ("cost.inflate", "water within this of land costs the level set the land price (closes gaps narrower than twice this in sensed shore), m (0 to 50)"),
    ("optimizer.initial_step", "Hooke-Jeeves initial pattern step, in units of u"),
    ("optimizer.shrink", "Hooke-Jeeves step reduction factor, in (0, 1)"),
    ("optimizer.min_step", "Hooke-Jeeves stops when the step falls below this"),
    ("optimizer.max_evals", "cost evaluations allowed per start"),
    ("optimizer.starts", "starts solved in parallel: warm start, straight, hard left, hard right, then seeded random (1 to 64)"),
    ("sensor.range", "laser line scanner range, m (at most 2000)"),
    ("sensor.fov_deg", "field of view centered on the heading, degrees"),
    ("sensor.beams", "number of beams across the field of view"),
    ("fusion.prior_land", "Dempster-Shafer prior mass [m(land), m(water)] of a cell the imagery calls land; the rest is m(unknown)"),
    ("fusion.prior_water", "prior mass [m(land), m(water)] of a cell the imagery calls water"),
    ("fusion.hit", "evidence [m(land), m(water)] of a laser return in a cell"),
    ("fusion.free", "evidence [m(land), m(water)] of a beam passing through a cell"),
    ("replanning.policy", "when Q is recomputed: matching (the paper: when the matching condition (6) fails on a stale Q), matching+stall (the paper's rule plus rhplan's no-progress rule, see stall_steps), every-step, periodic=SECONDS (at step boundaries), never"),
    ("replanning.stall_steps", "the no-progress rule of the matching+stall policy (rhplan's, not the paper's; 0 = off): a check that passes (6) also fails when Q at the end of the applied trajectories fell by less than stall_fraction * speed * delta per step over this many steps while cells within the sensor range of the vehicle changed since Q was computed (loitering in front of shore Q does not know)"),
    ("replanning.stall_fraction", "see stall_steps: the fraction of the free-water progress speed * delta per step below which the vehicle counts as stalled"),
    ("replanning.level_set_update", "how Q is recomputed: full (fast marching over the whole grid) or incremental (only the cells whose Q changes; same result)"),
];

/// The flattened keys (`section.key`) and values of a TOML table, in order.
pub fn flat_keys(prefix: &str, t: &toml::Table, out: &mut Vec<(String, toml::Value)>) {
    for (k, v) in t {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::Table(inner) => flat_keys(&key, inner, out),
            _ => out.push((key, v.clone())),
        }
    }
}

/// Keys a scenario may give that the built-in one does not.
pub const OPTIONAL_FIELDS: &[(&str, &str)] = &[
    ("mission.start_latlon", "the start as [latitude, longitude], degrees, on a georeferenced map (a GeoTIFF); instead of mission.start, not with it; off the map is an error"),
    ("mission.goal_latlon", "the goal as [latitude, longitude], degrees, on a georeferenced map; instead of mission.goal, not with it"),
];

/// What [`FIELDS`] (or [`OPTIONAL_FIELDS`]) says about `key`.
fn field_doc(key: &str) -> &'static str {
    FIELDS
        .iter()
        .chain(OPTIONAL_FIELDS)
        .find(|f| f.0 == key)
        .map_or("(undocumented)", |f| f.1)
}

impl Scenario {
    /// Every key and its value, flattened (`horizon.t`), in file order.
    pub fn flat_values(&self) -> Vec<(String, toml::Value)> {
        let table = toml::Table::try_from(self).expect("a scenario always serializes");
        let mut out = Vec::new();
        flat_keys("", &table, &mut out);
        out
    }

    /// The scenario as TOML with every key documented in a comment above
    /// it: `rhplan scenario show`. Parses back to the same scenario.
    pub fn annotated_toml(&self) -> String {
        let mut out = format!(
            "# rhplan scenario {:?} (rhplan {}). Every key is shown; a missing key\n\
             # takes its default (docs/scenario.md). Run it: rhplan run --scenario FILE.toml\n",
            self.name,
            env!("CARGO_PKG_VERSION")
        );
        let mut section = String::new();
        for (key, value) in self.flat_values() {
            let (sec, leaf) = key.rsplit_once('.').unwrap_or(("", &key));
            if sec != section {
                out.push_str(&format!("\n[{sec}]\n"));
                section = sec.to_owned();
            }
            out.push_str(&format!("# {}\n{leaf} = {value}\n", field_doc(&key)));
        }
        out
    }

    /// The reference table of every key with its default (the built-in
    /// riverine scenario's value where the key has no default).
    pub fn reference_markdown() -> String {
        let s = Scenario::builtin("riverine").expect("the built-in scenario is valid");
        let mut out = String::from(
            "# Scenario reference\n\n\
             Generated by `rhplan scenario doc` from `src/config.rs` (a test keeps it current).\n\
             A scenario is a TOML file; start from `rhplan scenario show riverine > my.toml`,\n\
             run it with `rhplan run --scenario my.toml`, and override any key with\n\
             `--set key=value` (for example `--set horizon.t=48 --set replanning.policy=never`).\n\
             Sections other than `[map]` and `[mission]` may be left out: their keys take the\n\
             defaults below. Values in the riverine column are the built-in scenario's.\n\n\
             | key | riverine | meaning |\n|---|---|---|\n",
        );
        for (key, value) in s.flat_values() {
            out.push_str(&format!(
                "| `{key}` | `{}` | {} |\n",
                value.to_string().replace('|', "\\|"),
                field_doc(&key)
            ));
        }
        out.push_str(
            "\nKeys the riverine scenario does not set:\n\n| key | meaning |\n|---|---|\n",
        );
        for (key, doc) in OPTIONAL_FIELDS {
            out.push_str(&format!("| `{key}` | {doc} |\n"));
        }
        out
    }
}

/// Generated rivers ([`crate::generate`]) as scenarios.
impl Scenario {
    /// The built-in `riverine` scenario with `river`'s map and mission
    /// (name `random-<seed>`; the map paths are labels, not files), its
    /// simulated-time limit 2.5 × the centerline time plus 10 minutes, and
    /// the assets.
    pub fn of_river(river: &GeneratedRiver) -> anyhow::Result<(Scenario, Assets)> {
        let mut s = Scenario::builtin("riverine")?;
        let seed = river.spec.seed;
        s.name = format!("random-{seed}");
        s.seed = seed;
        s.description = format!("Random river {seed} (rhplan::generate::random_river)");
        s.map.imagery = format!("generated:random-{seed}/imagery.png");
        s.map.truth = format!("generated:random-{seed}/truth.png");
        s.map.cell_size = river.cell_size;
        s.mission.start = river.start;
        s.mission.start_heading_deg = river.start_heading_deg;
        s.mission.goal = river.goal;
        s.mission.max_sim_time = (2.5 * river.channel_length / s.vehicle.speed + 600.0).round();
        let assets = Assets::of_river(river, &s.map.classifier);
        Ok((s, assets))
    }

    /// Writes `imagery.png`, `truth.png` and `scenario.toml` into `dir`; the
    /// scenario (returned, as [`Scenario::from_file`] reads it back) names
    /// the two pictures relative to the TOML file, so the directory can be
    /// moved and `--scenario DIR/scenario.toml` runs from anywhere, with
    /// the same track as `--scenario random-SEED`.
    pub fn write_river(river: &GeneratedRiver, dir: &Path) -> anyhow::Result<Scenario> {
        let (s, _) = Scenario::of_river(river)?;
        s.write_with_pictures(&river.imagery, &river.truth, dir)
    }

    /// Writes `imagery.png`, `truth.png` and a `scenario.toml` of this
    /// scenario reading them into `dir`; returns the written scenario.
    fn write_with_pictures(
        &self,
        imagery: &RgbImage,
        truth: &image::GrayImage,
        dir: &Path,
    ) -> anyhow::Result<Scenario> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        for (file, res) in [
            ("imagery.png", imagery.save(dir.join("imagery.png"))),
            ("truth.png", truth.save(dir.join("truth.png"))),
        ] {
            res.with_context(|| format!("writing {}", dir.join(file).display()))?;
        }
        let mut s = self.clone();
        s.map.imagery = "imagery.png".into();
        s.map.truth = "truth.png".into();
        let toml = dir.join("scenario.toml");
        std::fs::write(&toml, s.to_toml())
            .with_context(|| format!("writing {}", toml.display()))?;
        s.base_dir = Some(dir.to_path_buf());
        Ok(s)
    }
}

impl Scenario {
    /// Writes a scenario whose pictures are generated (`long-river`,
    /// `random-SEED`) as a directory of its own: `imagery.png` and
    /// `truth.png` drawn at its cell size, and `scenario.toml` reading
    /// them. Returns the written scenario. An error for a scenario whose
    /// pictures are not both generated.
    pub fn write_generated(&self, dir: &Path) -> anyhow::Result<Scenario> {
        let Some((imagery, truth)) = self.generated_pair()? else {
            bail!(
                "{}: its pictures are not generated (map.imagery = {:?})",
                self.name,
                self.map.imagery
            );
        };
        self.write_with_pictures(&imagery, &truth, dir)
    }
}

impl Scenario {
    /// Both pictures of a generated river (`random-SEED`, `long-river`),
    /// drawn once, when `map.imagery` and `map.truth` are its `generated:`
    /// sources.
    fn generated_pair(&self) -> anyhow::Result<Option<(RgbImage, image::GrayImage)>> {
        let Some(name) = self
            .map
            .imagery
            .strip_prefix("generated:")
            .and_then(|r| r.strip_suffix("/imagery.png"))
        else {
            return Ok(None);
        };
        if self.map.truth != format!("generated:{name}/truth.png") {
            return Ok(None);
        }
        draw_generated(name, self.map.cell_size)
            .with_context(|| format!("map.imagery = {:?}", self.map.imagery))
            .map(Some)
    }

    /// Where a picture source points: `builtin:` sources as they are, file
    /// paths relative to the scenario file's directory.
    pub fn asset_path(&self, src: &str) -> String {
        match &self.base_dir {
            Some(dir)
                if !src.starts_with("builtin:") && std::path::Path::new(src).is_relative() =>
            {
                dir.join(src).display().to_string()
            }
            _ => src.to_owned(),
        }
    }

    fn load_image(&self, key: &str, src: &str) -> anyhow::Result<image::DynamicImage> {
        let path = self.asset_path(src);
        let img =
            load_image(&path, self.map.cell_size).with_context(|| format!("{key} = {src:?}"))?;
        if img.width() < 8 || img.height() < 8 {
            bail!(
                "{key} = {src:?}: the picture is {}×{} pixels; a map needs at least 8×8",
                img.width(),
                img.height()
            );
        }
        Ok(img)
    }
}

/// Loads the picture `src`; a `generated:` one is drawn at `cell` meters a
/// pixel.
fn load_image(src: &str, cell: f64) -> anyhow::Result<image::DynamicImage> {
    if let Some(rest) = src.strip_prefix("generated:") {
        let (name, file) = rest.split_once('/').unwrap_or((rest, ""));
        if !matches!(file, "imagery.png" | "truth.png") {
            bail!("no generated picture {src:?}");
        }
        let (imagery, truth) = draw_generated(name, cell)?;
        return Ok(if file == "imagery.png" {
            image::DynamicImage::ImageRgb8(imagery)
        } else {
            image::DynamicImage::ImageLuma8(truth)
        });
    }
    let bytes: Vec<u8> = if let Some(rest) = src.strip_prefix("builtin:") {
        let (scen, file) = rest.split_once('/').unwrap_or((rest, ""));
        let b = BUILTIN
            .iter()
            .find(|b| b.0 == scen)
            .with_context(|| format!("no built-in asset {src:?}"))?;
        match file {
            "imagery.png" => b.2.to_vec(),
            "truth.png" => b.3.to_vec(),
            _ => bail!("no built-in asset {src:?}"),
        }
    } else {
        if std::path::Path::new(src).is_dir() {
            bail!("{src} is a directory, not a picture");
        }
        crate::input::read_regular(std::path::Path::new(src), "picture", max_picture_bytes())?
    };
    decode_picture(src, &bytes)
}

/// The map's size before anything is decoded, for the memory estimate
/// ([`crate::budget`]).
impl Scenario {
    /// The imagery's width and height in pixels (= grid columns and rows),
    /// read from the picture's header alone (PNG IHDR, JPEG SOF); a
    /// generated river's from its spec. There is no pixel cap here: the
    /// memory estimate of the run is the map's limit. `None` when the
    /// header cannot be read: then
    /// [`Scenario::load_assets`] refuses the picture, with the reason,
    /// before it decodes anything.
    pub fn map_dimensions(&self) -> anyhow::Result<Option<(u32, u32)>> {
        let src = &self.map.imagery;
        if let Some(rest) = src.strip_prefix("generated:") {
            let name = rest.split_once('/').map_or(rest, |(n, _)| n);
            if name == "long-river" {
                let (rows, cols) = crate::generate::long::dimensions(self.map.cell_size);
                let dim = |v: usize| u32::try_from(v).unwrap_or(u32::MAX);
                return Ok(Some((dim(cols), dim(rows))));
            }
            return Ok(random_river_seed(name).map(|seed| {
                let spec = crate::generate::RiverSpec::random(seed);
                (spec.cols as u32, spec.rows as u32)
            }));
        }
        let bytes: Vec<u8> = if let Some(rest) = src.strip_prefix("builtin:") {
            let scen = rest.split_once('/').map_or(rest, |(s, _)| s);
            match BUILTIN.iter().find(|b| b.0 == scen) {
                Some(b) => b.2.to_vec(),
                None => return Ok(None),
            }
        } else {
            // The header, not the picture: PNG's is in the first 33 bytes,
            // a JPEG's frame header after its APP segments (EXIF thumbnails
            // included), well within 1 MiB. Regular files only (a FIFO
            // would block).
            let path = self.asset_path(src);
            let p = std::path::Path::new(&path);
            if !std::fs::metadata(p).is_ok_and(|m| m.is_file()) {
                return Ok(None);
            }
            if let Ok(Some(g)) = crate::geo::read_georef_file("map.imagery", p) {
                return Ok(Some((g.width, g.height)));
            }
            let mut magic = [0u8; 4];
            let tiff = std::fs::File::open(p)
                .and_then(|mut f| std::io::Read::read_exact(&mut f, &mut magic))
                .is_ok()
                && crate::geo::is_tiff(&magic);
            if tiff {
                let dims = std::fs::File::open(p)
                    .ok()
                    .and_then(|f| crate::geo::tiff_dimensions(std::io::BufReader::new(f)));
                return Ok(dims);
            }
            let mut head = Vec::new();
            let read = std::fs::File::open(p).and_then(|f| {
                std::io::Read::read_to_end(&mut std::io::Read::take(f, 1 << 20), &mut head)
            });
            if read.is_err() {
                return Ok(None);
            }
            head
        };
        let Ok(format) = image::guess_format(&bytes) else {
            return Ok(None);
        };
        let reader = image::ImageReader::with_format(std::io::Cursor::new(&bytes), format);
        let Ok((w, h)) = reader.into_dimensions() else {
            return Ok(None);
        };
        Ok(Some((w, h)))
    }

    /// The map's georeference: `map.imagery`'s GeoTIFF tags (read alone,
    /// not the picture), `None` for a picture without them. A georeferenced
    /// `map.truth` must place its pixels where the imagery does, a truth
    /// GeoTIFF needs a georeferenced imagery, and `map.cell_size` must be
    /// the GeoTIFF's pixel size (UTM: within 1e-6; EPSG:4326: within
    /// [`crate::geo::SQUARE_TOLERANCE`] of the center pixel's mean side,
    /// which then is the grid's scale).
    pub fn georef(&self) -> anyhow::Result<Option<crate::geo::GeoRef>> {
        let file = |src: &str| {
            (!src.starts_with("builtin:") && !src.starts_with("generated:") && src != "prior")
                .then(|| self.asset_path(src))
        };
        let read = |key: &str, src: &str| -> anyhow::Result<Option<crate::geo::GeoRef>> {
            match file(src) {
                Some(path) if std::path::Path::new(&path).is_file() => {
                    crate::geo::read_georef_file(&format!("{key} = {src:?}"), path.as_ref())
                }
                _ => Ok(None),
            }
        };
        let imagery = read("map.imagery", &self.map.imagery)?;
        let truth = read("map.truth", &self.map.truth)?;
        match (&imagery, &truth) {
            (None, Some(_)) => bail!(
                "map.truth = {:?} is a georeferenced GeoTIFF but map.imagery = {:?} has no georeference: give both in the same place",
                self.map.truth,
                self.map.imagery
            ),
            (Some(i), Some(t)) if !i.same_place(t) => bail!(
                "map.truth = {:?} and map.imagery = {:?} differ in georeference ({} against {}): they must cover the same place pixel for pixel",
                self.map.truth,
                self.map.imagery,
                t.describe(),
                i.describe()
            ),
            _ => {}
        }
        let Some(mut g) = imagery else {
            return Ok(None);
        };
        let h = self.map.cell_size;
        let tol = match g.crs {
            crate::geo::Crs::Utm { .. } => 1e-6,
            crate::geo::Crs::LonLat => crate::geo::SQUARE_TOLERANCE,
        };
        if ((h - g.cell) / g.cell).abs() > tol {
            bail!(
                "map.cell_size = {} but map.imagery = {:?} has pixels of {} m (EPSG:{}): set map.cell_size = {}",
                Num(h),
                self.map.imagery,
                g.cell,
                g.crs.epsg(),
                g.cell
            );
        }
        g.cell = h;
        Ok(Some(g))
    }

    /// Fills `mission.start` (`goal`) from `mission.start_latlon`
    /// (`goal_latlon`) on the map's georeference; refuses a point off the
    /// map and lat/lon on a map without georeference.
    pub fn resolve_latlon(&mut self) -> anyhow::Result<()> {
        let wanted = [
            ("mission.start_latlon", self.mission.start_latlon),
            ("mission.goal_latlon", self.mission.goal_latlon),
        ];
        if wanted.iter().all(|w| w.1.is_none()) {
            return Ok(());
        }
        let geo = self.georef()?;
        let mut out = [self.mission.start, self.mission.goal];
        for (k, (key, ll)) in wanted.into_iter().enumerate() {
            let Some(ll) = ll else { continue };
            let at = format!("[{}, {}]", Num(ll[0]), Num(ll[1]));
            if !(ll[0].is_finite()
                && ll[1].is_finite()
                && ll[0].abs() <= 90.0
                && ll[1].abs() <= 180.0)
            {
                bail!(
                    "{key} = {at}: latitude must be within ±90 and longitude within ±180 degrees"
                );
            }
            let Some(g) = &geo else {
                bail!(
                    "{key} = {at} needs a georeferenced map, but map.imagery = {:?} has no georeference (a GeoTIFF in EPSG:4326 or a UTM zone): give mission.{} in meters",
                    self.map.imagery,
                    &key["mission.".len()..key.len() - "_latlon".len()]
                );
            };
            let p = g.position(ll);
            let ext = g.extent();
            if !(p.x >= 0.0 && p.y >= 0.0 && p.x < ext.x && p.y < ext.y) {
                bail!("{key} = {at} is off the map ({})", g.describe());
            }
            out[k] = [p.x, p.y];
        }
        [self.mission.start, self.mission.goal] = out;
        Ok(())
    }
}

/// The largest picture file read: an uncompressed RGBA PNG of the most
/// pixels the memory limit lets be decoded
/// ([`crate::input::picture_pixel_cap`]), and room for its chunks.
pub fn max_picture_bytes() -> u64 {
    4 * crate::input::picture_pixel_cap() + (1 << 20)
}

pub use crate::input::check_picture_pixels;

/// The largest scenario file read (a documented one is about 10 kB).
pub const MAX_SCENARIO_BYTES: u64 = 1 << 20;

/// Decodes the PNG or JPEG picture `bytes` (named `src` in the errors),
/// refusing pictures too large to decode within the memory limit
/// ([`check_picture_pixels`]) before they are decoded.
pub fn decode_picture(src: &str, bytes: &[u8]) -> anyhow::Result<image::DynamicImage> {
    if bytes.is_empty() {
        bail!("{src} is an empty file, not a picture");
    }
    if crate::geo::is_tiff(bytes) {
        return Ok(crate::geo::decode_tiff(src, bytes)?.0);
    }
    let format = image::guess_format(bytes)
        .map_err(|_| anyhow::anyhow!("{src} is not a PNG, JPEG or TIFF picture"))?;
    if !matches!(format, image::ImageFormat::Png | image::ImageFormat::Jpeg) {
        bail!("{src} is a {format:?} picture; use PNG, JPEG or (Geo)TIFF");
    }
    // The JPEG decoder fills a truncated file's missing rows in silence: a
    // JPEG must end with its end-of-image marker (trailing padding aside).
    if format == image::ImageFormat::Jpeg {
        let tail = &bytes[bytes.len().saturating_sub(4096)..];
        if !tail.windows(2).any(|w| w == [0xFF, 0xD9]) {
            bail!(
                "{src}: cannot decode the JPEG picture: it is truncated (no end-of-image marker)"
            );
        }
    }
    let reader = image::ImageReader::with_format(std::io::Cursor::new(bytes), format);
    let (w, h) = reader
        .into_dimensions()
        .map_err(|e| anyhow::anyhow!("{src}: cannot decode the {format:?} picture ({e})"))?;
    check_picture_pixels(src, w, h)?;
    let mut reader = image::ImageReader::with_format(std::io::Cursor::new(bytes), format);
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(w.max(1));
    limits.max_image_height = Some(h.max(1));
    limits.max_alloc = Some(crate::input::memory_limit().0);
    reader.limits(limits);
    reader
        .decode()
        .map_err(|e| anyhow::anyhow!("{src}: cannot decode the {format:?} picture ({e})"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_riverine_round_trips_through_toml() {
        let s = Scenario::builtin("riverine").unwrap();
        assert_eq!(s.goal(), Pos::new(85.0, 1550.0));
        let again = Scenario::from_toml(&s.to_toml()).unwrap();
        assert_eq!(s, again);
    }

    #[test]
    fn every_key_is_documented_once_and_show_round_trips() {
        let s = Scenario::builtin("riverine").unwrap();
        let keys: Vec<String> = s.flat_values().into_iter().map(|(k, _)| k).collect();
        let documented: Vec<String> = FIELDS.iter().map(|f| f.0.to_owned()).collect();
        let mut a = keys.clone();
        let mut b = documented.clone();
        a.sort();
        b.sort();
        assert_eq!(a, b, "FIELDS and the Scenario struct disagree");
        b.dedup();
        assert_eq!(b.len(), FIELDS.len(), "a key is documented twice");
        let shown = s.annotated_toml();
        assert!(!shown.contains("(undocumented)"));
        assert_eq!(Scenario::from_toml(&shown).unwrap(), s);
    }

    #[test]
    fn docs_scenario_md_is_current() {
        let on_disk = include_str!("../docs/scenario.md");
        assert!(
            on_disk == Scenario::reference_markdown(),
            "docs/scenario.md is stale: run `cargo run --release -- scenario doc > docs/scenario.md`"
        );
    }

    #[test]
    fn sets_override_in_order_and_errors_name_the_key() {
        let s = Scenario::resolve(
            "riverine",
            &[
                "mission.start=[310, 45]".into(),
                "replanning.policy=periodic=2.5".into(),
                "map.classifier.blur_radius=2".into(),
                "horizon.t=30".into(),
                "horizon.t=36".into(),
            ],
        )
        .unwrap();
        assert_eq!(s.mission.start, [310.0, 45.0]);
        assert_eq!(s.replanning.policy, Policy::Periodic(2.5));
        assert_eq!(s.map.classifier.blur_radius, 2);
        assert_eq!(s.horizon.t, 36.0);
        for (set, needle) in [
            ("vehicle.speed=fast", "vehicle.speed=fast"),
            ("vehicle.speed=-1", "vehicle.speed"),
            ("horizon.t", "KEY=VALUE"),
            ("replanning.policy=sometimes", "unknown policy"),
            ("seed.x=1", "seed"),
        ] {
            let e = Scenario::resolve("riverine", &[set.into()]).unwrap_err();
            let text = format!("{e:#}");
            assert!(text.contains(needle), "{set}: {text}");
        }
    }

    #[test]
    fn policies_parse_and_print() {
        for p in Policy::COMPARED {
            assert_eq!(p.to_string().parse::<Policy>().unwrap(), p);
        }
        assert!("periodic=0".parse::<Policy>().is_err());
        assert!("periodic=nan".parse::<Policy>().is_err());
    }

    #[test]
    fn bad_values_name_their_key() {
        let s = Scenario::builtin("riverine").unwrap();
        let text = s.to_toml().replace("delta = 6.0", "delta = 7.0");
        let err = Scenario::from_toml(&text).unwrap_err().to_string();
        assert!(err.contains("horizon.t"), "{err}");
        let err = Scenario::builtin("nope").unwrap_err().to_string();
        assert!(err.contains("riverine"), "{err}");
    }

    #[test]
    fn position_errors_hint_at_pixels_and_inverted_masks() {
        // 20 × 40 cells of 0.5 m (10 m north, 20 m east): land in the
        // north half, water in the south half.
        let cells: Vec<bool> = (0..20 * 40).map(|k| k / 40 >= 10).collect();
        let truth = Grid::from_vec(20, 40, 0.5, cells).unwrap();
        let err = |p: Pos, g: &Grid<bool>| {
            check_position("mission.start", p, g, "map.truth")
                .unwrap_err()
                .to_string()
        };
        assert!(check_position("mission.start", Pos::new(2.0, 3.0), &truth, "map.truth").is_ok());
        // On land at [8, 3] m; as pixels it is [4, 1.5] m, on water.
        let e = err(Pos::new(8.0, 3.0), &truth);
        assert_eq!(
            e,
            "mission.start = [8, 3] is on land in map.truth; read as pixels it would be [4, 1.5] m, on water: positions are meters [north, east], pixels × map.cell_size (0.5)"
        );
        // Outside at [15, 30] m; as pixels it is on the map, on land.
        let e = err(Pos::new(15.0, 30.0), &truth);
        assert!(e.starts_with("mission.start = [15, 30] lies outside the map (0..10 north, 0..20 east); read as pixels it would be [7.5, 15] m, on the map:"), "{e}");
        // Outside in pixels too: no hint.
        let e = err(Pos::new(150.0, 30.0), &truth);
        assert_eq!(
            e,
            "mission.start = [150, 30] lies outside the map (0..10 north, 0..20 east)"
        );
        // A mask that is nearly all land (inverted): 95% land.
        let cells: Vec<bool> = (0..20 * 40).map(|k| k % 20 != 0).collect();
        let inverted = Grid::from_vec(20, 40, 1.0, cells).unwrap();
        let e = err(Pos::new(5.5, 3.5), &inverted);
        assert_eq!(
            e,
            "mission.start = [5.5, 3.5] is on land in map.truth; most of map.truth is land (95%): is the mask inverted? land is luma >= 128"
        );
        let e = check_position(
            "mission.goal",
            Pos::new(5.5, 3.5),
            &inverted,
            "map.truth (= the prior map)",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("most of the prior map is land (95%)")
                && e.contains("map.classifier.threshold"),
            "{e}"
        );
        // Half land: no hint (cell size 1: no pixel reading either).
        let half = Grid::from_vec(2, 2, 1.0, vec![true, true, false, false]).unwrap();
        assert_eq!(
            err(Pos::new(0.5, 0.5), &half),
            "mission.start = [0.5, 0.5] is on land in map.truth"
        );
    }
}
