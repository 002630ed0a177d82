//! The renderer shared by the random rivers and the `braided` built-in: a
//! river described as a list of painted shapes becomes a satellite-like
//! picture and a truth mask.
//!
//! Both maps start as land. Each [`Stroke`] paints water or land into the
//! truth, the picture, or both, in order. What the picture and the truth
//! disagree on is what the prior map (classified from the picture) gets
//! wrong. Textures are value noise on precomputed lattices and a per-pixel
//! integer hash, so rendering is deterministic and fast (≈ 50 ns a pixel).

use image::{GrayImage, RgbImage};
use rayon::prelude::*;

use super::{forest_color, hash01, mix, to_rgb};

/// A centerline vertex: (north, east, half-width), meters.
pub(crate) type Vertex = (f64, f64, f64);

/// Which maps a stroke paints.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Layer {
    /// The truth and the picture.
    Both,
    /// Only the truth: the picture does not show it.
    Truth,
    /// Only the picture: the truth does not have it.
    Image,
}

/// How land painted by a stroke looks in the picture.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Look {
    /// Forest (sandy within a few meters of water).
    Canopy,
    /// Bare sand or gravel (bars).
    Sand,
    /// For truth-only land: no trace in the picture (without it, truth-only
    /// land under the picture's water looks murky, like flooded ground).
    Unseen,
}

/// A shape, in meters.
#[derive(Clone, Debug)]
pub(crate) enum Shape {
    /// Every point within the (linearly interpolated) half-width of the
    /// polyline, banks wobbling by ±[`Layout::bank_wobble`].
    Channel(Vec<Vertex>),
    /// An ellipse centred at (north `n`, east `e`) with semi-axes `along`
    /// (direction `angle`, radians from east toward north) and `across`;
    /// its radius wobbles by ±[`Layout::rim_wobble`].
    Ellipse {
        n: f64,
        e: f64,
        along: f64,
        across: f64,
        angle: f64,
    },
    /// A rectangle, same parameters as the ellipse, sharp edges.
    Rect {
        n: f64,
        e: f64,
        along: f64,
        across: f64,
        angle: f64,
    },
}

/// One painting step.
#[derive(Clone, Debug)]
pub(crate) struct Stroke {
    pub shape: Shape,
    pub layer: Layer,
    /// Paints water (true) or land.
    pub water: bool,
    /// How painted land looks (ignored for water).
    pub look: Look,
}

impl Stroke {
    pub fn water(shape: Shape, layer: Layer) -> Self {
        Self {
            shape,
            layer,
            water: true,
            look: Look::Canopy,
        }
    }
    pub fn land(shape: Shape, layer: Layer, look: Look) -> Self {
        Self {
            shape,
            layer,
            water: false,
            look,
        }
    }
}

/// A whole river: map size and strokes.
pub(crate) struct Layout {
    /// Cells north.
    pub rows: usize,
    /// Cells east.
    pub cols: usize,
    /// Meters per cell.
    pub cell: f64,
    /// Seed of the textures and bank wobble.
    pub seed: u64,
    /// How far channel banks wander in and out, ± meters
    /// ([`BANK_WOBBLE`] for natural-looking rivers, 0 for exact widths).
    pub bank_wobble: f64,
    /// How much an ellipse's radius wanders, ± fraction ([`RIM_WOBBLE`]).
    pub rim_wobble: f64,
    pub strokes: Vec<Stroke>,
}

/// The usual [`Layout::bank_wobble`]: ±3 m.
pub(crate) const BANK_WOBBLE: f64 = 3.0;
/// The usual [`Layout::rim_wobble`]: ±12 %.
pub(crate) const RIM_WOBBLE: f64 = 0.12;

/// Value noise on a precomputed lattice, in [0, 1).
struct Lattice {
    inv: f64,
    w: usize,
    h: usize,
    v: Vec<f32>,
}

impl Lattice {
    fn new(north: f64, east: f64, spacing: f64, seed: u64) -> Self {
        let w = (east.max(0.0) / spacing).ceil() as usize + 3;
        let h = (north.max(0.0) / spacing).ceil() as usize + 3;
        let v = (0..h)
            .flat_map(|iy| (0..w).map(move |ix| hash01(ix as i64, iy as i64, seed) as f32))
            .collect();
        Self {
            inv: 1.0 / spacing,
            w,
            h,
            v,
        }
    }

    #[inline]
    fn at(&self, n: f64, e: f64) -> f64 {
        let x = (e * self.inv).clamp(0.0, (self.w - 2) as f64 - 1e-6);
        let y = (n * self.inv).clamp(0.0, (self.h - 2) as f64 - 1e-6);
        let (ix, iy) = (x as usize, y as usize);
        let (fx, fy) = (x - ix as f64, y - iy as f64);
        let (sx, sy) = (fx * fx * (3.0 - 2.0 * fx), fy * fy * (3.0 - 2.0 * fy));
        let k = iy * self.w + ix;
        let (a, b) = (self.v[k] as f64, self.v[k + 1] as f64);
        let (c, d) = (self.v[k + self.w] as f64, self.v[k + self.w + 1] as f64);
        (a + (b - a) * sx) * (1.0 - sy) + (c + (d - c) * sx) * sy
    }
}

/// Two lattices an octave apart, in [0, 1).
struct Fbm(Lattice, Lattice);

impl Fbm {
    fn new(north: f64, east: f64, spacing: f64, seed: u64) -> Self {
        Self(
            Lattice::new(north, east, spacing, seed),
            Lattice::new(north, east, spacing / 2.03, seed ^ 0x5bd1_e995),
        )
    }
    #[inline]
    fn at(&self, n: f64, e: f64) -> f64 {
        (2.0 * self.0.at(n, e) + self.1.at(n, e)) / 3.0
    }
}

/// What rendering produces.
pub(crate) struct Rendered {
    /// Satellite-like picture, north up.
    pub imagery: RgbImage,
    /// True land mask, 255 = land, north up.
    pub truth: GrayImage,
}

/// Cells of a `rows × cols` grid (row 0 = south) overlapped by the box
/// `[n0, n1] × [e0, e1]` meters, as half-open index ranges.
fn cell_box(
    (rows, cols, cell): (usize, usize, f64),
    (n0, n1, e0, e1): (f64, f64, f64, f64),
) -> Option<(std::ops::Range<usize>, std::ops::Range<usize>)> {
    let r0 = (n0 / cell).floor().max(0.0);
    let r1 = ((n1 / cell).ceil() + 1.0).min(rows as f64);
    let c0 = (e0 / cell).floor().max(0.0);
    let c1 = ((e1 / cell).ceil() + 1.0).min(cols as f64);
    (r0 < r1 && c0 < c1).then_some((r0 as usize..r1 as usize, c0 as usize..c1 as usize))
}

/// Renders the layout.
pub(crate) fn render(layout: &Layout) -> Rendered {
    let (rows, cols, cell) = (layout.rows, layout.cols, layout.cell);
    let dims = (rows, cols, cell);
    let (north, east) = (rows as f64 * cell, cols as f64 * cell);
    let seed = layout.seed;
    let wobble = Fbm::new(north, east, 50.0, seed.wrapping_add(101));
    let (bank, bank_span) = (layout.bank_wobble, 2.0 * layout.bank_wobble);
    let rim_span = 2.0 * layout.rim_wobble;
    let rim = Lattice::new(north, east, 10.0, seed.wrapping_add(102));

    let n_cells = rows * cols;
    let mut truth_land = vec![true; n_cells];
    let mut image_land = vec![true; n_cells];
    let mut look = vec![Look::Canopy; n_cells];
    // Truth-only land the picture shows as murky water.
    let mut murky = vec![false; n_cells];
    let mut field = vec![f32::INFINITY; n_cells];

    for stroke in &layout.strokes {
        let mut apply = |k: usize| {
            if stroke.layer != Layer::Image {
                truth_land[k] = !stroke.water;
                murky[k] = !stroke.water && stroke.look != Look::Unseen;
            }
            if stroke.layer != Layer::Truth {
                image_land[k] = !stroke.water;
                look[k] = stroke.look;
            }
        };
        match &stroke.shape {
            Shape::Channel(line) => {
                // Per cell, the smallest (distance to a segment − half-width there).
                let mut touched: Option<(f64, f64, f64, f64)> = None;
                for w in line.windows(2) {
                    let ((n0, e0, h0), (n1, e1, h1)) = (w[0], w[1]);
                    let pad = h0.max(h1) + 4.0;
                    let bb = (
                        n0.min(n1) - pad,
                        n0.max(n1) + pad,
                        e0.min(e1) - pad,
                        e0.max(e1) + pad,
                    );
                    let Some((rr, cc)) = cell_box(dims, bb) else {
                        continue;
                    };
                    touched = Some(match touched {
                        None => bb,
                        Some(t) => (t.0.min(bb.0), t.1.max(bb.1), t.2.min(bb.2), t.3.max(bb.3)),
                    });
                    let (dn, de) = (n1 - n0, e1 - e0);
                    let inv_len2 = 1.0 / (dn * dn + de * de).max(1e-12);
                    for i in rr {
                        let pn = (i as f64 + 0.5) * cell;
                        let row = &mut field[i * cols..(i + 1) * cols];
                        for j in cc.clone() {
                            let pe = (j as f64 + 0.5) * cell;
                            let t = (((pn - n0) * dn + (pe - e0) * de) * inv_len2).clamp(0.0, 1.0);
                            let (qn, qe) = (pn - n0 - t * dn, pe - e0 - t * de);
                            let d = (qn * qn + qe * qe).sqrt() - (h0 + t * (h1 - h0));
                            if (d as f32) < row[j] {
                                row[j] = d as f32;
                            }
                        }
                    }
                }
                if let Some((rr, cc)) = touched.and_then(|bb| cell_box(dims, bb)) {
                    for i in rr {
                        let pn = (i as f64 + 0.5) * cell;
                        for j in cc.clone() {
                            let k = i * cols + j;
                            let f = field[k] as f64;
                            // The wobble is within ±bank: only the rim needs it.
                            if f < -bank {
                                apply(k);
                            } else if f < bank {
                                let pe = (j as f64 + 0.5) * cell;
                                if f < bank_span * (wobble.at(pn, pe) - 0.5) {
                                    apply(k);
                                }
                            }
                            field[k] = f32::INFINITY;
                        }
                    }
                }
            }
            &Shape::Ellipse {
                n,
                e,
                along,
                across,
                angle,
            }
            | &Shape::Rect {
                n,
                e,
                along,
                across,
                angle,
            } => {
                let ellipse = matches!(stroke.shape, Shape::Ellipse { .. });
                let r = along.max(across) * 1.15 + 1.0;
                let Some((rr, cc)) = cell_box(dims, (n - r, n + r, e - r, e + r)) else {
                    continue;
                };
                let (ca, sa) = (angle.cos(), angle.sin());
                for i in rr {
                    let dn = (i as f64 + 0.5) * cell - n;
                    for j in cc.clone() {
                        let de = (j as f64 + 0.5) * cell - e;
                        let u = (de * ca + dn * sa) / along;
                        let v = (-de * sa + dn * ca) / across;
                        let inside = if ellipse {
                            let lim = 1.0 + rim_span * (rim.at(n + dn, e + de) - 0.5);
                            u * u + v * v <= lim * lim
                        } else {
                            u.abs() <= 1.0 && v.abs() <= 1.0
                        };
                        if inside {
                            apply(i * cols + j);
                        }
                    }
                }
            }
        }
    }

    // The distance field is done with: not held while the pictures are painted.
    drop(field);
    paint_pictures(layout, &truth_land, &murky, &image_land, &look)
}

/// A polyline through `line` smoothed by a uniform Catmull-Rom spline,
/// sampled about every `step` meters; half-widths are interpolated linearly.
pub(crate) fn smooth(line: &[Vertex], step: f64) -> Vec<Vertex> {
    if line.len() < 3 {
        return line.to_vec();
    }
    let at = |i: isize| line[i.clamp(0, line.len() as isize - 1) as usize];
    let mut out = Vec::new();
    for i in 0..line.len() as isize - 1 {
        let (p0, p1, p2, p3) = (at(i - 1), at(i), at(i + 1), at(i + 2));
        let len = ((p2.0 - p1.0).powi(2) + (p2.1 - p1.1).powi(2)).sqrt();
        let n = (len / step).ceil().max(1.0) as usize;
        for k in 0..n {
            let t = k as f64 / n as f64;
            let cr = |a: f64, b: f64, c: f64, d: f64| {
                0.5 * (2.0 * b
                    + (c - a) * t
                    + (2.0 * a - 5.0 * b + 4.0 * c - d) * t * t
                    + (3.0 * b - a - 3.0 * c + d) * t * t * t)
            };
            out.push((
                cr(p0.0, p1.0, p2.0, p3.0),
                cr(p0.1, p1.1, p2.1, p3.1),
                p1.2 + (p2.2 - p1.2) * t,
            ));
        }
    }
    out.push(line[line.len() - 1]);
    out
}

/// 3-4 chamfer distance, in thirds of a cell, from every cell to the
/// nearest cell whose `land` equals `target`, saturated at `cap` thirds.
fn chamfer(land: &[bool], rows: usize, cols: usize, target: bool, cap: u16) -> Vec<u16> {
    let mut d: Vec<u16> = land
        .iter()
        .map(|&l| if l == target { 0 } else { cap })
        .collect();
    for i in 0..rows {
        let (above, row) = d.split_at_mut(i * cols);
        let row = &mut row[..cols];
        let prev = (i > 0).then(|| &above[(i - 1) * cols..]);
        for j in 0..cols {
            let mut v = row[j];
            if j > 0 {
                v = v.min(row[j - 1] + 3);
            }
            if let Some(p) = prev {
                v = v.min(p[j] + 3);
                if j > 0 {
                    v = v.min(p[j - 1] + 4);
                }
                if j + 1 < cols {
                    v = v.min(p[j + 1] + 4);
                }
            }
            row[j] = v.min(cap);
        }
    }
    for i in (0..rows).rev() {
        let (row, below) = d.split_at_mut((i + 1) * cols);
        let row = &mut row[i * cols..];
        let next = (i + 1 < rows).then_some(&below[..cols.min(below.len())]);
        for j in (0..cols).rev() {
            let mut v = row[j];
            if j + 1 < cols {
                v = v.min(row[j + 1] + 3);
            }
            if let Some(p) = next {
                v = v.min(p[j] + 3);
                if j + 1 < cols {
                    v = v.min(p[j + 1] + 4);
                }
                if j > 0 {
                    v = v.min(p[j - 1] + 4);
                }
            }
            row[j] = v.min(cap);
        }
    }
    d
}

/// Colours the picture from the picture's land/water and writes the truth.
fn paint_pictures(
    layout: &Layout,
    truth_land: &[bool],
    murky: &[bool],
    image_land: &[bool],
    look: &[Look],
) -> Rendered {
    let (rows, cols, cell) = (layout.rows, layout.cols, layout.cell);
    let (north, east) = (rows as f64 * cell, cols as f64 * cell);
    let seed = layout.seed;
    let canopy_n = Fbm::new(north, east, 22.0, seed.wrapping_add(1));
    let clearing_n = Lattice::new(north, east, 125.0, seed.wrapping_add(3));
    let ripple_n = Lattice::new(north, east, 16.0, seed.wrapping_add(4));
    // Thirds of a cell; the bank is 4 m of sand, water deepens over 30 m.
    let third = cell / 3.0;
    let to_water = chamfer(
        image_land,
        rows,
        cols,
        false,
        ((4.0 / third).ceil() as u16).max(1),
    );
    let to_land = chamfer(
        image_land,
        rows,
        cols,
        true,
        ((30.0 / third).ceil() as u16).max(1),
    );

    let mut rgb = vec![0u8; rows * cols * 3];
    let mut mask = vec![0u8; rows * cols];
    // Rows in parallel: each pixel depends on its own cell alone, so the
    // pictures are the same whatever the threads.
    let paint_row = |(py, (out, out_mask)): (usize, (&mut [u8], &mut [u8]))| {
        let i = rows - 1 - py;
        let pn = (i as f64 + 0.5) * cell;
        for j in 0..cols {
            let k = i * cols + j;
            let pe = (j as f64 + 0.5) * cell;
            let fine = hash01(j as i64, i as i64, seed.wrapping_add(2));
            let c = if image_land[k] {
                let bank = to_water[k] as f64 * third;
                match look[k] {
                    Look::Canopy | Look::Unseen => {
                        let canopy = canopy_n.at(pn, pe);
                        let clearing = clearing_n.at(pn, pe);
                        forest_color(canopy, fine, clearing, 0.75, bank)
                    }
                    Look::Sand => {
                        let g = 12.0 * (ripple_n.at(pn, pe) - 0.5) + 10.0 * fine;
                        [178.0 + g, 160.0 + g, 120.0 + 0.6 * g]
                    }
                }
            } else {
                let depth = (to_land[k] as f64 * third / 30.0).min(1.0);
                let mut c = mix([78.0, 92.0, 104.0], [30.0, 58.0, 82.0], depth);
                let b = 14.0 * (ripple_n.at(pn, pe) - 0.5) + 5.0 * (fine - 0.5);
                c = [c[0] + b, c[1] + b, c[2] + b];
                if murky[k] {
                    // Flooded ground: murkier and greener, still open water to a camera.
                    c = mix(c, [62.0, 82.0, 88.0], 0.6);
                }
                c
            };
            out[3 * j..3 * j + 3].copy_from_slice(&to_rgb(c));
            out_mask[j] = if truth_land[k] { 255 } else { 0 };
        }
    };
    rgb.par_chunks_mut(cols * 3)
        .zip(mask.par_chunks_mut(cols))
        .enumerate()
        .for_each(paint_row);
    Rendered {
        imagery: RgbImage::from_raw(cols as u32, rows as u32, rgb).expect("rows × cols × 3 bytes"),
        truth: GrayImage::from_raw(cols as u32, rows as u32, mask).expect("rows × cols bytes"),
    }
}
