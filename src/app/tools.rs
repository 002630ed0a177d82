//! The commands that do not run the planner: `levelset`, `generate`,
//! `scenarios` and `scenario`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use super::args::LevelsetConfig;
use super::cli::{LevelsetArgs, ScenarioCommand};
use super::Failure;
use crate::config::{self, Scenario};

/// `rhplan levelset`: Q of a .npy slowness grid, written as .npy.
pub fn levelset(a: LevelsetArgs) -> Result<ExitCode, Failure> {
    use crate::levelset::{fast_marching, Order};
    let a = LevelsetConfig::from_cli(a).map_err(Failure::Input)?;
    let order = if a.order == 1 {
        Order::First
    } else {
        Order::Second
    };
    let t0 = Instant::now();
    let q = fast_marching(&a.slowness, a.source, order);
    let solve_ms = t0.elapsed().as_secs_f64() * 1e3;
    // Written whole: a signal lets it finish (see main).
    let _writing = super::signals::writing();
    crate::npy::write_grid(&a.out, &q).map_err(Failure::Runtime)?;
    outln!("solve_ms={solve_ms:.3}");
    Ok(ExitCode::SUCCESS)
}

/// `rhplan scenarios`: the built-in scenarios, one a line.
pub fn scenarios() -> Result<ExitCode, Failure> {
    for name in config::builtin_names() {
        let s = Scenario::builtin(name).expect("built-in scenarios are valid");
        outln!("{name}\t{}", s.description);
    }
    Ok(ExitCode::SUCCESS)
}

/// `rhplan scenario show|doc`.
pub fn scenario(what: ScenarioCommand) -> Result<ExitCode, Failure> {
    match what {
        ScenarioCommand::Show { name, sets } => Scenario::resolve(&name, &sets)
            .map(|s| {
                out!("{}", s.annotated_toml());
                ExitCode::SUCCESS
            })
            .map_err(Failure::Input),
        ScenarioCommand::Doc => {
            out!("{}", Scenario::reference_markdown());
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// `rhplan generate`: the built-in scenarios' pictures, or a random river
/// as a scenario directory.
pub fn generate(
    out: Option<PathBuf>,
    scenario: Option<String>,
    river: Option<u64>,
) -> Result<ExitCode, Failure> {
    use crate::generate;
    // The pictures are written whole: a signal lets them finish (see main).
    let _writing = super::signals::writing();
    let written = |dir: &Path| {
        outln!(
            "wrote {0}/imagery.png, truth.png and scenario.toml (run it: rhplan run --scenario {0}/scenario.toml)",
            dir.display()
        );
        Ok(ExitCode::SUCCESS)
    };
    if let Some(seed) = river {
        let dir = out.unwrap_or_else(|| PathBuf::from(format!("random-{seed}")));
        let r = generate::random_river(&generate::RiverSpec::random(seed));
        Scenario::write_river(&r, &dir).map_err(Failure::Runtime)?;
        return written(&dir);
    }
    if let Some(n) = scenario.as_deref().filter(|n| *n == "long-river") {
        // Drawn at load time, not committed: written as a scenario
        // directory of its own (20100 × 2000 px at its 1 m cells).
        let dir = out.unwrap_or_else(|| PathBuf::from(n));
        let s = Scenario::builtin(n).map_err(Failure::Input)?;
        s.write_generated(&dir).map_err(Failure::Runtime)?;
        return written(&dir);
    }
    let names: Vec<&str> = match &scenario {
        Some(n) if generate::BUILTIN_PICTURES.contains(&n.as_str()) => vec![n.as_str()],
        Some(n) => {
            return Err(Failure::Input(anyhow::anyhow!(
                "--scenario {n}: no generator; built-in pictures: {}, long-river",
                generate::BUILTIN_PICTURES.join(", ")
            )))
        }
        None => generate::BUILTIN_PICTURES.to_vec(),
    };
    if out.is_some() && names.len() > 1 {
        return Err(Failure::Input(anyhow::anyhow!(
            "--out needs --scenario NAME (one scenario per directory)"
        )));
    }
    for name in names {
        let dir = out
            .clone()
            .unwrap_or_else(|| Path::new("assets").join(name));
        generate::write_builtin(name, &dir).map_err(Failure::Runtime)?;
        outln!("wrote {}/imagery.png and truth.png", dir.display());
    }
    Ok(ExitCode::SUCCESS)
}
