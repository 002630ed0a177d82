//! Picture layers (the imagery, the prior, the truth, the unseen land, the
//! belief, the level set) logged as tiles the viewer can show on a map of
//! any size.
//!
//! The viewer uploads each image as one GPU texture and rejects one wider
//! or taller than the GPU's limit ([`MAX_TEXTURE_PX`], 4096 here; rerun
//! does no tiling or mipmaps), so a picture is cut into tiles of at most
//! [`PICTURE_TILE_PX`] a side, each a PNG `EncodedImage` at `PATH/tile_R_C`
//! (R from the north edge, C from the west edge), placed by a static
//! `Transform3D` in the map view's frame exactly as the value tiles are
//! ([`super::grids`]): tile (R, C) starts at picture column `x0`, row `y0`
//! and is drawn at `cell · (x0, y0)`, scaled by `cell`. The tile at the
//! north-west corner of a 1 m map needs no transform and gets none.
//!
//! A picture wider or taller than one tile also gets a downsampled
//! **overview** at `PATH/overview`: at most [`OVERVIEW_PX`] on its long
//! side, a box average (alpha-weighted, so a translucent mask keeps its
//! colour), scaled by a static `Transform3D` so that it covers the map's
//! extent exactly. It is drawn at [`overview_draw_order`]: under every
//! picture tile, so wherever the tiles are drawn they cover it (the imagery
//! tiles are opaque); the value layers are in a view of their own. A
//! picture that fits one tile (the built-in maps) is one tile and no
//! overview: the same single PNG as before, at `PATH/tile_0_0`.
//!
//! An update (the belief, the level set) re-encodes every tile, compares
//! the PNG bytes with the ones last logged (the encoder is deterministic
//! and lossless, so equal bytes are equal pixels), and logs only the tiles
//! that differ, and the overview only when some tile did.

use image::ExtendedColorType;

use super::grids::{tiles, Tile, MAX_TEXTURE_PX};

/// The side of a picture tile, px. Half the viewer's texture limit, not the
/// limit itself: a 2048² RGBA tile is 16 MB of texture, a 4096² one 64 MB, and
/// an update re-logs a changed tile whole, so smaller tiles keep a local
/// change (newly sensed shore) from re-sending a sixteenth of a 50 M-cell
/// map; and the built-in maps (1700 × 600 px) still fit in one tile.
pub const PICTURE_TILE_PX: usize = 2048;

/// The side of the belief picture's tiles on a map larger than one
/// [`PICTURE_TILE_PX`] tile, px. The belief changes around the vessel every
/// few steps and a changed tile is re-logged whole, so smaller tiles cut
/// the recording's growth: a 2048² RGBA tile is 16 MB to encode, a 512² one
/// 1 MB (a map that fits one tile stays one tile).
pub const BELIEF_TILE_PX: usize = 512;

/// The overview's long side is at most this, px.
pub const OVERVIEW_PX: usize = 2048;

/// The draw order of the overview of a picture layer drawn at `draw` (0–4):
/// under every picture tile (0 and up), the overviews in their layers'
/// order (and above the value layers' −5 to −1, which are in a view of
/// their own).
///
/// ```
/// use rhplan::viz::pictures::overview_draw_order;
/// assert!(-1.0 < overview_draw_order(0.0) && overview_draw_order(4.0) < 0.0);
/// assert!(overview_draw_order(2.0) < overview_draw_order(3.0));
/// ```
pub fn overview_draw_order(draw: f32) -> f32 {
    -0.95 + draw / 100.0
}

/// The entity name of a picture's overview below its layer.
pub const OVERVIEW: &str = "overview";

const _: () = assert!(PICTURE_TILE_PX <= MAX_TEXTURE_PX && OVERVIEW_PX <= MAX_TEXTURE_PX);

/// The overview of a `width` × `height` picture: every `factor` × `factor`
/// block of pixels (clipped at the east and south edges) averaged into one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Overview {
    /// Width, px.
    pub width: usize,
    /// Height, px.
    pub height: usize,
    /// Picture pixels per overview pixel along each axis.
    pub factor: usize,
}

impl Overview {
    /// The overview of a `width` × `height` picture, `None` when it fits in
    /// one tile (it is then logged whole and needs none).
    pub fn of(width: usize, height: usize) -> Option<Self> {
        if width <= PICTURE_TILE_PX && height <= PICTURE_TILE_PX {
            return None;
        }
        let factor = width.max(height).div_ceil(OVERVIEW_PX);
        Some(Self {
            width: width.div_ceil(factor),
            height: height.div_ceil(factor),
            factor,
        })
    }

    /// The scale along x and y that makes the overview cover the
    /// `width` × `height` picture of `cell`-meter pixels: its extent, m,
    /// divided by the overview's pixels (the last block may be clipped, so
    /// this is not quite `factor · cell`).
    pub fn scale(&self, width: usize, height: usize, cell: f64) -> [f64; 2] {
        [
            width as f64 * cell / self.width as f64,
            height as f64 * cell / self.height as f64,
        ]
    }

    /// The overview of `raw` (`channels` bytes a pixel, row by row from the
    /// north edge): a box average ([`Overview::block`]).
    pub fn downsample(&self, raw: &[u8], width: usize, height: usize, channels: usize) -> Vec<u8> {
        let pixel = |x: usize, y: usize| {
            let mut p = [0u8; 4];
            p[..channels].copy_from_slice(&raw[(y * width + x) * channels..][..channels]);
            p
        };
        use rayon::prelude::*;
        let mut out = vec![0; self.width * self.height * channels];
        let rows = out.par_chunks_exact_mut(self.width * channels).enumerate();
        rows.for_each(|(oy, row)| {
            for (ox, px) in row.chunks_exact_mut(channels).enumerate() {
                self.block(ox, oy, width, height, channels, &pixel, px);
            }
        });
        out
    }

    /// Overview pixel `(ox, oy)` of a `width` × `height` picture whose
    /// pixels `pixel(x, y)` gives (`channels` of its 4 bytes used), written
    /// into `out`: the average of its `factor` × `factor` block (clipped at
    /// the east and south edges); with 4 channels the colour is weighted
    /// by alpha, so transparent pixels do not darken a translucent mask.
    #[allow(clippy::too_many_arguments)]
    pub fn block(
        &self,
        ox: usize,
        oy: usize,
        width: usize,
        height: usize,
        channels: usize,
        pixel: &impl Fn(usize, usize) -> [u8; 4],
        out: &mut [u8],
    ) {
        let k = self.factor;
        let mut sum = [0u64; 4];
        let mut n = 0u64;
        for y in oy * k..((oy + 1) * k).min(height) {
            for x in ox * k..((ox + 1) * k).min(width) {
                let p = pixel(x, y);
                n += 1;
                if channels == 4 {
                    let a = p[3] as u64;
                    for c in 0..3 {
                        sum[c] += p[c] as u64 * a;
                    }
                    sum[3] += a;
                } else {
                    for c in 0..channels {
                        sum[c] += p[c] as u64;
                    }
                }
            }
        }
        if channels == 4 {
            let a = sum[3];
            for c in 0..3 {
                out[c] = (sum[c] + a / 2).checked_div(a).unwrap_or(0) as u8;
            }
            out[3] = ((a + n / 2) / n) as u8;
        } else {
            for c in 0..channels {
                out[c] = ((sum[c] + n / 2) / n) as u8;
            }
        }
    }
}

/// The pixels of `tile` cut from `raw` (`channels` bytes a pixel, `width`
/// pixels a row), row by row.
pub fn crop(raw: &[u8], width: usize, channels: usize, tile: &Tile) -> Vec<u8> {
    let mut out = Vec::with_capacity(tile.w * tile.h * channels);
    crop_into(raw, width, channels, tile, &mut out);
    out
}

/// [`crop`], appended to `out`.
fn crop_into(raw: &[u8], width: usize, channels: usize, tile: &Tile, out: &mut Vec<u8>) {
    for y in tile.y0..tile.y0 + tile.h {
        let s = (y * width + tile.x0) * channels;
        out.extend_from_slice(&raw[s..s + tile.w * channels]);
    }
}

/// `f` of an empty buffer that this thread keeps for the next call: a
/// tile's raw pixels (16 MB for a 2048² RGBA tile) live only while the
/// tile is encoded, and a fresh buffer each time was 4 K page faults and an
/// `munmap` a tile (a 50 M-cell run logs hundreds). Each thread keeps the
/// largest tile it built, at most two tiles' worth on the two cores. A
/// nested call (none is made today) gets a buffer of its own.
fn with_scratch<R>(f: impl FnOnce(&mut Vec<u8>) -> R) -> R {
    use std::cell::RefCell;
    thread_local! {
        static SCRATCH: RefCell<Vec<u8>> = const { RefCell::new(Vec::new()) };
    }
    SCRATCH.with(|cell| match cell.try_borrow_mut() {
        Ok(mut raw) => {
            raw.clear();
            f(&mut raw)
        }
        Err(_) => f(&mut Vec::new()),
    })
}

/// PNG with fast compression: the maps are mostly flat colour, so this
/// costs little size and a fraction of the default encoder's time (the
/// belief map is re-encoded whenever sensed shore changes it).
pub fn png(raw: &[u8], w: u32, h: u32, color: ExtendedColorType) -> Vec<u8> {
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    use image::ImageEncoder;
    let mut out = Vec::new();
    PngEncoder::new_with_quality(&mut out, CompressionType::Fast, FilterType::Adaptive)
        .write_image(raw, w, h, color)
        .expect("PNG encoding into memory cannot fail");
    out
}

/// One picture layer logged as tiles (and an overview) under `path`.
#[derive(Clone, Debug)]
pub struct Picture {
    path: &'static str,
    width: usize,
    height: usize,
    cell: f64,
    draw: f32,
    tiles: Vec<Tile>,
    /// Per tile, the PNG last logged.
    last: Vec<Option<Vec<u8>>>,
    overview: Option<Overview>,
    /// [`Picture::log_tiles`]'s overview once built whole, kept to
    /// recompute only its changed blocks.
    overview_raw: Option<Vec<u8>>,
    /// The placements have been logged.
    placed: bool,
    /// [`Picture::log_tiles`] changed the overview without logging it.
    overview_pending: bool,
}

impl Picture {
    /// A `width` × `height` picture of `cell`-meter pixels at `path`, drawn
    /// at `draw`, nothing logged yet.
    pub fn new(path: &'static str, width: usize, height: usize, cell: f64, draw: f32) -> Self {
        Self::with_tiles(path, width, height, cell, draw, PICTURE_TILE_PX)
    }

    /// [`Picture::new`] cut into tiles of `tile_px` a side when the picture
    /// does not fit one [`PICTURE_TILE_PX`] tile (it is then one tile).
    pub fn with_tiles(
        path: &'static str,
        width: usize,
        height: usize,
        cell: f64,
        draw: f32,
        tile_px: usize,
    ) -> Self {
        let one = width <= PICTURE_TILE_PX && height <= PICTURE_TILE_PX;
        let side = if one {
            PICTURE_TILE_PX
        } else {
            tile_px.min(PICTURE_TILE_PX)
        };
        let tiles = tiles(width, height, side);
        Self {
            path,
            width,
            height,
            cell,
            draw,
            last: vec![None; tiles.len()],
            tiles,
            overview: Overview::of(width, height),
            overview_raw: None,
            placed: false,
            overview_pending: false,
        }
    }

    /// Logs the tiles' and the overview's placements, once.
    fn place(&mut self, rec: &rerun::RecordingStream) -> rerun::RecordingStreamResult<()> {
        let h = self.cell;
        if !self.placed {
            self.placed = true;
            for t in &self.tiles {
                if (t.x0, t.y0) == (0, 0) && h == 1.0 {
                    continue; // where it is drawn untransformed
                }
                let at = [(t.x0 as f64 * h) as f32, (t.y0 as f64 * h) as f32, 0.0];
                rec.log_static(
                    format!("{}/{}", self.path, t.name()),
                    &rerun::Transform3D::from_translation_scale(
                        at,
                        rerun::Scale3D::uniform(h as f32),
                    ),
                )?;
            }
            if let Some(o) = self.overview {
                let [sx, sy] = o.scale(self.width, self.height, h);
                rec.log_static(
                    format!("{}/{OVERVIEW}", self.path),
                    &rerun::Transform3D::from_scale([sx as f32, sy as f32, 1.0]),
                )?;
            }
        }
        Ok(())
    }

    /// Logs tile `k`'s `png` unless it is the one last logged; true when
    /// logged.
    fn log_tile(
        &mut self,
        rec: &rerun::RecordingStream,
        k: usize,
        png: Vec<u8>,
        static_: bool,
    ) -> rerun::RecordingStreamResult<bool> {
        if self.last[k].as_ref() == Some(&png) {
            return Ok(false);
        }
        let path = format!("{}/{}", self.path, self.tiles[k].name());
        log_png(rec, &path, png.clone(), self.draw, static_)?;
        self.last[k] = Some(png);
        Ok(true)
    }

    /// Logs the overview `small` (of `o`'s size, `color` pixels).
    fn log_overview(
        &self,
        rec: &rerun::RecordingStream,
        o: &Overview,
        small: &[u8],
        color: ExtendedColorType,
        static_: bool,
    ) -> rerun::RecordingStreamResult<()> {
        let png = png(small, o.width as u32, o.height as u32, color);
        let path = format!("{}/{OVERVIEW}", self.path);
        log_png(rec, &path, png, overview_draw_order(self.draw), static_)
    }

    /// [`Picture::log_tiles`] has an overview not logged yet.
    pub fn overview_pending(&self) -> bool {
        self.overview_pending
    }

    /// Per tile, the PNG last logged (`None` before the first).
    pub fn last_logged(&self) -> &[Option<Vec<u8>>] {
        &self.last
    }

    /// The tiles.
    pub fn tiles(&self) -> &[Tile] {
        &self.tiles
    }

    /// The overview, when the picture needs more than one tile.
    pub fn overview(&self) -> Option<Overview> {
        self.overview
    }

    /// Logs the tiles of `raw` (the picture, RGB or RGBA by `color`, row by
    /// row from the north edge) whose PNG differs from the one last logged
    /// (all of them the first time), the overview when any did, and the
    /// placements once; static when `static_`. Returns the tiles logged.
    pub fn log(
        &mut self,
        rec: &rerun::RecordingStream,
        raw: &[u8],
        color: ExtendedColorType,
        static_: bool,
    ) -> rerun::RecordingStreamResult<usize> {
        let channels = match color {
            ExtendedColorType::Rgb8 => 3,
            ExtendedColorType::Rgba8 => 4,
            other => panic!("picture layers are RGB8 or RGBA8, not {other:?}"),
        };
        assert_eq!(
            raw.len(),
            self.width * self.height * channels,
            "{}",
            self.path
        );
        self.place(rec)?;
        let width = self.width;
        let pngs = encode_tiles(&self.tiles, color, |_, t, out| {
            crop_into(raw, width, channels, t, out);
            true
        });
        let mut logged = 0;
        for (k, png) in pngs.into_iter().enumerate() {
            if let Some(png) = png {
                logged += usize::from(self.log_tile(rec, k, png, static_)?);
            }
        }
        if let (Some(o), true) = (self.overview, logged > 0) {
            let small = o.downsample(raw, self.width, self.height, channels);
            self.log_overview(rec, &o, &small, color, static_)?;
        }
        Ok(logged)
    }
}

impl Picture {
    /// [`Picture::log`] of an RGBA picture given by its tiles, without
    /// building it whole: `tile(t, raw)` appends tile `t`'s pixels to the
    /// empty `raw`, row by row (it may
    /// prepare what its pixels share, as the belief's dilated new shore),
    /// `pixel(x, y)` the pixel at column `x`, row `y` from the north edge
    /// (for the overview's blocks; both must agree). Only the tiles never
    /// logged and those overlapping `within` (`[x0, y0, x1, y1)`, the
    /// pixels that may have changed; `None`: all) are built, encoded and
    /// compared, and only the overview blocks overlapping it are
    /// recomputed. On a 40 M-cell map, where the belief changes around the
    /// vessel only, that is a tile or two instead of the whole picture
    /// (160 MB of RGBA) at every update. With `overview_due` false the
    /// overview's blocks are brought up to date but it is not logged: it is
    /// logged at the next call with `overview_due` (the belief's overview,
    /// a 2048 px PNG, re-logged with its tiles every few steps was 3 MB of
    /// a 50 M-cell recording).
    pub fn log_tiles(
        &mut self,
        rec: &rerun::RecordingStream,
        tile: impl Fn(&Tile, &mut Vec<u8>) + Sync,
        pixel: &(impl Fn(usize, usize) -> [u8; 4] + Sync),
        within: Option<[usize; 4]>,
        static_: bool,
        overview_due: bool,
    ) -> rerun::RecordingStreamResult<usize> {
        self.place(rec)?;
        let color = ExtendedColorType::Rgba8;
        let last = &self.last;
        let pngs = encode_tiles(&self.tiles, color, |k, t, raw| {
            if last[k].is_some() && within.is_some_and(|r| !t.overlaps(r)) {
                return false;
            }
            tile(t, raw);
            true
        });
        let mut logged = 0;
        for (k, png) in pngs.into_iter().enumerate() {
            if let Some(png) = png {
                logged += usize::from(self.log_tile(rec, k, png, static_)?);
            }
        }
        if let (Some(o), true) = (self.overview, logged > 0 || self.overview_pending) {
            let (w, h) = (self.width, self.height);
            let first = self.overview_raw.is_none();
            let mut small = self
                .overview_raw
                .take()
                .unwrap_or_else(|| vec![0; o.width * o.height * 4]);
            let k = o.factor;
            let [bx0, by0, bx1, by1] = match within {
                Some([x0, y0, x1, y1]) if !first => [
                    x0 / k,
                    y0 / k,
                    x1.div_ceil(k).min(o.width),
                    y1.div_ceil(k).min(o.height),
                ],
                _ => [0, 0, o.width, o.height],
            };
            if logged > 0 {
                use rayon::prelude::*;
                let rows = small.par_chunks_exact_mut(o.width * 4).enumerate();
                rows.skip(by0).take(by1 - by0).for_each(|(oy, row)| {
                    for ox in bx0..bx1 {
                        o.block(ox, oy, w, h, 4, pixel, &mut row[ox * 4..][..4]);
                    }
                });
            }
            let logged_overview = if overview_due || first {
                self.overview_pending = false;
                self.log_overview(rec, &o, &small, color, static_)
            } else {
                self.overview_pending = true;
                Ok(())
            };
            self.overview_raw = Some(small);
            logged_overview?;
        }
        Ok(logged)
    }
}

/// For every tile `k`, the PNG (of `color` pixels) of what `fill(k, tile,
/// raw)` appends to the empty `raw` (the pixels to compare and log), or
/// `None` when it returns false (skip the tile); the tiles shared out over
/// the rayon pool: building and encoding a tile is the whole cost of
/// logging a picture, and each tile is independent. The results come back
/// in tile order, so what is logged (and its order) is what a serial loop
/// logs.
fn encode_tiles(
    tiles: &[Tile],
    color: ExtendedColorType,
    fill: impl Fn(usize, &Tile, &mut Vec<u8>) -> bool + Sync,
) -> Vec<Option<Vec<u8>>> {
    use rayon::prelude::*;
    // One tile a task: a tile is 0.25–4 M pixels, far above rayon's
    // per-task cost; each thread builds its tiles in the buffer it keeps.
    tiles
        .par_iter()
        .enumerate()
        .with_max_len(1)
        .map(|(k, t)| {
            with_scratch(|raw| fill(k, t, raw).then(|| png(raw, t.w as u32, t.h as u32, color)))
        })
        .collect()
}

fn log_png(
    rec: &rerun::RecordingStream,
    path: &str,
    png: Vec<u8>,
    draw: f32,
    static_: bool,
) -> rerun::RecordingStreamResult<()> {
    // Opaque as drawn: the viewer's default opacity for a colour image is
    // ½ in a view that also holds depth images.
    let img = rerun::EncodedImage::from_file_contents(png)
        .with_media_type(rerun::MediaType::PNG)
        .with_opacity(1.0)
        .with_draw_order(draw);
    if static_ {
        rec.log_static(path, &img)
    } else {
        rec.log(path, &img)
    }
}

/// The picture the tiles `(row, col, png)` make up, pixel for pixel (what
/// [`Picture::log`] cut), or why not: tiles missing, of mismatched sizes,
/// or not decodable.
pub fn reassemble(
    tiles: &[(usize, usize, Vec<u8>)],
    src: &str,
) -> anyhow::Result<image::RgbaImage> {
    use anyhow::{bail, Context};
    let rows = tiles.iter().map(|t| t.0 + 1).max().context("no tiles")?;
    let cols = tiles.iter().map(|t| t.1 + 1).max().unwrap_or(0);
    let mut grid: Vec<Option<image::RgbaImage>> = vec![None; rows * cols];
    for (r, c, png) in tiles {
        let img = crate::config::decode_picture(&format!("{src} tile {r} {c}"), png)?.to_rgba8();
        grid[r * cols + c] = Some(img);
    }
    let at = |r: usize, c: usize| {
        grid[r * cols + c]
            .as_ref()
            .with_context(|| format!("{src}: tile_{r}_{c} is missing"))
    };
    let widths: Vec<u32> = (0..cols)
        .map(|c| at(0, c).map(|t| t.width()))
        .collect::<Result<_, _>>()?;
    let heights: Vec<u32> = (0..rows)
        .map(|r| at(r, 0).map(|t| t.height()))
        .collect::<Result<_, _>>()?;
    let (w, h) = (widths.iter().sum::<u32>(), heights.iter().sum::<u32>());
    let mut out = image::RgbaImage::new(w, h);
    let mut y0 = 0;
    for (r, &th) in heights.iter().enumerate() {
        let mut x0 = 0;
        for (c, &tw) in widths.iter().enumerate() {
            let t = at(r, c)?;
            if t.dimensions() != (tw, th) {
                bail!(
                    "{src}: tile_{r}_{c} is {}×{}, not {tw}×{th}",
                    t.width(),
                    t.height()
                );
            }
            image::imageops::replace(&mut out, t, x0 as i64, y0 as i64);
            x0 += tw;
        }
        y0 += th;
    }
    Ok(out)
}

/// `tile_R_C` → (R, C).
pub fn parse_tile(name: &str) -> Option<(usize, usize)> {
    let (r, c) = name.strip_prefix("tile_")?.split_once('_')?;
    Some((r.parse().ok()?, c.parse().ok()?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn picture_tiles_cover_the_picture_once_within_the_texture_limit() {
        for &(w, h) in &[
            (1700, 600),
            (2048, 2048),
            (2049, 10),
            (5000, 1200),
            (10_000, 5000),
            (20_000, 5000),
        ] {
            let p = Picture::new("x", w, h, 0.5, 0.0);
            let mut hits = vec![0u8; w * h];
            for t in p.tiles() {
                assert!(t.w <= PICTURE_TILE_PX && t.h <= PICTURE_TILE_PX);
                assert!(t.w <= MAX_TEXTURE_PX && t.h <= MAX_TEXTURE_PX);
                for y in t.y0..t.y0 + t.h {
                    for x in t.x0..t.x0 + t.w {
                        hits[y * w + x] += 1;
                    }
                }
            }
            assert!(hits.iter().all(|&n| n == 1), "{w}×{h}");
            let one = w <= PICTURE_TILE_PX && h <= PICTURE_TILE_PX;
            assert_eq!(p.tiles().len() == 1, one, "{w}×{h}");
            assert_eq!(p.overview().is_none(), one, "{w}×{h}");
        }
    }

    #[test]
    fn the_overview_fits_a_texture_and_covers_the_map_extent() {
        for &(w, h, cell) in &[
            (2049, 10, 1.0),
            (5000, 1200, 1.0),
            (10_000, 5000, 0.5),
            (20_000, 5000, 1.0),
            (4097, 4097, 2.0),
            (12_345, 6_789, 0.25),
        ] {
            let o = Overview::of(w, h).unwrap();
            assert!(o.width <= OVERVIEW_PX && o.height <= OVERVIEW_PX, "{o:?}");
            assert!(o.width.max(o.height) * o.factor >= w.max(h));
            // The blocks cover the picture, the last one not empty.
            assert!(o.width * o.factor >= w && (o.width - 1) * o.factor < w);
            assert!(o.height * o.factor >= h && (o.height - 1) * o.factor < h);
            let [sx, sy] = o.scale(w, h, cell);
            assert!((o.width as f64 * sx - w as f64 * cell).abs() < 1e-9);
            assert!((o.height as f64 * sy - h as f64 * cell).abs() < 1e-9);
            // As logged (f32), within a millimetre at 20 km.
            assert!(
                (o.width as f32 * sx as f32 - (w as f64 * cell) as f32).abs()
                    < 1e-3 * (w as f32 * cell as f32) / 1e4
            );
        }
        assert_eq!(Overview::of(2048, 2048), None);
    }

    #[test]
    fn the_overview_averages_blocks_weighting_colour_by_alpha() {
        let o = Overview {
            width: 2,
            height: 1,
            factor: 2,
        };
        // 3 × 2 RGBA: block 0 = half opaque red, half transparent; block 1
        // (clipped to one column) = opaque blue.
        let px = |c: [u8; 4]| c.to_vec();
        let raw: Vec<u8> = [
            px([255, 0, 0, 255]),
            px([0, 0, 0, 0]),
            px([0, 0, 255, 255]),
            px([255, 0, 0, 255]),
            px([0, 0, 0, 0]),
            px([0, 0, 255, 255]),
        ]
        .concat();
        assert_eq!(
            o.downsample(&raw, 3, 2, 4),
            vec![255, 0, 0, 128, 0, 0, 255, 255]
        );
        let rgb: Vec<u8> = vec![
            0, 0, 0, 100, 100, 100, 7, 7, 7, 200, 200, 200, 100, 100, 100, 7, 7, 7,
        ];
        assert_eq!(o.downsample(&rgb, 3, 2, 3), vec![100, 100, 100, 7, 7, 7]);
    }

    #[test]
    fn cropped_tiles_reassemble_to_the_picture() {
        let (w, h) = (4100, 2100);
        let img = image::RgbaImage::from_fn(w, h, |x, y| {
            image::Rgba([
                (x % 251) as u8,
                (y % 241) as u8,
                ((x ^ y) % 256) as u8,
                255 - (x % 7) as u8,
            ])
        });
        let ts = tiles(w as usize, h as usize, PICTURE_TILE_PX);
        assert_eq!(ts.len(), 6);
        let pngs: Vec<_> = ts
            .iter()
            .map(|t| {
                (
                    t.row,
                    t.col,
                    png(
                        &crop(img.as_raw(), w as usize, 4, t),
                        t.w as u32,
                        t.h as u32,
                        ExtendedColorType::Rgba8,
                    ),
                )
            })
            .collect();
        assert_eq!(reassemble(&pngs, "x").unwrap(), img);
        let err = reassemble(&pngs[1..], "x").unwrap_err().to_string();
        assert!(err.contains("tile_0_0 is missing"), "{err}");
        assert_eq!(parse_tile("tile_12_3"), Some((12, 3)));
        assert_eq!(parse_tile("overview"), None);
    }
}
