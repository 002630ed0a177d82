//! Scenarios: every parameter of a run, their defaults, validation, and the
//! built-in scenarios with their embedded pictures.
//!
//! A scenario is TOML. The built-in `riverine` scenario is
//! `assets/riverine/scenario.toml`; its pictures are embedded in the binary so
//! `rhplan run` works from any directory.

use anyhow::{bail, Context};
use image::RgbImage;

use crate::grid::{Grid, Pos};
use crate::map::belief::{FusionParams, Mass};
use crate::map::{Classifier, CostParams};
use crate::planner::hooke_jeeves::HookeJeeves;
use crate::sensor::LaserScanner;
use crate::vehicle::VehicleParams;

/// The built-in scenarios: (name, TOML, imagery PNG, truth PNG).
const BUILTIN: &[(&str, &str, &[u8], &[u8])] = &[(
    "riverine",
    include_str!("../assets/riverine/scenario.toml"),
    include_bytes!("../assets/riverine/imagery.png"),
    include_bytes!("../assets/riverine/truth.png"),
)];

/// Names of the built-in scenarios.
pub fn builtin_names() -> Vec<&'static str> {
    BUILTIN.iter().map(|b| b.0).collect()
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
}

/// Where the maps come from.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapSpec {
    /// The satellite-like picture (north up) the prior is classified from.
    pub imagery: String,
    /// The ground-truth land mask (north up, white = land) the sensor sees.
    pub truth: String,
    /// Meters per pixel (= grid cell size).
    pub cell_size: f64,
    /// The water classifier.
    #[serde(default)]
    pub classifier: Classifier,
}

/// Start, goal and how a run ends.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mission {
    /// Start (north, east), meters.
    pub start: [f64; 2],
    /// Initial heading ψ, degrees from north toward east.
    pub start_heading_deg: f64,
    /// Goal ξ (north, east), meters.
    pub goal: [f64; 2],
    /// The goal counts as reached within this distance, meters.
    #[serde(default = "default_goal_radius")]
    pub goal_radius: f64,
    /// The run stops with `timeout` after this much simulated time, seconds.
    #[serde(default = "default_max_sim_time")]
    pub max_sim_time: f64,
}

fn default_goal_radius() -> f64 {
    10.0
}
fn default_max_sim_time() -> f64 {
    3000.0
}

/// Optimization and implementation horizons.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Horizon {
    /// Optimization horizon T, seconds (paper: 60).
    pub t: f64,
    /// Implementation horizon δ = length of one control segment, seconds (paper: 6).
    pub delta: f64,
    /// T may be lengthened by δ up to this when matching fails on a fresh level set.
    pub t_max: f64,
    /// Integration sub-steps per segment (cost and matching are sampled there).
    pub substeps: usize,
}

impl Default for Horizon {
    fn default() -> Self {
        Self {
            t: 60.0,
            delta: 6.0,
            t_max: 120.0,
            substeps: 6,
        }
    }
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
    pub prior_land: [f64; 2],
    /// Prior mass of a cell the imagery calls water.
    pub prior_water: [f64; 2],
    /// Evidence of a laser return in a cell.
    pub hit: [f64; 2],
    /// Evidence of a beam passing through a cell.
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
                format!("fusion.{name} = {v:?}: masses must be in [0, 1] and sum to at most 1")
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
}

impl Assets {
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
        }
    }
}

impl Scenario {
    /// A built-in scenario by name.
    pub fn builtin(name: &str) -> anyhow::Result<Self> {
        let Some(b) = BUILTIN.iter().find(|b| b.0 == name) else {
            bail!(
                "unknown scenario {name:?}; built-in scenarios: {}",
                builtin_names().join(", ")
            );
        };
        Self::from_toml(b.1).with_context(|| format!("built-in scenario {name}"))
    }

    /// Parses and validates a scenario.
    pub fn from_toml(text: &str) -> anyhow::Result<Self> {
        let s: Scenario = toml::from_str(text).map_err(|e| anyhow::anyhow!("{}", e.message()))?;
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
                bail!("{name} = {v} must be a positive number");
            }
            Ok(())
        };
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
            ("cost.land_risk", self.cost.land_risk),
        ] {
            pos(n, x)?;
        }
        if !(self.cost.inflate.is_finite() && self.cost.inflate >= 0.0) {
            bail!("cost.inflate = {} must be ≥ 0", self.cost.inflate);
        }
        let h = &self.horizon;
        let segs = h.t / h.delta;
        if (segs - segs.round()).abs() > 1e-9 || segs < 1.0 {
            bail!(
                "horizon.t = {} must be a whole number (≥ 1) of horizon.delta = {}",
                h.t,
                h.delta
            );
        }
        if h.t_max < h.t {
            bail!("horizon.t_max = {} must be ≥ horizon.t = {}", h.t_max, h.t);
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
                self.mission.start_heading_deg
            );
        }
        let cl = &self.map.classifier;
        if !cl.threshold.is_finite() || cl.blur_radius > 64 {
            bail!("map.classifier: threshold must be finite and blur_radius at most 64");
        }
        let o = &self.optimizer;
        if !(o.shrink > 0.0 && o.shrink < 1.0) {
            bail!("optimizer.shrink = {} must be in (0, 1)", o.shrink);
        }
        if o.starts == 0 || o.max_evals == 0 {
            bail!("optimizer.starts and optimizer.max_evals must be ≥ 1");
        }
        self.fusion.params()?;
        for (n, p) in [
            ("mission.start", self.mission.start),
            ("mission.goal", self.mission.goal),
        ] {
            if !p.iter().all(|x| x.is_finite()) {
                bail!("{n} = {p:?} must be finite");
            }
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

    /// Loads the pictures (embedded `builtin:` ones or files), classifies the
    /// prior, and checks that start and goal lie on the maps.
    pub fn load_assets(&self) -> anyhow::Result<Assets> {
        let imagery = load_image(&self.map.imagery)?.to_rgb8();
        let truth_img = load_image(&self.map.truth)?.to_luma8();
        if imagery.dimensions() != truth_img.dimensions() {
            bail!(
                "map.imagery is {:?} pixels but map.truth is {:?}: they must match",
                imagery.dimensions(),
                truth_img.dimensions()
            );
        }
        let h = self.map.cell_size;
        let prior = crate::map::classify(&imagery, h, &self.map.classifier);
        let truth = crate::map::mask_from_image(&truth_img, h);
        for (n, p) in [
            ("mission.start", self.start()),
            ("mission.goal", self.goal()),
        ] {
            let Some((r, c)) = truth.cell_of(p) else {
                bail!(
                    "{n} = [{}, {}] lies outside the map (0..{} north, 0..{} east)",
                    p.x,
                    p.y,
                    truth.extent().x,
                    truth.extent().y
                );
            };
            if *truth.get(r, c) {
                bail!("{n} = [{}, {}] is on land in map.truth", p.x, p.y);
            }
        }
        Ok(Assets {
            imagery,
            prior,
            truth,
        })
    }
}

fn load_image(src: &str) -> anyhow::Result<image::DynamicImage> {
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
        std::fs::read(src).with_context(|| format!("reading {src}"))?
    };
    image::load_from_memory(&bytes).with_context(|| format!("decoding image {src}"))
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
    fn bad_values_name_their_key() {
        let s = Scenario::builtin("riverine").unwrap();
        let text = s.to_toml().replace("delta = 6.0", "delta = 7.0");
        let err = Scenario::from_toml(&text).unwrap_err().to_string();
        assert!(err.contains("horizon.t"), "{err}");
        let err = Scenario::builtin("nope").unwrap_err().to_string();
        assert!(err.contains("riverine"), "{err}");
    }
}
