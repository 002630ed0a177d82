//! The deterministic generator of the built-in `riverine` scenario's pictures.
//!
//! It mirrors the paper's Section V example: a meandering river about 1.6 km
//! long (east), 140–170 m wide, 1 m cells, the goal at north 85 m, east 1550 m.
//! Two geometries are drawn:
//!
//! - the **truth**: the river as it is. In the middle it makes a large loop
//!   to the north around a peninsula, and it holds several islands and a bar;
//! - the **image-time** river: what the satellite saw. The base of the
//!   peninsula was flooded when the picture was taken, so the picture shows a
//!   straight channel across it (the "large portion of the shore … removed" of
//!   the paper's Fig. 2), and the islands and the bar were under water.
//!
//! The satellite-like RGB picture is rendered from the image-time geometry;
//! the prior map is *classified from that picture* at load time
//! ([`crate::map::classify`]), as the paper does. The truth is saved as a
//! grayscale mask (255 = land). Nothing here is random at run time: the
//! texture comes from an integer hash, so the PNGs are byte-for-byte
//! reproducible (`rhplan generate` rewrites `assets/riverine/`).
//!
//! Two more generators share one renderer (`layout`: channels, ellipses and
//! rectangles painted into the truth, the picture, or both):
//!
//! - [`random`]: seeded random rivers for batch runs —
//!   [`RiverSpec::random`]`(seed)` → [`random_river`] → [`GeneratedRiver`]
//!   (pictures, start, heading, goal, the placed [`Feature`]s, and
//!   [`crate::config::Scenario::of_river`] for a ready-to-run scenario);
//! - [`braided()`]: the built-in `braided` scenario's pictures ([`braided` module](mod@braided));
//! - [`narrow()`]: the built-in `narrow` scenario's pictures, and the
//!   `tests/data` rivers [`island90()`] and [`channel18()`]
//!   ([`narrow` module](mod@narrow)).
//!
//! - [`long_river`]: the built-in `long-river` scenario's pictures, 20.1 km
//!   × 2 km, drawn in memory at load time ([`long` module](mod@long); they
//!   are not committed).
//!
//! [`write_builtin`] writes any built-in scenario's committed pictures.

pub mod braided;
mod layout;
pub mod long;
pub mod narrow;
pub mod random;

pub use braided::braided;
pub use long::{long_river, LongRiver};
pub use narrow::{channel18, island90, narrow};
pub use random::{random_river, Feature, FeatureKind, GeneratedRiver, RiverSpec};

use std::path::Path;

use anyhow::Context;
use image::{GrayImage, RgbImage};

/// Size of the riverine map in cells (rows = north, cols = east), 1 m cells.
pub const RIVERINE_ROWS: usize = 600;
/// See [`RIVERINE_ROWS`].
pub const RIVERINE_COLS: usize = 1700;

/// A centerline vertex: (north, east, half-width), meters.
type Vertex = (f64, f64, f64);

/// The true river: west stretch, the northern loop around the peninsula, and
/// the south-eastern stretch past the goal to the east edge.
const RIVER: &[Vertex] = &[
    (300.0, -30.0, 85.0),
    (315.0, 150.0, 85.0),
    (305.0, 330.0, 80.0),
    (300.0, 470.0, 75.0),
    (335.0, 555.0, 70.0),
    (430.0, 585.0, 70.0),
    (495.0, 640.0, 70.0),
    (512.0, 760.0, 70.0),
    (495.0, 880.0, 70.0),
    (430.0, 945.0, 70.0),
    (335.0, 965.0, 70.0),
    (270.0, 1010.0, 75.0),
    (235.0, 1120.0, 80.0),
    (185.0, 1260.0, 85.0),
    (120.0, 1400.0, 85.0),
    (85.0, 1550.0, 80.0),
    (80.0, 1760.0, 80.0),
];

/// The flooded channel the satellite saw across the base of the peninsula.
const FLOODED: &[Vertex] = &[
    (300.0, 470.0, 75.0),
    (292.0, 760.0, 75.0),
    (270.0, 1010.0, 75.0),
];

/// Land in the truth that the picture shows as water: (north, east, radius
/// north, radius east). Islands and one long bar.
const HIDDEN_LAND: &[(f64, f64, f64, f64)] = &[
    (303.0, 250.0, 22.0, 26.0),
    (228.0, 1150.0, 14.0, 16.0),
    (150.0, 1345.0, 10.0, 28.0),
];

/// Everything the generator makes.
pub struct RiverinePictures {
    /// Satellite-like picture, row 0 = north edge (as images are stored).
    pub imagery: RgbImage,
    /// True land mask, 255 = land, row 0 = north edge.
    pub truth: GrayImage,
}

/// Renders the riverine scenario's pictures.
pub fn riverine() -> RiverinePictures {
    let (rows, cols) = (RIVERINE_ROWS, RIVERINE_COLS);
    let mut truth_water = vec![false; rows * cols];
    paint_river(&mut truth_water, rows, cols, RIVER);
    let mut image_water = truth_water.clone();
    paint_river(&mut image_water, rows, cols, FLOODED);
    for &(n, e, rn, re) in HIDDEN_LAND {
        paint_ellipse(&mut truth_water, rows, cols, (n, e, rn, re), false);
    }
    // The flooded channel is land in truth: undo it where the true river is not.
    let image_land: Vec<bool> = image_water.iter().map(|w| !w).collect();
    let truth_land: Vec<bool> = truth_water.iter().map(|w| !w).collect();
    let to_water = chamfer_distance(&image_land, rows, cols, true);
    let to_land = chamfer_distance(&image_land, rows, cols, false);

    let mut imagery = RgbImage::new(cols as u32, rows as u32);
    let mut truth = GrayImage::new(cols as u32, rows as u32);
    for i in 0..rows {
        for j in 0..cols {
            let k = i * cols + j;
            let (x, y) = (j as f64, i as f64);
            let rgb = if image_land[k] {
                land_color(x, y, to_water[k])
            } else {
                let flooded = truth_land[k];
                water_color(x, y, to_land[k], flooded)
            };
            // Images are stored north-up: grid row i (north = i m) is picture row rows-1-i.
            let py = (rows - 1 - i) as u32;
            imagery.put_pixel(j as u32, py, image::Rgb(rgb));
            truth.put_pixel(
                j as u32,
                py,
                image::Luma([if truth_land[k] { 255 } else { 0 }]),
            );
        }
    }
    RiverinePictures { imagery, truth }
}

/// Writes `imagery.png` and `truth.png` into `dir`.
pub fn write_riverine(dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let pics = riverine();
    for (name, res) in [
        ("imagery.png", pics.imagery.save(dir.join("imagery.png"))),
        ("truth.png", pics.truth.save(dir.join("truth.png"))),
    ] {
        res.with_context(|| format!("writing {}", dir.join(name).display()))?;
    }
    Ok(())
}

/// The built-in scenarios whose pictures this module makes.
pub const BUILTIN_PICTURES: &[&str] = &["riverine", "braided", "narrow"];

/// Writes the built-in scenario `name`'s `imagery.png` and `truth.png` into
/// `dir` (`rhplan generate`; the scenario files are written by hand).
pub fn write_builtin(name: &str, dir: &Path) -> anyhow::Result<()> {
    let (imagery, truth) = match name {
        "riverine" => return write_riverine(dir),
        "braided" => braided(),
        "narrow" => narrow(),
        _ => anyhow::bail!(
            "no generator for {name:?}; built-in pictures: {}",
            BUILTIN_PICTURES.join(", ")
        ),
    };
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    for (file, res) in [
        ("imagery.png", imagery.save(dir.join("imagery.png"))),
        ("truth.png", truth.save(dir.join("truth.png"))),
    ] {
        res.with_context(|| format!("writing {}", dir.join(file).display()))?;
    }
    Ok(())
}

/// Marks as water every cell within the (linearly interpolated) half-width of
/// the polyline.
fn paint_river(water: &mut [bool], rows: usize, cols: usize, line: &[Vertex]) {
    for w in line.windows(2) {
        let ((n0, e0, h0), (n1, e1, h1)) = (w[0], w[1]);
        let hmax = h0.max(h1);
        let r0 = ((n0.min(n1) - hmax).floor().max(0.0)) as usize;
        let r1 = ((n0.max(n1) + hmax).ceil().min(rows as f64 - 1.0)).max(0.0) as usize;
        let c0 = ((e0.min(e1) - hmax).floor().max(0.0)) as usize;
        let c1 = ((e0.max(e1) + hmax).ceil().min(cols as f64 - 1.0)).max(0.0) as usize;
        let (dn, de) = (n1 - n0, e1 - e0);
        let len2 = dn * dn + de * de;
        for i in r0..=r1 {
            for j in c0..=c1 {
                let (pn, pe) = (i as f64 + 0.5, j as f64 + 0.5);
                let t = (((pn - n0) * dn + (pe - e0) * de) / len2).clamp(0.0, 1.0);
                let (qn, qe) = (n0 + t * dn, e0 + t * de);
                // A gentle wobble keeps the banks from looking ruled.
                let wobble = 6.0 * (fbm(pe * 0.02, pn * 0.02, 7) - 0.5);
                let half = h0 + t * (h1 - h0) + wobble;
                if (pn - qn).powi(2) + (pe - qe).powi(2) <= half * half {
                    water[i * cols + j] = true;
                }
            }
        }
    }
}

/// Sets the cells of an axis-aligned ellipse to `value`.
fn paint_ellipse(
    water: &mut [bool],
    rows: usize,
    cols: usize,
    el: (f64, f64, f64, f64),
    value: bool,
) {
    let (n, e, rn, re) = el;
    let r0 = (n - rn).floor().max(0.0) as usize;
    let r1 = ((n + rn).ceil() as usize).min(rows - 1);
    let c0 = (e - re).floor().max(0.0) as usize;
    let c1 = ((e + re).ceil() as usize).min(cols - 1);
    for i in r0..=r1 {
        for j in c0..=c1 {
            let (dn, de) = ((i as f64 + 0.5 - n) / rn, (j as f64 + 0.5 - e) / re);
            let wobble = 0.15 * (fbm(j as f64 * 0.1, i as f64 * 0.1, 11) - 0.5);
            if dn * dn + de * de <= 1.0 + wobble {
                water[i * cols + j] = value;
            }
        }
    }
}

/// Approximate (3-4 chamfer) distance in cells from every cell to the nearest
/// water cell (`to_water`) or land cell.
fn chamfer_distance(land: &[bool], rows: usize, cols: usize, to_water: bool) -> Vec<f64> {
    // Sources (distance 0) are the water cells when measuring to water, else the land cells.
    let big = 1e9;
    let mut d: Vec<f64> = land
        .iter()
        .map(|&l| if l != to_water { 0.0 } else { big })
        .collect();
    let at = |i: usize, j: usize| i * cols + j;
    for i in 0..rows {
        for j in 0..cols {
            let mut v = d[at(i, j)];
            if j > 0 {
                v = v.min(d[at(i, j - 1)] + 1.0);
            }
            if i > 0 {
                v = v.min(d[at(i - 1, j)] + 1.0);
                if j > 0 {
                    v = v.min(d[at(i - 1, j - 1)] + 4.0 / 3.0);
                }
                if j + 1 < cols {
                    v = v.min(d[at(i - 1, j + 1)] + 4.0 / 3.0);
                }
            }
            d[at(i, j)] = v;
        }
    }
    for i in (0..rows).rev() {
        for j in (0..cols).rev() {
            let mut v = d[at(i, j)];
            if j + 1 < cols {
                v = v.min(d[at(i, j + 1)] + 1.0);
            }
            if i + 1 < rows {
                v = v.min(d[at(i + 1, j)] + 1.0);
                if j + 1 < cols {
                    v = v.min(d[at(i + 1, j + 1)] + 4.0 / 3.0);
                }
                if j > 0 {
                    v = v.min(d[at(i + 1, j - 1)] + 4.0 / 3.0);
                }
            }
            d[at(i, j)] = v;
        }
    }
    d
}

fn land_color(x: f64, y: f64, to_water: f64) -> [u8; 3] {
    let canopy = fbm(x * 0.045, y * 0.045, 1);
    let fine = fbm(x * 0.35, y * 0.35, 2);
    let clearing = fbm(x * 0.008, y * 0.008, 3);
    to_rgb(forest_color(canopy, fine, clearing, 0.72, to_water))
}

/// The pictures' forest: canopy and fine texture (noise in [0, 1]) give the
/// green, a clearing shows where `clearing` exceeds `clearing_from`, and a
/// sandy bank a few meters wide lines the water (`to_water` meters away).
fn forest_color(
    canopy: f64,
    fine: f64,
    clearing: f64,
    clearing_from: f64,
    to_water: f64,
) -> [f64; 3] {
    let mut c = [
        26.0 + 40.0 * canopy + 14.0 * fine,
        58.0 + 48.0 * canopy + 16.0 * fine,
        22.0 + 26.0 * canopy + 8.0 * fine,
    ];
    if clearing > clearing_from {
        let k = ((clearing - clearing_from) * 8.0).min(1.0);
        c = mix(c, [112.0 + 20.0 * fine, 104.0 + 16.0 * fine, 66.0], k);
    }
    if to_water < 4.0 {
        let k = 1.0 - to_water / 4.0;
        c = mix(c, [172.0 + 10.0 * fine, 154.0 + 10.0 * fine, 114.0], k);
    }
    c
}

fn water_color(x: f64, y: f64, to_land: f64, flooded: bool) -> [u8; 3] {
    let depth = (to_land / 30.0).min(1.0);
    let ripple = fbm(x * 0.06, y * 0.06, 4);
    let fine = fbm(x * 0.4, y * 0.4, 5);
    let shallow = [78.0, 92.0, 104.0];
    let deep = [30.0, 58.0, 82.0];
    let mut c = mix(shallow, deep, depth);
    let b = 14.0 * (ripple - 0.5) + 5.0 * (fine - 0.5);
    c = [c[0] + b, c[1] + b, c[2] + b];
    if flooded {
        // Flooded forest: murkier and greener, but still open water to a camera.
        c = mix(c, [62.0, 82.0, 88.0], 0.6);
    }
    to_rgb(c)
}

fn mix(a: [f64; 3], b: [f64; 3], t: f64) -> [f64; 3] {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

fn to_rgb(c: [f64; 3]) -> [u8; 3] {
    c.map(|v| v.round().clamp(0.0, 255.0) as u8)
}

/// Integer hash of a lattice point to [0, 1).
fn hash01(ix: i64, iy: i64, seed: u64) -> f64 {
    let mut h = (ix as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (iy as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ seed.wrapping_mul(0x1656_67B1_9E37_79F9);
    h ^= h >> 33;
    h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    h ^= h >> 33;
    h = h.wrapping_mul(0xC4CE_B9FE_1A85_EC53);
    h ^= h >> 33;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// Smooth value noise in [0, 1).
fn value_noise(x: f64, y: f64, seed: u64) -> f64 {
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let (sx, sy) = (fx * fx * (3.0 - 2.0 * fx), fy * fy * (3.0 - 2.0 * fy));
    let (ix, iy) = (x0 as i64, y0 as i64);
    let a = hash01(ix, iy, seed);
    let b = hash01(ix + 1, iy, seed);
    let c = hash01(ix, iy + 1, seed);
    let d = hash01(ix + 1, iy + 1, seed);
    (a + (b - a) * sx) * (1.0 - sy) + (c + (d - c) * sx) * sy
}

/// Three octaves of value noise, in [0, 1).
fn fbm(x: f64, y: f64, seed: u64) -> f64 {
    let mut sum = 0.0;
    let mut amp = 0.5;
    let mut f = 1.0;
    for o in 0..3 {
        sum += amp * value_noise(x * f, y * f, seed * 7 + o);
        amp *= 0.5;
        f *= 2.03;
    }
    sum / 0.875
}

/// Asserts that [`write_builtin`] writes, for the built-in scenario
/// `name`, exactly the committed pictures `imagery` and `truth` (the unit
/// tests of each generator).
#[cfg(test)]
pub(crate) fn assert_committed_pictures(name: &str, imagery: &[u8], truth: &[u8]) {
    let dir = std::env::temp_dir().join(format!("rhplan-{name}-{}", std::process::id()));
    write_builtin(name, &dir).unwrap();
    let read = |file: &str| std::fs::read(dir.join(file)).unwrap();
    let (written_i, written_t) = (read("imagery.png"), read("truth.png"));
    std::fs::remove_dir_all(&dir).ok();
    for (file, written, committed) in [
        ("imagery.png", written_i, imagery),
        ("truth.png", written_t, truth),
    ] {
        assert!(
            written == committed,
            "{name}/{file} differs from the committed one: run `rhplan generate --scenario {name}`"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn generator_is_deterministic_and_truth_differs_from_picture_where_designed() {
        let a = riverine();
        let b = riverine();
        assert_eq!(a.imagery.as_raw(), b.imagery.as_raw());
        assert_eq!(a.truth.as_raw(), b.truth.as_raw());
        // The goal (north 85, east 1550) is water in the truth.
        let py = (RIVERINE_ROWS - 1 - 85) as u32;
        assert_eq!(a.truth.get_pixel(1550, py)[0], 0);
        // The middle of the flooded channel is land in the truth.
        let py = (RIVERINE_ROWS - 1 - 292) as u32;
        assert_eq!(a.truth.get_pixel(760, py)[0], 255);
    }

    #[test]
    fn committed_pictures_are_what_the_generator_makes() {
        let pics = riverine();
        let imagery = image::load_from_memory(include_bytes!("../assets/riverine/imagery.png"))
            .unwrap()
            .to_rgb8();
        let truth = image::load_from_memory(include_bytes!("../assets/riverine/truth.png"))
            .unwrap()
            .to_luma8();
        assert!(
            imagery.as_raw() == pics.imagery.as_raw(),
            "run `rhplan generate`"
        );
        assert!(
            truth.as_raw() == pics.truth.as_raw(),
            "run `rhplan generate`"
        );
    }

    #[test]
    fn written_riverine_pngs_are_byte_identical_to_the_committed_ones() {
        assert_committed_pictures(
            "riverine",
            include_bytes!("../assets/riverine/imagery.png"),
            include_bytes!("../assets/riverine/truth.png"),
        );
    }
}
