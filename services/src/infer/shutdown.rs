//! SIGTERM and SIGINT ask the service loop to stop, so it can print its final latency summary.

use std::sync::atomic::{AtomicBool, Ordering};

static REQUESTED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    // Only an atomic store: async-signal-safe.
    REQUESTED.store(true, Ordering::SeqCst);
}

/// Installing a handler failed.
#[derive(Debug, thiserror::Error)]
#[error("cannot install the handler of signal {signal}: {source}")]
pub struct SignalError {
    signal: libc::c_int,
    source: std::io::Error,
}

/// Routes SIGTERM and SIGINT to [`requested`].
pub fn install() -> Result<(), SignalError> {
    for signal in [libc::SIGTERM, libc::SIGINT] {
        // SAFETY: a zeroed sigaction is a valid empty one; the handler only stores an atomic.
        let rc = unsafe {
            let mut action: libc::sigaction = std::mem::zeroed();
            action.sa_sigaction = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
            libc::sigemptyset(&mut action.sa_mask);
            libc::sigaction(signal, &action, std::ptr::null_mut())
        };
        if rc != 0 {
            return Err(SignalError {
                signal,
                source: std::io::Error::last_os_error(),
            });
        }
    }
    Ok(())
}

/// Whether SIGTERM or SIGINT arrived.
pub fn requested() -> bool {
    REQUESTED.load(Ordering::SeqCst)
}

/// A bus wait's result, where an interruption by SIGTERM or SIGINT is the wake-up it is (the
/// loop then sees [`requested`]) rather than an error.
pub fn unless_stopping(
    waited: Result<bool, flowrt_runtime::bus::BusError>,
) -> Result<(), flowrt_runtime::bus::BusError> {
    match waited {
        Err(_) if requested() => Ok(()),
        other => other.map(drop),
    }
}
