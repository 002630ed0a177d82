//! Value layers: grids logged as numbers the viewer can hover (Q, the risk
//! q, the belief masses), not as pictures.
//!
//! Each grid is cut into tiles of at most [`TILE_PX`] × [`TILE_PX`] pixels
//! (the viewer rejects textures wider or taller than [`MAX_TEXTURE_PX`]), each
//! logged as a single-channel `DepthImage` (`meter = 1`, so hovering shows
//! the stored value itself) at `PATH/tile_R_C`, R counted from the map's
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

use half::f16;
use rerun::datatypes::ChannelDatatype;

use crate::paths;
use crate::sensor::Scan;
use crate::sim::Simulation;

/// The largest texture side the viewer accepts, px.
pub const MAX_TEXTURE_PX: usize = 4096;

/// The side of a tile, px: small enough that a local change (a few meters
/// of newly sensed shore) re-logs a small part of the map, large enough that
/// a 1 M-cell map is a few dozen tiles.
pub const TILE_PX: usize = 256;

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

/// A value a tile can hold: sent (and compared, by the hash of the bytes)
/// as little-endian bytes of a single-channel image.
pub trait Texel: Copy {
    /// The image channel type.
    const DATATYPE: ChannelDatatype;
    /// Appends the value's little-endian bytes.
    fn put(self, out: &mut Vec<u8>);
}

impl Texel for f32 {
    const DATATYPE: ChannelDatatype = ChannelDatatype::F32;
    fn put(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
}

impl Texel for f16 {
    const DATATYPE: ChannelDatatype = ChannelDatatype::F16;
    fn put(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
}

/// What was last logged of each tile of one grid.
#[derive(Clone, Debug)]
pub struct Tracker<T: Texel> {
    width: usize,
    height: usize,
    size: usize,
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
            size,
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

    /// The position of `tile` in [`Tracker::tiles`].
    pub fn index(&self, tile: &Tile) -> usize {
        tile.row * self.width.div_ceil(self.size) + tile.col
    }

    /// The tiles whose values differ (bitwise) from what was last taken, all
    /// of them the first time, each with its values row by row; they are
    /// remembered as taken. `value(x, y)` is the picture's pixel (x east,
    /// y from the north edge). With `within = Some([x0, y0, x1, y1])` only
    /// the tiles overlapping that pixel rectangle are looked at: the caller
    /// promises nothing changed outside it (tiles never taken are looked at
    /// anyway).
    pub fn take_changed(
        &mut self,
        value: impl Fn(usize, usize) -> T,
        within: Option<[usize; 4]>,
    ) -> Vec<(Tile, Vec<T>)> {
        let mut out = Vec::new();
        let mut buf = Vec::new();
        for (k, tile) in self.tiles.iter().enumerate() {
            let seen = self.last[k].is_some();
            if seen && within.is_some_and(|r| !tile.overlaps(r)) {
                continue;
            }
            let mut vals = Vec::with_capacity(tile.w * tile.h);
            for y in tile.y0..tile.y0 + tile.h {
                for x in tile.x0..tile.x0 + tile.w {
                    vals.push(value(x, y));
                }
            }
            buf.clear();
            vals.iter().for_each(|v| v.put(&mut buf));
            let hash = xxhash_rust::xxh3::xxh3_64(&buf);
            if self.last[k] == Some(hash) {
                continue;
            }
            self.last[k] = Some(hash);
            out.push((*tile, vals));
        }
        out
    }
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

/// The little-endian bytes of `vals`.
pub fn bytes<T: Texel>(vals: &[T]) -> Vec<u8> {
    let mut out = Vec::with_capacity(std::mem::size_of_val(vals));
    for &v in vals {
        v.put(&mut out);
    }
    out
}

/// How a value layer is drawn and where it goes.
#[derive(Clone, Copy, Debug)]
pub struct Look {
    /// Colormap of the values.
    pub colormap: rerun::components::Colormap,
    /// The values mapped to the colormap's ends.
    pub range: [f64; 2],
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
        value: impl Fn(usize, usize) -> T,
        within: Option<[usize; 4]>,
    ) -> rerun::RecordingStreamResult<usize> {
        let changed = self.tracker.take_changed(value, within);
        for (tile, vals) in &changed {
            let path = format!("{}/{}", self.path, tile.name());
            let k = self.tracker.index(tile);
            if !self.placed[k] {
                self.placed[k] = true;
                let h = self.cell as f32;
                let at = [tile.x0 as f32 * h, tile.y0 as f32 * h, 0.0];
                rec.log_static(
                    path.as_str(),
                    &rerun::Transform3D::from_translation_scale(at, rerun::Scale3D::uniform(h)),
                )?;
            }
            let img = rerun::DepthImage::from_data_type_and_bytes(
                bytes(vals),
                [tile.w as u32, tile.h as u32],
                T::DATATYPE,
            )
            .with_meter(1.0)
            .with_colormap(self.look.colormap)
            .with_depth_range(self.look.range)
            .with_draw_order(self.look.draw_order);
            rec.log(path.as_str(), &img)?;
        }
        Ok(changed.len())
    }
}

/// Draw orders of the value layers: all under the imagery (0), so the map
/// looks as the pictures draw it, and the viewer still shows every value
/// under the pointer (it lists all the images there, hidden or not).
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
    q_level_set: Layer<f16>,
    risk: Layer<f32>,
    land: Layer<f16>,
    water: Layer<f16>,
    unknown: Layer<f16>,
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
        let look = |range: [f64; 2], draw_order: f32| Look {
            colormap: viridis,
            range,
            draw_order,
        };
        let cost = sim.setup().cost;
        Self {
            q_level_set: Layer::new(paths::VALUES_Q, w, h, cell, look([0.0, 1.0], order::Q)),
            // Water 0, the band 1e3 at the top of the scale, land beyond it.
            risk: Layer::new(
                paths::VALUES_RISK,
                w,
                h,
                cell,
                look([0.0, cost.near_land], order::RISK),
            ),
            land: Layer::new(
                paths::VALUES_LAND,
                w,
                h,
                cell,
                look([0.0, 1.0], order::LAND),
            ),
            water: Layer::new(
                paths::VALUES_WATER,
                w,
                h,
                cell,
                look([0.0, 1.0], order::WATER),
            ),
            unknown: Layer::new(
                paths::VALUES_UNKNOWN,
                w,
                h,
                cell,
                look([0.0, 1.0], order::UNKNOWN),
            ),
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
        self.q_level_set
            .log(rec, |x, y| f16::from_f64(*q.get(rows - 1 - y, x)), None)?;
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
            .log(rec, |x, y| f16::from_f32(at(x, y).land), within)?;
        self.water
            .log(rec, |x, y| f16::from_f32(at(x, y).water), within)?;
        self.unknown
            .log(rec, |x, y| f16::from_f32(at(x, y).unknown), within)?;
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
        for (tile, vals) in &first {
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
            let tile = changed[0].0;
            assert_eq!((tile.col, tile.row), (x / 16, y / 16));
            assert_eq!(
                changed[0].1[(y - tile.y0) * tile.w + x - tile.x0],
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
        assert_eq!((near[0].0.col, near[0].0.row), (2, 2));
        let rest = t.take_changed(|x, y| g[y * w + x], None);
        assert_eq!(rest.len(), 1);
        assert_eq!((rest[0].0.col, rest[0].0.row), (0, 0));
    }

    #[test]
    fn bytes_are_little_endian_values() {
        let b = bytes(&[1.0f32, -2.5]);
        assert_eq!(b.len(), 8);
        assert_eq!(f32::from_le_bytes(b[4..8].try_into().unwrap()), -2.5);
    }
}
