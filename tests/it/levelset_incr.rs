//! `LevelSet::update` (the exact incremental repair of the level set)
//! against `LevelSet::compute` on the new map: random maps and edits
//! (proptest), and the built-in riverine scenario's shore and island edits.

use proptest::prelude::*;
use rhplan::config::Scenario;
use rhplan::grid::{Grid, Pos};
use rhplan::levelset::{ClassGrid, Fallback, LevelSet, UpdateStats};
use rhplan::map::Layers;
use rhplan::rng::{below, seeded, unit};

/// Slowness of land at the default level-set risk (`1 + 1e6`).
const LAND: f64 = 1e6 + 1.0;

/// How the cells of a random map are drawn.
#[derive(Clone, Copy, Debug)]
enum MapKind {
    /// Slowness 1 everywhere.
    Uniform,
    /// A smooth field between 0.5 and 2.5.
    Smooth,
    /// Water (1) with 15% obstacles (`+∞`).
    Obstacles,
    /// Water, near-shore (1001) and land (`1 + 1e6`) cells at random.
    Levels,
    /// A meandering water channel in finite land, with an island.
    Channel,
}

/// A `rows × cols` map of cell `h` of kind `kind`.
fn map(kind: MapKind, rows: usize, cols: usize, h: f64, seed: u64) -> Grid<f64> {
    let rng = &mut seeded(seed);
    let (fi, fj) = (0.05 + 0.3 * unit(rng), 0.05 + 0.3 * unit(rng));
    let mut g = Grid::new(rows, cols, h, 1.0);
    for i in 0..rows {
        for j in 0..cols {
            let u = unit(rng);
            let v = match kind {
                MapKind::Uniform => 1.0,
                MapKind::Smooth => 1.5 + (fi * i as f64).sin() * (fj * j as f64).cos(),
                MapKind::Obstacles if u < 0.15 => f64::INFINITY,
                MapKind::Obstacles => 1.0,
                MapKind::Levels => [1.0, 1.0, 1001.0, LAND][below(rng, 4)],
                MapKind::Channel => {
                    let center = cols as f64 * (0.5 + 0.25 * (fi * i as f64).sin());
                    let island = (i as f64 - rows as f64 / 2.0).abs() < 3.0
                        && (j as f64 - center).abs() < 2.0;
                    if (j as f64 - center).abs() < cols as f64 / 5.0 && !island {
                        1.0
                    } else {
                        LAND
                    }
                }
            };
            g.set(i, j, v);
        }
    }
    g
}

/// Where an edit is centered.
#[derive(Clone, Copy, Debug)]
enum Place {
    /// At fractions of the grid's extent.
    Anywhere(f64, f64),
    /// At this offset (cells) from the goal cell.
    NearGoal(i32, i32),
    /// On one of the four borders, at a fraction along it.
    Border(u8, f64),
}

/// What an edit writes into its cells.
#[derive(Clone, Copy, Debug)]
enum Change {
    /// An obstacle (`+∞`).
    Obstacle,
    /// Finite land.
    Land,
    /// Open water (removes obstacles and land).
    Water,
    /// The slowness times this factor.
    Scale(f64),
    /// The next larger `f64` (the smallest change there is).
    Ulp,
    /// Random values in `[0.5, 3)`.
    Noise,
}

/// A local edit: every cell within `radius` cells of the center (all of
/// them for `radius = None`, the "touching everything" edit).
#[derive(Clone, Copy, Debug)]
struct Edit {
    place: Place,
    radius: Option<f64>,
    change: Change,
}

/// `g` with `edit` applied around goal cell `goal`.
fn apply(g: &Grid<f64>, goal: (usize, usize), edit: Edit, seed: u64) -> Grid<f64> {
    let (rows, cols) = (g.rows(), g.cols());
    let clamp = |v: i64, n: usize| v.clamp(0, n as i64 - 1) as usize;
    let (ci, cj) = match edit.place {
        Place::Anywhere(a, b) => (
            clamp((a * rows as f64) as i64, rows),
            clamp((b * cols as f64) as i64, cols),
        ),
        Place::NearGoal(di, dj) => (
            clamp(goal.0 as i64 + di as i64, rows),
            clamp(goal.1 as i64 + dj as i64, cols),
        ),
        Place::Border(side, t) => {
            let (along_r, along_c) = (
                clamp((t * rows as f64) as i64, rows),
                clamp((t * cols as f64) as i64, cols),
            );
            match side % 4 {
                0 => (0, along_c),
                1 => (rows - 1, along_c),
                2 => (along_r, 0),
                _ => (along_r, cols - 1),
            }
        }
    };
    let rng = &mut seeded(seed);
    let mut out = g.clone();
    for i in 0..rows {
        for j in 0..cols {
            let (di, dj) = (i as f64 - ci as f64, j as f64 - cj as f64);
            if edit.radius.is_some_and(|r| di * di + dj * dj > r * r) {
                continue;
            }
            let f = *g.get(i, j);
            let v = match edit.change {
                Change::Obstacle => f64::INFINITY,
                Change::Land => LAND,
                Change::Water => 1.0,
                Change::Scale(s) => f * s,
                Change::Ulp => f64::from_bits(f.to_bits() + 1),
                Change::Noise => 0.5 + 2.5 * unit(rng),
            };
            out.set(i, j, v);
        }
    }
    out
}

/// Largest `|a − b| / max(|a|, |b|)` over the cells (0 where both are equal,
/// `+∞` where only one is infinite).
fn max_relative_difference(a: &Grid<f64>, b: &Grid<f64>) -> f64 {
    a.data()
        .iter()
        .zip(b.data())
        .map(|(&x, &y)| {
            if x == y {
                0.0
            } else if x.is_finite() && y.is_finite() {
                (x - y).abs() / x.abs().max(y.abs())
            } else {
                f64::INFINITY
            }
        })
        .fold(0.0, f64::max)
}

/// Cells where `a` and `b` differ bit for bit.
fn differing_bits(a: &Grid<f64>, b: &Grid<f64>) -> usize {
    a.data()
        .iter()
        .zip(b.data())
        .filter(|(x, y)| x.to_bits() != y.to_bits())
        .count()
}

/// Asserts that `up` equals `full` as a level set: Q (bit for bit, and
/// within 1e-9 relative), the gradient grids, and `value` and `gradient` at
/// `samples` points (on centers, edges and corners of cells).
fn assert_same_level_set(up: &LevelSet, full: &LevelSet, samples: &[Pos], what: &str) {
    let rel = max_relative_difference(up.q(), full.q());
    assert!(rel <= 1e-9, "{what}: max relative difference of Q {rel:e}");
    let diff = differing_bits(up.q(), full.q());
    assert_eq!(diff, 0, "{what}: {diff} cells of Q differ in their bits");
    let ((us, ue), (fs, fe)) = (up.gradient_grids(), full.gradient_grids());
    assert_eq!(differing_bits(&us, &fs), 0, "{what}: ∂Q/∂s");
    assert_eq!(differing_bits(&ue, &fe), 0, "{what}: ∂Q/∂e");
    assert_eq!(up.source(), full.source(), "{what}");
    for &p in samples {
        let (a, b) = (up.value(p), full.value(p));
        assert_eq!(a.to_bits(), b.to_bits(), "{what}: value at {p}: {a} vs {b}");
        let (ga, gb) = (up.gradient(p), full.gradient(p));
        assert!(
            ga.x.to_bits() == gb.x.to_bits() && ga.y.to_bits() == gb.y.to_bits(),
            "{what}: gradient at {p}: {ga} vs {gb}"
        );
    }
}

/// Sample points over the grid of `g`: `n` pseudo-random ones.
fn samples(g: &Grid<f64>, n: usize, seed: u64) -> Vec<Pos> {
    let rng = &mut seeded(seed);
    let ext = g.extent();
    (0..n)
        .map(|_| Pos::new(unit(rng) * ext.x, unit(rng) * ext.y))
        .collect()
}

fn map_kind() -> impl Strategy<Value = MapKind> {
    prop_oneof![
        Just(MapKind::Uniform),
        Just(MapKind::Smooth),
        Just(MapKind::Obstacles),
        Just(MapKind::Levels),
        Just(MapKind::Channel),
    ]
}

fn edit() -> impl Strategy<Value = Edit> {
    let place = prop_oneof![
        4 => (0.0..1.0f64, 0.0..1.0f64).prop_map(|(a, b)| Place::Anywhere(a, b)),
        1 => (-8..=8i32, -8..=8i32).prop_map(|(a, b)| Place::NearGoal(a, b)),
        1 => (0..4u8, 0.0..1.0f64).prop_map(|(s, t)| Place::Border(s, t)),
    ];
    let radius = prop_oneof![
        8 => (0.0..9.0f64).prop_map(Some),
        1 => Just(None),
    ];
    let change = prop_oneof![
        Just(Change::Obstacle),
        Just(Change::Land),
        Just(Change::Water),
        prop_oneof![Just(0.5), Just(2.0), Just(1.25)].prop_map(Change::Scale),
        Just(Change::Ulp),
        Just(Change::Noise),
    ];
    (place, radius, change).prop_map(|(place, radius, change)| Edit {
        place,
        radius,
        change,
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 192, ..ProptestConfig::default() })]

    /// Random maps and goals, chains of one to three random local edits:
    /// each `update` (of the previous update's result) equals `compute` on
    /// the new map, whether it repaired or fell back. Where both maps have
    /// at most 256 values, `update_classes` on their palettes does the
    /// same, with the same stats.
    #[test]
    fn update_equals_compute_on_random_edits(
        kind in map_kind(),
        rows in 1usize..48,
        cols in 1usize..48,
        h in prop_oneof![Just(1.0), Just(0.5), Just(2.0)],
        seed in any::<u64>(),
        goal in (0.0..1.0f64, 0.0..1.0f64),
        edits in prop::collection::vec(edit(), 1..4),
    ) {
        let mut g = map(kind, rows, cols, h, seed);
        let goal = Pos::new(goal.0 * g.extent().x, goal.1 * g.extent().y);
        let goal_cell = g.cell_of(goal).unwrap_or((rows - 1, cols - 1));
        let pts = samples(&g, 64, seed ^ 1);
        let mut ls = LevelSet::compute(&g, goal);
        let of = |g: &Grid<f64>| ClassGrid::of(g).map(|c| LevelSet::compute_classes(c, goal));
        let mut lc = of(&g);
        for (n, &e) in edits.iter().enumerate() {
            let new = apply(&g, goal_cell, e, seed.wrapping_add(n as u64));
            let (up, stats) = ls.update(&g, &new);
            let full = LevelSet::compute(&new, goal);
            assert_same_level_set(&up, &full, &pts, &format!("edit {n} {e:?}: {stats:?}"));
            match (&mut lc, ClassGrid::of(&new)) {
                (Some(l), Some(c)) => {
                    let sc = l.update_classes(c);
                    assert_same_level_set(l, &full, &pts, &format!("classes, edit {n} {e:?}"));
                    prop_assert_eq!(sc, stats);
                }
                _ => lc = of(&new),
            }
            prop_assert!(stats.recomputed_cells <= g.len());
            if stats.full_recompute.is_none() {
                prop_assert!(stats.changed_q_cells <= stats.recomputed_cells);
            }
            (g, ls) = (new, up);
        }
    }
}

/// The built-in riverine scenario: its goal and level-set slowness on the
/// prior map, and the truth map.
fn riverine() -> (Pos, Layers, Grid<bool>, Grid<bool>) {
    let s = Scenario::builtin("riverine").unwrap();
    let assets = s.load_assets().unwrap();
    let layers = Layers::new(&assets.prior, s.cost, s.vehicle.speed).with_goal(s.goal());
    (s.goal(), layers, assets.prior, assets.truth)
}

/// The prior with the truth copied in within `radius` meters of `center`.
fn with_truth_near(prior: &Grid<bool>, truth: &Grid<bool>, center: Pos, radius: f64) -> Grid<bool> {
    let mut out = prior.clone();
    for (k, v) in out.data_mut().iter_mut().enumerate() {
        let (r, c) = prior.rc(k);
        if (prior.center(r, c) - center).norm() <= radius {
            *v = *truth.get(r, c);
        }
    }
    out
}

/// Updates the riverine level set from the prior to `land` and checks it
/// against a full compute, on the f64 maps and on the layers' palettes
/// (what a run marches on); returns the stats.
fn riverine_update(goal: Pos, prior: &Layers, land: &Grid<bool>) -> UpdateStats {
    let old = prior.slowness();
    let layers = Layers::new(land, *prior.params(), prior.speed()).with_goal(goal);
    let new = layers.slowness();
    let ls = LevelSet::compute(&old, goal);
    let (up, stats) = ls.update(&old, &new);
    let full = LevelSet::compute(&new, goal);
    let pts = samples(&new, 2000, 7);
    assert_same_level_set(&up, &full, &pts, &format!("{stats:?}"));
    let (old_c, new_c) = (
        prior.slowness_classes().unwrap(),
        layers.slowness_classes().unwrap(),
    );
    assert!(old_c.to_grid() == old && new_c.to_grid() == new);
    let mut lc = LevelSet::compute_classes(old_c, goal);
    assert_eq!(lc.update_classes(new_c), stats);
    assert_same_level_set(&lc, &full, &pts, "classes");
    println!("{stats:?} of {} cells", new.len());
    stats
}

#[test]
fn riverine_shore_edit_at_the_junction_is_exact() {
    // The shore the vehicle senses at its first failed check (step 71, at
    // about (329, 545)): the truth within 80 m of there closes the prior's
    // shortcut, which changes Q upstream of it.
    let (goal, layers, prior, truth) = riverine();
    let land = with_truth_near(&prior, &truth, Pos::new(329.0, 545.0), 80.0);
    let stats = riverine_update(goal, &layers, &land);
    assert_eq!(stats.full_recompute, None);
    assert!(stats.changed_cells > 1000, "{stats:?}");
    // Measured: 1552 cells changed, 181,188 recomputed, 180,219 of the
    // 1,020,000 cells change Q.
    assert!(stats.changed_q_cells > 100_000, "{stats:?}");
}

#[test]
fn riverine_island_edit_is_exact() {
    // The island at (228, 1150) that the prior lacks, 400 m upstream of
    // the goal. Every route from upstream passes it, so Q changes along
    // the whole river upstream: measured 1007 cells changed, 288,433
    // recomputed, 281,471 change Q.
    let (goal, layers, prior, truth) = riverine();
    let land = with_truth_near(&prior, &truth, Pos::new(228.0, 1150.0), 40.0);
    let stats = riverine_update(goal, &layers, &land);
    assert_eq!(stats.full_recompute, None);
    assert!(stats.changed_cells > 500, "{stats:?}");
    assert!(stats.changed_q_cells > 100_000, "{stats:?}");
}

#[test]
fn riverine_whole_truth_is_exact() {
    // Prior → truth changes Q on 94% of the cells: the repair gives up at
    // half of the grid and recomputes in full. (Without that limit it
    // repaired exactly too: 962,020 cells recomputed.)
    let (goal, layers, _, truth) = riverine();
    let stats = riverine_update(goal, &layers, &truth);
    assert_eq!(stats.full_recompute, Some(Fallback::Large));
    assert!(stats.changed_q_cells > 900_000, "{stats:?}");
}
