use nalgebra::Vector2;

use super::band::{Band, BandKey};
use super::repair::new_map_of;
use super::*;
use crate::rng::{below, seeded, unit, Rng};

mod reference;
use reference::reference_marching;

/// A `rows × cols` grid of cell `h` and uniform slowness `f`.
fn uniform(rows: usize, cols: usize, h: f64, f: f64) -> Grid<f64> {
    Grid::new(rows, cols, h, f)
}

/// Max and mean of `|q − exact(center)|` over the finite cells of `q`.
fn errors(q: &Grid<f64>, exact: impl Fn(Pos) -> f64) -> (f64, f64) {
    let (mut max, mut sum, mut n) = (0.0f64, 0.0, 0usize);
    for i in 0..q.rows() {
        for j in 0..q.cols() {
            let v = *q.get(i, j);
            if v.is_finite() {
                let e = (v - exact(q.center(i, j))).abs();
                max = max.max(e);
                sum += e;
                n += 1;
            }
        }
    }
    (max, sum / n.max(1) as f64)
}

/// Errors of `fast_marching` against the Euclidean distance from the
/// source center on a uniform unit-slowness grid.
fn point_source_errors(n: usize, h: f64, src: (usize, usize), order: Order) -> (f64, f64) {
    let g = uniform(n, n, h, 1.0);
    let q = fast_marching(&g, src, order);
    let c = g.center(src.0, src.1);
    errors(&q, |p| (p - c).norm())
}

#[test]
fn heap_pops_smallest_then_lowest_index() {
    let mut band = Band::default();
    for (q, idx) in [(3.0, 1), (1.0, 7), (1.0, 2), (2.0, 0)] {
        band.push(BandKey::new(q, idx, 1), q);
    }
    let order: Vec<usize> = std::iter::from_fn(|| band.pop(|_| true).map(BandKey::idx)).collect();
    assert_eq!(order, vec![2, 7, 0, 1]);
}

#[test]
fn band_pops_in_exact_order_with_stale_entries() {
    // Values spread over many magnitudes (so pushes land in `below`,
    // the buckets, `overflow` and `far`), many exact ties, infinities,
    // values below the last one popped, pushes interleaved with pops;
    // every third entry is stale.
    let rng = &mut seeded(7);
    let mut band = Band::default();
    let mut live = std::collections::BTreeSet::new();
    let mut stale = std::collections::BTreeSet::new();
    let mut popped = 0;
    // The last finite value popped.
    let mut floor = 0.0;
    let mut idx = 0usize;
    for round in 0..60 {
        // Every 20th round a burst below the last pop (so that the band
        // refines its window over them), the others mixed.
        let burst = round % 20 == 10;
        for _ in 0..if burst { 2000 } else { below(rng, 400) } {
            let q = match if burst { 8 } else { below(rng, 11) } {
                0..=1 => floor + below(rng, 4) as f64,
                2..=4 => floor + unit(rng),
                5..=6 => floor + 1e6 * unit(rng),
                7 => f64::INFINITY,
                8 if burst => floor - 1e-3 * unit(rng),
                8 => floor - 10.0 * unit(rng),
                _ => floor + 1e-9 * below(rng, 3) as f64,
            };
            let key = BandKey::new(q, idx, (idx % 4) as u8);
            idx += 1;
            if idx.is_multiple_of(3) {
                stale.insert(key);
            } else {
                live.insert(key);
            }
            band.push(key, q);
        }
        for _ in 0..below(rng, 300) + usize::from(round == 59) * 100_000 {
            let Some(key) = band.pop(|k| !stale.contains(&k)) else {
                break;
            };
            if stale.contains(&key) {
                continue;
            }
            // Exactly the smallest live entry, every time.
            assert_eq!(Some(&key), live.first(), "round {round}");
            live.remove(&key);
            if key.q().is_finite() {
                floor = key.q();
            }
            popped += 1;
        }
    }
    assert!(live.is_empty(), "{} left", live.len());
    assert!(popped > 5_000, "{popped}");
}

#[test]
fn matches_the_textbook_marcher_bit_for_bit() {
    // Random maps: uniform, obstacles (inf, NaN, negative), a few
    // slowness levels (water 1, near-shore 1001, land 1e6 + 1), smooth
    // random slowness, zero slowness; sources anywhere (also on
    // obstacles and outside, clamped); grids down to 1×1.
    let rng = &mut seeded(12345);
    let levels = [1.0, 2.0, 1e3 + 1.0, 1e6 + 1.0];
    for case in 0..400 {
        let rows = 1 + below(rng, if case % 10 == 0 { 3 } else { 48 });
        let cols = 1 + below(rng, if case % 7 == 0 { 3 } else { 48 });
        let h = [1.0, 0.5, 2.0, 0.1, 0.0][below(rng, 5)];
        let kind = below(rng, 6);
        let data = (0..rows * cols)
            .map(|_| {
                let u = unit(rng);
                match kind {
                    0 => 1.0,
                    1 if u < 0.2 => f64::INFINITY,
                    2 => levels[below(rng, 4)],
                    3 => 0.5 + 3.0 * u,
                    4 if u < 0.1 => [f64::NAN, -1.0, f64::INFINITY][below(rng, 3)],
                    4 if u < 0.15 => 0.0,
                    5 if u < 0.3 => 1e6 + 1.0,
                    _ => 1.0,
                }
            })
            .collect();
        let g = Grid::from_vec(rows, cols, h, data).unwrap();
        let src = (below(rng, rows + 2), below(rng, cols + 2));
        for order in [Order::First, Order::Second] {
            let fast = fast_marching(&g, src, order);
            let slow = reference_marching(&g, src, order);
            let same = fast
                .data()
                .iter()
                .zip(slow.data())
                .all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(
                same,
                "case {case}: {rows}×{cols}, h {h}, kind {kind}, {src:?}, {order:?}"
            );
        }
    }
}

#[test]
fn invalid_cell_sizes_give_infinity_but_at_the_source() {
    for h in [f64::NAN, f64::INFINITY, -1.0] {
        let q = fast_marching(&Grid::new(5, 6, h, 1.0), (2, 3), Order::Second);
        assert_eq!(*q.get(2, 3), 0.0);
        assert_eq!(q.data().iter().filter(|v| **v == f64::INFINITY).count(), 29);
    }
}

#[test]
fn second_order_on_512_squared_beats_scikit_fmm() {
    // benches/compare_fmm.py: scikit-fmm 2025.06.23, `travel_time(phi,
    // speed=1, dx=1, order=2)` from the circle of radius r0 = 2 h around
    // the center of cell (256, 256) of a 512² grid, r0 added back, has
    // max 0.1484 h and mean 0.0826 h of error against the exact
    // distance (cells outside the circle). rhplan, from the center of
    // that cell: measured max 0.1073 h, mean 0.0633 h (all cells).
    let (max, mean) = point_source_errors(512, 1.0, (256, 256), Order::Second);
    println!("512²: max {max:.4} mean {mean:.4}");
    assert!(max < 0.1484 && mean < 0.0826, "{max} {mean}");
}

#[test]
fn point_source_second_order_beats_first_order() {
    for src in [(100, 100), (40, 150)] {
        let (max1, mean1) = point_source_errors(201, 1.0, src, Order::First);
        let (max2, mean2) = point_source_errors(201, 1.0, src, Order::Second);
        println!(
            "src {src:?}: 1st max {max1:.4} mean {mean1:.4}; 2nd max {max2:.4} mean {mean2:.4}"
        );
        // First order overestimates off the axes by O(h·log(r/h)):
        // measured max 1.13 h / 1.28 h, mean 0.61 h / 0.58 h.
        assert!(max1 < 2.0 && mean1 < 1.0, "1st: {max1} {mean1}");
        // Second order with the exact radius-5 disc: measured max
        // 0.105 h / 0.106 h, mean 0.061 h / 0.054 h. What is left is the
        // point-source singularity: the stencil's truncation error
        // ~h²·κ², κ = 1/r the front curvature, integrated outward from
        // r₀ gives ~h²/r₀ — a constant underestimate picked up within ~10
        // cells of the source (max 0.30 h with r₀ = 2 h, 0.19 h with 3 h,
        // 0.15 h with 4 h, 0.11 h with 5 h, 0.07 h with 8 h). Bound 0.15 h.
        assert!(max2 < 0.15 && mean2 < 0.08, "2nd: {max2} {mean2}");
        // Second order is clearly better: measured ratios 10–12.
        assert!(
            max2 * 8.0 < max1 && mean2 * 8.0 < mean1,
            "{max2} {mean2} vs {max1} {mean1}"
        );
    }
}

#[test]
fn point_source_error_in_meters_shrinks_with_finer_cells() {
    // Same 201 m (resp. 200.5 m) extent at h = 1 and h = 0.5.
    let (c1, c2) = ((100, 100), (200, 200));
    for order in [Order::First, Order::Second] {
        let (max_a, mean_a) = point_source_errors(201, 1.0, c1, order);
        let (max_b, mean_b) = point_source_errors(401, 0.5, c2, order);
        println!(
            "{order:?}: h=1 max {max_a:.4} mean {mean_a:.4}; h=0.5 max {max_b:.4} mean {mean_b:.4}"
        );
        // Errors in meters must not grow; both orders converge about
        // linearly here (first order by O(h log h), second order because
        // the singularity term ~h²/r₀ with r₀ = 5h is ∝ h): measured
        // ratios 0.61–0.63 (first) and 0.51–0.52 (second).
        assert!(
            max_b <= 0.7 * max_a && mean_b <= 0.7 * mean_a,
            "{order:?}: {max_b} {mean_b}"
        );
    }
    // And the values are meters: 100 cells of 0.5 m due north is 50 m.
    let q = fast_marching(&uniform(401, 401, 0.5, 1.0), c2, Order::Second);
    assert!((q.get(300, 200) - 50.0).abs() < 1e-9);
}

#[test]
fn upwind_gradient_ignores_the_land_side() {
    // Water cells with Q 3 and 4, then a land cell with Q 1005.
    let ls = LevelSet::from_q(Grid::from_vec(1, 3, 1.0, vec![3.0, 4.0, 1005.0]).unwrap());
    let (gs, ge) = ls.gradient_grids();
    assert!(gs.data().iter().all(|&g| g == 0.0));
    // The middle cell's east derivative comes from the lower (west)
    // neighbour, not the land one: −∇Q points west, along the water.
    assert_eq!(ge.data(), &[0.0, 1.0, 1001.0]);
    // The minimum cell has no downhill neighbour: zero, not NaN.
    assert_eq!(ls.upwind_gradient(Pos::new(0.5, 0.5)), Vector2::zeros());
}

/// The wall-with-a-gap scene: 101×101 unit cells, row 50 is a wall
/// (slowness `wall`) except the gap columns 60..70.
fn wall_with_gap(wall: f64) -> Grid<f64> {
    let mut g = uniform(101, 101, 1.0, 1.0);
    for j in 0..101 {
        if !(60..70).contains(&j) {
            g.set(50, j, wall);
        }
    }
    g
}

#[test]
fn wall_with_gap_matches_exact_detour() {
    for wall in [f64::INFINITY, 1e9] {
        let g = wall_with_gap(wall);
        let (src, tgt) = ((20, 30), (80, 80));
        let q = fast_marching(&g, src, Order::Second);
        // The straight line from the source center (20.5, 30.5) to the
        // target center (80.5, 80.5) crosses the wall at e ≈ 55.5, so the
        // shortest path bends around the gap's near edge point (50, 60):
        // source → (50, 60) is below the wall, and (50, 60) → target
        // crosses the wall band s ∈ [50, 51] at e ∈ [60, 60.7], inside
        // the gap.
        let corner = Pos::new(50.0, 60.0);
        let exact =
            (g.center(src.0, src.1) - corner).norm() + (corner - g.center(tgt.0, tgt.1)).norm();
        let got = *q.get(tgt.0, tgt.1);
        println!(
            "wall {wall:e}: Q {got:.4} exact {exact:.4} diff {:.4}",
            got - exact
        );
        // Measured +0.11 h. Cell-center sampling puts the corner's
        // effective position anywhere within half a cell of (50, 60)
        // (up to ±0.5·√2 h on the length), plus the first-order fallback
        // next to the wall (a few tenths of h): bound 1 h.
        assert!((got - exact).abs() < 1.0, "{got} vs {exact}");
        // Wall cells are obstacles (or cost ~1e9 to cross).
        let w = *q.get(50, 10);
        assert!(w == f64::INFINITY || w > 1e8, "{w}");
        // Gradients never NaN, also next to the wall.
        let ls = LevelSet::from_q(q);
        for s in [49.6, 50.5, 51.4] {
            for e in [10.0, 59.9, 60.1, 65.0] {
                let gr = ls.gradient(Pos::new(s, e));
                assert!(gr.x.is_finite() && gr.y.is_finite(), "{s},{e}: {gr}");
            }
        }
    }
}

#[test]
fn obstacle_cells_are_never_accepted() {
    // A closed box of infinite cells around (5, 5): inside is unreachable.
    let mut g = uniform(20, 20, 1.0, 1.0);
    for k in 3..8 {
        for &(i, j) in &[(3, k), (7, k), (k, 3), (k, 7)] {
            g.set(i, j, f64::INFINITY);
        }
    }
    let q = fast_marching(&g, (15, 15), Order::Second);
    for i in 3..8 {
        for j in 3..8 {
            assert_eq!(*q.get(i, j), f64::INFINITY, "({i},{j})");
        }
    }
    assert!(q.get(0, 0).is_finite());
    let ls = LevelSet::from_q(q);
    assert_eq!(ls.gradient(Pos::new(5.5, 5.5)), Vector2::zeros());
    assert_eq!(ls.value(Pos::new(5.5, 5.5)), f64::INFINITY);
    assert_eq!(ls.descent_path(Pos::new(5.5, 5.5), 0.5, 50.0).len(), 1);
}

/// Asserts the descent path from `from` ends within 1.5 cells of the
/// source with Q non-increasing along it; returns it.
fn assert_reaches_goal(ls: &LevelSet, from: Pos, step: f64) -> Vec<Pos> {
    let h = ls.q().cell();
    let path = ls.descent_path(from, step, 1e5);
    let end = *path.last().unwrap();
    assert!(
        (end - ls.source()).norm() <= 1.5 * h,
        "from {from}: ended at {end}"
    );
    for w in path.windows(2) {
        assert!(
            ls.value(w[1]) <= ls.value(w[0]),
            "Q rose from {} to {}",
            w[0],
            w[1]
        );
    }
    path
}

#[test]
fn goal_is_zero_q_nonnegative_and_paths_reach_goal() {
    let g = uniform(80, 120, 2.0, 1.0);
    let goal = Pos::new(30.0, 170.0);
    let ls = LevelSet::compute(&g, goal);
    assert_eq!(ls.source(), g.center(15, 85));
    assert_eq!(*ls.q().get(15, 85), 0.0);
    assert_eq!(ls.value(ls.source()), 0.0);
    assert!(ls.q().data().iter().all(|&v| v >= 0.0 && v.is_finite()));
    for from in [
        Pos::new(1.0, 1.0),
        Pos::new(159.0, 239.0),
        Pos::new(150.0, 20.0),
        Pos::new(31.0, 173.0),
    ] {
        let path = assert_reaches_goal(&ls, from, 1.0);
        // On a uniform grid the path is straight: its length is within
        // a cell of the distance (the last hop snaps to the center).
        let len: f64 = path.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
        let d = (from - ls.source()).norm();
        assert!(len <= d + 2.0, "from {from}: len {len} vs {d}");
    }
}

/// A river scene with finite huge land: 60×100 unit cells of water
/// (slowness 1) with a land peninsula (1001) from the south bank up to
/// row 44 across columns 45..55; the goal is east of it, starts west.
fn peninsula() -> Grid<f64> {
    let mut g = uniform(60, 100, 1.0, 1.0);
    for i in 0..45 {
        for j in 45..55 {
            g.set(i, j, 1001.0);
        }
    }
    g
}

#[test]
fn descent_path_stays_on_water_around_finite_land() {
    let g = peninsula();
    let ls = LevelSet::compute(&g, Pos::new(10.5, 80.5));
    assert!(ls.q().data().iter().all(|&v| v >= 0.0 && v.is_finite()));
    for from in [
        Pos::new(10.5, 20.5),
        Pos::new(40.5, 40.0),
        Pos::new(2.0, 44.0),
    ] {
        let path = assert_reaches_goal(&ls, from, 0.5);
        for p in &path {
            let (i, j) = g.cell_of(*p).unwrap();
            assert_eq!(*g.get(i, j), 1.0, "from {from}: {p} is on land");
        }
        // It must round the tip (row 44 → north of s = 45).
        assert!(path.iter().any(|p| p.x > 45.0), "from {from}");
        // On water Q is the length of the optimal route, so the path is
        // about that long: measured |len − Q| ≤ 0.5 m (it keeps to the
        // first water row's centers at the tip); bound 2 cells.
        let len: f64 = path.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
        let q0 = ls.value(from);
        assert!((len - q0).abs() < 2.0, "from {from}: len {len} vs Q {q0}");
    }
}

#[test]
fn two_region_slowness() {
    // Rows 0..100 have slowness 1, rows 100..200 slowness 2.
    let mut g = uniform(200, 200, 1.0, 1.0);
    for i in 100..200 {
        for j in 0..200 {
            g.set(i, j, 2.0);
        }
    }
    let src = (170, 50);
    let q = fast_marching(&g, src, Order::Second);
    let sc = g.center(src.0, src.1);
    // Same region, far from the interface: 2 · distance (any path
    // through region 1 costs at least 2·(2·60) > 2·distance here).
    for &(i, j) in &[(150, 80), (190, 20), (170, 150), (130, 10)] {
        let exact = 2.0 * (g.center(i, j) - sc).norm();
        let got = *q.get(i, j);
        // Twice the unit-slowness second-order error bound (0.3 h).
        assert!((got - exact).abs() < 0.6, "({i},{j}): {got} vs {exact}");
    }
    // Straight down the interface normal: 70 cells at 2, 70 at 1. The
    // discrete interface lies between centers 99.5 and 100.5, so the
    // continuum answer 2·70.5 + 69.5 = 210.5 and the discrete 210 differ
    // by half a cell of ΔF; allow that plus the scheme error.
    let got = *q.get(30, 50);
    assert!((got - 210.0).abs() < 0.7, "{got}");
    // A refracted (Snell) path: minimize over the crossing point x on
    // the interface s = 100 by golden-section search.
    let tgt = g.center(30, 150);
    let cost = |x: f64| 2.0 * (sc - Pos::new(100.0, x)).norm() + (Pos::new(100.0, x) - tgt).norm();
    let (mut a, mut b) = (sc.y, tgt.y);
    let r = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..200 {
        let (c, d) = (b - r * (b - a), a + r * (b - a));
        if cost(c) < cost(d) {
            b = d;
        } else {
            a = c;
        }
    }
    let exact = cost(0.5 * (a + b));
    let got = *q.get(30, 150);
    println!("snell: Q {got:.4} exact {exact:.4}");
    // Interface position ambiguity (±0.5 h × ΔF = ±0.5) plus the
    // second-order error at this range (~0.3): 1.0.
    assert!((got - exact).abs() < 1.0, "{got} vs {exact}");
}

#[test]
fn upwind_gradient_next_to_land_ignores_the_land_cells() {
    // Water below row 20, land (slowness 1e6) from row 20 up; goal due
    // east. Half a cell from the shore the bilinear stencil straddles
    // land cells whose upwind gradient is ~1e6, yet |∇Q| stays ≈ 1 and
    // points east.
    let mut slow = Grid::new(40, 80, 1.0, 1.0);
    for r in 20..40 {
        for c in 0..80 {
            slow.set(r, c, 1e6);
        }
    }
    let ls = LevelSet::compute(&slow, Pos::new(10.5, 75.5));
    let g = ls.upwind_gradient(Pos::new(19.9, 30.0));
    assert!((g.norm() - 1.0).abs() < 0.05, "{g:?}");
    assert!(g.y < -0.9, "{g:?}");
}

/// A random map for the tests: `rows × cols` cells of one of a
/// few kinds (uniform, obstacles, slowness levels, smooth, zeros).
fn random_map(rng: &mut Rng, rows: usize, cols: usize, h: f64) -> Grid<f64> {
    let kind = below(rng, 6);
    let levels = [1.0, 2.0, 1e3 + 1.0, 1e6 + 1.0];
    let (fi, fj) = (0.05 + 0.3 * unit(rng), 0.05 + 0.3 * unit(rng));
    let mut g = Grid::new(rows, cols, h, 1.0);
    for i in 0..rows {
        for j in 0..cols {
            let u = unit(rng);
            let v = match kind {
                0 => 1.0,
                1 if u < 0.2 => f64::INFINITY,
                2 => levels[below(rng, 4)],
                3 => 1.5 + (fi * i as f64).sin() * (fj * j as f64).cos(),
                4 if u < 0.1 => [f64::NAN, -1.0, f64::INFINITY][below(rng, 3)],
                4 if u < 0.13 => 0.0,
                5 if u < 0.3 => 1e6 + 1.0,
                _ => 1.0,
            };
            g.set(i, j, v);
        }
    }
    g
}

/// A random local edit of `g`: a disc or rectangle of new values (an
/// obstacle, water, land, scaled slowness, one ulp more, zero), placed
/// anywhere (near the source and on the border included), or the whole
/// grid scaled.
fn random_edit(rng: &mut Rng, g: &Grid<f64>, src: (usize, usize)) -> Grid<f64> {
    let (rows, cols) = (g.rows(), g.cols());
    let mut out = g.clone();
    let (ci, cj) = match below(rng, 4) {
        0 => (src.0.min(rows - 1), src.1.min(cols - 1)),
        1 => ([0, rows - 1][below(rng, 2)], below(rng, cols)),
        _ => (below(rng, rows), below(rng, cols)),
    };
    let rad = [0.0, 1.0, 2.5, 4.0, 8.0, 1e9][below(rng, 6)];
    let what = below(rng, 8);
    let level = [1.0, 2.0, 1e6 + 1.0, 0.5][below(rng, 4)];
    for i in 0..rows {
        for j in 0..cols {
            let (di, dj) = (i as f64 - ci as f64, j as f64 - cj as f64);
            if di * di + dj * dj > rad * rad {
                continue;
            }
            let f = *g.get(i, j);
            let v = match what {
                0 => f64::INFINITY,
                1 => 1.0,
                2 => level,
                3 => f * 2.0,
                4 => f * 0.5,
                5 => f64::from_bits(f.to_bits() + 1),
                6 if below(rng, 4) == 0 => 0.0,
                _ => level * (0.5 + unit(rng)),
            };
            out.set(i, j, v);
        }
    }
    out
}

fn same_bits(a: &Grid<f64>, b: &Grid<f64>) -> bool {
    a.data()
        .iter()
        .zip(b.data())
        .all(|(x, y)| x.to_bits() == y.to_bits())
}

/// What a failed repair must leave: every cell at its old Q (`old`) or at
/// the full march's (`full`), and `failed.changed_q` the number of cells
/// moved from the one to the other, so that the level set's count of
/// changed cells (those left that differ from `full`, plus these) is the
/// count from `old` to `full`. `at` names the case.
fn check_failed(got: &Grid<f64>, old: &Grid<f64>, full: &Grid<f64>, failed: Failed, at: &str) {
    let (mut moved, mut left) = (0, 0);
    for ((g, o), f) in got.data().iter().zip(old.data()).zip(full.data()) {
        let (g, o, f) = (g.to_bits(), o.to_bits(), f.to_bits());
        assert!(g == o || g == f, "{at}: a cell neither old nor new");
        moved += usize::from(g != o);
        left += usize::from(g != f);
    }
    assert_eq!(moved, failed.changed_q, "{at}: {failed:?}");
    let differ = (0..old.len())
        .filter(|&k| old.data()[k].to_bits() != full.data()[k].to_bits())
        .count();
    assert_eq!(left + failed.changed_q, differ, "{at}: {failed:?}");
}

/// A river map for the split tests: a band of water (slowness 1, with
/// near-shore levels) across the grid from west to east, land above and
/// below (`1e6 + 1`), and random islands, lakes, obstacles and bridges,
/// so that the land the march reaches last makes one, two or several
/// parts.
fn river_map(rng: &mut Rng, rows: usize, cols: usize, h: f64) -> Grid<f64> {
    let land = 1e6 + 1.0;
    let mut g = Grid::new(rows, cols, h, land);
    let mid = rows as f64 * (0.3 + 0.4 * unit(rng));
    let half = 1.5 + unit(rng) * rows as f64 * 0.15;
    let (amp, freq) = (unit(rng) * rows as f64 * 0.2, 0.02 + 0.2 * unit(rng));
    for i in 0..rows {
        for j in 0..cols {
            let centre = mid + amp * (freq * j as f64).sin();
            let d = (i as f64 - centre).abs();
            if d < half {
                g.set(i, j, if d + 1.0 >= half { 1e3 + 1.0 } else { 1.0 });
            }
        }
    }
    for _ in 0..below(rng, 6) {
        let (ci, cj) = (below(rng, rows), below(rng, cols));
        let rad = 1.0 + unit(rng) * 4.0;
        let v = [land, 1.0, f64::INFINITY, 2.0, land * 2.0][below(rng, 5)];
        for i in 0..rows {
            for j in 0..cols {
                let (di, dj) = (i as f64 - ci as f64, j as f64 - cj as f64);
                if di * di + dj * dj <= rad * rad {
                    g.set(i, j, v);
                }
            }
        }
    }
    for _ in 0..below(rng, 4) {
        // A water channel one cell wide across the land: the land on its
        // two sides is two cells apart, within the stencil's reach.
        let j = below(rng, cols);
        let width = 1 + usize::from(below(rng, 3) == 0);
        for i in 0..rows {
            for jj in j..(j + width).min(cols) {
                if *g.get(i, jj) == land {
                    g.set(i, jj, 1.0);
                }
            }
        }
    }
    if below(rng, 4) == 0 {
        // A bridge of land across the river: the banks join.
        let j = below(rng, cols);
        for i in 0..rows {
            g.set(i, j, land);
        }
    }
    g
}

/// A map of 6 + up to `extra` rows and columns and a random cell size: a
/// [`random_map`] when `random`, else a [`river_map`].
fn sized_map(rng: &mut Rng, extra: (usize, usize), random: bool) -> Grid<f64> {
    let (rows, cols) = (6 + below(rng, extra.0), 6 + below(rng, extra.1));
    let h = [1.0, 0.5, 0.1][below(rng, 3)];
    if random {
        random_map(rng, rows, cols, h)
    } else {
        river_map(rng, rows, cols, h)
    }
}

#[test]
fn split_march_matches_the_serial_march_bit_for_bit() {
    // River maps and the random maps of the other tests, both orders, 2
    // and 3 threads: the march split into parts marched in parallel gives
    // the serial march's Q and monotone flag exactly, and it does split
    // on most of the river maps.
    use std::sync::atomic::Ordering::Relaxed;
    let rng = &mut seeded(4242);
    let before = march::SPLITS.load(Relaxed);
    let mut rivers = 0;
    for case in 0..240 {
        let random = case % 4 == 3;
        rivers += usize::from(!random);
        let g = sized_map(rng, (60, 90), random);
        let (rows, cols) = (g.rows(), g.cols());
        let src = (below(rng, rows), below(rng, cols));
        let order = [Order::First, Order::Second][below(rng, 2)];
        let threads = 2 + below(rng, 2);
        let (serial, serial_monotone) = march::march_split(&g, src, order, usize::MAX);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let (split, split_monotone) = pool.install(|| march::march_split(&g, src, order, 0));
        assert!(
            same_bits(&serial, &split),
            "case {case}: {rows}×{cols}, {order:?}"
        );
        assert_eq!(serial_monotone, split_monotone, "case {case}");
        let classes = ClassGrid::of(&g);
        if let Some(classes) = classes {
            let (on_classes, _) = pool.install(|| march::march_split(&classes, src, order, 0));
            assert!(same_bits(&serial, &on_classes), "case {case}: classes");
        }
    }
    let splits = march::SPLITS.load(Relaxed) - before;
    assert!(
        splits * 2 > rivers,
        "{splits} splits in {rivers} river maps"
    );
}

#[test]
fn the_march_anatomys_parts_give_the_marchs_bits() {
    // The floor replays the recorded acceptances with no band, the oracle
    // prefetches from the record: both must do the march's work exactly
    // (its values, its relaxations and their candidates in order), or
    // their times bound nothing. River and random maps, obstacles and
    // cut-off cells included.
    let rng = &mut seeded(777);
    for case in 0..60 {
        let g = sized_map(rng, (50, 70), case % 3 == 2);
        let (rows, cols) = (g.rows(), g.cols());
        let src = (below(rng, rows), below(rng, cols));
        let q = fast_marching(&g, src, Order::Second);
        let anatomy = MarchAnatomy::new(&g, src).unwrap();
        let finite = q.data().iter().filter(|v| v.is_finite()).count();
        // Every reached cell but those of the source's exact disc is
        // accepted once, by a pop.
        assert!(anatomy.accepted() < finite, "case {case}");
        assert!(anatomy.accepted() + 81 >= finite, "case {case}");
        let mut relaxed = Vec::new();
        for part in [MarchPart::Full, MarchPart::OraclePrefetch, MarchPart::Floor] {
            march::RELAXED.with(|r| r.set((0, 0)));
            let (got, _) = anatomy.run(part);
            relaxed.push(march::RELAXED.with(|r| r.get()));
            assert!(same_bits(&q, &got), "case {case}: {part:?}");
        }
        // The same relaxations, in the same order, with the same candidates.
        assert!(relaxed[0].0 > 0, "case {case}");
        assert!(
            relaxed.iter().all(|&r| r == relaxed[0]),
            "case {case}: {relaxed:?}"
        );
    }
    assert!(MarchAnatomy::new(&uniform(0, 4, 1.0, 1.0), (0, 0)).is_none());
    assert!(MarchAnatomy::new(&uniform(3, 4, f64::NAN, 1.0), (0, 0)).is_none());
}

#[test]
fn split_repair_matches_the_serial_repair_bit_for_bit() {
    // River maps (and some random maps), both orders, 2 and 3 threads,
    // chains of up to three edits, all too small for the region's limit:
    // the repair split into parts repaired in parallel succeeds exactly
    // when the serial repair does, with its Q, region and count of changed
    // cells exactly; on a failure both leave the same Q, each cell old or
    // new, with exact counts (`check_failed`). It does split on many of the
    // river repairs.
    use std::sync::atomic::Ordering::Relaxed;
    let rng = &mut seeded(4343);
    let before = repair::REPAIR_SPLITS.load(Relaxed);
    let (mut repairs, mut repaired) = (0, 0);
    for case in 0..240 {
        let (rows, cols) = (8 + below(rng, 50), 8 + below(rng, 80));
        let h = [1.0, 0.5, 0.1][below(rng, 3)];
        let mut g = if case % 4 == 3 {
            random_map(rng, rows, cols, h)
        } else {
            river_map(rng, rows, cols, h)
        };
        let src = (below(rng, rows), below(rng, cols));
        let order = [Order::First, Order::Second][below(rng, 2)];
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2 + below(rng, 2))
            .build()
            .unwrap();
        let (mut q, mut monotone) = march(&g, src, order);
        for step in 0..1 + below(rng, 3) {
            let new = if below(rng, 2) == 0 {
                random_edit(rng, &g, src)
            } else {
                // The water of a few columns made slower or faster: Q
                // changes beyond them, and so does the land of both banks.
                let mut new = g.clone();
                let (j0, w) = (below(rng, cols), 1 + below(rng, 4));
                let scale = [2.0, 0.5, 1.5][below(rng, 3)];
                for i in 0..rows {
                    for j in j0..(j0 + w).min(cols) {
                        let f = *g.get(i, j);
                        if f < 1e3 {
                            new.set(i, j, f * scale);
                        }
                    }
                }
                new
            };
            let changed: Vec<usize> = (0..g.len())
                .filter(|&k| g.data()[k].to_bits() != new.data()[k].to_bits())
                .collect();
            let (full, full_monotone) = march(&new, src, order);
            if monotone && !changed.is_empty() {
                repairs += 1;
                let run = |split_min: usize| {
                    let mut rq = q.clone();
                    let new_map = new_map_of(&new);
                    let got = repair::repair_split(
                        rq.data_mut(),
                        &g,
                        &new,
                        (src, order),
                        &changed,
                        new_map,
                        split_min,
                    );
                    (rq, got)
                };
                let (serial_q, serial) = run(usize::MAX);
                let (split_q, split) = pool.install(|| run(0));
                let at = format!("case {case} step {step}: {rows}×{cols} {src:?} {order:?}");
                assert!(same_bits(&serial_q, &split_q), "{at}");
                match (serial, split) {
                    (Ok(a), Ok(b)) => {
                        assert_eq!(a, b, "{at}");
                        assert!(same_bits(&split_q, &full), "{at}");
                        repaired += 1;
                    }
                    (Err(a), Err(b)) => {
                        check_failed(&serial_q, &q, &full, a, &at);
                        check_failed(&split_q, &q, &full, b, &at);
                    }
                    (a, b) => panic!("{at}: serial {a:?}, split {b:?}"),
                }
            }
            (g, q, monotone) = (new, full, full_monotone);
        }
    }
    let splits = repair::REPAIR_SPLITS.load(Relaxed) - before;
    println!("{repairs} repairs, {repaired} succeeded, {splits} split");
    assert!(repaired * 2 > repairs, "{repaired} of {repairs} repaired");
    assert!(
        splits * 4 > repaired,
        "{splits} splits in {repaired} repairs"
    );
}

#[test]
fn a_split_repair_that_finishes_past_the_limit_keeps_its_exact_work() {
    // 300 × 300 (over the limit's 65,536 cells): a river 30 rows wide
    // from west to east, banks of 135 rows, the goal at the east end. The
    // water of four columns three quarters of the way east gets slower:
    // Q changes west of them, on the water and both banks, about 3/4 of
    // the grid. The serial repair gives up at half the grid; split, each
    // bank stays within what is left of the limit, and the finished repair
    // is kept: the full march's Q, bit for bit, from a region past half.
    let (rows, cols) = (300, 300);
    let land = 1e6 + 1.0;
    let mut g = Grid::new(rows, cols, 1.0, land);
    for i in 135..165 {
        for j in 0..cols {
            g.set(i, j, 1.0);
        }
    }
    let src = (150, 298);
    let mut new = g.clone();
    for i in 135..165 {
        for j in 222..226 {
            new.set(i, j, 2.0);
        }
    }
    let (q, monotone) = march(&g, src, Order::Second);
    assert!(monotone);
    let (full, _) = march(&new, src, Order::Second);
    let changed: Vec<usize> = (0..g.len())
        .filter(|&k| g.data()[k].to_bits() != new.data()[k].to_bits())
        .collect();
    let run = |split_min: usize| {
        let mut rq = q.clone();
        let got = repair::repair_split(
            rq.data_mut(),
            &g,
            &new,
            (src, Order::Second),
            &changed,
            new_map_of(&new),
            split_min,
        );
        (rq, got)
    };
    let (serial_q, serial) = run(usize::MAX);
    let failed = serial.expect_err("the serial repair stops at the limit");
    assert_eq!(failed.why, Fallback::Large);
    check_failed(&serial_q, &q, &full, failed, "serial");
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let (split_q, split) = pool.install(|| run(0));
    let (region, changed_q) = split.expect("the split repair finishes");
    assert!(region > g.len() / 2 && region < g.len(), "region {region}");
    assert!(changed_q > g.len() / 2, "{changed_q} changed");
    assert!(same_bits(&split_q, &full));
    // The parts are the components, whatever the number of threads: on
    // one thread and on three the same parts finish, with the same counts.
    for threads in [1, 3] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let (q_t, got) = pool.install(|| run(0));
        assert_eq!(got, Ok((region, changed_q)), "{threads} threads");
        assert!(same_bits(&q_t, &full), "{threads} threads");
    }
}

#[test]
fn repair_matches_the_full_march_bit_for_bit() {
    // Both orders, random maps and edits, chains of up to three edits;
    // the repair must give the full march's Q exactly, and it must
    // actually repair (not fall back) most of the time.
    let rng = &mut seeded(2024);
    let (mut repaired, mut fell_back, mut smaller, mut partial) = (0, 0, 0, 0);
    let mut reasons = std::collections::BTreeMap::new();
    for case in 0..600 {
        let rows = 1 + below(rng, if case % 10 == 0 { 4 } else { 40 });
        let cols = 1 + below(rng, if case % 7 == 0 { 4 } else { 40 });
        let h = [1.0, 0.5, 2.0, 0.1][below(rng, 4)];
        let mut g = random_map(rng, rows, cols, h);
        let src = (below(rng, rows), below(rng, cols));
        let order = [Order::First, Order::Second][case % 2];
        let (mut q, mut monotone) = march(&g, src, order);
        for step in 0..1 + below(rng, 3) {
            let new = random_edit(rng, &g, src);
            let changed: Vec<usize> = (0..g.len())
                .filter(|&k| g.data()[k].to_bits() != new.data()[k].to_bits())
                .collect();
            let (full, full_monotone) = march(&new, src, order);
            if monotone && !changed.is_empty() {
                let mut rq = q.clone();
                match fast_marching_repair(
                    rq.data_mut(),
                    &g,
                    &new,
                    src,
                    order,
                    &changed,
                    new_map_of(&new),
                ) {
                    Ok((region, changed_q)) => {
                        assert!(
                            same_bits(&rq, &full),
                            "case {case} step {step}: {rows}×{cols} {src:?} {order:?}"
                        );
                        assert!(full_monotone, "case {case} step {step}");
                        let differ = (0..g.len())
                            .filter(|&k| q.data()[k].to_bits() != full.data()[k].to_bits())
                            .count();
                        assert_eq!(differ, changed_q, "case {case} step {step}");
                        repaired += 1;
                        smaller += usize::from(region < g.len());
                    }
                    Err(failed) => {
                        check_failed(&rq, &q, &full, failed, &format!("case {case}"));
                        partial += usize::from(failed.changed_q > 0);
                        fell_back += 1;
                        *reasons.entry(failed.why).or_insert(0) += 1;
                    }
                }
            }
            (g, q, monotone) = (new, full, full_monotone);
        }
    }
    println!("repaired {repaired}, fell back {fell_back} {reasons:?} ({partial} after changing Q), region smaller than the grid {smaller}");
    // Measured: 513 repaired, 442 fallbacks for the source disc (edits
    // at the source or of the whole grid), 35 for the order (zeros), 28 of
    // the fallbacks after the repair had changed some Q.
    assert!(repaired >= 450, "{repaired} {fell_back}");
    assert!(smaller > repaired / 2, "{smaller} of {repaired}");
    // Failures after the repair had set some cells are checked too.
    assert!(partial > 0, "{partial}");
}

#[test]
fn negative_zero_slowness_marches_as_zero() {
    // A slowness of −0 once stored a Far cell as +0, which the stencil
    // read as accepted at Q = 0; and a −0 source disc read as not
    // accepted. Now both march exactly as +0.
    let rng = &mut seeded(99);
    for case in 0..50 {
        let (rows, cols) = (1 + below(rng, 30), 1 + below(rng, 30));
        let mut plus = random_map(rng, rows, cols, 1.0);
        let mut minus = plus.clone();
        for k in 0..plus.len() {
            if below(rng, 3) == 0 || case % 5 == 0 {
                plus.data_mut()[k] = 0.0;
                minus.data_mut()[k] = -0.0;
            }
        }
        let src = (below(rng, rows), below(rng, cols));
        for order in [Order::First, Order::Second] {
            let (a, b) = (
                fast_marching(&plus, src, order),
                fast_marching(&minus, src, order),
            );
            assert!(same_bits(&a, &b), "case {case} {order:?}");
        }
    }
}

/// `ls.update(old, new)` against `LevelSet::compute(new, goal)`: Q and
/// gradient grids bit for bit; returns the stats.
fn check_update(ls: &LevelSet, old: &Grid<f64>, new: &Grid<f64>, goal: Pos) -> UpdateStats {
    let (up, stats) = ls.update(old, new);
    let full = LevelSet::compute(new, goal);
    assert!(same_bits(up.q(), full.q()), "{stats:?}");
    let ((us, ue), (fs, fe)) = (up.gradient_grids(), full.gradient_grids());
    assert!(same_bits(&us, &fs), "{stats:?}");
    assert!(same_bits(&ue, &fe), "{stats:?}");
    assert_eq!(up.slowness, full.slowness);
    assert_eq!(up.source, full.source);
    // The cells whose Q changed, also after a failed repair (which had
    // already set some of them).
    assert_eq!(
        stats.changed_q_cells,
        changed_q_cells(ls.q(), full.q()),
        "{stats:?}"
    );
    stats
}

#[test]
fn update_falls_back_and_says_why() {
    let goal = Pos::new(20.5, 20.5);
    let water = uniform(40, 50, 1.0, 1.0);
    let ls = LevelSet::compute(&water, goal);
    let mut island = water.clone();
    island.set(30, 40, f64::INFINITY);
    // A local edit is repaired.
    let stats = check_update(&ls, &water, &island, goal);
    assert_eq!(stats.full_recompute, None);
    assert_eq!(stats.changed_cells, 1);
    assert!(stats.recomputed_cells < water.len() / 2, "{stats:?}");
    assert!(stats.changed_q_cells <= stats.recomputed_cells);
    // Nothing changed: nothing recomputed.
    assert_eq!(
        check_update(&ls, &water, &water, goal),
        UpdateStats::default()
    );
    let reason = |ls: &LevelSet, old: &Grid<f64>, new: &Grid<f64>| {
        check_update(ls, old, new, goal).full_recompute
    };
    // A level set from `from_q` does not know its march.
    let bare = LevelSet::from_q(ls.q().clone());
    assert_eq!(reason(&bare, &water, &island), Some(Fallback::NotMarched));
    // Grids of another size or cell size.
    let small = uniform(40, 49, 1.0, 1.0);
    assert_eq!(reason(&ls, &small, &small), Some(Fallback::Shape));
    let coarse = uniform(40, 50, 2.0, 1.0);
    assert_eq!(reason(&ls, &water, &coarse), Some(Fallback::Shape));
    // `old` is not the map `ls` was computed on.
    assert_eq!(reason(&ls, &island, &water), Some(Fallback::OldMap));
    // An obstacle 4 cells from the source cuts the exact disc.
    let mut near = water.clone();
    near.set(24, 20, f64::INFINITY);
    assert_eq!(reason(&ls, &water, &near), Some(Fallback::SourceDisc));
    // A change in the source's box that leaves the disc as it is (the
    // box corner, 7.07 cells away) is repaired.
    let mut corner = water.clone();
    corner.set(25, 25, 3.0);
    assert_eq!(reason(&ls, &water, &corner), None);
    // Zeros tie Q, so cells are accepted by index, below the previous
    // one: the new march is not monotone...
    let mut zeros = water.clone();
    for i in 30..36 {
        for j in 30..36 {
            zeros.set(i, j, 0.0);
        }
    }
    assert_eq!(reason(&ls, &water, &zeros), Some(Fallback::NewOrder));
    // ... and then the old one is not, when that map is changed again.
    let ls_zeros = LevelSet::compute(&zeros, goal);
    assert!(!ls_zeros.march.unwrap().monotone);
    assert_eq!(reason(&ls_zeros, &zeros, &water), Some(Fallback::OldOrder));
    // On a large grid, a change of Q on most of it gives up at half.
    let goal = Pos::new(128.5, 128.5);
    let open = uniform(256, 256, 1.0, 1.0);
    let ls = LevelSet::compute(&open, goal);
    let mut slower = open.clone();
    for i in 0..256usize {
        for j in 0..256usize {
            if i.abs_diff(128) > 8 || j.abs_diff(128) > 8 {
                slower.set(i, j, 2.0);
            }
        }
    }
    let stats = check_update(&ls, &open, &slower, goal);
    assert_eq!(stats.full_recompute, Some(Fallback::Large));
    assert_eq!(stats.recomputed_cells, 256 * 256);
}

#[test]
fn updates_chain() {
    // Each update's result can be updated again: islands appear one by
    // one, then go; every step is repaired and exact.
    let goal = Pos::new(5.5, 60.5);
    let mut map = uniform(70, 80, 0.5, 1.0);
    let mut ls = LevelSet::compute(&map, goal);
    let spots = [(40, 20), (20, 50), (60, 70), (35, 35)];
    let mut steps: Vec<(usize, usize, f64)> = spots.iter().map(|&(i, j)| (i, j, 1e6)).collect();
    steps.extend(spots.iter().map(|&(i, j)| (i, j, 1.0)));
    for (i0, j0, v) in steps {
        let mut next = map.clone();
        for i in i0..i0 + 4 {
            for j in j0..j0 + 3 {
                next.set(i, j, v);
            }
        }
        let stats = check_update(&ls, &map, &next, goal);
        assert_eq!(stats.full_recompute, None, "{i0},{j0}");
        ls = ls.update(&map, &next).0;
        map = next;
    }
    // Back to open water: the level set is the original, bit for bit.
    let first = LevelSet::compute(&uniform(70, 80, 0.5, 1.0), goal);
    assert!(same_bits(ls.q(), first.q()));
}

/// Q scales with the slowness: at both ends of [`STEP_COST_RANGE`] the
/// march gives the unit-slowness Q times the scale (to rounding), around
/// an obstacle wall, in both orders; a step cost a little past the upper
/// end (where the stencil's squares overflow) does not, which is why the
/// command line refuses it.
#[test]
fn q_scales_exactly_across_the_step_cost_range() {
    let wall = |s: f64| {
        let mut g = uniform(24, 36, 1.0, s);
        for r in 4..20 {
            g.set(r, 18, f64::INFINITY);
        }
        g
    };
    let agrees = |s: f64, order: Order| {
        let unit = fast_marching(&wall(1.0), (0, 0), order);
        let scaled = fast_marching(&wall(s), (0, 0), order);
        unit.data().iter().zip(scaled.data()).all(|(&u, &q)| {
            if u.is_finite() {
                (q / s - u).abs() <= 1e-12 * u.max(1.0)
            } else {
                q == f64::INFINITY
            }
        })
    };
    for order in [Order::First, Order::Second] {
        assert!(agrees(*STEP_COST_RANGE.start(), order), "{order:?}");
        assert!(agrees(*STEP_COST_RANGE.end(), order), "{order:?}");
        assert!(!agrees(1e155, order), "{order:?}");
    }
    let mut g = wall(2.0);
    g.set(0, 1, 7.0);
    assert_eq!(max_passable_slowness(&g), Some(7.0));
    assert_eq!(
        max_passable_slowness(&uniform(2, 2, 1.0, f64::INFINITY)),
        None
    );
}

#[test]
fn a_repair_behind_a_new_island_keeps_its_bands_ladders_shallow() {
    // The benchmark's island (`incr_island_1024`, a 15 m disc of land 250
    // m from the goal on open water). When the cells' entries had a band
    // of their own, its first window was built when it held one island
    // cell (Q ≈ 6.7·10⁵), and the whole water front was then pushed below
    // it: before a rung whose last bucket is spread gave its place to the
    // finer rung, those spreads stacked up to 330 rungs, each push going
    // through 180 of them on average (a fifth of the repair's time), and
    // 20 after. With the sentinels and events in the same band, its first
    // window spans their old keys too, and the ladder is 1 rung deep.
    use std::sync::atomic::Ordering::Relaxed;
    let n = 1024;
    let old = Grid::new(n, n, 1.0, 1.0);
    let goal = Pos::new(400.5, 500.5);
    let mut new = old.clone();
    let center = Pos::new(650.5, 500.5);
    for i in 0..n {
        for j in 0..n {
            if (new.center(i, j) - center).norm() <= 7.5 {
                new.set(i, j, 1e6);
            }
        }
    }
    let mut ls = LevelSet::compute(&old, goal);
    repair::DEEPEST.store(0, Relaxed);
    let stats = ls.update_in_place(&old, &new);
    assert_eq!(stats.full_recompute, None);
    assert!(stats.recomputed_cells > 90_000, "{stats:?}");
    let deepest = repair::DEEPEST.load(Relaxed);
    println!("deepest ladder {deepest}");
    assert!(deepest <= 32, "a ladder of {deepest} rungs");
}
