//! Reading rhplan recordings back, with rerun's own decoder
//! (`re_log_encoding`): what `rhplan replay` and `rhplan inspect` need.
//!
//! A recording carries everything needed to reproduce its run:
//! - `meta/scenario`: the fully resolved scenario as TOML (in a fenced
//!   block of the markdown document), with the seed, version and commit;
//! - `world/imagery` and `world/map/truth`: the pictures the run used, pixel
//!   for pixel, as PNG tiles at `LAYER/tile_R_C` ([`crate::viz::pictures`];
//!   older recordings: one PNG at the layer's path), reassembled here (the
//!   prior is classified again from the imagery);
//! - `meta/summary` and `meta/track`, logged at the end: the summary as JSON
//!   and the executed track as full-precision CSV.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{bail, Context};
use rerun::external::re_log_encoding::DecoderApp;
use rerun::log::{Chunk, LogMsg};

use crate::config::{Assets, Scenario};
use crate::grid::Grid;
use crate::paths;

/// One text logged on a timeline (a matching event, the end of the run).
#[derive(Clone, Debug, PartialEq)]
pub struct Logged {
    /// The `step` timeline value (−1 for static data).
    pub step: i64,
    /// Entity path, without the leading `/`.
    pub path: String,
    /// The text.
    pub text: String,
}

/// One single-channel image logged at a path (a `DepthImage`, such as a
/// tile of a value layer), its pixels as logged.
#[derive(Clone, Debug, PartialEq)]
pub struct LoggedImage {
    /// The `step` timeline value (−1 for static data).
    pub step: i64,
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// The channel type.
    pub datatype: rerun::datatypes::ChannelDatatype,
    /// The pixels, row by row, little-endian.
    pub bytes: Vec<u8>,
}

impl LoggedImage {
    /// The value of pixel (x, y) (x right, y down), widened to f64; `None`
    /// outside the image or for a channel type it does not read.
    pub fn value(&self, x: u32, y: u32) -> Option<f64> {
        use rerun::datatypes::ChannelDatatype as D;
        if x >= self.width || y >= self.height {
            return None;
        }
        let k = (y as usize) * (self.width as usize) + x as usize;
        let n = self.datatype.bits() / 8;
        let b = self.bytes.get(k * n..(k + 1) * n)?;
        Some(match self.datatype {
            D::U8 => b[0] as f64,
            D::I8 => b[0] as i8 as f64,
            D::U16 => u16::from_le_bytes(b.try_into().ok()?) as f64,
            D::I16 => i16::from_le_bytes(b.try_into().ok()?) as f64,
            D::U32 => u32::from_le_bytes(b.try_into().ok()?) as f64,
            D::I32 => i32::from_le_bytes(b.try_into().ok()?) as f64,
            D::F16 => half::f16::from_le_bytes(b.try_into().ok()?).to_f64(),
            D::F32 => f32::from_le_bytes(b.try_into().ok()?) as f64,
            D::F64 => f64::from_le_bytes(b.try_into().ok()?),
            _ => return None,
        })
    }
}

/// One `EncodedImage` logged at a path (a picture tile or overview): its
/// size as its header gives it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LoggedPicture {
    /// The `step` timeline value (−1 for static data).
    pub step: i64,
    /// Width, px (0 when the header does not decode).
    pub width: u32,
    /// Height, px (0 when the header does not decode).
    pub height: u32,
    /// The encoded size, bytes.
    pub bytes: usize,
}

/// A `Transform3D`'s translation and scale as last logged at a path.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Placement {
    /// Translation, if logged.
    pub translation: Option<[f32; 3]>,
    /// Scale, if logged.
    pub scale: Option<[f32; 3]>,
}

/// What an rhplan recording holds, decoded.
#[derive(Clone, Debug, Default)]
pub struct Recording {
    /// The `meta/scenario` document (markdown).
    pub scenario_doc: Option<String>,
    /// `meta/summary` (JSON).
    pub summary_json: Option<String>,
    /// `meta/track` (CSV, see [`crate::sim::Simulation::track_csv`]).
    pub track_csv: Option<String>,
    /// The `meta/track_rows` texts by step: the track as it was executed
    /// (what remains of it when the run never reached its end).
    pub track_rows: Vec<(i64, String)>,
    /// The `meta/fork` document of a branched run (markdown).
    pub fork_doc: Option<String>,
    /// The recording's id.
    pub recording_id: Option<String>,
    /// The `world/imagery` picture (PNG): the single tile's bytes as logged,
    /// or the tiles reassembled pixel for pixel and encoded again, or
    /// (older recordings) the one picture logged at the layer's path.
    pub imagery: Option<Vec<u8>>,
    /// The `world/map/truth` picture (PNG, land opaque), the same way.
    pub truth: Option<Vec<u8>>,
    /// Why a tiled picture could not be reassembled, by layer path.
    pub picture_errors: BTreeMap<String, String>,
    /// TextLog texts at `events/*`, ordered by step then log order.
    pub events: Vec<Logged>,
    /// Rows per entity path (static rows included), without the leading `/`.
    pub rows: BTreeMap<String, usize>,
    /// Every TextLog text per entity path, in log order.
    pub texts: BTreeMap<String, Vec<String>>,
    /// The instance count of each Boxes2D row per entity path, in log order.
    pub boxes: BTreeMap<String, Vec<usize>>,
    /// Every Scalars value per entity path with its `step` (−1 static),
    /// ordered by step then log order.
    pub scalars: BTreeMap<String, Vec<(i64, f64)>>,
    /// Every row of labels (LineStrips2D, Points2D) per entity path with
    /// its `step`, in log order.
    pub labels: BTreeMap<String, Vec<(i64, Vec<String>)>>,
    /// Every StateChange state per entity path with its `step`, in log order.
    pub states: BTreeMap<String, Vec<(i64, String)>>,
    /// Every EncodedImage per entity path, in log order.
    pub pictures: BTreeMap<String, Vec<LoggedPicture>>,
    /// Every `DepthImage` (the value layers' tiles) per entity path, in log order.
    pub value_images: BTreeMap<String, Vec<LoggedImage>>,
    /// The last row of `GeoPoints` positions, or the first line of the last
    /// row of `GeoLineStrings`, per entity path: `[latitude, longitude]`.
    pub geo: BTreeMap<String, Vec<[f64; 2]>>,
    /// The last Transform3D translation and scale per entity path.
    pub placements: BTreeMap<String, Placement>,
    /// Rerun's recording properties (the `__properties/…` entities): per
    /// entity path, each field's last value as text.
    pub properties: BTreeMap<String, BTreeMap<String, String>>,
    /// The last `step` any row was logged at (static rows aside).
    pub last_step: Option<i64>,
    /// Set when the file ends in the middle of a message (a cut or crashed
    /// recording): the decoder's error; the rest holds what came before.
    pub truncated: Option<String>,
}

/// Decodes the recording file at `path`.
pub fn read(path: &Path) -> anyhow::Result<Recording> {
    let (msgs, truncated) = messages(path)?;
    let mut r = decode(msgs);
    r.truncated = truncated;
    Ok(r)
}

/// The messages of the recording file at `path`, and the decoder's error
/// when the file ends in the middle of one (a cut or crashed recording:
/// the messages before the cut are kept). A file that yields no message
/// at all is not a recording.
pub fn messages(path: &Path) -> anyhow::Result<(Vec<LogMsg>, Option<String>)> {
    let shown = path.display();
    if path.is_dir() {
        bail!("{shown}: is a directory, not a recording");
    }
    let file = std::fs::File::open(path).with_context(|| format!("opening {shown}"))?;
    let reader = std::io::BufReader::new(file);
    let mut msgs = Vec::new();
    let mut truncated = None;
    for msg in DecoderApp::decode_lazy(reader) {
        match msg {
            Ok(m) => msgs.push(m),
            Err(e) if msgs.is_empty() => {
                bail!("{shown}: not a readable Rerun recording ({e})")
            }
            Err(e) => {
                truncated = Some(e.to_string());
                break;
            }
        }
    }
    if msgs.is_empty() {
        bail!("{shown}: not a Rerun recording (no messages)");
    }
    Ok((msgs, truncated))
}

/// Decodes the messages of the recording store (the blueprint is skipped).
pub fn decode(msgs: Vec<LogMsg>) -> Recording {
    let text_log = rerun::TextLog::descriptor_text().component;
    let text_doc = rerun::TextDocument::descriptor_text().component;
    let blob = rerun::EncodedImage::descriptor_blob().component;
    let centers = rerun::Boxes2D::descriptor_centers().component;
    let scalar = rerun::Scalars::descriptor_scalars().component;
    let strip_labels = rerun::LineStrips2D::descriptor_labels().component;
    let point_labels = rerun::Points2D::descriptor_labels().component;
    let state = rerun::StateChange::descriptor_state().component;
    let value_buffer = rerun::DepthImage::descriptor_buffer().component;
    let value_format = rerun::DepthImage::descriptor_format().component;
    let translation = rerun::Transform3D::descriptor_translation().component;
    let scale = rerun::Transform3D::descriptor_scale().component;
    let step = rerun::TimelineName::from_static_str(paths::STEP);
    let mut r = Recording::default();
    let mut events: Vec<(i64, usize, Logged)> = Vec::new();
    // The last PNG of each tile of the imagery and of the truth.
    let mut tiles: [BTreeMap<(usize, usize), Vec<u8>>; 2] = Default::default();
    for msg in msgs {
        let LogMsg::ArrowMsg(store, arrow) = msg else {
            continue;
        };
        if store.kind() != rerun::StoreKind::Recording {
            continue;
        }
        if r.recording_id.is_none() {
            r.recording_id = Some(store.recording_id().to_string());
        }
        let Ok(chunk) = Chunk::from_arrow_msg(&arrow) else {
            continue;
        };
        let path = chunk.entity_path().to_string();
        let path = path.trim_start_matches('/').to_owned();
        *r.rows.entry(path.clone()).or_default() += chunk.num_rows();
        if let Some(last) = chunk
            .timelines()
            .get(&step)
            .and_then(|c| c.times_raw().iter().copied().max())
        {
            r.last_step = Some(r.last_step.map_or(last, |l| l.max(last)));
        }
        if path.starts_with("__properties") {
            for (field, column) in chunk.components().iter() {
                let values = column.list_array.values();
                let last = values.len().checked_sub(1).and_then(|k| {
                    rerun::external::arrow::util::display::array_value_to_string(values, k).ok()
                });
                if let Some(v) = last {
                    r.properties
                        .entry(path.clone())
                        .or_default()
                        .insert(field.to_string(), v);
                }
            }
        }
        for batch in chunk.iter_slices::<String>(text_log) {
            r.texts
                .entry(path.clone())
                .or_default()
                .extend(batch.iter().map(|s| s.to_string()));
        }
        let spans: Vec<usize> = chunk
            .iter_component_offsets(centers)
            .map(|s| s.len)
            .collect();
        if !spans.is_empty() {
            r.boxes.entry(path.clone()).or_default().extend(spans);
        }
        let steps_of = |c: &Chunk, comp| -> Vec<i64> {
            c.iter_component_indices(step, comp)
                .map(|(t, _)| if c.is_static() { -1 } else { t.as_i64() })
                .collect()
        };
        for (s, batch) in steps_of(&chunk, scalar)
            .into_iter()
            .zip(chunk.iter_slices::<f64>(scalar))
        {
            let out = r.scalars.entry(path.clone()).or_default();
            out.extend(batch.iter().map(|v| (s, *v)));
        }
        for comp in [strip_labels, point_labels] {
            for (s, batch) in steps_of(&chunk, comp)
                .into_iter()
                .zip(chunk.iter_slices::<String>(comp))
            {
                let row = batch.iter().map(|l| l.to_string()).collect();
                r.labels.entry(path.clone()).or_default().push((s, row));
            }
        }
        for (s, batch) in steps_of(&chunk, state)
            .into_iter()
            .zip(chunk.iter_slices::<String>(state))
        {
            let out = r.states.entry(path.clone()).or_default();
            out.extend(batch.iter().map(|v| (s, v.to_string())));
        }
        for (s, batch) in steps_of(&chunk, blob)
            .into_iter()
            .zip(chunk.iter_slices::<&[u8]>(blob))
        {
            for b in batch {
                let (width, height) = image::ImageReader::new(std::io::Cursor::new(&b[..]))
                    .with_guessed_format()
                    .ok()
                    .and_then(|r| r.into_dimensions().ok())
                    .unwrap_or((0, 0));
                let p = LoggedPicture {
                    step: s,
                    width,
                    height,
                    bytes: b.len(),
                };
                r.pictures.entry(path.clone()).or_default().push(p);
            }
        }
        decode_value_images(&chunk, step, value_buffer, value_format)
            .into_iter()
            .for_each(|img| r.value_images.entry(path.clone()).or_default().push(img));
        let lat_lon = rerun::GeoPoints::descriptor_positions().component;
        let geo_lines = rerun::GeoLineStrings::descriptor_line_strings().component;
        if let Some(row) = chunk
            .iter_component::<rerun::components::LatLon>(lat_lon)
            .map(|b| b.iter().map(|ll| (ll.0).0).collect::<Vec<_>>())
            .last()
        {
            r.geo.insert(path.clone(), row);
        }
        if let Some(row) = chunk
            .iter_component::<rerun::components::GeoLineString>(geo_lines)
            .filter_map(|b| {
                b.iter()
                    .next()
                    .map(|l| l.0.iter().map(|p| p.0).collect::<Vec<_>>())
            })
            .last()
        {
            r.geo.insert(path.clone(), row);
        }
        let vec3 = |v: rerun::datatypes::Vec3D| v.0;
        if let Some(t) = chunk
            .iter_component::<rerun::components::Translation3D>(translation)
            .flat_map(|b| b.iter().map(|t| vec3(t.0)).collect::<Vec<_>>())
            .last()
        {
            r.placements.entry(path.clone()).or_default().translation = Some(t);
        }
        if let Some(t) = chunk
            .iter_component::<rerun::components::Scale3D>(scale)
            .flat_map(|b| b.iter().map(|t| vec3(t.0)).collect::<Vec<_>>())
            .last()
        {
            r.placements.entry(path.clone()).or_default().scale = Some(t);
        }
        let last_text = |c: &Chunk| {
            c.iter_slices::<String>(text_doc)
                .flat_map(|b| b.into_iter().map(|s| s.to_string()).collect::<Vec<_>>())
                .last()
        };
        let last_blob = |c: &Chunk| {
            c.iter_slices::<&[u8]>(blob)
                .flat_map(|b| b.into_iter().map(|s| s.to_vec()).collect::<Vec<_>>())
                .last()
        };
        match path.as_str() {
            paths::META_SCENARIO => r.scenario_doc = last_text(&chunk).or(r.scenario_doc),
            paths::META_SUMMARY => r.summary_json = last_text(&chunk).or(r.summary_json),
            paths::META_TRACK => r.track_csv = last_text(&chunk).or(r.track_csv),
            paths::META_FORK => r.fork_doc = last_text(&chunk).or(r.fork_doc),
            paths::META_TRACK_ROWS => {
                for (s, batch) in steps_of(&chunk, text_log)
                    .into_iter()
                    .zip(chunk.iter_slices::<String>(text_log))
                {
                    r.track_rows
                        .extend(batch.iter().map(|t| (s, t.to_string())));
                }
            }
            paths::IMAGERY => r.imagery = last_blob(&chunk).or(r.imagery),
            paths::MAP_TRUTH => r.truth = last_blob(&chunk).or(r.truth),
            p if tile_of(p).is_some() => {
                let (layer, at) = tile_of(p).expect("matched");
                if let Some(png) = last_blob(&chunk) {
                    tiles[layer].insert(at, png);
                }
            }
            p if p.starts_with("events/") => {
                let steps: Vec<i64> = chunk
                    .iter_component_indices(step, text_log)
                    .map(|(t, _)| if chunk.is_static() { -1 } else { t.as_i64() })
                    .collect();
                let texts = chunk.iter_slices::<String>(text_log);
                for (s, batch) in steps.into_iter().zip(texts) {
                    for text in batch {
                        let n = events.len();
                        events.push((
                            s,
                            n,
                            Logged {
                                step: s,
                                path: path.clone(),
                                text: text.to_string(),
                            },
                        ));
                    }
                }
            }
            _ => {}
        }
    }
    for (layer, tiles) in tiles.into_iter().enumerate() {
        let (path, out) = match layer {
            0 => (paths::IMAGERY, &mut r.imagery),
            _ => (paths::MAP_TRUTH, &mut r.truth),
        };
        if out.is_some() || tiles.is_empty() {
            continue;
        }
        if tiles.len() == 1 && tiles.contains_key(&(0, 0)) {
            *out = tiles.into_values().next();
            continue;
        }
        let list: Vec<_> = tiles.into_iter().map(|((r, c), png)| (r, c, png)).collect();
        match crate::viz::pictures::reassemble(&list, path) {
            Ok(img) => {
                let (w, h) = img.dimensions();
                let color = image::ExtendedColorType::Rgba8;
                *out = Some(crate::viz::pictures::png(img.as_raw(), w, h, color));
            }
            Err(e) => {
                r.picture_errors.insert(path.to_owned(), format!("{e:#}"));
            }
        }
    }
    r.track_rows.sort_by_key(|e| e.0);
    for v in r.scalars.values_mut() {
        v.sort_by_key(|e| e.0);
    }
    for v in r.labels.values_mut() {
        v.sort_by_key(|e| e.0);
    }
    for v in r.states.values_mut() {
        v.sort_by_key(|e| e.0);
    }
    events.sort_by_key(|e| (e.0, e.1));
    r.events = events.into_iter().map(|e| e.2).collect();
    r
}

/// A tile of the imagery (0) or of the truth (1): `LAYER/tile_R_C` → (layer, (R, C)).
fn tile_of(path: &str) -> Option<(usize, (usize, usize))> {
    [paths::IMAGERY, paths::MAP_TRUTH]
        .iter()
        .enumerate()
        .find_map(|(k, layer)| {
            let name = path.strip_prefix(layer)?.strip_prefix('/')?;
            Some((k, crate::viz::pictures::parse_tile(name)?))
        })
}

/// The `DepthImage`s of a chunk, row by row.
fn decode_value_images(
    chunk: &Chunk,
    step: rerun::TimelineName,
    buffer: rerun::ComponentIdentifier,
    format: rerun::ComponentIdentifier,
) -> Vec<LoggedImage> {
    let steps: Vec<i64> = chunk
        .iter_component_indices(step, buffer)
        .map(|(t, _)| if chunk.is_static() { -1 } else { t.as_i64() })
        .collect();
    let formats: Vec<rerun::components::ImageFormat> = chunk
        .iter_component::<rerun::components::ImageFormat>(format)
        .filter_map(|b| b.first().copied())
        .collect();
    let buffers = chunk.iter_slices::<&[u8]>(buffer);
    steps
        .into_iter()
        .zip(formats)
        .zip(buffers)
        .filter_map(|((step, f), b)| {
            Some(LoggedImage {
                step,
                width: f.width,
                height: f.height,
                datatype: f.channel_datatype?,
                bytes: b.first()?.to_vec(),
            })
        })
        .collect()
}

/// A picture the recording holds at `path`, decoded as scenario pictures
/// are ([`crate::config::decode_picture`]: PNG or JPEG, size-limited).
fn recorded_picture(
    png: &Option<Vec<u8>>,
    errors: &BTreeMap<String, String>,
    path: &str,
) -> anyhow::Result<image::DynamicImage> {
    if let Some(e) = errors.get(path) {
        bail!("the recorded {path} tiles do not make a picture: {e}");
    }
    let png = png
        .as_deref()
        .with_context(|| format!("the recording has no {path} picture"))?;
    crate::config::decode_picture(&format!("the recorded {path}"), png)
}

impl Recording {
    /// How often the picture layer at `layer` was logged: the most rows of
    /// any of its tiles (`LAYER/tile_R_C`; an update logs the changed tiles
    /// only), or the rows at `layer` itself in an older recording.
    pub fn picture_logs(&self, layer: &str) -> usize {
        let tiles = self.rows.iter().filter(|(p, _)| {
            p.strip_prefix(layer)
                .and_then(|t| t.strip_prefix('/'))
                .and_then(crate::viz::pictures::parse_tile)
                .is_some()
        });
        tiles.map(|(_, n)| *n).max().unwrap_or(self.rows(layer))
    }

    /// Rows logged at `path` (0 when none).
    pub fn rows(&self, path: &str) -> usize {
        self.rows.get(path).copied().unwrap_or(0)
    }

    /// The TextLog texts logged at `path`, in log order.
    pub fn texts(&self, path: &str) -> &[String] {
        self.texts.get(path).map_or(&[], Vec::as_slice)
    }

    /// The scenario TOML inside `meta/scenario`.
    pub fn scenario_toml(&self) -> Option<&str> {
        let doc = self.scenario_doc.as_deref()?;
        let start = doc.find("```toml\n")? + "```toml\n".len();
        let len = doc[start..].find("```")?;
        Some(&doc[start..start + len])
    }

    /// The recorded scenario, parsed and validated.
    pub fn scenario(&self) -> anyhow::Result<Scenario> {
        let text = self.scenario_toml().with_context(|| {
            format!(
                "no {} document with a TOML block: not an rhplan recording",
                paths::META_SCENARIO
            )
        })?;
        Scenario::from_toml(text).context("the recorded scenario")
    }

    /// The maps of the recorded run, rebuilt from the recorded pictures:
    /// the imagery (the prior is classified from it again, with the recorded
    /// classifier) and the truth mask (opaque = land).
    pub fn assets(&self, scenario: &Scenario) -> anyhow::Result<Assets> {
        let h = scenario.map.cell_size;
        let imagery =
            recorded_picture(&self.imagery, &self.picture_errors, paths::IMAGERY)?.to_rgb8();
        let truth_img =
            recorded_picture(&self.truth, &self.picture_errors, paths::MAP_TRUTH)?.to_rgba8();
        if truth_img.dimensions() != imagery.dimensions() {
            bail!("the recorded imagery and truth pictures differ in size");
        }
        let (w, hgt) = (truth_img.width() as usize, truth_img.height() as usize);
        let mut truth = Grid::new(hgt, w, h, false);
        for (x, py, p) in truth_img.enumerate_pixels() {
            truth.set(hgt - 1 - py as usize, x as usize, p[3] > 0);
        }
        let prior = crate::map::classify(&imagery, h, &scenario.map.classifier);
        // A recording keeps no georeference: a replay logs no geo/ view.
        Ok(Assets {
            imagery,
            prior,
            truth,
            geo: None,
        })
    }

    /// The executed track as CSV: `meta/track` when the run finished,
    /// else rebuilt from the rows logged step by step (`true`: complete).
    pub fn track(&self) -> Option<(String, bool)> {
        if let Some(csv) = &self.track_csv {
            return Some((csv.clone(), true));
        }
        if self.track_rows.is_empty() {
            return None;
        }
        let mut csv = format!("{}\n", crate::sim::TRACK_CSV_HEADER);
        for (_, rows) in &self.track_rows {
            csv.push_str(rows);
        }
        Some((csv, false))
    }

    /// The JSON block of a branched run's `meta/fork` document.
    pub fn fork_json(&self) -> Option<&str> {
        let doc = self.fork_doc.as_deref()?;
        let start = doc.find("```json\n")? + "```json\n".len();
        let len = doc[start..].find("```")?;
        Some(&doc[start..start + len])
    }

    /// The rhplan recording property `field` ([`paths::PROPERTIES`]), as text.
    pub fn property(&self, field: &str) -> Option<&str> {
        self.properties
            .get(paths::PROPERTIES_ENTITY)?
            .get(field)
            .map(String::as_str)
    }

    /// The recorded summary, parsed.
    pub fn summary(&self) -> Option<serde_json::Value> {
        serde_json::from_str(self.summary_json.as_deref()?).ok()
    }
}
