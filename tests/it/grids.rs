//! The value layers (`world/values/**`): the riverine run recorded into
//! memory, decoded, and the numbers the viewer would show on hover compared
//! with the simulation's own grids.

use std::collections::{BTreeMap, BTreeSet};

use crate::decode::{decode, Decoded};
use rhplan::config::Scenario;
use rhplan::paths;
use rhplan::sim::{self, RunOptions, Simulation, Summary};
use rhplan::viz::grids::MAX_TEXTURE_PX;
use rhplan::viz::{sinks, RerunObserver, Scenery};

use rhplan::viz::grids::{MASS_STEPS, Q_LAND_BITS, Q_WATER_BITS};

/// Q's relative rounding error on the level set's water (2⁻¹¹) and on land.
const Q_WATER_REL: f64 = 1.0 / (2u64 << Q_WATER_BITS) as f64;
const Q_LAND_REL: f64 = 1.0 / (2u64 << Q_LAND_BITS) as f64;
/// A mass's rounding error: half a step.
const MASS_TOL: f64 = 0.5 / MASS_STEPS as f64 + 1e-9;
/// Water at or above this Q is cut off from the goal (as the level-set
/// picture draws it).
const Q_CUT_OFF: f64 = 1e5;

fn record_riverine() -> (Simulation, Summary, Decoded) {
    let scenario = Scenario::builtin("riverine").unwrap();
    let assets = scenario.load_assets().unwrap();
    let (mut sim, scenery) = Scenery::simulation(scenario, assets).unwrap();
    let (rec, storage) = sinks::memory_stream().unwrap();
    let mut obs = RerunObserver::new(rec, scenery);
    let summary = sim::run(&mut sim, &mut obs, RunOptions::default());
    assert!(obs.error().is_none(), "{:?}", obs.error());
    drop(obs);
    (sim, summary, decode(storage.take()))
}

/// Stored units per value, read back from a tile's channel type: the
/// masses are bytes of 1/MASS_STEPS (whole percent), the rest values.
fn meter(img: &rhplan::rrd::LoggedImage) -> f64 {
    match img.datatype {
        rerun::datatypes::ChannelDatatype::U8 => MASS_STEPS as f64,
        _ => 1.0,
    }
}

/// The tiles of a layer: entity path → (images in log order, placement).
fn tiles<'a>(rec: &'a Decoded, layer: &str) -> Vec<&'a String> {
    let prefix = format!("{layer}/tile_");
    rec.value_images
        .keys()
        .filter(|p| p.starts_with(&prefix))
        .collect()
}

/// A layer as the viewer shows it at the end of the run: the last image of
/// each tile painted at its placement, in view pixels (x east, y from the
/// north edge; one pixel per meter on riverine, checked).
fn assemble(rec: &Decoded, layer: &str, w: usize, h: usize) -> Vec<f64> {
    let mut out = vec![f64::NAN; w * h];
    for path in tiles(rec, layer) {
        let img = rec.value_images[path].last().unwrap();
        let pl = rec.placements[path];
        let t = pl.translation.expect("each tile is placed");
        assert_eq!(pl.scale, Some([1.0, 1.0, 1.0]), "{path}");
        let (x0, y0) = (t[0] as usize, t[1] as usize);
        assert_eq!([x0 as f32, y0 as f32, 0.0], t, "{path}");
        for y in 0..img.height {
            for x in 0..img.width {
                let k = (y0 + y as usize) * w + x0 + x as usize;
                assert!(
                    out[k].is_nan(),
                    "{path} overlaps another tile at ({x}, {y})"
                );
                // What the viewer shows on hover, in the value's units.
                out[k] = img.value(x, y).unwrap() / meter(img);
            }
        }
    }
    out
}

#[test]
fn the_value_layers_hold_q_the_risk_and_the_masses_tiled_and_logged_when_they_change() {
    let (sim, summary, rec) = record_riverine();
    let q = sim.level_set().q();
    let (rows, cols) = (q.rows(), q.cols());
    assert_eq!(q.cell(), 1.0, "riverine has 1 m cells");
    let at = |grid: &[f64], (y, x): (usize, usize)| grid[y * cols + x];
    // Grid cell (r, c) is view pixel (y, x) = (rows − 1 − r, c): the view's
    // y is meters south of the north edge.
    let cell_pixel = |r: usize, c: usize| (rows - 1 - r, c);

    // Every tile within the texture limit; the layers cover the map once.
    for layer in paths::REQUIRED_TILED {
        assert!(!tiles(&rec, layer).is_empty(), "no tiles at {layer}");
        for path in tiles(&rec, layer) {
            for img in &rec.value_images[path] {
                assert!(
                    img.width as usize <= MAX_TEXTURE_PX && img.height as usize <= MAX_TEXTURE_PX,
                    "{path}: {}×{}",
                    img.width,
                    img.height
                );
            }
        }
    }

    // Q: the last logged Q is the simulation's final one, within 2⁻¹¹
    // below the price of one land cell (all water a route takes) and 2⁻⁵
    // above, finite wherever Q is (f16 made every Q above 65504, the
    // land's, +∞).
    let stored_q = assemble(&rec, paths::VALUES_Q, cols, rows);
    let land_cell = rhplan::viz::grids::land_cell_price(&sim);
    assert!(land_cell > 1e6, "{land_cell}");
    let (mut max_fine, mut max_coarse, mut above_f16) = (0f64, 0f64, 0usize);
    for r in 0..rows {
        for c in 0..cols {
            let (v, s) = (*q.get(r, c), at(&stored_q, cell_pixel(r, c)));
            if v.is_infinite() {
                assert_eq!(s, f64::INFINITY, "unreachable at ({r}, {c})");
                continue;
            }
            assert!(s.is_finite(), "Q {v} at ({r}, {c}) shows as {s}");
            above_f16 += usize::from(v > 65504.0);
            let rel = if v == 0.0 {
                s.abs()
            } else {
                ((s - v) / v).abs()
            };
            if v < land_cell {
                max_fine = max_fine.max(rel);
            } else {
                max_coarse = max_coarse.max(rel);
            }
            if sim.layers().is_level_set_water(r, c) && v < Q_CUT_OFF {
                assert!(v < land_cell, "water Q {v} at ({r}, {c})");
            }
        }
    }
    println!(
        "Q: max relative error {max_fine:.3e} below {land_cell:e}, {max_coarse:.3e} above; \
         {above_f16} cells above f16's 65504"
    );
    assert!(above_f16 > 100_000, "riverine's land Q is above 65504");
    assert!(max_fine <= Q_WATER_REL, "{max_fine}");
    assert!(max_coarse <= Q_LAND_REL, "{max_coarse}");
    let goal = sim.setup().mission.goal;
    let start = sim.setup().mission.start;
    let (gr, gc) = q.cell_of(goal).unwrap();
    let q_goal = at(&stored_q, cell_pixel(gr, gc));
    // The goal cell holds 0, the smallest Q anywhere.
    assert_eq!((q_goal, *q.get(gr, gc)), (0.0, 0.0));
    assert!(stored_q.iter().all(|&v| v >= 0.0), "Q below the goal's");
    let (sr, sc) = q.cell_of(start).unwrap();
    let q_start = at(&stored_q, cell_pixel(sr, sc));
    assert!(*q.get(sr, sc) > 1000.0, "{}", q.get(sr, sc));
    assert!(
        (q_start - q.get(sr, sc)).abs() <= Q_WATER_REL * q.get(sr, sc),
        "stored {q_start}, Q {}",
        q.get(sr, sc)
    );

    // q: the final risk map, exactly (f32).
    let stored_risk = assemble(&rec, paths::VALUES_RISK, cols, rows);
    let risk = &sim.layers().q;
    for r in 0..rows {
        for c in 0..cols {
            assert_eq!(at(&stored_risk, cell_pixel(r, c)), risk.at(r, c));
        }
    }
    let cost = sim.setup().cost;
    // A land cell the prior did not have (newly sensed shore), and open water
    // at the start.
    let belief = sim.belief();
    let shore = (0..rows * cols)
        .map(|k| belief.land().shape().rc(k))
        .find(|&(r, c)| belief.is_land(r, c) && !belief.prior_land(r, c))
        .expect("the run sensed shore the prior lacks");
    assert_eq!(at(&stored_risk, cell_pixel(shore.0, shore.1)), cost.land);
    assert_eq!(cost.land, 1e6);
    assert_eq!(at(&stored_risk, cell_pixel(sr, sc)), 0.0);
    let distinct: BTreeSet<u64> = stored_risk.iter().map(|v| v.to_bits()).collect();
    assert_eq!(distinct.len(), 3, "q takes 0, 1e3 and 1e6");

    // The masses: the final belief within half a step of 1/MASS_STEPS,
    // summing to 1 within three.
    let land = assemble(&rec, paths::VALUES_LAND, cols, rows);
    let water = assemble(&rec, paths::VALUES_WATER, cols, rows);
    let unknown = assemble(&rec, paths::VALUES_UNKNOWN, cols, rows);
    for r in 0..rows {
        for c in 0..cols {
            let m = belief.mass(r, c);
            let k = cell_pixel(r, c);
            let stored = [at(&land, k), at(&water, k), at(&unknown, k)];
            for (s, v) in stored.iter().zip([m.land, m.water, m.unknown]) {
                assert!((s - v as f64).abs() <= MASS_TOL, "({r}, {c}): {s} vs {v}");
            }
            let sum: f64 = stored.iter().sum();
            assert!((sum - 1.0).abs() <= 3.0 * MASS_TOL, "({r}, {c}): sum {sum}");
        }
    }
    let m = belief.mass(shore.0, shore.1);
    assert!(m.land > 0.5, "{m:?}");

    // Updates re-log only what changed: the first log holds every tile,
    // later ones (a scan's neighborhood, a repaired part of Q) fewer.
    for layer in paths::REQUIRED_TILED {
        let all = tiles(&rec, layer);
        let mut per_step: BTreeMap<i64, usize> = BTreeMap::new();
        for path in &all {
            for img in &rec.value_images[*path] {
                *per_step.entry(img.step).or_default() += 1;
            }
        }
        let (&first, &n0) = per_step.iter().next().unwrap();
        assert_eq!((first, n0), (0, all.len()), "{layer}: {per_step:?}");
        let later: Vec<usize> = per_step.range(1..).map(|(_, &n)| n).collect();
        assert!(!later.is_empty(), "{layer}: never re-logged");
        assert!(
            later.iter().all(|&n| n < all.len()),
            "{layer}: a full re-log after the start: {per_step:?}"
        );
        println!(
            "{layer}: {} tiles; re-logged at {} moments, {} tiles in all (max {})",
            all.len(),
            later.len(),
            later.iter().sum::<usize>(),
            later.iter().max().unwrap()
        );
    }
    // Q is re-logged at the updates only.
    let q_steps: BTreeSet<i64> = tiles(&rec, paths::VALUES_Q)
        .iter()
        .flat_map(|p| rec.value_images[*p].iter().map(|i| i.step))
        .collect();
    assert_eq!(
        q_steps.len(),
        1 + summary.level_set_updates as usize,
        "{q_steps:?}"
    );
}
