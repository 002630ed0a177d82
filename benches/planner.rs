//! The local planner and the whole run.
//!
//! - `replan/*`: one receding-horizon solve (T = 60 s, δ = 6 s, the riverine
//!   default: 6 Hooke–Jeeves starts) at a few moments of the riverine run,
//!   on one thread and on the default pool.
//! - `run/riverine_noop`, `run/riverine_file`: the whole riverine run without
//!   a recording and recorded to an `.rrd` (the difference is the cost of
//!   logging).
//! - `run/scale_{1x,2x,4x}`: the same river on 1×, 2× and 4× the cells.
//!
//! `cargo bench --bench planner`

use criterion::{criterion_group, criterion_main, Criterion};
use rhplan::config::Scenario;
use rhplan::sim::{self, NoopObserver, RunOptions, Simulation};
use rhplan::viz::{sinks, RerunObserver, Scenery};

fn riverine() -> Simulation {
    let s = Scenario::builtin("riverine").unwrap();
    let a = s.load_assets().unwrap();
    s.simulation(a).unwrap()
}

/// The simulation after `steps` steps.
fn at_step(steps: u64) -> Simulation {
    let mut sim = riverine();
    for _ in 0..steps {
        sim.step(&mut NoopObserver);
    }
    sim
}

fn replan(c: &mut Criterion) {
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    // Open water, the island ahead, the new shore at the junction.
    for step in [5u64, 14, 80] {
        let sim = at_step(step);
        let plan = sim.replan();
        let full = plan.evals * plan.segments.count * plan.segments.substeps;
        eprintln!(
            "replan at step {step}: {} cost evaluations per solve, {} sub-steps integrated \
             ({:.0}% of {} full rollouts)",
            plan.evals,
            plan.substeps,
            100.0 * plan.substeps as f64 / full as f64,
            plan.evals,
        );
        c.bench_function(&format!("replan/step{step}/1thread"), |b| {
            b.iter(|| one.install(|| sim.replan()))
        });
        c.bench_function(&format!("replan/step{step}/pool"), |b| {
            b.iter(|| sim.replan())
        });
    }
}

fn whole_run(c: &mut Criterion) {
    c.bench_function("run/riverine_noop", |b| {
        b.iter(|| {
            let mut sim = riverine();
            sim::run(&mut sim, &mut NoopObserver, RunOptions::default())
        })
    });
    // The same run recorded to an .rrd file: the cost of logging.
    let path = std::env::temp_dir().join("rhplan-bench.rrd");
    c.bench_function("run/riverine_file", |b| {
        b.iter(|| {
            let (rec, _writes) = sinks::file_stream(&path).unwrap();
            let s = Scenario::builtin("riverine").unwrap();
            let a = s.load_assets().unwrap();
            let (mut sim, scenery) = Scenery::simulation(s, a).unwrap();
            let mut obs = RerunObserver::new(rec, scenery);
            sim::run(&mut sim, &mut obs, RunOptions::default())
        })
    });
    std::fs::remove_file(&path).ok();
}

/// The same river on 1×, 2× and 4× the cells (cell 1, 1/√2 and 1/2 m).
fn scaling(c: &mut Criterion) {
    let s = Scenario::builtin("riverine").unwrap();
    let base = s.load_assets().unwrap();
    for (name, cell) in [
        ("1x", 1.0),
        ("2x", std::f64::consts::FRAC_1_SQRT_2),
        ("4x", 0.5),
    ] {
        let assets = base.resampled(cell);
        eprintln!("scale {name}: {} cells", assets.truth.len());
        c.bench_function(&format!("run/scale_{name}"), |b| {
            b.iter(|| {
                let mut sim = s.simulation(assets.resampled(cell)).unwrap();
                sim::run(&mut sim, &mut NoopObserver, RunOptions::default())
            })
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = replan, whole_run, scaling
}
criterion_main!(benches);
