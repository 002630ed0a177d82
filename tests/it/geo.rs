//! Georeferenced maps (issue 15, item 4): GeoTIFFs written here with the
//! `tiff` crate's encoder and their GeoTIFF tags, in EPSG:4326 and in UTM
//! zone 33N; the pixel ↔ lat/lon mapping at the corners and the center,
//! a run between lat/lon start and goal with its GeoJSON track and geo/
//! entities, and the refusals.

use std::path::{Path, PathBuf};

use rhplan::config::Scenario;
use rhplan::grid::Pos;
use tiff::encoder::{colortype, TiffEncoder};
use tiff::tags::Tag;

use super::workflow::{call, scratch};

const WATER: [u8; 3] = [30, 60, 170];
const LAND: [u8; 3] = [70, 140, 50];

/// A `w`×`h` RGB picture: water, with `land_rows` rows of land along the
/// top and the bottom edges (a straight river).
fn river(w: u32, h: u32, land_rows: u32) -> Vec<u8> {
    let mut px = Vec::with_capacity((w * h * 3) as usize);
    for y in 0..h {
        for _ in 0..w {
            let land = y < land_rows || y >= h - land_rows;
            px.extend_from_slice(if land { &LAND } else { &WATER });
        }
    }
    px
}

/// Writes an RGB GeoTIFF: one tiepoint at pixel (0, 0) = model `origin`
/// (X, Y), pixel scale `scale`, PixelIsArea, EPSG `epsg` (4326:
/// geographic; else projected).
fn write_geotiff(
    path: &Path,
    w: u32,
    h: u32,
    rgb: &[u8],
    epsg: u16,
    origin: [f64; 2],
    scale: [f64; 2],
) {
    let file = std::fs::File::create(path).unwrap();
    let mut enc = TiffEncoder::new(std::io::BufWriter::new(file)).unwrap();
    let mut img = enc.new_image::<colortype::RGB8>(w, h).unwrap();
    let keys: Vec<u16> = if epsg == 4326 {
        vec![1, 1, 0, 3, 1024, 0, 1, 2, 1025, 0, 1, 1, 2048, 0, 1, 4326]
    } else {
        vec![1, 1, 0, 3, 1024, 0, 1, 1, 1025, 0, 1, 1, 3072, 0, 1, epsg]
    };
    let d = img.encoder();
    d.write_tag(Tag::Unknown(33550), &[scale[0], scale[1], 0.0][..])
        .unwrap();
    d.write_tag(
        Tag::Unknown(33922),
        &[0.0, 0.0, 0.0, origin[0], origin[1], 0.0][..],
    )
    .unwrap();
    d.write_tag(Tag::Unknown(34735), &keys[..]).unwrap();
    img.write_data(rgb).unwrap();
}

/// UTM 33N map of 100 × 50 pixels of 2 m, top-left corner at E 400 000,
/// N 5 800 000 (near Berlin).
const UTM_ORIGIN: [f64; 2] = [400_000.0, 5_800_000.0];
/// EPSG:4326 map of 100 × 50 pixels, top-left corner at 52.5° N 13° E;
/// 1e-5° of latitude, 1.6386e-5° of longitude: 1.1128 m square pixels
/// at 52.49975° N (WGS84: 111 276.8 and 67 910.6 m per degree).
const LL_ORIGIN: [f64; 2] = [13.0, 52.5];
const LL_SCALE: [f64; 2] = [1.6386e-5, 1e-5];

fn scenario_text(imagery: &str, truth: &str, cell: f64, mission: &str) -> String {
    format!(
        "name = \"geo\"\nseed = 1\n[map]\nimagery = \"{imagery}\"\ntruth = \"{truth}\"\ncell_size = {cell}\n\
         [map.classifier]\nthreshold = 0.0\nblur_radius = 1\n[mission]\n{mission}\nstart_heading_deg = 90.0\n\
         goal_radius = 10.0\nmax_sim_time = 600.0\n"
    )
}

fn write_scenario(dir: &Path, text: &str) -> PathBuf {
    let p = dir.join("scenario.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn near(a: [f64; 2], b: [f64; 2], tol: f64) -> bool {
    (a[0] - b[0]).abs() <= tol && (a[1] - b[1]).abs() <= tol
}

#[test]
fn utm_geotiff_corners_and_center_match_proj() {
    let dir = scratch("geo-utm-corners");
    write_geotiff(
        &dir.join("m.tif"),
        100,
        50,
        &river(100, 50, 5),
        32633,
        UTM_ORIGIN,
        [2.0, 2.0],
    );
    let text = scenario_text(
        "m.tif",
        "prior",
        2.0,
        "start = [50.0, 20.0]\ngoal = [50.0, 150.0]",
    );
    let s = Scenario::from_file(&write_scenario(&dir, &text)).unwrap();
    let g = s.georef().unwrap().expect("georeferenced");
    assert_eq!(g.crs.epsg(), 32633);
    // PROJ 9 (pyproj, EPSG:32633 → EPSG:4326) of E/N 400000/5799900 (the
    // bottom-left corner), 400200/5800000 (top-right), 400100/5799950
    // (center) and 400000/5800000 (top-left), to 1e-10°.
    let cases = [
        (Pos::new(0.0, 0.0), [52.340_276_598_8, 13.532_151_567_0]),
        (Pos::new(100.0, 200.0), [52.341_211_775_3, 13.535_056_514_7]),
        (Pos::new(50.0, 100.0), [52.340_744_195_9, 13.533_604_025_4]),
        (Pos::new(100.0, 0.0), [52.341_175_347_1, 13.532_121_800_5]),
    ];
    for (p, ll) in cases {
        // 1e-9° is 0.1 mm of latitude here.
        assert!(
            near(g.latlon(p), ll, 1e-9),
            "{p:?}: {:?} against {ll:?}",
            g.latlon(p)
        );
        let back = g.position(ll);
        assert!((back - p).norm() < 1e-3, "{p:?} back as {back:?}");
    }
    // `--set` in lat/lon replaces the meters, and back.
    let ll = [52.340_744_195_9, 13.533_604_025_4];
    let s2 = s
        .with_set(&format!("mission.start_latlon=[{}, {}]", ll[0], ll[1]))
        .unwrap();
    assert!(
        (Pos::new(s2.mission.start[0], s2.mission.start[1]) - Pos::new(50.0, 100.0)).norm() < 1e-3
    );
    assert_eq!(s2.mission.start_latlon, Some(ll));
    let s3 = s2.with_set("mission.start=[50.0, 20.0]").unwrap();
    assert_eq!(
        (s3.mission.start, s3.mission.start_latlon),
        ([50.0, 20.0], None)
    );
}

#[test]
fn lonlat_geotiff_corners_and_center_are_linear_in_the_pixels() {
    let dir = scratch("geo-ll-corners");
    write_geotiff(
        &dir.join("m.tif"),
        100,
        50,
        &river(100, 50, 5),
        4326,
        LL_ORIGIN,
        LL_SCALE,
    );
    let text = scenario_text(
        "m.tif",
        "prior",
        1.1128,
        "start = [25.0, 20.0]\ngoal = [25.0, 100.0]",
    );
    let s = Scenario::from_file(&write_scenario(&dir, &text)).unwrap();
    let g = s.georef().unwrap().expect("georeferenced");
    assert_eq!(g.crs.epsg(), 4326);
    let h = 1.1128;
    let (n, e) = (50.0 * h, 100.0 * h);
    let (top, bottom) = (52.5, 52.5 - 50.0 * 1e-5);
    let (left, right) = (13.0, 13.0 + 100.0 * 1.6386e-5);
    let cases = [
        (Pos::new(0.0, 0.0), [bottom, left]),
        (Pos::new(n, e), [top, right]),
        (
            Pos::new(n / 2.0, e / 2.0),
            [(top + bottom) / 2.0, (left + right) / 2.0],
        ),
        (Pos::new(n, 0.0), [top, left]),
    ];
    for (p, ll) in cases {
        assert!(
            near(g.latlon(p), ll, 1e-12),
            "{p:?}: {:?} against {ll:?}",
            g.latlon(p)
        );
        assert!((g.position(ll) - p).norm() < 1e-6);
    }
    // The grid's meters are the ellipsoid's at the center within 1e-4.
    let m = g.meters_per_degree();
    assert!((m[0] * 1e-5 / h - 1.0).abs() < 1e-4, "{m:?}");
    assert!((m[1] * 1.6386e-5 / h - 1.0).abs() < 1e-4, "{m:?}");
}

/// [latitude, longitude] of UTM 33N `e`, `n` (the library's Krüger series,
/// checked against PROJ in its unit tests and above).
fn utm_ll(e: f64, n: f64) -> [f64; 2] {
    rhplan::geo::utm_to_latlon(33, true, e, n)
}

#[test]
fn a_run_between_lat_lon_points_reaches_the_goal_and_is_logged_on_the_earth() {
    let dir = scratch("geo-run");
    // 150 × 40 pixels of 2 m: a 300 m reach, 64 m of water between banks.
    write_geotiff(
        &dir.join("m.tif"),
        150,
        40,
        &river(150, 40, 4),
        32633,
        UTM_ORIGIN,
        [2.0, 2.0],
    );
    // Start 40 m, goal 240 m from the west edge, mid-channel (40 m north
    // of the bottom edge, which is at N 5 799 920).
    let start = utm_ll(400_040.0, 5_799_960.0);
    let goal = utm_ll(400_240.0, 5_799_960.0);
    let mission = format!(
        "start_latlon = [{}, {}]\ngoal_latlon = [{}, {}]",
        start[0], start[1], goal[0], goal[1]
    );
    let sc = write_scenario(&dir, &scenario_text("m.tif", "prior", 2.0, &mission));
    let (rrd, gj, csv) = (dir.join("r.rrd"), dir.join("t.geojson"), dir.join("t.csv"));
    let args = [
        "run",
        "--scenario",
        sc.to_str().unwrap(),
        "--save",
        rrd.to_str().unwrap(),
        "--track-geojson",
        gj.to_str().unwrap(),
        "--track-csv",
        csv.to_str().unwrap(),
    ];
    let (code, out, err) = call(&args);
    assert_eq!(code, 0, "{out}{err}");
    // The start resolved to 40 m north, 40 m east of the bottom-left corner.
    let first = std::fs::read_to_string(&csv).unwrap();
    let row: Vec<f64> = first
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .map(|x| x.parse().unwrap())
        .collect();
    assert!(
        (row[1] - 40.0).abs() < 1e-6 && (row[2] - 40.0).abs() < 1e-6,
        "{row:?}"
    );

    let doc: serde_json::Value = serde_json::from_slice(&std::fs::read(&gj).unwrap()).unwrap();
    assert_eq!(doc["type"], "Feature");
    assert_eq!(doc["geometry"]["type"], "LineString");
    assert_eq!(doc["properties"]["map_epsg"], 32633);
    let coords = doc["geometry"]["coordinates"].as_array().unwrap();
    let pt = |v: &serde_json::Value| [v[1].as_f64().unwrap(), v[0].as_f64().unwrap()];
    // RFC 7946 order [lon, lat]; the first point is the start to 1e-9°
    // (0.1 mm), the last within the goal radius (10 m ≈ 9e-5° of latitude,
    // 1.5e-4° of longitude here).
    assert!(
        near(pt(&coords[0]), start, 1e-9),
        "{:?} against {start:?}",
        coords[0]
    );
    let last = pt(coords.last().unwrap());
    let m = rhplan::geo::meters_per_degree(goal[0]);
    let d = (((last[0] - goal[0]) * m[0]).powi(2) + ((last[1] - goal[1]) * m[1]).powi(2)).sqrt();
    assert!(d <= 10.0 + 1e-6, "last point {d} m from the goal");
    assert_eq!(
        coords.len(),
        first.lines().count() - 1,
        "one position per track sample"
    );

    let rec = rhplan::rrd::read(&rrd).unwrap();
    for p in [
        "geo/start_goal",
        "geo/vehicle",
        "geo/track",
        "geo/plan/local",
    ] {
        assert!(
            rec.rows.get(p).copied().unwrap_or(0) > 0,
            "{p} missing: {:?}",
            rec.rows.keys()
        );
    }
    let sg = &rec.geo["geo/start_goal"];
    assert!(
        near(sg[0], start, 1e-9) && near(sg[1], goal, 1e-9),
        "{sg:?}"
    );
    let track = &rec.geo["geo/track"];
    assert_eq!(track.len(), coords.len());
    assert!(near(track[0], start, 1e-9));
    assert!(near(*track.last().unwrap(), last, 1e-12));
    // The blueprint has a Map view (its background: OpenStreetMap).
    assert!(
        blueprint_paths(&rrd)
            .iter()
            .any(|p| p.ends_with("/MapBackground")),
        "{:?}",
        blueprint_paths(&rrd)
    );

    // The same river as a PNG, start and goal in meters: no geo/ entity,
    // no Map view, and the same track.
    image::RgbImage::from_raw(150, 40, river(150, 40, 4))
        .unwrap()
        .save(dir.join("m.png"))
        .unwrap();
    let plain = dir.join("plain");
    std::fs::create_dir_all(&plain).unwrap();
    std::fs::copy(dir.join("m.png"), plain.join("m.png")).unwrap();
    let text = scenario_text(
        "m.png",
        "prior",
        2.0,
        "start = [40.0, 40.0]\ngoal = [40.0, 240.0]",
    );
    let sc = write_scenario(&plain, &text);
    let (rrd2, csv2) = (plain.join("r.rrd"), plain.join("t.csv"));
    let (code, out, err) = call(&[
        "run",
        "--scenario",
        sc.to_str().unwrap(),
        "--save",
        rrd2.to_str().unwrap(),
        "--track-csv",
        csv2.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{out}{err}");
    let rec2 = rhplan::rrd::read(&rrd2).unwrap();
    assert!(
        rec2.rows.keys().all(|k| !k.starts_with("geo")),
        "{:?}",
        rec2.rows.keys()
    );
    assert!(rec2.geo.is_empty());
    assert!(!blueprint_paths(&rrd2)
        .iter()
        .any(|p| p.ends_with("/MapBackground")));
    assert_eq!(std::fs::read(&csv2).unwrap(), std::fs::read(&csv).unwrap());
}

/// The entity paths of a recording's blueprint.
fn blueprint_paths(rrd: &Path) -> Vec<String> {
    let (msgs, _) = rhplan::rrd::messages(rrd).unwrap();
    msgs.iter()
        .filter_map(|m| match m {
            rerun::log::LogMsg::ArrowMsg(store, arrow)
                if store.kind() == rerun::StoreKind::Blueprint =>
            {
                rerun::log::Chunk::from_arrow_msg(arrow)
                    .ok()
                    .map(|c| c.entity_path().to_string())
            }
            _ => None,
        })
        .collect()
}

/// Runs `rhplan args`; asserts exit 2 with one line on stderr holding `want`.
fn refused(args: &[&str], want: &str) {
    let (code, out, err) = call(args);
    assert_eq!(code, 2, "{args:?}: {out}{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
    assert!(err.contains(want), "{args:?}: {err}");
}

#[test]
fn mismatched_unsupported_and_misplaced_georeferences_are_refused() {
    let dir = scratch("geo-refusals");
    let rgb = river(100, 50, 5);
    write_geotiff(
        &dir.join("m.tif"),
        100,
        50,
        &rgb,
        32633,
        UTM_ORIGIN,
        [2.0, 2.0],
    );
    // The truth one pixel east of the imagery.
    let shifted = [UTM_ORIGIN[0] + 2.0, UTM_ORIGIN[1]];
    write_geotiff(
        &dir.join("t.tif"),
        100,
        50,
        &rgb,
        32633,
        shifted,
        [2.0, 2.0],
    );
    write_geotiff(
        &dir.join("merc.tif"),
        100,
        50,
        &rgb,
        3857,
        UTM_ORIGIN,
        [2.0, 2.0],
    );
    image::RgbImage::from_raw(100, 50, rgb.clone())
        .unwrap()
        .save(dir.join("m.png"))
        .unwrap();
    let inside = utm_ll(400_040.0, 5_799_950.0);
    let ll = format!(
        "start_latlon = [{}, {}]\ngoal = [50.0, 150.0]",
        inside[0], inside[1]
    );
    let meters = "start = [50.0, 20.0]\ngoal = [50.0, 150.0]";
    let save = dir.join("x.rrd");
    let save = save.to_str().unwrap();
    let case = |name: &str, text: String, extra: &[&str], want: &str| {
        let sub = dir.join(name);
        std::fs::create_dir_all(&sub).unwrap();
        for f in ["m.tif", "t.tif", "merc.tif", "m.png"] {
            std::fs::copy(dir.join(f), sub.join(f)).unwrap();
        }
        let sc = write_scenario(&sub, &text);
        let mut args = vec!["run", "--scenario", sc.to_str().unwrap(), "--save", save];
        args.extend_from_slice(extra);
        refused(&args, want);
    };
    case(
        "mismatch",
        scenario_text("m.tif", "t.tif", 2.0, meters),
        &[],
        "differ in georeference",
    );
    case(
        "png-latlon",
        scenario_text("m.png", "prior", 2.0, &ll),
        &[],
        "needs a georeferenced map",
    );
    case(
        "epsg",
        scenario_text("merc.tif", "prior", 2.0, meters),
        &[],
        "EPSG:3857",
    );
    case(
        "cell",
        scenario_text("m.tif", "prior", 1.0, meters),
        &[],
        "set map.cell_size = 2",
    );
    let both = format!("start = [50.0, 20.0]\n{ll}");
    case(
        "both",
        scenario_text("m.tif", "prior", 2.0, &both),
        &[],
        "both given",
    );
    let off = utm_ll(399_000.0, 5_799_950.0);
    let off = format!(
        "start_latlon = [{}, {}]\ngoal = [50.0, 150.0]",
        off[0], off[1]
    );
    case(
        "off",
        scenario_text("m.tif", "prior", 2.0, &off),
        &[],
        "is off the map",
    );
    // EPSG:4326: degree-square pixels at 52.5° N are 1.64 times wider
    // than high; 3000 rows of 1e-4° at 80° N span 0.3°, over which the
    // meters per degree of longitude vary by 1.46%.
    write_geotiff(
        &dir.join("m.tif"),
        100,
        50,
        &rgb,
        4326,
        LL_ORIGIN,
        [1e-5, 1e-5],
    );
    case(
        "ll-square",
        scenario_text("m.tif", "prior", 1.1128, meters),
        &[],
        "square pixels",
    );
    let m = rhplan::geo::meters_per_degree(79.85);
    let tall = river(20, 3000, 1);
    write_geotiff(
        &dir.join("m.tif"),
        20,
        3000,
        &tall,
        4326,
        [10.0, 80.0],
        [1e-4 * m[0] / m[1], 1e-4],
    );
    let text = scenario_text(
        "m.tif",
        "prior",
        1e-4 * m[0],
        "start = [100.0, 50.0]\ngoal = [200.0, 50.0]",
    );
    case("ll-distortion", text, &[], "vary by 1.46%");
    let gj = dir.join("t.geojson");
    case(
        "no-geo-geojson",
        scenario_text("m.png", "prior", 2.0, meters),
        &["--track-geojson", gj.to_str().unwrap()],
        "has no georeference",
    );
    assert!(!gj.exists());
}

/// The memory estimate reads a GeoTIFF's size from its header, as it does
/// a PNG's: the run is refused before the picture is decoded.
#[test]
fn a_geotiff_map_is_sized_from_its_header_for_the_memory_estimate() {
    let dir = scratch("geo-budget");
    write_geotiff(
        &dir.join("m.tif"),
        1000,
        1000,
        &river(1000, 1000, 100),
        32633,
        UTM_ORIGIN,
        [1.0, 1.0],
    );
    let text = scenario_text(
        "m.tif",
        "prior",
        1.0,
        "start = [500.0, 20.0]\ngoal = [500.0, 900.0]",
    );
    let sc = write_scenario(&dir, &text);
    let save = dir.join("x.rrd");
    let args = [
        "run",
        "--scenario",
        sc.to_str().unwrap(),
        "--memory-limit",
        "20M",
        "--save",
        save.to_str().unwrap(),
    ];
    refused(&args, "1000000 cells");
    assert!(!save.exists());
}
