//! Fast-marching benchmarks: second-order solves on uniform grids and on a
//! river-like map (a meandering water channel in land), plus building a
//! [`LevelSet`] (solve + gradient grids) on the river; and the incremental
//! [`LevelSet::update`] against a full [`LevelSet::compute`] of the same new
//! map, side by side:
//! - `incr_island_1024`: a new 15 m island 250 m from the goal on 1024² of
//!   open water;
//! - `incr_riverine_junction`: the built-in riverine scenario, the prior
//!   with the true land within 100 m of where the vehicle first fails its
//!   matching check (step 71) — the base of the peninsula, closing the
//!   prior's shortcut;
//! - `incr_riverine_truth`: the same, prior → whole truth.
//!
//! `march_anatomy/{uniform_2048,uniform_4096}/{full,oracle_prefetch,floor}`
//! split a one-thread march's time: the march, the march with perfect
//! prefetch hints, and its arithmetic and memory traffic alone, with no
//! band (see [`MarchAnatomy`]).
//!
//! Each incremental case prints its repair statistics (changed,
//! recomputed and changed-Q cells) once, and also times the same pair on
//! the palette maps the planner marches (`{name}/full_classes`:
//! [`LevelSet::compute_classes`];
//! `{name}/update_classes`: [`LevelSet::update_classes`], whose scan reads
//! one byte a cell of each map where the f64 update reads eight). Run with
//! `cargo bench --bench levelset`;
//! `benches/compare_fmm.py` times the solver against scikit-fmm and eikonalfm.
//!
//! Measured 2026-12-15 (2 shared cores, medians; in place as a fraction
//! of full, f64 maps / palette maps): island 8.9% of the cells
//! recomputed, 0.29 / 0.25; junction 35.0%, 0.84 / 0.80. An exact repair
//! costs 2.3–3.3× a full march per recomputed cell (BENCHMARKS.md, seventh
//! session), and Q changes (in its last bits at least) on every cell
//! downstream of an edit. On 2026-12-12 the truth case changed Q on 94%
//! of the cells, so the repair gave up at half the grid and recomputed.
use std::f64::consts::PI;
use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use rhplan::config::Scenario;
use rhplan::grid::{Grid, Pos};
use rhplan::levelset::{fast_marching, ClassGrid, LevelSet, MarchAnatomy, MarchPart, Order};
use rhplan::map::Layers;

/// Slowness of water (cost per meter).
const WATER: f64 = 1.0;
/// Slowness of land: the planner's `1 + g` with `g = 1e6` on land.
const LAND: f64 = 1e6 + 1.0;

/// A `rows × cols` map of 1 m cells: land, cut by a channel of water about
/// 120 m wide that meanders three times across the map from south to north,
/// with a few islands in it.
fn river(rows: usize, cols: usize) -> Grid<f64> {
    let center = |i: usize| {
        let t = i as f64 / rows as f64;
        cols as f64 * (0.5 + 0.25 * (6.0 * PI * t).sin())
    };
    let mut g = Grid::new(rows, cols, 1.0, LAND);
    for i in 0..rows {
        let half_width = 60.0 + 20.0 * (17.0 * i as f64 / rows as f64).cos();
        let c = center(i);
        for j in 0..cols {
            if (j as f64 - c).abs() < half_width {
                g.set(i, j, WATER);
            }
        }
    }
    for k in 1..6 {
        let ci = rows * k / 6;
        let cj = center(ci) as usize;
        for i in ci.saturating_sub(15)..(ci + 15).min(rows) {
            for j in cj.saturating_sub(8)..(cj + 8).min(cols) {
                g.set(i, j, LAND);
            }
        }
    }
    g
}

fn uniform(c: &mut Criterion) {
    for n in [512usize, 1024, 2048] {
        let slow = Grid::new(n, n, 1.0, WATER);
        c.bench_function(&format!("fmm_uniform_{n}_order2"), |b| {
            b.iter(|| fast_marching(black_box(&slow), (n / 2, n / 2), Order::Second))
        });
    }
}

/// The parts of a one-thread march's time ([`MarchAnatomy`]):
/// `march_anatomy/{name}/full` is the march, `oracle_prefetch` the march
/// prefetching from a record of its own pops, `floor` the record's
/// acceptances and relaxations with no band. Each times the march's loop
/// only (not the set-up); all three give the march's bits.
fn anatomy(c: &mut Criterion, name: &str, slow: &Grid<f64>, goal: (usize, usize)) {
    let a = MarchAnatomy::new(slow, goal).unwrap();
    println!("march_anatomy/{name}: {} cells accepted", a.accepted());
    let mut group = c.benchmark_group(format!("march_anatomy/{name}"));
    for (id, part) in [
        ("full", MarchPart::Full),
        ("oracle_prefetch", MarchPart::OraclePrefetch),
        ("floor", MarchPart::Floor),
    ] {
        group.bench_function(id, |b| {
            b.iter_custom(|iters| (0..iters).map(|_| a.run(part).1).sum())
        });
    }
    group.finish();
}

fn anatomies(c: &mut Criterion) {
    for n in [2048usize, 4096] {
        let slow = Grid::new(n, n, 1.0, WATER);
        anatomy(c, &format!("uniform_{n}"), &slow, (n / 2, n / 2));
    }
}

fn river_map(c: &mut Criterion) {
    let (rows, cols) = (1700, 600);
    let slow = river(rows, cols);
    // The goal in the water near the north end.
    let goal = (rows - 50, river_center_col(&slow, rows - 50));
    c.bench_function("fmm_river_1700x600_order2", |b| {
        b.iter(|| fast_marching(black_box(&slow), goal, Order::Second))
    });
    let goal_pos: Pos = slow.center(goal.0, goal.1);
    c.bench_function("levelset_river_1700x600", |b| {
        b.iter(|| LevelSet::compute(black_box(&slow), goal_pos))
    });
}

/// A water column of row `i` (the middle of its widest water run).
fn river_center_col(g: &Grid<f64>, i: usize) -> usize {
    let water: Vec<usize> = (0..g.cols()).filter(|&j| *g.get(i, j) == WATER).collect();
    water.get(water.len() / 2).copied().unwrap_or(g.cols() / 2)
}

/// True when `a` and `b` have the same Q, bit for bit.
fn same_q(a: &LevelSet, b: &LevelSet) -> bool {
    let (a, b) = (a.q().data(), b.q().data());
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// Benches `LevelSet::compute(new)`, `ls.update(old, new)` and
/// `ls.update_in_place(old, new)` (with `ls` computed on `old`; the clone
/// it works on is made outside the timing) as `{name}/full`,
/// `{name}/update` and `{name}/update_in_place`, after printing what the
/// update does; then, on the same maps as palettes (when they are),
/// `compute_classes` and `update_classes` as `{name}/full_classes` and
/// `{name}/update_classes`.
fn full_vs_update(c: &mut Criterion, name: &str, old: &Grid<f64>, new: &Grid<f64>, goal: Pos) {
    let ls = LevelSet::compute(old, goal);
    let (up, stats) = ls.update(old, new);
    let full = LevelSet::compute(new, goal);
    assert!(
        same_q(&up, &full),
        "{name}: the update differs from the full compute"
    );
    let n = new.len() as f64;
    println!(
        "{name}: {} cells, {} changed, {} recomputed ({:.2}%), {} changed Q ({:.2}%), fallback {:?}",
        new.len(),
        stats.changed_cells,
        stats.recomputed_cells,
        100.0 * stats.recomputed_cells as f64 / n,
        stats.changed_q_cells,
        100.0 * stats.changed_q_cells as f64 / n,
        stats.full_recompute
    );
    let mut group = c.benchmark_group(name);
    group.bench_function("full", |b| {
        b.iter(|| LevelSet::compute(black_box(new), goal))
    });
    group.bench_function("update", |b| {
        b.iter(|| ls.update(black_box(old), black_box(new)))
    });
    group.bench_function("update_in_place", |b| {
        b.iter_batched(
            || ls.clone(),
            |mut l| {
                l.update_in_place(black_box(old), black_box(new));
                l
            },
            BatchSize::LargeInput,
        )
    });
    if let (Some(old_c), Some(new_c)) = (ClassGrid::of(old), ClassGrid::of(new)) {
        let ls_c = LevelSet::compute_classes(old_c, goal);
        let mut check = ls_c.clone();
        check.update_classes(new_c.clone());
        assert!(
            same_q(&check, &up),
            "{name}: the palette update differs from the f64 one"
        );
        group.bench_function("full_classes", |b| {
            b.iter_batched(
                || new_c.clone(),
                |c| LevelSet::compute_classes(c, goal),
                BatchSize::LargeInput,
            )
        });
        group.bench_function("update_classes", |b| {
            b.iter_batched(
                || (ls_c.clone(), new_c.clone()),
                |(mut l, c)| {
                    l.update_classes(c);
                    l
                },
                BatchSize::LargeInput,
            )
        });
    }
    group.finish();
}

fn incremental(c: &mut Criterion) {
    // (a) A 15 m island (a disc of diameter 15 cells) 250 m north of the
    // goal, on open water.
    let n = 1024;
    let old = Grid::new(n, n, 1.0, WATER);
    let goal = Pos::new(400.5, 500.5);
    let mut new = old.clone();
    let center = Pos::new(650.5, 500.5);
    for i in 0..n {
        for j in 0..n {
            if (new.center(i, j) - center).norm() <= 7.5 {
                new.set(i, j, LAND);
            }
        }
    }
    full_vs_update(c, "incr_island_1024", &old, &new, goal);

    // (b) The riverine scenario's first update: the base of the peninsula.
    let s = Scenario::builtin("riverine").unwrap();
    let assets = s.load_assets().unwrap();
    let slowness = |land: &Grid<bool>| {
        Layers::new(land, s.cost, s.vehicle.speed)
            .with_goal(s.goal())
            .slowness()
    };
    let prior = slowness(&assets.prior);
    // Where the vehicle is at its first failed check (step 71).
    let junction = Pos::new(329.2, 545.1);
    let mut land = assets.prior.clone();
    for (k, v) in land.data_mut().iter_mut().enumerate() {
        let (r, c) = assets.prior.rc(k);
        if (assets.prior.center(r, c) - junction).norm() <= 100.0 {
            *v = *assets.truth.get(r, c);
        }
    }
    full_vs_update(
        c,
        "incr_riverine_junction",
        &prior,
        &slowness(&land),
        s.goal(),
    );
    full_vs_update(
        c,
        "incr_riverine_truth",
        &prior,
        &slowness(&assets.truth),
        s.goal(),
    );
}

/// `RHPLAN_FMM_SCENARIOS=a/scenario.toml,b/scenario.toml`: the second-order
/// solve on each scenario's true map, with the planner's slowness (land
/// passable at `1 + g`), as `fmm_scenario/{name}` (and its anatomy,
/// `march_anatomy/{name}/…`) — for the large upscaled
/// riverine maps (`RHPLAN_UPSCALE_DIR=… RHPLAN_UPSCALE=5,7 cargo test
/// --release --test it upscaled_riverine -- --ignored`). With
/// `RHPLAN_FMM_NPY_DIR` set, each slowness is also written there as
/// `{name}.npy` and its goal cell printed, for `rhplan levelset`; with
/// `RHPLAN_FMM_NPY_ONLY` set, nothing is timed.
fn scenarios(c: &mut Criterion) {
    let Ok(list) = std::env::var("RHPLAN_FMM_SCENARIOS") else {
        return;
    };
    for path in list.split(',').filter(|p| !p.is_empty()) {
        let s = Scenario::from_file(std::path::Path::new(path)).unwrap();
        let assets = s.load_assets().unwrap();
        let slow = Layers::new(&assets.truth, s.cost, s.vehicle.speed)
            .with_goal(s.goal())
            .slowness();
        let goal = slow.cell_of(s.goal()).unwrap();
        println!(
            "{}: {} x {} cells of {} m, goal cell {},{}",
            s.name,
            slow.rows(),
            slow.cols(),
            slow.cell(),
            goal.0,
            goal.1
        );
        if let Ok(dir) = std::env::var("RHPLAN_FMM_NPY_DIR") {
            let out = std::path::Path::new(&dir).join(format!("{}.npy", s.name));
            rhplan::npy::write_grid(&out, &slow).unwrap();
            println!("wrote {}", out.display());
        }
        if std::env::var_os("RHPLAN_FMM_NPY_ONLY").is_some() {
            continue;
        }
        c.bench_function(&format!("fmm_scenario/{}", s.name), |b| {
            b.iter(|| fast_marching(black_box(&slow), goal, Order::Second))
        });
        anatomy(c, &s.name, &slow, goal);
        // The same march on the one-byte palette a run marches on.
        let classes = ClassGrid::of(&slow).unwrap();
        c.bench_function(&format!("fmm_scenario_classes/{}", s.name), |b| {
            b.iter(|| LevelSet::compute_classes(black_box(classes.clone()), s.goal()))
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = uniform, anatomies, river_map, incremental, scenarios
}
criterion_main!(benches);
