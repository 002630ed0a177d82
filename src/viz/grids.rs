//! Value layers: grids logged as numbers the viewer can hover (Q, the risk
//! q, the belief masses), not as pictures.
//!
//! Each grid is cut into tiles of at most [`TILE_PX`] × [`TILE_PX`] pixels
//! (the viewer rejects textures wider or taller than [`MAX_TEXTURE_PX`]), each
//! logged as a single-channel `DepthImage` (its `meter` makes hovering show
//! the value: Q and q as themselves, the masses as bytes of whole percent
//! with `meter = 100`) at `PATH/tile_R_C`, R counted from the map's
//! north edge and C from its west edge. A tile carries a static
//! `Transform3D` that places it in the map view's frame (x = east, y = meters
//! south of the north edge): pixel (x, y) of tile (R, C) is the cell at
//! picture column `x0 + x`, picture row `y0 + y`, drawn at
//! `cell · (x0 + x, y0 + y)`.
//!
//! [`Tracker`] remembers a 64-bit hash (XXH3) of the bytes each tile last
//! held, so an update logs only the tiles whose values changed, without
//! keeping a copy of every layer (12 bytes a cell for the five layers, on a
//! 50 M-cell map 600 MB): a changed tile goes unnoticed only if its new
//! bytes hash to the old value, a chance of 2⁻⁶⁴ per tile and update.

use rerun::datatypes::ChannelDatatype;

use crate::paths;
use crate::sensor::Scan;
use crate::sim::Simulation;

/// The largest texture side the viewer accepts, px.
pub const MAX_TEXTURE_PX: usize = 4096;

/// The side of a tile, px: small enough that a local change (a few meters
/// of newly sensed shore) re-logs a small part of the map, large enough
/// that a 50 M-cell map is 200 tiles a layer, not 800: each tile is two
/// chunks (its placement and its first values), and a chunk costs ≈ 3 KB
/// of schema and file index whatever it holds (at 256 px, 26 MB of a 50
/// M-cell recording's 130). The built-in maps are 4 × 2 tiles.
pub const TILE_PX: usize = 512;

/// A rectangle of picture pixels: columns `x0 .. x0 + w` (east), rows
/// `y0 .. y0 + h` counted from the north edge.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Tile {
    /// Tile row, from the north edge.
    pub row: usize,
    /// Tile column, from the west edge.
    pub col: usize,
    /// First picture column.
    pub x0: usize,
    /// First picture row (from the north edge).
    pub y0: usize,
    /// Width, px.
    pub w: usize,
    /// Height, px.
    pub h: usize,
}

impl Tile {
    /// The tile's entity name below its layer: `tile_R_C`.
    pub fn name(&self) -> String {
        format!("tile_{}_{}", self.row, self.col)
    }

    /// True when the tile and the pixel rectangle `[x0, x1) × [y0, y1)` overlap.
    pub fn overlaps(&self, [x0, y0, x1, y1]: [usize; 4]) -> bool {
        self.x0 < x1 && x0 < self.x0 + self.w && self.y0 < y1 && y0 < self.y0 + self.h
    }
}

/// The tiles of a `width` × `height` picture, row by row from the north-west
/// corner: every pixel in exactly one tile, none wider or taller than
/// `size` (the last row and column of tiles take what is left).
///
/// # Panics
/// When `size` is 0 or above [`MAX_TEXTURE_PX`].
pub fn tiles(width: usize, height: usize, size: usize) -> Vec<Tile> {
    assert!(
        (1..=MAX_TEXTURE_PX).contains(&size),
        "tile size {size} outside 1..={MAX_TEXTURE_PX}"
    );
    let mut out = Vec::new();
    for (row, y0) in (0..height).step_by(size).enumerate() {
        for (col, x0) in (0..width).step_by(size).enumerate() {
            out.push(Tile {
                row,
                col,
                x0,
                y0,
                w: size.min(width - x0),
                h: size.min(height - y0),
            });
        }
    }
    out
}

/// A value a tile can hold: a tile's values are sent (and compared, by the
/// hash of the bytes) as the little-endian bytes of a single-channel image
/// of the type [`Texel::encode`] picks for the tile.
pub trait Texel: Copy + Send {
    /// The tile's channel type and the bytes of its `n` values `vals`, row
    /// by row. The values come from an iterator, not a slice, so that a
    /// tile is encoded as it is read, with no copy of its values (a
    /// 512² tile of Q was 4 MB of values and 2 MB of rounded values for
    /// 1 MB sent; each fresh buffer is page faults).
    fn encode(n: usize, vals: impl Iterator<Item = Self> + Clone) -> (ChannelDatatype, Vec<u8>);

    /// [`Texel::encode`] of a slice.
    fn encode_slice(vals: &[Self]) -> (ChannelDatatype, Vec<u8>) {
        Self::encode(vals.len(), vals.iter().copied())
    }
}

impl Texel for f32 {
    fn encode(n: usize, vals: impl Iterator<Item = Self> + Clone) -> (ChannelDatatype, Vec<u8>) {
        let mut b = Vec::with_capacity(4 * n);
        vals.for_each(|v| b.extend_from_slice(&v.to_le_bytes()));
        (ChannelDatatype::F32, b)
    }
}

impl Texel for u8 {
    fn encode(n: usize, vals: impl Iterator<Item = Self> + Clone) -> (ChannelDatatype, Vec<u8>) {
        let mut b = Vec::with_capacity(n);
        b.extend(vals);
        (ChannelDatatype::U8, b)
    }
}

/// Fraction bits Q keeps below the price of one land cell (f16's 10: a
/// relative error of at most 2⁻¹¹): all the water a route can take.
pub const Q_WATER_BITS: u32 = 10;

/// Fraction bits Q keeps at or above the price of one land cell,
/// `(1 + κ·q_land/ν)·h` (2·10⁶ on the built-in maps: Q there is the price
/// of crossing land, or of water cut off behind it, and only its order
/// matters): a relative error of at most 2⁻⁵ (3 %). Fewer bits, fewer
/// distinct values: land's Q, most of a map, compresses 4× better than at
/// 10 bits (riverine).
pub const Q_LAND_BITS: u32 = 4;

/// `v` rounded (half up, on the magnitude) to `bits` fraction bits of its
/// binary significand: within `2^-(bits+1)` of `v`, relatively. 0, ±∞ and
/// NaN stay as they are; a value that would round past `f64::MAX` is cut
/// to `bits` instead.
pub fn round_fraction(v: f64, bits: u32) -> f64 {
    if v == 0.0 || !v.is_finite() || bits >= 52 {
        return v;
    }
    let drop = 52 - bits;
    let x = v.to_bits();
    let keep = !((1u64 << drop) - 1);
    let up = f64::from_bits((x + (1 << (drop - 1))) & keep);
    if up.is_finite() {
        up
    } else {
        f64::from_bits(x & keep)
    }
}

/// One cell of Q as logged: its value and whether it is below the price
/// of one land cell (which decides the precision kept, [`Q_WATER_BITS`] or
/// [`Q_LAND_BITS`]).
///
/// A tile is f32 when every rounded finite value fits f32 (then exactly:
/// at most 11 significant bits; below f32's normal range, 1.2·10⁻³⁸,
/// subnormal), else f64, so no finite Q ever shows as +∞; an unreachable
/// cell (+∞) stays +∞.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QCell {
    /// Q.
    pub q: f64,
    /// Q is below the price of one land cell: [`Q_WATER_BITS`] kept.
    pub fine: bool,
}

impl QCell {
    /// Q's cell, `fine` below `land_cell` (the price of one land cell).
    pub fn new(q: f64, land_cell: f64) -> Self {
        Self {
            q,
            fine: q < land_cell,
        }
    }

    /// The value the viewer is sent: Q rounded to the cell's precision.
    pub fn rounded(self) -> f64 {
        round_fraction(self.q, if self.fine { Q_WATER_BITS } else { Q_LAND_BITS })
    }
}

impl Texel for QCell {
    fn encode(n: usize, vals: impl Iterator<Item = Self> + Clone) -> (ChannelDatatype, Vec<u8>) {
        // f32 unless a rounded finite value does not fit it (then the tile
        // is encoded again, as f64): one pass over the values, almost always.
        let mut b = Vec::with_capacity(4 * n);
        for c in vals.clone() {
            let v = c.rounded();
            if v.is_finite() && v.abs() > f32::MAX as f64 {
                let mut b = Vec::with_capacity(8 * n);
                vals.for_each(|c| b.extend_from_slice(&c.rounded().to_le_bytes()));
                return (ChannelDatatype::F64, b);
            }
            b.extend_from_slice(&(v as f32).to_le_bytes());
        }
        (ChannelDatatype::F32, b)
    }
}

/// What was last logged of each tile of one grid.
#[derive(Clone, Debug)]
pub struct Tracker<T: Texel> {
    width: usize,
    height: usize,
    tiles: Vec<Tile>,
    /// Per tile, the hash of its values' bytes (row-major) when last taken.
    last: Vec<Option<u64>>,
    _texel: std::marker::PhantomData<T>,
}

impl<T: Texel> Tracker<T> {
    /// A `width` × `height` picture in tiles of `size` px, nothing logged yet.
    pub fn new(width: usize, height: usize, size: usize) -> Self {
        let tiles = tiles(width, height, size);
        let last = vec![None; tiles.len()];
        Self {
            width,
            height,
            tiles,
            last,
            _texel: std::marker::PhantomData,
        }
    }

    /// The picture's width and height, px.
    pub fn size(&self) -> [usize; 2] {
        [self.width, self.height]
    }

    /// The tiles.
    pub fn tiles(&self) -> &[Tile] {
        &self.tiles
    }

    /// The tiles whose values differ (bitwise, as encoded) from what was
    /// last taken, all of them the first time, each with its values row
    /// by row and their encoding ([`Texel::encode`]); they are remembered
    /// as taken. `value(x, y)` is the picture's pixel (x east, y from the
    /// north edge). With `within = Some([x0, y0, x1, y1])` only the tiles
    /// overlapping that pixel rectangle are looked at: the caller promises
    /// nothing changed outside it (tiles never taken are looked at anyway).
    pub fn take_changed(
        &mut self,
        value: impl Fn(usize, usize) -> T + Sync,
        within: Option<[usize; 4]>,
    ) -> Vec<Taken> {
        let mut out = Vec::new();
        let none: Result<(), std::convert::Infallible> =
            self.for_each_changed(value, within, |_, t| {
                out.push(t);
                Ok(())
            });
        let Ok(()) = none;
        out
    }

    /// [`Tracker::take_changed`] a few tiles at a time: `f` gets each
    /// changed tile (with its position in [`Tracker::tiles`]) in tile
    /// order, as soon as its batch is read, so only a batch of tiles'
    /// values is held (on a first logging, a whole layer's would be). The
    /// tiles of a batch (two per thread) are read, encoded and hashed in
    /// parallel. Stops at `f`'s first error, with the tiles before it taken.
    pub fn for_each_changed<E>(
        &mut self,
        value: impl Fn(usize, usize) -> T + Sync,
        within: Option<[usize; 4]>,
        mut f: impl FnMut(usize, Taken) -> Result<(), E>,
    ) -> Result<(), E> {
        use rayon::prelude::*;
        let wanted: Vec<usize> = (0..self.tiles.len())
            .filter(|&k| self.last[k].is_none() || within.is_none_or(|r| self.tiles[k].overlaps(r)))
            .collect();
        let batch = 2 * rayon::current_num_threads().max(1);
        for ks in wanted.chunks(batch) {
            let read: Vec<(Taken, u64)> = ks
                .par_iter()
                .map(|&k| {
                    let tile = self.tiles[k];
                    let value = &value;
                    let (x0, w) = (tile.x0, tile.w);
                    let vals = (tile.y0..tile.y0 + tile.h)
                        .flat_map(move |y| (x0..x0 + w).map(move |x| value(x, y)));
                    let (datatype, bytes) = T::encode(tile.w * tile.h, vals);
                    // Seeded by the channel type: equal bytes of another type differ.
                    let hash = xxhash_rust::xxh3::xxh3_64_with_seed(&bytes, datatype as u64);
                    let taken = Taken {
                        tile,
                        datatype,
                        bytes,
                    };
                    (taken, hash)
                })
                .collect();
            for (&k, (taken, hash)) in ks.iter().zip(read) {
                if self.last[k] == Some(hash) {
                    continue;
                }
                self.last[k] = Some(hash);
                f(k, taken)?;
            }
        }
        Ok(())
    }
}

/// A tile [`Tracker::take_changed`] took: its values' encoding.
#[derive(Clone, Debug)]
pub struct Taken {
    /// The tile.
    pub tile: Tile,
    /// The channel type sent.
    pub datatype: ChannelDatatype,
    /// The bytes sent.
    pub bytes: Vec<u8>,
}

/// Widens the pixel rectangle `window` (`[x0, y0, x1, y1)`, `None`: empty)
/// to hold `rect`.
pub fn widen(window: &mut Option<[usize; 4]>, rect: [usize; 4]) {
    let w = window.get_or_insert(rect);
    *w = [
        w[0].min(rect[0]),
        w[1].min(rect[1]),
        w[2].max(rect[2]),
        w[3].max(rect[3]),
    ];
}

/// How a value layer is drawn and where it goes.
#[derive(Clone, Copy, Debug)]
pub struct Look {
    /// Colormap of the values.
    pub colormap: rerun::components::Colormap,
    /// The stored values mapped to the colormap's ends.
    pub range: [f64; 2],
    /// Stored units per shown unit: the viewer shows a stored value
    /// divided by this on hover (1: the value itself).
    pub meter: f32,
    /// Draw order (the value layers go under the pictures).
    pub draw_order: f32,
}

/// One value grid logged as tiles under `path`.
#[derive(Clone, Debug)]
pub struct Layer<T: Texel> {
    path: &'static str,
    cell: f64,
    look: Look,
    tracker: Tracker<T>,
    /// Per tile: its placement has been logged.
    placed: Vec<bool>,
}

impl<T: Texel> Layer<T> {
    /// A `width` × `height` grid of `cell`-meter cells, drawn with `look`.
    pub fn new(path: &'static str, width: usize, height: usize, cell: f64, look: Look) -> Self {
        let tracker = Tracker::new(width, height, TILE_PX);
        Self {
            path,
            cell,
            look,
            placed: vec![false; tracker.tiles().len()],
            tracker,
        }
    }

    /// The layer's entity path.
    pub fn path(&self) -> &'static str {
        self.path
    }

    /// Sets the colormap range (for tiles logged from now on).
    pub fn set_range(&mut self, range: [f64; 2]) {
        self.look.range = range;
    }

    /// Logs the tiles whose values changed (all of them the first time),
    /// each tile's placement once; returns how many tiles were logged.
    /// `value` and `within` as in [`Tracker::take_changed`].
    pub fn log(
        &mut self,
        rec: &rerun::RecordingStream,
        value: impl Fn(usize, usize) -> T + Sync,
        within: Option<[usize; 4]>,
    ) -> rerun::RecordingStreamResult<usize> {
        let (path0, cell, look) = (self.path, self.cell, self.look);
        let placed = &mut self.placed;
        let mut logged = 0;
        // One tile at a time: a first logging holds one tile's values, not
        // a whole layer's.
        self.tracker.for_each_changed(value, within, |k, taken| {
            let Taken {
                tile,
                datatype,
                bytes,
                ..
            } = taken;
            let path = format!("{}/{}", path0, tile.name());
            if !placed[k] {
                placed[k] = true;
                let h = cell as f32;
                let at = [tile.x0 as f32 * h, tile.y0 as f32 * h, 0.0];
                rec.log_static(
                    path.as_str(),
                    &rerun::Transform3D::from_translation_scale(at, rerun::Scale3D::uniform(h)),
                )?;
            }
            let img = rerun::DepthImage::from_data_type_and_bytes(
                bytes,
                [tile.w as u32, tile.h as u32],
                datatype,
            )
            .with_meter(look.meter)
            .with_colormap(look.colormap)
            .with_depth_range(look.range)
            .with_draw_order(look.draw_order);
            rec.log(path.as_str(), &img)?;
            logged += 1;
            Ok::<(), rerun::RecordingStreamError>(())
        })?;
        Ok(logged)
    }
}

/// The price of one land cell in Q, `(1 + κ·q_land/ν)·h`: from it on Q
/// keeps [`Q_LAND_BITS`].
pub fn land_cell_price(sim: &Simulation) -> f64 {
    let c = sim.setup().cost;
    (1.0 + c.risk_scale * c.land / sim.vehicle().speed) * sim.layers().q.cell()
}

/// A belief mass is sent as a whole percent (a byte of `1 / MASS_STEPS`,
/// the convention of occupancy grids; with `meter = MASS_STEPS` the viewer
/// shows the mass itself): within `1 / (2 · MASS_STEPS)` = 0.005 of it.
/// The masses the prior and the sensor start from (.6, .4, .8, .7, …) are
/// whole steps.
pub const MASS_STEPS: u8 = 100;

/// `m` (in [0, 1]) in whole [`MASS_STEPS`], rounded.
pub fn mass_step(m: f32) -> u8 {
    (m.clamp(0.0, 1.0) * MASS_STEPS as f32).round() as u8
}

/// Draw orders of the value layers, in their own view ("Values", beside
/// the map view: `viz::blueprint`), so that they never cover the
/// pictures. In one view with the pictures, Rerun 0.36.3 drew them over
/// the pictures of a map of several tiles, whatever their draw order, and
/// as transparent images they still blanked tiles of the level set on a
/// 50 M-cell map (`scripts/viewer_multitile_repro.py`). The viewer lists
/// every value under the pointer (all the images there, drawn or not).
mod order {
    pub const Q: f32 = -5.0;
    pub const RISK: f32 = -4.0;
    pub const LAND: f32 = -3.0;
    pub const WATER: f32 = -2.0;
    pub const UNKNOWN: f32 = -1.0;
}

/// The run's value layers: Q at each level-set computation, and the risk q
/// and the belief masses as the vessel senses, with the same cadence as the
/// belief picture (at most every `every` steps, and whenever forced).
pub struct Values {
    q_level_set: Layer<QCell>,
    risk: Layer<f32>,
    land: Layer<u8>,
    water: Layer<u8>,
    unknown: Layer<u8>,
    /// Picture rows (= grid rows).
    rows: usize,
    /// Pixels beyond a fused cell that q can change in.
    reach: usize,
    /// The pixel rectangle sensed since the masses were last logged.
    window: Option<[usize; 4]>,
    /// The step the masses were last logged at.
    logged: Option<u64>,
    every: u64,
    /// Q has been logged (its colormap range is set then).
    q_logged: bool,
}

impl Values {
    /// The layers of `sim`'s map; the masses are logged at most every
    /// `every` steps unless forced.
    pub fn new(sim: &Simulation, every: u64) -> Self {
        let q = &sim.layers().q;
        let (w, h, cell) = (q.cols(), q.rows(), q.cell());
        let viridis = rerun::components::Colormap::Viridis;
        let look = |range: [f64; 2], meter: f32, draw_order: f32| Look {
            colormap: viridis,
            range,
            meter,
            draw_order,
        };
        let cost = sim.setup().cost;
        let mass = |path, draw| {
            let m = MASS_STEPS as f64;
            Layer::new(path, w, h, cell, look([0.0, m], MASS_STEPS as f32, draw))
        };
        Self {
            q_level_set: Layer::new(paths::VALUES_Q, w, h, cell, look([0.0, 1.0], 1.0, order::Q)),
            // Water 0, the band 1e3 at the top of the scale, land beyond it.
            risk: Layer::new(
                paths::VALUES_RISK,
                w,
                h,
                cell,
                look([0.0, cost.near_land], 1.0, order::RISK),
            ),
            land: mass(paths::VALUES_LAND, order::LAND),
            water: mass(paths::VALUES_WATER, order::WATER),
            unknown: mass(paths::VALUES_UNKNOWN, order::UNKNOWN),
            rows: h,
            reach: (sim.layers().near.cap() / cell).ceil() as usize + 2,
            window: None,
            logged: None,
            every,
            q_logged: false,
        }
    }

    /// Logs the tiles of Q that changed (all of them the first time; the
    /// colormap spans the first Q's values on water, as the picture's shade).
    pub fn level_set(
        &mut self,
        rec: &rerun::RecordingStream,
        sim: &Simulation,
        qmax: f64,
    ) -> rerun::RecordingStreamResult<()> {
        let q = sim.level_set().q();
        if !self.q_logged {
            self.q_logged = true;
            self.q_level_set.set_range([0.0, qmax]);
        }
        let rows = self.rows;
        let land_cell = land_cell_price(sim);
        let cell = |x: usize, y: usize| QCell::new(*q.get(rows - 1 - y, x), land_cell);
        self.q_level_set.log(rec, cell, None)?;
        Ok(())
    }

    /// Notes the cells a scan fused (the masses can change there, q within
    /// its reach of them).
    pub fn sensed(&mut self, scan: &Scan) {
        let rows = self.rows;
        for &(r, c) in scan.cells.iter().flatten() {
            let (x, y) = (c, rows - 1 - r);
            widen(&mut self.window, [x, y, x + 1, y + 1]);
        }
    }

    /// Logs the changed tiles of q and the masses: the first time all of
    /// them, then when something was sensed since, at most every `every`
    /// steps unless `force`.
    pub fn belief(
        &mut self,
        rec: &rerun::RecordingStream,
        sim: &Simulation,
        force: bool,
    ) -> rerun::RecordingStreamResult<()> {
        let step = sim.steps();
        let first = self.logged.is_none();
        let due = self.logged.is_none_or(|last| step >= last + self.every);
        if !first && (self.window.is_none() || !(force || due)) {
            return Ok(());
        }
        // The masses change on the fused cells only, q within its reach of them.
        let within = self.window.take();
        let reach = within.map(|[x0, y0, x1, y1]| {
            let m = self.reach;
            [x0.saturating_sub(m), y0.saturating_sub(m), x1 + m, y1 + m]
        });
        self.logged = Some(step);
        let rows = self.rows;
        let q = &sim.layers().q;
        self.risk
            .log(rec, |x, y| q.at(rows - 1 - y, x) as f32, reach)?;
        let b = sim.belief();
        let at = |x: usize, y: usize| b.mass(rows - 1 - y, x);
        self.land
            .log(rec, |x, y| mass_step(at(x, y).land), within)?;
        self.water
            .log(rec, |x, y| mass_step(at(x, y).water), within)?;
        self.unknown
            .log(rec, |x, y| mass_step(at(x, y).unknown), within)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiles_cover_the_picture_exactly_once_and_stay_within_the_texture_limit() {
        for &(w, h, s) in &[
            (1700, 600, TILE_PX),
            (1700, 600, 4096),
            (10_000, 5000, 4096),
            (1, 1, 7),
            (17, 9, 4),
            (256, 512, 256),
        ] {
            let ts = tiles(w, h, s);
            let mut hits = vec![0u8; w * h];
            for t in &ts {
                assert!(t.w >= 1 && t.h >= 1, "{t:?}");
                assert!(t.w <= s && t.h <= s && t.w <= MAX_TEXTURE_PX && t.h <= MAX_TEXTURE_PX);
                assert_eq!((t.x0, t.y0), (t.col * s, t.row * s));
                for y in t.y0..t.y0 + t.h {
                    for x in t.x0..t.x0 + t.w {
                        hits[y * w + x] += 1;
                    }
                }
            }
            assert!(hits.iter().all(|&n| n == 1), "{w}×{h} in {s}");
            assert_eq!(ts.len(), w.div_ceil(s) * h.div_ceil(s));
        }
    }

    #[test]
    #[should_panic(expected = "outside")]
    fn a_tile_larger_than_the_texture_limit_is_refused() {
        tiles(5000, 10, MAX_TEXTURE_PX + 1);
    }

    /// The f32 values of a tile's bytes.
    fn f32s(bytes: &[u8]) -> Vec<f32> {
        let four = bytes.chunks_exact(4);
        four.map(|b| f32::from_le_bytes(b.try_into().unwrap()))
            .collect()
    }

    fn grid(w: usize, h: usize) -> Vec<f32> {
        (0..w * h).map(|k| (k as f32).sqrt()).collect()
    }

    #[test]
    fn the_first_take_holds_every_tile_then_an_unchanged_grid_holds_none() {
        let (w, h) = (50, 30);
        let g = grid(w, h);
        let mut t = Tracker::<f32>::new(w, h, 16);
        let first = t.take_changed(|x, y| g[y * w + x], None);
        assert_eq!(first.len(), t.tiles().len());
        for Taken { tile, bytes, .. } in &first {
            let vals = f32s(bytes);
            assert_eq!(vals.len(), tile.w * tile.h);
            assert_eq!(vals[0], g[tile.y0 * w + tile.x0]);
            assert_eq!(
                *vals.last().unwrap(),
                g[(tile.y0 + tile.h - 1) * w + tile.x0 + tile.w - 1]
            );
        }
        assert!(t.take_changed(|x, y| g[y * w + x], None).is_empty());
        assert!(t
            .take_changed(|x, y| g[y * w + x], Some([0, 0, w, h]))
            .is_empty());
    }

    #[test]
    fn a_changed_cell_marks_exactly_its_tile_dirty() {
        let (w, h) = (50, 30);
        let mut g = grid(w, h);
        let mut t = Tracker::<f32>::new(w, h, 16);
        t.take_changed(|x, y| g[y * w + x], None);
        for &(x, y) in &[(0, 0), (15, 15), (16, 15), (49, 29), (33, 17)] {
            g[y * w + x] += 1.0;
            let changed = t.take_changed(|x, y| g[y * w + x], None);
            assert_eq!(changed.len(), 1, "({x}, {y})");
            let tile = changed[0].tile;
            assert_eq!((tile.col, tile.row), (x / 16, y / 16));
            assert_eq!(
                f32s(&changed[0].bytes)[(y - tile.y0) * tile.w + x - tile.x0],
                g[y * w + x]
            );
            assert!(t.take_changed(|x, y| g[y * w + x], None).is_empty());
        }
    }

    #[test]
    fn equality_is_bitwise() {
        let (w, h) = (4, 4);
        let mut g = vec![0.0f32; w * h];
        let mut t = Tracker::<f32>::new(w, h, 4);
        t.take_changed(|x, y| g[y * w + x], None);
        g[5] = -0.0; // == 0.0, other bits
        assert_eq!(t.take_changed(|x, y| g[y * w + x], None).len(), 1);
        g[5] = f32::NAN; // != itself, same bits each time
        assert_eq!(t.take_changed(|x, y| g[y * w + x], None).len(), 1);
        assert!(t.take_changed(|x, y| g[y * w + x], None).is_empty());
    }

    #[test]
    fn a_window_limits_the_tiles_looked_at() {
        let (w, h) = (64, 64);
        let mut g = grid(w, h);
        let mut t = Tracker::<f32>::new(w, h, 16);
        t.take_changed(|x, y| g[y * w + x], None);
        g[40 * w + 40] = -1.0;
        g[2 * w + 2] = -1.0;
        // Only the window's tile is looked at: the change at (2, 2) waits.
        let near = t.take_changed(|x, y| g[y * w + x], Some([35, 35, 45, 45]));
        assert_eq!(near.len(), 1);
        assert_eq!((near[0].tile.col, near[0].tile.row), (2, 2));
        let rest = t.take_changed(|x, y| g[y * w + x], None);
        assert_eq!(rest.len(), 1);
        assert_eq!((rest[0].tile.col, rest[0].tile.row), (0, 0));
    }

    #[test]
    fn tiles_are_sent_as_little_endian_values_of_their_type() {
        let (d, b) = f32::encode_slice(&[1.0, -2.5]);
        assert_eq!((d, b.len()), (ChannelDatatype::F32, 8));
        assert_eq!(f32::from_le_bytes(b[4..8].try_into().unwrap()), -2.5);
        assert_eq!(
            u8::encode_slice(&[3, 250]),
            (ChannelDatatype::U8, vec![3, 250])
        );
    }

    /// What the viewer shows on hover for pixel `k` of a tile sent as
    /// `(datatype, bytes)` with `meter`: the stored value / meter.
    fn shown((d, b): &(ChannelDatatype, Vec<u8>), k: usize, meter: f64) -> f64 {
        let v = match d {
            ChannelDatatype::F32 => f32::from_le_bytes(b[4 * k..][..4].try_into().unwrap()) as f64,
            ChannelDatatype::F64 => f64::from_le_bytes(b[8 * k..][..8].try_into().unwrap()),
            ChannelDatatype::U8 => b[k] as f64,
            other => panic!("{other:?}"),
        };
        v / meter
    }

    #[test]
    fn q_keeps_its_whole_finite_range_within_the_stated_tolerance_and_infinity() {
        // f16 made every Q above 65504 +∞: the land's (≈ 2e6 a meter in),
        // and a long river's water (1e5 and more).
        let qs = [
            0.0,
            1e-3,
            0.7,
            1.0,
            1234.567,
            65504.0,
            65520.0,
            123_456.7,
            2.5e6,
            8.8e8,
            3.0e38,
            f64::INFINITY,
        ];
        for fine in [true, false] {
            let cells: Vec<QCell> = qs.iter().map(|&q| QCell { q, fine }).collect();
            let sent = QCell::encode_slice(&cells);
            assert_eq!(sent.0, ChannelDatatype::F32, "all fit f32");
            let bits = if fine { Q_WATER_BITS } else { Q_LAND_BITS };
            let tol = 2f64.powi(-(bits as i32 + 1));
            for (k, &q) in qs.iter().enumerate() {
                let s = shown(&sent, k, 1.0);
                if q.is_infinite() {
                    assert_eq!(s, f64::INFINITY);
                } else {
                    assert!(s.is_finite(), "Q {q} shows as {s}");
                    assert!((s - q).abs() <= tol * q, "Q {q} shows as {s} (fine {fine})");
                }
            }
        }
        // Beyond f32's range the tile is f64, still within the tolerance.
        let big = [QCell::new(1.0, 2e6), QCell::new(7.7e120, 2e6)];
        assert_eq!((big[0].fine, big[1].fine), (true, false));
        let sent = QCell::encode_slice(&big);
        assert_eq!(sent.0, ChannelDatatype::F64);
        assert_eq!(shown(&sent, 0, 1.0), 1.0);
        let s = shown(&sent, 1, 1.0);
        assert!(
            (s / 7.7e120 - 1.0).abs() <= 2f64.powi(-(Q_LAND_BITS as i32 + 1)),
            "{s}"
        );
    }

    #[test]
    fn rounding_to_fraction_bits_is_to_the_nearest_and_keeps_the_special_values() {
        assert_eq!(
            round_fraction(1.0 + 2f64.powi(-11), 10),
            1.0 + 2f64.powi(-10)
        );
        assert_eq!(round_fraction(1.0 + 2f64.powi(-12), 10), 1.0);
        assert_eq!(round_fraction(2047.0, 10), 2047.0); // 11 significant bits
        assert_eq!(round_fraction(2047.5, 10), 2048.0); // carries into the exponent
        assert_eq!(round_fraction(-3.0, 0), -4.0);
        assert_eq!(
            round_fraction(f64::MAX, 4),
            f64::from_bits(f64::MAX.to_bits() & !((1 << 48) - 1))
        );
        for v in [0.0, -0.0, f64::INFINITY, f64::NEG_INFINITY] {
            assert_eq!(round_fraction(v, 5).to_bits(), v.to_bits());
        }
        assert!(round_fraction(f64::NAN, 5).is_nan());
        // Within 2^-(bits+1) relatively, over many magnitudes.
        let mut v = 1e-30;
        while v < 1e300 {
            for bits in [Q_LAND_BITS, Q_WATER_BITS] {
                let r = round_fraction(v, bits);
                assert!(
                    (r - v).abs() <= 2f64.powi(-(bits as i32 + 1)) * v,
                    "{v} {bits}"
                );
            }
            v *= 1.37;
        }
    }

    #[test]
    fn masses_are_whole_steps_within_half_a_step() {
        for k in 0..=1000 {
            let m = k as f32 / 1000.0;
            let sent = (ChannelDatatype::U8, vec![mass_step(m)]);
            let s = shown(&sent, 0, MASS_STEPS as f64);
            assert!(
                (s - m as f64).abs() <= 0.5 / MASS_STEPS as f64 + 1e-7,
                "{m}: {s}"
            );
        }
        for m in [0.0f32, 0.2, 0.3, 0.4, 0.6, 0.7, 0.8, 1.0] {
            let s = mass_step(m) as f64 / MASS_STEPS as f64;
            assert!((s - m as f64).abs() < 1e-7, "{m} is a whole step");
        }
        assert_eq!((mass_step(-0.1), mass_step(1.5)), (0, MASS_STEPS));
    }
}
