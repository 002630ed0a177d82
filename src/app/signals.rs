//! SIGINT, SIGTERM and SIGHUP, the same for every subcommand.
//!
//! - While a command has nothing on disk that a signal could leave half
//!   written (reading the scenario, decoding the pictures, the initial level
//!   set, printing), the first signal ends the process at once, with exit
//!   code 128 + the signal: there is nothing to finish, and a long
//!   computation must not hold the process up.
//! - While a command writes (a [`Writing`] guard is alive: a recording is
//!   open, a batch is appending rows), the first signal only asks it to stop
//!   at the next step boundary ([`stop`]); the command then completes what it
//!   wrote and exits with [`exit_code`]. A second signal ends the process at
//!   once.
//!
//! SIGHUP (the terminal closed) is handled as SIGTERM is, with its own
//! code, 129.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};

struct State {
    /// Set by the first signal: stop at the next step boundary.
    stop: Arc<AtomicBool>,
    /// The first signal's number (0: none).
    which: Arc<AtomicUsize>,
    /// True while nothing is being written: a signal ends the process.
    at_once: Arc<AtomicBool>,
    /// How many [`Writing`] guards are alive.
    writers: AtomicUsize,
}

static STATE: OnceLock<State> = OnceLock::new();

fn state() -> &'static State {
    STATE.get_or_init(|| State {
        stop: Arc::new(AtomicBool::new(false)),
        which: Arc::new(AtomicUsize::new(0)),
        at_once: Arc::new(AtomicBool::new(true)),
        writers: AtomicUsize::new(0),
    })
}

/// Installs the handlers (once, at the start of `main`).
pub fn install() -> std::io::Result<()> {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    use signal_hook::flag;
    let s = state();
    for sig in [SIGINT, SIGTERM, SIGHUP] {
        // In order: nothing being written ends the process; so does a
        // second signal (the stop flag already set); the first one records
        // itself and sets the flag.
        flag::register_conditional_shutdown(sig, 128 + sig, Arc::clone(&s.at_once))?;
        flag::register_conditional_shutdown(sig, 128 + sig, Arc::clone(&s.stop))?;
        flag::register_usize(sig, Arc::clone(&s.which), sig as usize)?;
        flag::register(sig, Arc::clone(&s.stop))?;
    }
    Ok(())
}

/// The flag a run checks between steps.
pub fn stop() -> &'static AtomicBool {
    &state().stop
}

/// True once a signal asked the command to stop.
pub fn stopped() -> bool {
    state().stop.load(Ordering::SeqCst)
}

/// The exit code of a command stopped by a signal: 128 + the signal, or
/// 130 when there was none (a run stopped by `--max-steps`).
pub fn exit_code() -> u8 {
    match state().which.load(Ordering::SeqCst) {
        0 => 130,
        sig => (128 + sig).min(255) as u8,
    }
}

/// The signal's name, for messages.
pub fn name() -> &'static str {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    match state().which.load(Ordering::SeqCst) as i32 {
        SIGINT => "SIGINT",
        SIGTERM => "SIGTERM",
        SIGHUP => "SIGHUP",
        _ => "a signal",
    }
}

/// While alive, a signal asks the command to stop at its next step
/// boundary instead of ending the process: the command is writing files it
/// must complete.
pub struct Writing(());

/// Starts a [`Writing`] section (they nest).
pub fn writing() -> Writing {
    let s = state();
    s.writers.fetch_add(1, Ordering::SeqCst);
    s.at_once.store(false, Ordering::SeqCst);
    Writing(())
}

impl Drop for Writing {
    fn drop(&mut self) {
        let s = state();
        if s.writers.fetch_sub(1, Ordering::SeqCst) == 1 {
            s.at_once.store(true, Ordering::SeqCst);
        }
    }
}
