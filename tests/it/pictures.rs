//! The picture layers as tiles (`viz::pictures`): an update re-logs only the
//! tiles that changed, and a map wider than the viewer's texture limit is
//! recorded in tiles that cover it, with an overview, and replays.

use std::collections::BTreeMap;

use rhplan::paths;
use rhplan::viz::grids::MAX_TEXTURE_PX;
use rhplan::viz::pictures::{parse_tile, Picture, OVERVIEW, PICTURE_TILE_PX};
use rhplan::viz::sinks;

use crate::workflow::call;

/// Rows of EncodedImages per entity below `layer`, by the name below it.
fn images_below(rec: &rhplan::rrd::Recording, layer: &str) -> BTreeMap<String, usize> {
    rec.pictures
        .iter()
        .filter_map(|(p, v)| {
            let name = p.strip_prefix(layer)?.strip_prefix('/')?;
            Some((name.to_owned(), v.len()))
        })
        .collect()
}

#[test]
fn an_update_relogs_only_the_tiles_that_changed_and_the_overview() {
    let (w, h) = (5000usize, 1200usize);
    let mut img = image::RgbaImage::from_fn(w as u32, h as u32, |x, y| {
        image::Rgba([(x % 200) as u8, (y % 150) as u8, 90, 200])
    });
    let (rec, storage) = sinks::memory_stream().unwrap();
    let mut pic = Picture::new(paths::MAP_BELIEF, w, h, 0.5, 3.0);
    assert_eq!(pic.tiles().len(), 3);
    let rgba = image::ExtendedColorType::Rgba8;
    let mut logged = Vec::new();
    for step in 0..4 {
        rec.set_time_sequence(paths::STEP, step);
        match step {
            // One pixel of the middle tile (columns 2048..4096).
            1 => img.put_pixel(3000, 700, image::Rgba([1, 2, 3, 4])),
            // A pixel on each side of the first tile boundary.
            3 => {
                img.put_pixel(2047, 0, image::Rgba([0; 4]));
                img.put_pixel(2048, 0, image::Rgba([0; 4]));
            }
            _ => {} // 2: nothing changed
        }
        logged.push(pic.log(&rec, img.as_raw(), rgba, false).unwrap());
    }
    assert_eq!(logged, [3, 1, 0, 2]);
    rec.flush_blocking().unwrap();
    drop(rec);
    let d = rhplan::rrd::decode(storage.take());
    let rows = images_below(&d, paths::MAP_BELIEF);
    let want: BTreeMap<String, usize> = [
        ("tile_0_0", 2),
        ("tile_0_1", 3),
        ("tile_0_2", 1),
        (OVERVIEW, 3),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_owned(), v))
    .collect();
    assert_eq!(rows, want);
    // The overview is logged at the steps where some tile changed.
    let steps: Vec<i64> = d.pictures[&format!("{}/{OVERVIEW}", paths::MAP_BELIEF)]
        .iter()
        .map(|p| p.step)
        .collect();
    assert_eq!(steps, [0, 1, 3]);
}

/// `Picture::log_tiles` (pixels computed per tile, only the tiles and overview
/// blocks within the changed window rebuilt) logs exactly what `log` of the
/// whole picture logs: the same tiles at the same steps, the same PNG bytes,
/// the same overview.
#[test]
fn logging_from_pixels_within_a_window_equals_logging_the_whole_picture() {
    let (w, h) = (5000usize, 1200usize);
    let mut img = image::RgbaImage::from_fn(w as u32, h as u32, |x, y| {
        image::Rgba([
            (x % 200) as u8,
            (y % 150) as u8,
            (x * y % 7) as u8,
            (x % 3 * 80) as u8,
        ])
    });
    let (whole, whole_storage) = sinks::memory_stream().unwrap();
    let (parts, parts_storage) = sinks::memory_stream().unwrap();
    let mut a = Picture::new(paths::MAP_BELIEF, w, h, 0.5, 3.0);
    let mut b = Picture::new(paths::MAP_BELIEF, w, h, 0.5, 3.0);
    let rgba = image::ExtendedColorType::Rgba8;
    // Changes, each with the window the caller promises holds them: one
    // pixel of the middle tile, a block across the first tile boundary and
    // an overview block boundary, nothing.
    type Change = (Vec<(u32, u32)>, Option<[usize; 4]>);
    let changes: [Change; 4] = [
        (vec![], None),
        (vec![(3000, 700)], Some([2990, 690, 3010, 710])),
        (
            (2040..2056)
                .flat_map(|x| (0..5).map(move |y| (x, y)))
                .collect(),
            Some([2040, 0, 2056, 5]),
        ),
        (vec![], Some([10, 10, 11, 11])),
    ];
    let mut counts = Vec::new();
    for (step, (pixels, within)) in changes.iter().enumerate() {
        for &(x, y) in pixels {
            img.put_pixel(x, y, image::Rgba([1, 2, 3, 200]));
        }
        whole.set_time_sequence(paths::STEP, step as i64);
        parts.set_time_sequence(paths::STEP, step as i64);
        let n = a.log(&whole, img.as_raw(), rgba, false).unwrap();
        let pixel = |x: usize, y: usize| img.get_pixel(x as u32, y as u32).0;
        let tile = |t: &rhplan::viz::grids::Tile, raw: &mut Vec<u8>| {
            for y in t.y0..t.y0 + t.h {
                for x in t.x0..t.x0 + t.w {
                    raw.extend_from_slice(&pixel(x, y));
                }
            }
        };
        let m = b
            .log_tiles(&parts, tile, &pixel, *within, false, true)
            .unwrap();
        counts.push((n, m));
        assert!(a.last_logged() == b.last_logged(), "step {step}");
    }
    assert_eq!(counts, [(3, 3), (1, 1), (2, 2), (0, 0)]);
    let decoded = |rec: rerun::RecordingStream, st: rerun::sink::MemorySinkStorage| {
        rec.flush_blocking().unwrap();
        drop(rec);
        rhplan::rrd::decode(st.take())
    };
    let (da, db) = (decoded(whole, whole_storage), decoded(parts, parts_storage));
    // What was logged where and when, with the encoded sizes (the tiles'
    // bytes are compared above; the overview's size stands for its bytes).
    let logged = |d: &rhplan::rrd::Recording| -> BTreeMap<String, Vec<(i64, u32, u32, usize)>> {
        d.pictures
            .iter()
            .filter(|(p, _)| p.starts_with(paths::MAP_BELIEF))
            .map(|(p, v)| {
                let rows = v.iter().map(|x| (x.step, x.width, x.height, x.bytes));
                (p.clone(), rows.collect())
            })
            .collect()
    };
    let (la, lb) = (logged(&da), logged(&db));
    assert_eq!(la, lb);
    assert_eq!(la[&format!("{}/{OVERVIEW}", paths::MAP_BELIEF)].len(), 3);
}

/// A 5000 × 1200 px river, west to east, on 1 m cells.
fn wide_scenario(dir: &std::path::Path) -> std::path::PathBuf {
    let (w, h) = (5000u32, 1200u32);
    let centre = |x: u32| 600.0 + 300.0 * (x as f64 / 2500.0 * std::f64::consts::TAU).sin();
    let img = image::RgbImage::from_fn(w, h, |x, y| {
        if (y as f64 - centre(x)).abs() < 150.0 {
            image::Rgb([30, 60, 140])
        } else {
            image::Rgb([40, 120, 40])
        }
    });
    img.save(dir.join("river.png")).unwrap();
    let start_n = h as f64 - centre(100);
    let goal_n = h as f64 - centre(4900);
    let toml = format!(
        "name = \"wide\"\n[map]\nimagery = \"river.png\"\ntruth = \"prior\"\ncell_size = 1.0\n\
         [mission]\nstart = [{start_n:.1}, 100.0]\nstart_heading_deg = 90.0\n\
         goal = [{goal_n:.1}, 4900.0]\n"
    );
    let path = dir.join("wide.toml");
    std::fs::write(&path, toml).unwrap();
    path
}

#[test]
fn a_map_wider_than_a_texture_is_recorded_in_tiles_that_cover_it_and_replays() {
    let dir = std::env::temp_dir().join(format!("rhplan-wide-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scen = wide_scenario(&dir);
    let rrd = dir.join("x.rrd");
    let (code, out, err) = call(&[
        "run",
        "--scenario",
        scen.to_str().unwrap(),
        "--max-steps",
        "2",
        "--save",
        rrd.to_str().unwrap(),
    ]);
    // --max-steps ends the run as interrupted.
    assert!(code == 0 || code == 130, "{code}: {out}{err}");
    let d = rhplan::rrd::read(&rrd).unwrap();

    // Every image the viewer is sent fits a texture.
    assert!(!d.pictures.is_empty());
    for (path, v) in &d.pictures {
        for p in v {
            assert!(p.width >= 1 && p.height >= 1, "{path}: {p:?}");
            assert!(
                p.width as usize <= MAX_TEXTURE_PX && p.height as usize <= MAX_TEXTURE_PX,
                "{path}: {p:?}"
            );
        }
    }
    for (path, v) in &d.value_images {
        for p in v {
            assert!(p.width as usize <= MAX_TEXTURE_PX && p.height as usize <= MAX_TEXTURE_PX);
            assert!(p.height >= 1, "{path}");
        }
    }

    // Each picture layer's tiles, where they are placed, cover the map
    // once; its overview covers the same extent.
    let (w, h) = (5000usize, 1200usize);
    for layer in paths::PICTURES {
        let mut hits = vec![0u8; w * h];
        let mut n = 0;
        for (name, _) in images_below(&d, layer) {
            let path = format!("{layer}/{name}");
            let size = *d.pictures[&path].last().unwrap();
            let pl = d.placements.get(&path).copied().unwrap_or_default();
            let [sx, sy, _] = pl.scale.unwrap_or([1.0; 3]);
            let [tx, ty, _] = pl.translation.unwrap_or([0.0; 3]);
            if name == OVERVIEW {
                assert!((size.width as f32 * sx - w as f32).abs() < 1e-2, "{path}");
                assert!((size.height as f32 * sy - h as f32).abs() < 1e-2, "{path}");
                assert_eq!([tx, ty], [0.0, 0.0], "{path}");
                continue;
            }
            parse_tile(&name).unwrap_or_else(|| panic!("{path}"));
            assert_eq!([sx, sy], [1.0, 1.0], "{path}");
            assert!(
                size.width as usize <= PICTURE_TILE_PX && size.height as usize <= PICTURE_TILE_PX
            );
            n += 1;
            for y in ty as usize..ty as usize + size.height as usize {
                for x in tx as usize..tx as usize + size.width as usize {
                    hits[y * w + x] += 1;
                }
            }
        }
        assert_eq!(n, 3, "{layer}");
        assert!(
            hits.iter().all(|&k| k == 1),
            "{layer}: the tiles do not cover the map once"
        );
        assert!(
            d.pictures.contains_key(&format!("{layer}/{OVERVIEW}")),
            "{layer}"
        );
    }

    // The run's pictures come back whole from the tiles.
    let scenario = d.scenario().unwrap();
    let assets = d.assets(&scenario).unwrap();
    let original = image::open(dir.join("river.png")).unwrap().to_rgb8();
    assert_eq!(assets.imagery, original);
    assert_eq!((assets.truth.cols(), assets.truth.rows()), (w, h));
    let (code, out, err) = call(&["replay", rrd.to_str().unwrap()]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("bit for bit"), "{out}");
    std::fs::remove_dir_all(&dir).ok();
}
