//! A large map in the real viewer (issue 15, item 3): a recording of a map
//! cut into many picture and value tiles opens in a headless Rerun viewer
//! and shows the map, not the value layers over it.

use super::workflow::{call, rhplan, scratch, upscale_riverine, viewer_path_or_skip};

/// Shares of a screenshot's map view (its top half, the whole width) that
/// are the imagery's land (green), the level set's water (cream), and the
/// teal the value layers' old colormap covered a multi-tile map with.
#[derive(Debug)]
struct MapColours {
    green: f64,
    cream: f64,
    teal: f64,
}

fn map_colours(png: &std::path::Path) -> MapColours {
    let img = image::open(png).unwrap().to_rgb8();
    let (w, h) = img.dimensions();
    // The map view spans the window's width from below the tab bar to
    // about 55 % of its height (`viz::blueprint`).
    let (y0, y1) = (h * 7 / 100, h * 55 / 100);
    let (mut green, mut cream, mut teal) = (0u64, 0u64, 0u64);
    for y in y0..y1 {
        for x in 0..w {
            let [r, g, b] = img.get_pixel(x, y).0.map(i32::from);
            green += u64::from(g > r + 10 && g > b + 10);
            cream += u64::from(r > 200 && g > 200 && b > 180);
            teal += u64::from(b > r + 40 && g > r + 40);
        }
    }
    let n = f64::from(w) * f64::from(y1 - y0);
    MapColours {
        green: green as f64 / n,
        cream: cream as f64 / n,
        teal: teal as f64 / n,
    }
}

/// The riverine map at 0.5 m: 3400 × 1200 cells, two picture tiles a layer
/// (and an overview), 21 value tiles a layer. While the value layers were
/// in the map view, this map showed as a uniform teal rectangle (green
/// 0.001, cream 0.000, teal 0.580 of the view; the 1 m map, one tile:
/// green 0.52, cream 0.27).
#[test]
fn a_map_of_many_tiles_shows_its_imagery_and_level_set_in_the_viewer() {
    let dir = scratch("viewer-tiles");
    let scenario = upscale_riverine(&dir, 2);
    let rrd = dir.join("x2.rrd");
    let (code, _, err) = call(&[
        "run",
        "--scenario",
        scenario.to_str().unwrap(),
        "--max-steps",
        "3",
        "--save",
        rrd.to_str().unwrap(),
    ]);
    assert_eq!(code, 130, "{err}");
    let rec = rhplan::rrd::decode(rhplan::rrd::messages(&rrd).unwrap().0);
    let tiles = |layer: &str| {
        rec.pictures
            .keys()
            .chain(rec.value_images.keys())
            .filter(|p| p.starts_with(&format!("{layer}/tile_")))
            .count()
    };
    assert_eq!(tiles(rhplan::paths::IMAGERY), 2);
    assert_eq!(tiles(rhplan::paths::VALUES_Q), 7 * 3);

    let Some(path) = viewer_path_or_skip("the multi-tile map test") else {
        std::fs::remove_dir_all(&dir).ok();
        return;
    };
    let png = dir.join("x2.png");
    let out = rhplan()
        .env("PATH", &path)
        .args(["snapshot", rrd.to_str().unwrap(), "--step", "3"])
        .args(["--out", png.to_str().unwrap(), "--size", "1600x900"])
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{said}");
    let c = map_colours(&png);
    assert!(
        c.green >= 0.25 && c.cream >= 0.10 && c.teal <= 0.05,
        "the map view does not show the map: {c:?} (screenshot {})",
        png.display()
    );
    std::fs::remove_dir_all(&dir).ok();
}
