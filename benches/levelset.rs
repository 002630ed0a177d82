//! Fast-marching benchmarks: second-order solves on uniform grids and on a
//! river-like map (a meandering water channel in land), plus building a
//! [`LevelSet`] (solve + gradient grids) on the river.
//!
//! Run with `cargo bench --bench levelset`; `benches/compare_fmm.py` times
//! the same solver against scikit-fmm.
use std::f64::consts::PI;
use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use rhplan::grid::{Grid, Pos};
use rhplan::levelset::{fast_marching, LevelSet, Order};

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
    for n in [512usize, 1024] {
        let slow = Grid::new(n, n, 1.0, WATER);
        c.bench_function(&format!("fmm_uniform_{n}_order2"), |b| {
            b.iter(|| fast_marching(black_box(&slow), (n / 2, n / 2), Order::Second))
        });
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

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = uniform, river_map
}
criterion_main!(benches);
