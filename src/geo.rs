//! Georeferenced maps: a GeoTIFF's georeference (EPSG:4326 or a WGS84 UTM
//! zone) and the conversion between the planner's grid positions (meters
//! `[north, east]` from the picture's bottom-left corner) and latitude /
//! longitude.
//!
//! * **UTM** (EPSG:326zz north, 327zz south): the picture's pixels are
//!   square meters of the zone's grid, so a grid position is the UTM
//!   easting/northing less the bottom-left corner's; lat/lon come from the
//!   transverse Mercator projection in Krüger's series to order n⁶
//!   (Karney 2011, "Transverse Mercator with an accuracy of a few
//!   nanometers"), written here: the one crate for it (`utm` 0.1) uses the
//!   GRS80 flattening under the name WGS84 and is not kept up.
//! * **EPSG:4326** (longitude/latitude degrees): the grid is the picture's
//!   pixels scaled to meters at the map's center (a local equirectangular
//!   projection on the WGS84 ellipsoid). Lat/lon stay exactly linear in the
//!   pixels, so what is drawn on the map sits where the picture says; only
//!   the planner's distances are approximate. A map is refused unless its
//!   pixels are square in meters at the center within
//!   [`SQUARE_TOLERANCE`], and the meters per degree vary over its
//!   latitude span by at most [`DISTORTION_TOLERANCE`]: larger maps belong
//!   in a UTM zone (`gdalwarp -t_srs EPSG:326zz`).
//!
//! Only north-up rasters: a ModelTransformationTag with rotation or shear
//! is refused.

use anyhow::{bail, Context};

use crate::grid::Pos;

/// WGS84 semi-major axis, m.
pub const WGS84_A: f64 = 6_378_137.0;
/// WGS84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// UTM scale on the central meridian.
const UTM_K0: f64 = 0.9996;

/// How far an EPSG:4326 pixel's width and height in meters (at the map's
/// center) may differ, relative.
pub const SQUARE_TOLERANCE: f64 = 0.01;
/// How much the meters per degree of longitude may vary over an EPSG:4326
/// map's latitude span, relative to the center's: the planner's distance
/// error at the map's edges.
pub const DISTORTION_TOLERANCE: f64 = 0.01;

/// The coordinate reference system of a georeferenced map.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Crs {
    /// EPSG:4326: model X = longitude, Y = latitude, degrees.
    LonLat,
    /// A WGS84 UTM zone (EPSG:32600 + zone north, 32700 + zone south):
    /// model X = easting, Y = northing, meters.
    Utm {
        /// 1 to 60.
        zone: u8,
        /// The northern hemisphere's false northing (0) or the southern's
        /// (10 000 km).
        north: bool,
    },
}

impl Crs {
    /// The EPSG code.
    pub fn epsg(self) -> u32 {
        match self {
            Crs::LonLat => 4326,
            Crs::Utm { zone, north } => (if north { 32600 } else { 32700 }) + u32::from(zone),
        }
    }
}

/// A raster's georeference: where its pixels are on the Earth.
#[derive(Clone, Debug, PartialEq)]
pub struct GeoRef {
    /// The coordinate reference system.
    pub crs: Crs,
    /// Picture width and height, pixels.
    pub width: u32,
    /// Picture height, pixels.
    pub height: u32,
    /// Model coordinates (X, Y) of the top-left pixel's top-left corner.
    pub origin: [f64; 2],
    /// Model units per pixel, (X, Y), both positive (Y grows up, rows down).
    pub scale: [f64; 2],
    /// Meters per pixel on the planner's grid.
    pub cell: f64,
    /// EPSG:4326: meters per degree of latitude and of longitude at the
    /// map's center.
    m_per_deg: [f64; 2],
}

/// Meters per degree of latitude and of longitude at latitude `lat`
/// (degrees) on the WGS84 ellipsoid.
pub fn meters_per_degree(lat: f64) -> [f64; 2] {
    let e2 = WGS84_F * (2.0 - WGS84_F);
    let s = lat.to_radians().sin();
    let w = (1.0 - e2 * s * s).sqrt();
    let m = WGS84_A * (1.0 - e2) / (w * w * w);
    let n = WGS84_A / w;
    let rad = std::f64::consts::PI / 180.0;
    [m * rad, n * lat.to_radians().cos() * rad]
}

impl GeoRef {
    /// A georeference from its parts; checks the EPSG:4326 tolerances and
    /// the pixel shape. `what` names the picture in errors.
    pub fn new(
        what: &str,
        crs: Crs,
        (width, height): (u32, u32),
        origin: [f64; 2],
        scale: [f64; 2],
    ) -> anyhow::Result<GeoRef> {
        if !(scale.iter().all(|s| s.is_finite() && *s > 0.0)
            && origin.iter().all(|o| o.is_finite()))
        {
            bail!("{what}: the GeoTIFF's pixel scale {scale:?} and origin {origin:?} must be finite, the scale positive");
        }
        let (cell, m_per_deg) = match crs {
            Crs::Utm { .. } => {
                if ((scale[0] - scale[1]) / scale[0]).abs() > 1e-6 {
                    bail!(
                        "{what}: the GeoTIFF's pixels are {} m × {} m; the grid needs square pixels",
                        scale[0],
                        scale[1]
                    );
                }
                (scale[0], [0.0, 0.0])
            }
            Crs::LonLat => {
                let top = origin[1];
                let bottom = origin[1] - scale[1] * f64::from(height);
                let right = origin[0] + scale[0] * f64::from(width);
                if !(-90.0..=90.0).contains(&bottom)
                    || !(-90.0..=90.0).contains(&top)
                    || !(-180.0..=180.0).contains(&origin[0])
                    || !(-180.0..=180.0).contains(&right)
                {
                    bail!("{what}: the GeoTIFF spans latitude {bottom} to {top} and longitude {} to {right}: outside the Earth's range", origin[0]);
                }
                let m = meters_per_degree((top + bottom) / 2.0);
                let (h, w) = (scale[1] * m[0], scale[0] * m[1]);
                if (w / h - 1.0).abs() > SQUARE_TOLERANCE {
                    bail!(
                        "{what}: the GeoTIFF's pixels are {w:.4} m wide and {h:.4} m high at the map's center (EPSG:4326); the grid needs square pixels within {}%: reproject it to its UTM zone",
                        SQUARE_TOLERANCE * 100.0
                    );
                }
                let worst = [top, bottom]
                    .iter()
                    .map(|&lat| (meters_per_degree(lat)[1] / m[1] - 1.0).abs())
                    .fold(0.0, f64::max);
                if worst > DISTORTION_TOLERANCE {
                    bail!(
                        "{what}: the GeoTIFF spans latitude {bottom:.6} to {top:.6}: the meters per degree of longitude vary by {:.2}% over it, above the {}% a local projection of EPSG:4326 allows: reproject it to its UTM zone",
                        worst * 100.0,
                        DISTORTION_TOLERANCE * 100.0
                    );
                }
                ((w + h) / 2.0, m)
            }
        };
        Ok(GeoRef {
            crs,
            width,
            height,
            origin,
            scale,
            cell,
            m_per_deg,
        })
    }

    /// True when `other` places the same pixels at the same places
    /// (relative 1e-9 of a pixel).
    pub fn same_place(&self, other: &GeoRef) -> bool {
        let close = |a: f64, b: f64, unit: f64| (a - b).abs() <= 1e-9 * unit.abs().max(1e-12);
        self.crs == other.crs
            && (self.width, self.height) == (other.width, other.height)
            && close(self.scale[0], other.scale[0], self.scale[0])
            && close(self.scale[1], other.scale[1], self.scale[1])
            && close(self.origin[0], other.origin[0], self.scale[0])
            && close(self.origin[1], other.origin[1], self.scale[1])
    }

    /// One line on where the map is.
    pub fn describe(&self) -> String {
        let [sw, ne] = [self.latlon(Pos::new(0.0, 0.0)), self.latlon(self.extent())];
        format!(
            "EPSG:{}, {}×{} pixels of {} m, latitude {:.6} to {:.6}, longitude {:.6} to {:.6}",
            self.crs.epsg(),
            self.width,
            self.height,
            self.cell,
            sw[0],
            ne[0],
            sw[1],
            ne[1]
        )
    }

    /// The grid's extent, m (north, east).
    pub fn extent(&self) -> Pos {
        Pos::new(
            f64::from(self.height) * self.cell,
            f64::from(self.width) * self.cell,
        )
    }

    /// Model coordinates of a continuous pixel position (column `i`, row
    /// `j`, from the top-left corner).
    fn model_of_pixel(&self, i: f64, j: f64) -> [f64; 2] {
        [
            self.origin[0] + i * self.scale[0],
            self.origin[1] - j * self.scale[1],
        ]
    }

    /// `[latitude, longitude]`, degrees, of the grid position `p`.
    pub fn latlon(&self, p: Pos) -> [f64; 2] {
        let (i, j) = (p.y / self.cell, f64::from(self.height) - p.x / self.cell);
        let [x, y] = self.model_of_pixel(i, j);
        match self.crs {
            Crs::LonLat => [y, x],
            Crs::Utm { zone, north } => utm_to_latlon(zone, north, x, y),
        }
    }

    /// The grid position of `[latitude, longitude]` (degrees); it may lie
    /// off the map.
    pub fn position(&self, latlon: [f64; 2]) -> Pos {
        let [x, y] = match self.crs {
            Crs::LonLat => [latlon[1], latlon[0]],
            Crs::Utm { zone, north } => latlon_to_utm(zone, north, latlon[0], latlon[1]),
        };
        let i = (x - self.origin[0]) / self.scale[0];
        let j = (self.origin[1] - y) / self.scale[1];
        Pos::new((f64::from(self.height) - j) * self.cell, i * self.cell)
    }

    /// Meters per degree (latitude, longitude) at an EPSG:4326 map's center;
    /// zeros for UTM.
    pub fn meters_per_degree(&self) -> [f64; 2] {
        self.m_per_deg
    }
}

// ---------------------------------------------------------------- UTM

fn krueger() -> (f64, [f64; 6], [f64; 6]) {
    let n = WGS84_F / (2.0 - WGS84_F);
    let (n2, n3) = (n * n, n * n * n);
    let (n4, n5, n6) = (n2 * n2, n2 * n3, n3 * n3);
    let a = WGS84_A / (1.0 + n) * (1.0 + n2 / 4.0 + n4 / 64.0 + n6 / 256.0);
    let alpha = [
        n / 2.0 - 2.0 / 3.0 * n2 + 5.0 / 16.0 * n3 + 41.0 / 180.0 * n4 - 127.0 / 288.0 * n5
            + 7891.0 / 37800.0 * n6,
        13.0 / 48.0 * n2 - 3.0 / 5.0 * n3 + 557.0 / 1440.0 * n4 + 281.0 / 630.0 * n5
            - 1983433.0 / 1935360.0 * n6,
        61.0 / 240.0 * n3 - 103.0 / 140.0 * n4 + 15061.0 / 26880.0 * n5 + 167603.0 / 181440.0 * n6,
        49561.0 / 161280.0 * n4 - 179.0 / 168.0 * n5 + 6601661.0 / 7257600.0 * n6,
        34729.0 / 80640.0 * n5 - 3418889.0 / 1995840.0 * n6,
        212378941.0 / 319334400.0 * n6,
    ];
    let beta = [
        n / 2.0 - 2.0 / 3.0 * n2 + 37.0 / 96.0 * n3 - 1.0 / 360.0 * n4 - 81.0 / 512.0 * n5
            + 96199.0 / 604800.0 * n6,
        1.0 / 48.0 * n2 + 1.0 / 15.0 * n3 - 437.0 / 1440.0 * n4 + 46.0 / 105.0 * n5
            - 1118711.0 / 3870720.0 * n6,
        17.0 / 480.0 * n3 - 37.0 / 840.0 * n4 - 209.0 / 4480.0 * n5 + 5569.0 / 90720.0 * n6,
        4397.0 / 161280.0 * n4 - 11.0 / 504.0 * n5 - 830251.0 / 7257600.0 * n6,
        4583.0 / 161280.0 * n5 - 108847.0 / 3991680.0 * n6,
        20648693.0 / 638668800.0 * n6,
    ];
    (a, alpha, beta)
}

fn central_meridian(zone: u8) -> f64 {
    f64::from(zone) * 6.0 - 183.0
}

/// UTM `[easting, northing]`, m, of `lat`, `lon` (degrees) in `zone`.
pub fn latlon_to_utm(zone: u8, north: bool, lat: f64, lon: f64) -> [f64; 2] {
    let (a, alpha, _) = krueger();
    let e = (WGS84_F * (2.0 - WGS84_F)).sqrt();
    let phi = lat.to_radians();
    let lam = (lon - central_meridian(zone)).to_radians();
    let s = phi.sin();
    let t = (s.atanh() - e * (e * s).atanh()).sinh();
    let xi_p = t.atan2(lam.cos());
    let eta_p = (lam.sin() / (1.0 + t * t).sqrt()).atanh();
    let (mut xi, mut eta) = (xi_p, eta_p);
    for (j, al) in alpha.iter().enumerate() {
        let k = 2.0 * (j + 1) as f64;
        xi += al * (k * xi_p).sin() * (k * eta_p).cosh();
        eta += al * (k * xi_p).cos() * (k * eta_p).sinh();
    }
    let false_n = if north { 0.0 } else { 10_000_000.0 };
    [500_000.0 + UTM_K0 * a * eta, false_n + UTM_K0 * a * xi]
}

/// `[latitude, longitude]`, degrees, of UTM `easting`, `northing` (m) in
/// `zone`.
pub fn utm_to_latlon(zone: u8, north: bool, easting: f64, northing: f64) -> [f64; 2] {
    let (a, _, beta) = krueger();
    let e2 = WGS84_F * (2.0 - WGS84_F);
    let e = e2.sqrt();
    let false_n = if north { 0.0 } else { 10_000_000.0 };
    let xi = (northing - false_n) / (UTM_K0 * a);
    let eta = (easting - 500_000.0) / (UTM_K0 * a);
    let (mut xi_p, mut eta_p) = (xi, eta);
    for (j, b) in beta.iter().enumerate() {
        let k = 2.0 * (j + 1) as f64;
        xi_p -= b * (k * xi).sin() * (k * eta).cosh();
        eta_p -= b * (k * xi).cos() * (k * eta).sinh();
    }
    let lam = eta_p.sinh().atan2(xi_p.cos());
    let tau_p = xi_p.sin() / (eta_p.sinh().powi(2) + xi_p.cos().powi(2)).sqrt();
    // τ from τ′ by Newton's method (Karney 2011, eqs. 19-21).
    let mut tau = tau_p;
    for _ in 0..8 {
        let s1 = (1.0 + tau * tau).sqrt();
        let sigma = (e * (e * tau / s1).atanh()).sinh();
        let ti = tau * (1.0 + sigma * sigma).sqrt() - sigma * s1;
        let d = (tau_p - ti) / (1.0 + ti * ti).sqrt() * (1.0 + (1.0 - e2) * tau * tau)
            / ((1.0 - e2) * s1);
        tau += d;
        if d.abs() < 1e-15 {
            break;
        }
    }
    [
        tau.atan().to_degrees(),
        central_meridian(zone) + lam.to_degrees(),
    ]
}

// ---------------------------------------------------------------- GeoTIFF

/// GeoTIFF tags.
const MODEL_PIXEL_SCALE: u16 = 33550;
const MODEL_TIEPOINT: u16 = 33922;
const MODEL_TRANSFORMATION: u16 = 34264;
const GEO_KEY_DIRECTORY: u16 = 34735;
/// GeoKeys.
const KEY_MODEL_TYPE: u16 = 1024;
const KEY_RASTER_TYPE: u16 = 1025;
const KEY_GEOGRAPHIC_TYPE: u16 = 2048;
const KEY_GEOG_ANGULAR_UNITS: u16 = 2054;
const KEY_PROJECTED_CS_TYPE: u16 = 3072;
const KEY_PROJ_LINEAR_UNITS: u16 = 3076;

/// True when `bytes` start like a TIFF file.
pub fn is_tiff(bytes: &[u8]) -> bool {
    bytes.starts_with(b"II*\0")
        || bytes.starts_with(b"MM\0*")
        || bytes.starts_with(b"II+\0")
        || bytes.starts_with(b"MM\0+")
}

fn tag_f64s<R: std::io::Read + std::io::Seek>(
    d: &mut tiff::decoder::Decoder<R>,
    tag: u16,
) -> anyhow::Result<Option<Vec<f64>>> {
    match d.find_tag(tiff::tags::Tag::Unknown(tag))? {
        None => Ok(None),
        Some(v) => Ok(Some(v.into_f64_vec()?)),
    }
}

/// The georeference in a TIFF's tags, `None` when it has none (a plain
/// TIFF). `what` names the picture in errors. Only the tags are read.
pub fn read_georef<R: std::io::Read + std::io::Seek>(
    what: &str,
    d: &mut tiff::decoder::Decoder<R>,
) -> anyhow::Result<Option<GeoRef>> {
    let dims = d
        .dimensions()
        .with_context(|| format!("{what}: TIFF header"))?;
    let keys = match d.find_tag(tiff::tags::Tag::Unknown(GEO_KEY_DIRECTORY))? {
        None => return Ok(None),
        Some(v) => v
            .into_u16_vec()
            .with_context(|| format!("{what}: GeoKeyDirectoryTag"))?,
    };
    if keys.len() < 4 || keys.len() < 4 + 4 * usize::from(keys[3]) {
        bail!("{what}: the GeoKeyDirectoryTag is truncated");
    }
    let key = |id: u16| -> Option<u16> {
        keys[4..4 + 4 * usize::from(keys[3])]
            .chunks_exact(4)
            .find(|k| k[0] == id && k[1] == 0)
            .map(|k| k[3])
    };
    let epsg_note =
        "only EPSG:4326 and the WGS84 UTM zones (EPSG:32601-32660, 32701-32760) are supported";
    let crs = if let Some(code) = key(KEY_PROJECTED_CS_TYPE) {
        match code {
            32601..=32660 => Crs::Utm {
                zone: (code - 32600) as u8,
                north: true,
            },
            32701..=32760 => Crs::Utm {
                zone: (code - 32700) as u8,
                north: false,
            },
            32767 => bail!(
                "{what}: the GeoTIFF's projection is user-defined, not an EPSG code; {epsg_note}"
            ),
            c => bail!("{what}: the GeoTIFF is in EPSG:{c}; {epsg_note}"),
        }
    } else if let Some(code) = key(KEY_GEOGRAPHIC_TYPE) {
        if key(KEY_MODEL_TYPE) == Some(1) {
            bail!(
                "{what}: the GeoTIFF is projected but names no ProjectedCSTypeGeoKey; {epsg_note}"
            );
        }
        match code {
            4326 => Crs::LonLat,
            32767 => bail!("{what}: the GeoTIFF's geographic system is user-defined, not an EPSG code; {epsg_note}"),
            c => bail!("{what}: the GeoTIFF is in EPSG:{c}; {epsg_note}"),
        }
    } else {
        bail!("{what}: the GeoTIFF names no ProjectedCSTypeGeoKey (3072) or GeographicTypeGeoKey (2048); {epsg_note}");
    };
    if matches!(crs, Crs::Utm { .. }) && key(KEY_PROJ_LINEAR_UNITS).is_some_and(|u| u != 9001) {
        bail!(
            "{what}: the GeoTIFF's linear unit is EPSG:{} , not the meter (9001)",
            key(KEY_PROJ_LINEAR_UNITS).unwrap_or(0)
        );
    }
    if crs == Crs::LonLat && key(KEY_GEOG_ANGULAR_UNITS).is_some_and(|u| u != 9102) {
        bail!(
            "{what}: the GeoTIFF's angular unit is EPSG:{}, not the degree (9102)",
            key(KEY_GEOG_ANGULAR_UNITS).unwrap_or(0)
        );
    }
    let (origin, scale) = if let Some(t) = tag_f64s(d, MODEL_TRANSFORMATION)? {
        if t.len() != 16 {
            bail!(
                "{what}: the ModelTransformationTag has {} values, not 16",
                t.len()
            );
        }
        if t[1] != 0.0 || t[4] != 0.0 {
            bail!("{what}: the GeoTIFF is rotated or sheared (ModelTransformationTag); only north-up rasters are supported");
        }
        ([t[3], t[7]], [t[0], -t[5]])
    } else {
        let tie = tag_f64s(d, MODEL_TIEPOINT)?
            .with_context(|| format!("{what}: the GeoTIFF has a GeoKeyDirectoryTag but no ModelTiepointTag or ModelTransformationTag"))?;
        let sc = tag_f64s(d, MODEL_PIXEL_SCALE)?.with_context(|| {
            format!("{what}: the GeoTIFF has a ModelTiepointTag but no ModelPixelScaleTag")
        })?;
        if tie.len() < 6 || sc.len() < 2 {
            bail!("{what}: the ModelTiepointTag needs 6 values and the ModelPixelScaleTag 2 or 3");
        }
        if tie.len() > 6 {
            bail!("{what}: the GeoTIFF has {} tiepoints; only one tiepoint with a pixel scale is supported", tie.len() / 6);
        }
        let scale = [sc[0], sc[1]];
        (
            [tie[3] - tie[0] * scale[0], tie[4] + tie[1] * scale[1]],
            scale,
        )
    };
    // PixelIsPoint (2): the model coordinates are the pixels' centers.
    let origin = if key(KEY_RASTER_TYPE) == Some(2) {
        [origin[0] - scale[0] / 2.0, origin[1] + scale[1] / 2.0]
    } else {
        origin
    };
    GeoRef::new(what, crs, dims, origin, scale).map(Some)
}

/// The georeference of the TIFF file `path`, from its tags alone; `None`
/// when the file is not a TIFF or has no georeference.
pub fn read_georef_file(what: &str, path: &std::path::Path) -> anyhow::Result<Option<GeoRef>> {
    let mut f = std::fs::File::open(path).with_context(|| format!("{what}: {}", path.display()))?;
    let mut magic = [0u8; 4];
    if std::io::Read::read_exact(&mut f, &mut magic).is_err() || !is_tiff(&magic) {
        return Ok(None);
    }
    std::io::Seek::rewind(&mut f)?;
    let mut d = tiff::decoder::Decoder::new(std::io::BufReader::new(f))
        .map_err(|e| anyhow::anyhow!("{what}: cannot read the TIFF ({e})"))?;
    read_georef(what, &mut d)
}

/// The dimensions of the TIFF in `bytes` (read from its first image's
/// directory).
pub fn tiff_dimensions<R: std::io::Read + std::io::Seek>(r: R) -> Option<(u32, u32)> {
    tiff::decoder::Decoder::new(r).ok()?.dimensions().ok()
}

/// Decodes an 8-bit gray, gray+alpha, RGB or RGBA TIFF (any compression
/// the `tiff` crate reads) into a picture, with its georeference if any.
pub fn decode_tiff(
    what: &str,
    bytes: &[u8],
) -> anyhow::Result<(image::DynamicImage, Option<GeoRef>)> {
    let mut d = tiff::decoder::Decoder::new(std::io::Cursor::new(bytes))
        .map_err(|e| anyhow::anyhow!("{what}: cannot decode the TIFF ({e})"))?;
    let (w, h) = d
        .dimensions()
        .map_err(|e| anyhow::anyhow!("{what}: cannot decode the TIFF ({e})"))?;
    crate::input::check_picture_pixels(what, w, h)?;
    let geo = read_georef(what, &mut d)?;
    let ct = d
        .colortype()
        .map_err(|e| anyhow::anyhow!("{what}: cannot decode the TIFF ({e})"))?;
    let data = match d
        .read_image()
        .map_err(|e| anyhow::anyhow!("{what}: cannot decode the TIFF ({e})"))?
    {
        tiff::decoder::DecodingResult::U8(v) => v,
        _ => bail!("{what}: the TIFF has {ct:?} samples; only 8-bit gray, gray+alpha, RGB and RGBA are supported"),
    };
    let bad = || anyhow::anyhow!("{what}: the TIFF's data do not fill {w}×{h} pixels of {ct:?}");
    use tiff::ColorType as C;
    let img = match ct {
        C::Gray(8) => image::DynamicImage::ImageLuma8(image::GrayImage::from_raw(w, h, data).ok_or_else(bad)?),
        C::GrayA(8) => image::DynamicImage::ImageLumaA8(image::GrayAlphaImage::from_raw(w, h, data).ok_or_else(bad)?),
        C::RGB(8) => image::DynamicImage::ImageRgb8(image::RgbImage::from_raw(w, h, data).ok_or_else(bad)?),
        C::RGBA(8) => image::DynamicImage::ImageRgba8(image::RgbaImage::from_raw(w, h, data).ok_or_else(bad)?),
        c => bail!("{what}: the TIFF has {c:?} pixels; only 8-bit gray, gray+alpha, RGB and RGBA are supported"),
    };
    Ok((img, geo))
}

/// The executed track as a GeoJSON (RFC 7946) Feature: a LineString of
/// `[longitude, latitude]` in degrees (WGS84), one position per track
/// sample `(t, position)`, with the sample times (`t_s`), the scenario
/// name and the map's EPSG code as properties. Written by the `geojson`
/// crate (georust).
pub fn track_geojson(geo: &GeoRef, name: &str, track: &[(f64, Pos)]) -> String {
    let coords: Vec<[f64; 2]> = track
        .iter()
        .map(|&(_, p)| {
            let [lat, lon] = geo.latlon(p);
            [lon, lat]
        })
        .collect();
    let mut feature = geojson::Feature::from(geojson::GeometryValue::new_line_string(coords));
    let mut props = geojson::JsonObject::new();
    props.insert("scenario".into(), name.into());
    props.insert("map_epsg".into(), geo.crs.epsg().into());
    props.insert(
        "t_s".into(),
        track.iter().map(|s| s.0).collect::<Vec<f64>>().into(),
    );
    feature.properties = Some(props);
    geojson::GeoJson::Feature(feature).to_string() + "\n"
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utm_round_trip_is_sub_millimetre() {
        for &(zone, north, lat, lon) in &[
            (33, true, 52.5, 13.4),
            (33, true, 48.2, 16.37),
            (33, true, 60.0, 9.0),
            (33, false, -33.9, 18.4),
            (18, true, 40.7, -74.0),
        ] {
            let [e, n] = latlon_to_utm(zone, north, lat, lon);
            let [la, lo] = utm_to_latlon(zone, north, e, n);
            let m = meters_per_degree(lat);
            assert!(((la - lat) * m[0]).abs() < 1e-6, "{lat} {lon}");
            assert!(((lo - lon) * m[1]).abs() < 1e-6, "{lat} {lon}");
        }
    }

    /// Reference values from PROJ 9 (pyproj `Transformer.from_crs(
    /// "EPSG:4326", "EPSG:326zz", always_xy=True)`), printed to 1 µm.
    #[test]
    fn utm_agrees_with_proj_to_a_millimetre() {
        for &(zone, north, lat, lon, e, n) in &[
            (33, true, 52.5, 13.4, 391390.731340, 5817855.240817),
            (33, true, 48.2, 16.37, 601799.145791, 5339437.153786),
            (33, true, 60.0, 9.0, 165640.332108, 6666593.572147),
            (33, false, -33.9, 18.4, 814420.330951, 6243724.840075),
            (18, true, 40.7, -74.0, 584482.352282, 4505935.869447),
        ] {
            let [ge, gn] = latlon_to_utm(zone, north, lat, lon);
            assert!(
                (ge - e).abs() < 1e-3 && (gn - n).abs() < 1e-3,
                "{lat} {lon}: {ge} {gn}"
            );
            let [la, lo] = utm_to_latlon(zone, north, e, n);
            let m = meters_per_degree(lat);
            assert!(((la - lat) * m[0]).abs() < 1e-3 && ((lo - lon) * m[1]).abs() < 1e-3);
        }
    }

    /// A GeoTIFF with `tags` (and 4 × 2 gray pixels), read back.
    fn georef_of(tags: &[(u16, Vec<f64>)], keys: &[u16]) -> anyhow::Result<Option<GeoRef>> {
        use tiff::encoder::{colortype, TiffEncoder};
        let mut buf = std::io::Cursor::new(Vec::new());
        {
            let mut enc = TiffEncoder::new(&mut buf).unwrap();
            let mut img = enc.new_image::<colortype::Gray8>(4, 2).unwrap();
            for (tag, v) in tags {
                img.encoder()
                    .write_tag(tiff::tags::Tag::Unknown(*tag), &v[..])
                    .unwrap();
            }
            img.encoder()
                .write_tag(tiff::tags::Tag::Unknown(GEO_KEY_DIRECTORY), keys)
                .unwrap();
            img.write_data(&[0u8; 8]).unwrap();
        }
        buf.set_position(0);
        read_georef("t", &mut tiff::decoder::Decoder::new(buf).unwrap())
    }

    #[test]
    fn transformation_tag_and_pixel_is_point_place_the_corner() {
        let utm = [
            1,
            1,
            0,
            2,
            KEY_MODEL_TYPE,
            0,
            1,
            1,
            KEY_PROJECTED_CS_TYPE,
            0,
            1,
            32633,
        ];
        // A north-up ModelTransformationTag: 3 m pixels, corner at (500000, 100).
        let mut t = vec![0.0; 16];
        (t[0], t[3], t[5], t[7], t[15]) = (3.0, 500_000.0, -3.0, 100.0, 1.0);
        let g = georef_of(&[(MODEL_TRANSFORMATION, t.clone())], &utm)
            .unwrap()
            .unwrap();
        assert_eq!(
            (g.origin, g.scale, g.cell),
            ([500_000.0, 100.0], [3.0, 3.0], 3.0)
        );
        // Rotated: refused.
        t[1] = 0.1;
        let e = georef_of(&[(MODEL_TRANSFORMATION, t)], &utm).unwrap_err();
        assert!(e.to_string().contains("rotated"), "{e}");
        // PixelIsPoint: the tiepoint is the first pixel's center.
        let mut keys = vec![
            1,
            1,
            0,
            3,
            KEY_MODEL_TYPE,
            0,
            1,
            1,
            KEY_RASTER_TYPE,
            0,
            1,
            2,
        ];
        keys.extend([KEY_PROJECTED_CS_TYPE, 0, 1, 32633]);
        let tags = [
            (MODEL_TIEPOINT, vec![0.0, 0.0, 0.0, 500_001.0, 99.0, 0.0]),
            (MODEL_PIXEL_SCALE, vec![2.0, 2.0, 0.0]),
        ];
        let g = georef_of(&tags, &keys).unwrap().unwrap();
        assert_eq!(g.origin, [500_000.0, 100.0]);
        // A GeoKeyDirectory that names no system: refused.
        let e = georef_of(&tags, &[1, 1, 0, 0]).unwrap_err();
        assert!(
            e.to_string().contains("names no ProjectedCSTypeGeoKey"),
            "{e}"
        );
    }

    #[test]
    fn central_meridian_on_the_equator() {
        let [e, n] = latlon_to_utm(31, true, 0.0, 3.0);
        assert!((e - 500_000.0).abs() < 1e-9 && n.abs() < 1e-9);
        let [e, n] = latlon_to_utm(31, false, 0.0, 3.0);
        assert!((e - 500_000.0).abs() < 1e-9 && (n - 10_000_000.0).abs() < 1e-9);
    }
}
