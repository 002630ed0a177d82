//! `rhplan snapshot REC --step N --out PNG`: one moment of a recording,
//! rendered by the real Rerun viewer, headless. The recording is cut at
//! step N first ([`crate::viz::cut`]), so the viewer, which opens on the
//! latest data, shows step N.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};

use super::args::check_output_file;
use super::Failure;
use crate::viz::cut;

/// How long the viewer may take to render.
const TIMEOUT: Duration = Duration::from_secs(180);

/// The viewer rhplan's SDK matches.
const GET_VIEWER: &str = "pip install rerun-sdk==0.36.3";

/// The flags of `snapshot`, validated.
pub struct SnapshotConfig {
    /// The recording.
    pub recording: PathBuf,
    /// The step to show.
    pub step: u64,
    /// The PNG to write.
    pub out: PathBuf,
    /// The viewer's window, logical points (the PNG has the viewer's
    /// pixels per point, 2 on the headless renderer).
    pub size: (u32, u32),
    /// Overwrite `out`.
    pub force: bool,
}

/// `--size WxH`, each side 200..=4096 points.
pub fn parse_size(s: &str) -> anyhow::Result<(u32, u32)> {
    let parsed = s
        .split_once(['x', 'X'])
        .and_then(|(w, h)| Some((w.trim().parse().ok()?, h.trim().parse().ok()?)));
    match parsed {
        Some((w, h)) if (200..=4096).contains(&w) && (200..=4096).contains(&h) => Ok((w, h)),
        Some(_) => bail!("--size {s}: each side must be between 200 and 4096"),
        None => bail!("--size {s}: expected WIDTHxHEIGHT, e.g. 1600x900"),
    }
}

/// The first executable `name` on `PATH`.
fn on_path(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|d| d.join(name))
        .find(|p| p.is_file())
}

/// `rhplan snapshot`.
pub fn snapshot(c: SnapshotConfig) -> Result<ExitCode, Failure> {
    let input = |e: anyhow::Error| Failure::Input(e);
    check_output_file("--out", &c.out).map_err(input)?;
    if c.out.exists() && !c.force {
        return Err(input(anyhow::anyhow!(
            "--out {}: exists; pass --force to overwrite it",
            c.out.display()
        )));
    }
    let (msgs, _) = crate::rrd::messages(&c.recording).map_err(input)?;
    let step = i64::try_from(c.step).unwrap_or(i64::MAX);
    let cut = cut::cut(msgs, step);
    let stats = cut.stats;
    match stats.last_step {
        None => {
            return Err(input(anyhow::anyhow!(
                "{}: holds no steps to show",
                c.recording.display()
            )))
        }
        Some(last) if step > last => {
            return Err(input(anyhow::anyhow!(
                "{}: --step {}: beyond the recording, whose last step is {last}",
                c.recording.display(),
                c.step
            )))
        }
        Some(_) => {}
    }
    let Some(viewer) = on_path("rerun") else {
        return Err(input(anyhow::anyhow!(
            "no `rerun` viewer on PATH to render with; install the one matching rhplan's SDK: {GET_VIEWER}"
        )));
    };
    let dir = std::env::temp_dir().join(format!("rhplan-snapshot-{}", std::process::id()));
    let res = render(&viewer, cut, &dir, &c);
    let _ = std::fs::remove_dir_all(&dir);
    let (w, h, bytes) = res.map_err(Failure::Runtime)?;
    outln!(
        "{}: step {} of {} ({w}×{h} px, {} KB; rows after step {} left out: {})",
        c.out.display(),
        c.step,
        c.recording.display(),
        bytes / 1024,
        c.step,
        stats.rows_dropped
    );
    Ok(ExitCode::SUCCESS)
}

/// Writes the cut into `dir`, renders it, and moves the PNG to `c.out`;
/// returns its size in pixels and bytes.
fn render(
    viewer: &Path,
    cut: cut::Cut,
    dir: &Path,
    c: &SnapshotConfig,
) -> anyhow::Result<(u32, u32, u64)> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let rrd = dir.join("cut.rrd");
    cut.write(&rrd)?;
    let png = dir.join("shot.png");
    let log = dir.join("viewer.log");
    let log_file =
        std::fs::File::create(&log).with_context(|| format!("creating {}", log.display()))?;
    // `--port auto`: a viewer already listening on the default port
    // (another snapshot, the user's own viewer) would otherwise be handed
    // the recording, and this one would exit with no screenshot.
    let mut child = Command::new(viewer)
        .arg("--headless")
        .arg("--port")
        .arg("auto")
        .arg("--window-size")
        .arg(format!("{}x{}", c.size.0, c.size.1))
        .arg("--screenshot-to")
        .arg(&png)
        .arg(&rrd)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(log_file)
        .spawn()
        .with_context(|| format!("starting {}", viewer.display()))?;
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().context("waiting for the viewer")? {
            break s;
        }
        if t0.elapsed() > TIMEOUT {
            let _ = child.kill();
            let _ = child.wait();
            bail!(
                "the viewer ({}) did not render within {} s",
                viewer.display(),
                TIMEOUT.as_secs()
            );
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let last_line = || {
        std::fs::read_to_string(&log)
            .ok()
            .and_then(|t| {
                t.lines()
                    .rev()
                    .find(|l| !l.trim().is_empty())
                    .map(str::to_owned)
            })
            .unwrap_or_default()
    };
    let bytes = std::fs::metadata(&png).map(|m| m.len()).unwrap_or(0);
    if !status.success() || bytes == 0 {
        bail!(
            "the viewer ({}) wrote no screenshot ({status}): {}",
            viewer.display(),
            last_line()
        );
    }
    let (w, h) = image::image_dimensions(&png).context("the viewer's screenshot is not a PNG")?;
    // Copied, not renamed: the temporary directory may be on another disk.
    std::fs::copy(&png, &c.out).with_context(|| format!("writing {}", c.out.display()))?;
    Ok((w, h, bytes))
}
