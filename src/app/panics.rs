//! What a panic says, kept for the recording: a run that panics ends its
//! recording with the message and location as an ERROR line and the
//! summary's `result = "crashed"`, then exits 101 (see
//! [`super::runs`]). The hook also prints the panic as Rust does.

use std::sync::Mutex;

static LAST: Mutex<Option<String>> = Mutex::new(None);

/// The environment variable that makes `rhplan run` panic after step K
/// (tests of the crash path only).
pub const FAULT_ENV: &str = "RHPLAN_FAULT_PANIC_AT_STEP";

/// Installs the hook that keeps the latest panic's message and location.
pub fn install() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let payload = info.payload();
        let msg = payload
            .downcast_ref::<&str>()
            .map(|s| (*s).to_owned())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "(no message)".to_owned());
        let at = info.location().map_or(String::new(), |l| {
            format!(" at {}:{}:{}", l.file(), l.line(), l.column())
        });
        if let Ok(mut last) = LAST.lock() {
            *last = Some(format!("{msg}{at}"));
        }
        default(info);
    }));
}

/// The latest panic's message and location.
pub fn last() -> String {
    LAST.lock()
        .ok()
        .and_then(|l| l.clone())
        .unwrap_or_else(|| "a panic (no message kept)".to_owned())
}

/// The step after which [`FAULT_ENV`] asks a run to panic.
pub fn fault_step() -> Option<u64> {
    std::env::var(FAULT_ENV).ok()?.parse().ok()
}
