//! Where recordings go: the run's streams (a saved file or stdout, and live
//! viewers), viewer URL checks, and the saved file's lifecycle — written
//! under `NAME.partial` and renamed to `NAME` only once complete, so a crash
//! never leaves a half-written file under the real name.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{bail, Context};
use rerun::external::re_uri::{ProxyUri, RedapUri};
use rerun::sink::MemorySinkStorage;
use rerun::sink::{GrpcSink, LogSink};
use rerun::RecordingStreamBuilder;

/// A recording stream (what a figure or a run is logged into).
pub use rerun::RecordingStream;

pub use crate::output::{create_exclusive, partial_path, publish, resolved, same_file};

use super::blueprint::{blueprint, blueprint_for};
use super::{RerunObserver, Scenery};
use std::sync::Arc;

/// A saved recording is flushed at the first step boundary this long after
/// its previous flush (and at the end).
pub const FILE_FLUSH_EVERY: Duration = Duration::from_millis(500);

/// The longest a live viewer's stream is waited for, at a flush and at the
/// end: a viewer that is slow or hung never holds a run up longer.
pub const LIVE_FLUSH_TIMEOUT: Duration = Duration::from_secs(2);

/// [`LIVE_FLUSH_TIMEOUT`] once [`Sinks::hurry`] is set: an interrupted run
/// ends within a second of its step, whatever the viewer does.
pub const LIVE_FLUSH_HURRIED: Duration = Duration::from_millis(200);

/// The application id every rhplan recording carries.
const APP_ID: &str = "rhplan";

/// Where a run's recording goes.
#[derive(Clone, Debug, Default)]
pub struct Sinks {
    /// Save to this file (written as [`partial_path`], renamed by [`publish`]).
    pub save: Option<PathBuf>,
    /// Stream to the viewer at this URL.
    pub connect: Option<String>,
    /// Start a viewer and stream to it.
    pub spawn: bool,
    /// Write the recording to standard output.
    pub stdout: bool,
    /// Once set (a signal asked the run to stop), a live viewer is waited
    /// for at most [`LIVE_FLUSH_HURRIED`], not [`LIVE_FLUSH_TIMEOUT`].
    pub hurry: Option<&'static std::sync::atomic::AtomicBool>,
}

impl Sinks {
    /// Only a saved file at `path`.
    pub fn file(path: Option<PathBuf>) -> Self {
        Self {
            save: path,
            ..Self::default()
        }
    }
}

/// A viewer URL, checked: `rerun+http(s)://HOST:PORT/proxy`.
pub fn proxy_uri(url: &str) -> anyhow::Result<ProxyUri> {
    match url.parse::<RedapUri>() {
        Ok(RedapUri::Proxy(uri)) => Ok(uri),
        Ok(_) => bail!("--connect {url}: not a viewer URL; it must end in /proxy"),
        Err(e) => bail!("--connect {url}: {e} (expected rerun+http://HOST:PORT/proxy)"),
    }
}

/// A recording written to the file `path` as is (no blueprint). Check
/// [`Writes`] once the stream is dropped: a write that failed (a full
/// disk) is reported there, with its cause.
pub fn file_stream(path: &Path) -> anyhow::Result<(RecordingStream, Writes)> {
    save_to(RecordingStreamBuilder::new(APP_ID), path)
}

/// The recording `builder` describes, written to the file `path` by
/// [`RrdWriter`] (check the [`Writes`] once the stream is dropped).
pub fn save_to(
    builder: RecordingStreamBuilder,
    path: &Path,
) -> anyhow::Result<(RecordingStream, Writes)> {
    let (sink, writes) = RrdWriter::file(path)?;
    Ok((
        builder.set_sinks(vec![Box::new(sink) as Box<dyn LogSink>])?,
        writes,
    ))
}

/// Writes `msgs` to the recording file `path` as they are.
pub fn write_messages(msgs: Vec<rerun::log::LogMsg>, path: &Path) -> anyhow::Result<()> {
    let (sink, writes) = RrdWriter::file(path)?;
    for msg in msgs {
        sink.send(msg);
    }
    drop(sink); // writes the footer
    writes.check()
}

/// The outcome of an [`RrdWriter`]'s writes, readable after the stream
/// that wrote them is gone.
#[derive(Clone, Debug, Default)]
pub struct Writes(Arc<std::sync::Mutex<Option<String>>>);

impl Writes {
    /// The first write error, with its cause (`writing F: No space left on
    /// device (os error 28)`), or none.
    pub fn error(&self) -> Option<String> {
        self.0.lock().map_or(None, |e| e.clone())
    }

    /// [`Self::error`] as a result.
    pub fn check(&self) -> anyhow::Result<()> {
        match self.error() {
            Some(e) => bail!("{e}"),
            None => Ok(()),
        }
    }

    fn keep(&self, e: impl std::fmt::Display) {
        if let Ok(mut slot) = self.0.lock() {
            slot.get_or_insert_with(|| e.to_string());
        }
    }
}

/// A recording's bytes, encoded as rerun's file sink encodes them, to a
/// file or standard output, on a writer thread of its own (as rerun's
/// `FileSink` does, so the batcher never waits for the disk). Rerun's sink
/// logs a failed write and stops, and its flush then says only
/// "File-writer thread shut down prematurely"; this one keeps the first
/// error with its cause ([`Writes`]), returns it from every later flush,
/// and ends the file (its footer) when dropped, reporting a failure there
/// too.
struct RrdWriter {
    /// To the writer thread; `None` once closed.
    tx: std::sync::Mutex<Option<std::sync::mpsc::SyncSender<Write>>>,
    thread: Option<std::thread::JoinHandle<()>>,
    writes: Writes,
}

/// What the writer thread is asked to do.
enum Write {
    Message(Box<rerun::log::LogMsg>),
    /// Flush, then answer.
    Flush(std::sync::mpsc::Sender<()>),
}

type Encoder = re_log_encoding::Encoder<Box<dyn std::io::Write + Send>>;

impl RrdWriter {
    /// Writes to the file `path` (created or truncated).
    fn file(path: &Path) -> anyhow::Result<(Self, Writes)> {
        let file =
            std::fs::File::create(path).with_context(|| format!("opening {}", path.display()))?;
        Self::new(Box::new(file), path.display().to_string())
    }

    /// Writes to standard output.
    fn stdout() -> anyhow::Result<(Self, Writes)> {
        Self::new(Box::new(std::io::stdout()), "standard output".into())
    }

    fn new(out: Box<dyn std::io::Write + Send>, target: String) -> anyhow::Result<(Self, Writes)> {
        let mut encoder: Encoder = re_log_encoding::Encoder::new_eager(
            re_log_encoding::CrateVersion::LOCAL,
            re_log_encoding::EncodingOptions::PROTOBUF_COMPRESSED,
            out,
        )
        .map_err(|e| anyhow::anyhow!("writing {target}: {}", cause(&e)))?;
        let writes = Writes::default();
        let kept = writes.clone();
        // As many queued messages as rerun's file sink allows.
        let (tx, rx) = std::sync::mpsc::sync_channel::<Write>(1024);
        let thread = std::thread::Builder::new()
            .name("rrd_writer".into())
            .spawn(move || {
                // After a failure nothing more is written; the queue is
                // still drained, and flushes answered.
                let mut ok = true;
                let check = |r: Result<(), re_log_encoding::EncodeError>| {
                    if let Err(e) = r {
                        kept.keep(format!("writing {target}: {}", cause(&e)));
                        false
                    } else {
                        true
                    }
                };
                for cmd in rx {
                    match cmd {
                        Write::Message(msg) if ok => ok = check(encoder.append(&msg).map(drop)),
                        Write::Message(_) => {}
                        Write::Flush(done) => {
                            if ok {
                                ok = check(encoder.flush_blocking());
                            }
                            let _ = done.send(());
                        }
                    }
                }
                if ok {
                    check(encoder.finish().and_then(|()| encoder.flush_blocking()));
                } else {
                    // Dropped unfinished: `into_inner` keeps Drop from
                    // writing a footer after the failure.
                    let _ = encoder.into_inner();
                }
            })
            .context("starting the recording's writer thread")?;
        Ok((
            Self {
                tx: std::sync::Mutex::new(Some(tx)),
                thread: Some(thread),
                writes: writes.clone(),
            },
            writes,
        ))
    }

    fn submit(&self, cmd: Write) -> bool {
        let tx = self.tx.lock().ok().and_then(|tx| tx.clone());
        tx.is_some_and(|tx| tx.send(cmd).is_ok())
    }
}

/// The innermost cause of an encoder error (the I/O error: `No space left
/// on device (os error 28)`).
fn cause(e: &(dyn std::error::Error + 'static)) -> String {
    let mut at = e;
    while let Some(next) = at.source() {
        at = next;
    }
    at.to_string()
}

impl LogSink for RrdWriter {
    fn send(&self, msg: rerun::log::LogMsg) {
        self.submit(Write::Message(Box::new(msg)));
    }

    fn flush_blocking(&self, timeout: Duration) -> Result<(), rerun::sink::SinkFlushError> {
        let (done, answered) = std::sync::mpsc::channel();
        if self.submit(Write::Flush(done)) {
            match answered.recv_timeout(timeout) {
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                    return Err(rerun::sink::SinkFlushError::Timeout)
                }
                Ok(()) | Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {}
            }
        }
        match self.writes.error() {
            Some(e) => Err(rerun::sink::SinkFlushError::failed(e)),
            None => Ok(()),
        }
    }

    fn defers_finalization_to_shutdown(&self) -> bool {
        true
    }
}

impl Drop for RrdWriter {
    /// Ends the file (the writer thread writes the footer and flushes) and
    /// waits for it.
    fn drop(&mut self) {
        if let Ok(mut tx) = self.tx.lock() {
            tx.take();
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// A run's recording kept in memory, with the run blueprint, and the
/// storage to take its bytes from.
pub fn memory_stream() -> anyhow::Result<(RecordingStream, MemorySinkStorage)> {
    Ok(RecordingStreamBuilder::new(APP_ID)
        .with_blueprint(blueprint())
        .memory()?)
}

/// The recording observers of a run: the saved file (or stdout), whose
/// failure is the run's, and the live viewers, whose failure (a viewer
/// closed mid-run) is only a warning. Both carry the same recording id.
pub struct Streams {
    /// The file or stdout stream.
    pub primary: Option<RerunObserver>,
    /// Its writes' outcome, complete once `primary` is dropped.
    pub written: Option<Writes>,
    /// The live viewers' stream (flushes bounded by [`LIVE_FLUSH_TIMEOUT`]).
    pub live: Option<RerunObserver>,
    /// Where the recording goes, for the summary.
    pub names: Vec<String>,
}

/// Opens the streams `sinks` ask for: creates the save file's directory,
/// opens it under its [`partial_path`], starts a viewer for `spawn` (a
/// warning and saving only when that fails).
pub fn open(sinks: &Sinks, scenery: &Arc<Scenery>) -> anyhow::Result<Streams> {
    let id = format!(
        "rhplan-{:x}",
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0)
    );
    let builder = || {
        RecordingStreamBuilder::new(APP_ID)
            .recording_id(id.clone())
            .with_blueprint(blueprint_for(scenery.geo.is_some()))
    };
    // A saved file or stdout: the batcher never flushes on its own clock
    // (only past 2 MiB of an entity's rows); the observer flushes at step
    // boundaries instead, every FILE_FLUSH_EVERY at most, so the chunks end
    // with whole steps and a killed run's file holds every step up to the
    // last flush. (Per-step flushes made the riverine recording 23.8 MB
    // against 9.3 MB; the batcher's own 200 ms tick cut steps in two.)
    let saved = || {
        builder().batcher_config(rerun::log::ChunkBatcherConfig {
            flush_tick: Duration::MAX,
            ..rerun::log::ChunkBatcherConfig::DEFAULT
        })
    };
    if sinks.stdout {
        let (sink, written) = RrdWriter::stdout()?;
        let primary = RerunObserver::new(
            saved().set_sinks(vec![Box::new(sink) as Box<dyn LogSink>])?,
            Arc::clone(scenery),
        )
        .with_step_flushes(FILE_FLUSH_EVERY);
        scenery.release_imagery();
        return Ok(Streams {
            primary: Some(primary),
            written: Some(written),
            live: None,
            names: vec!["stdout".into()],
        });
    }
    let mut names = Vec::new();
    let mut primary = None;
    let mut written = None;
    if let Some(path) = &sinks.save {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        let tmp = partial_path(path);
        create_exclusive(&tmp)?;
        let (sink, w) = RrdWriter::file(&tmp)?;
        written = Some(w);
        primary = Some(
            RerunObserver::new(
                saved().set_sinks(vec![Box::new(sink) as Box<dyn LogSink>])?,
                Arc::clone(scenery),
            )
            .with_step_flushes(FILE_FLUSH_EVERY),
        );
        names.push(path.display().to_string());
    }
    let mut urls = Vec::new();
    if let Some(url) = &sinks.connect {
        urls.push(url.clone());
    }
    if sinks.spawn {
        match rerun::spawn(&rerun::SpawnOptions::default()) {
            Ok(info) => urls.push(format!("rerun+http://127.0.0.1:{}/proxy", info.port)),
            Err(e) => eprintln!("rhplan: warning: could not start the viewer ({e}); saving only"),
        }
    }
    let mut out: Vec<Box<dyn LogSink>> = Vec::new();
    for url in urls {
        out.push(Box::new(Unblocked::new(
            GrpcSink::new(proxy_uri(&url)?),
            sinks.hurry,
        )));
        names.push(url);
    }
    let live = if out.is_empty() {
        None
    } else {
        Some(
            RerunObserver::new(builder().set_sinks(out)?, Arc::clone(scenery))
                .with_flush_timeout(LIVE_FLUSH_TIMEOUT),
        )
    };
    // The observers hold the imagery until they have logged it.
    scenery.release_imagery();
    Ok(Streams {
        primary,
        written,
        live,
        names,
    })
}

/// A live viewer's sink that never holds the run up: messages go through an
/// unbounded queue to a thread of its own that hands them to `inner`. (The
/// gRPC client buffers 100 messages, then blocks its caller until the viewer
/// is connected, forever when there is none; a recording's value layers
/// are more messages than that.) A flush waits for the queue, within its
/// timeout, then flushes `inner`.
struct Unblocked {
    tx: std::sync::Mutex<std::sync::mpsc::Sender<rerun::log::LogMsg>>,
    /// Messages queued and not yet handed over.
    pending: Arc<std::sync::atomic::AtomicUsize>,
    inner: Arc<dyn LogSink>,
    hurry: Option<&'static std::sync::atomic::AtomicBool>,
}

impl Unblocked {
    fn new(inner: impl LogSink, hurry: Option<&'static std::sync::atomic::AtomicBool>) -> Self {
        let inner: Arc<dyn LogSink> = Arc::new(inner);
        let pending = Arc::new(std::sync::atomic::AtomicUsize::new(0));
        let (tx, rx) = std::sync::mpsc::channel::<rerun::log::LogMsg>();
        let (sink, left) = (Arc::clone(&inner), Arc::clone(&pending));
        // Detached: when the viewer never comes, it stays blocked in `send`
        // until the process ends.
        std::thread::spawn(move || {
            for msg in rx {
                sink.send(msg);
                left.fetch_sub(1, std::sync::atomic::Ordering::SeqCst);
            }
        });
        Self {
            tx: std::sync::Mutex::new(tx),
            pending,
            inner,
            hurry,
        }
    }
}

impl LogSink for Unblocked {
    fn send(&self, msg: rerun::log::LogMsg) {
        self.pending
            .fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        let sent = self.tx.lock().map(|tx| tx.send(msg).is_ok());
        if !matches!(sent, Ok(true)) {
            self.pending
                .fetch_sub(1, std::sync::atomic::Ordering::SeqCst);
        }
    }

    fn flush_blocking(&self, timeout: Duration) -> Result<(), rerun::sink::SinkFlushError> {
        // Never longer than LIVE_FLUSH_TIMEOUT (LIVE_FLUSH_HURRIED once the
        // run was asked to stop): the recording stream's own shutdown asks
        // for `Duration::MAX`, which a viewer that never answers would turn
        // into a hang.
        let hurried = self
            .hurry
            .is_some_and(|h| h.load(std::sync::atomic::Ordering::SeqCst));
        let timeout = timeout.min(if hurried {
            LIVE_FLUSH_HURRIED
        } else {
            LIVE_FLUSH_TIMEOUT
        });
        let deadline = std::time::Instant::now() + timeout;
        loop {
            let n = self.pending.load(std::sync::atomic::Ordering::SeqCst);
            if n == 0 {
                break;
            }
            if std::time::Instant::now() >= deadline {
                return Err(rerun::sink::SinkFlushError::failed(format!(
                    "{n} messages still unsent after {timeout:?}: is the viewer there?"
                )));
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        let left = deadline.saturating_duration_since(std::time::Instant::now());
        self.inner.flush_blocking(left)
    }

    fn default_batcher_config(&self) -> rerun::log::ChunkBatcherConfig {
        self.inner.default_batcher_config()
    }
}
