//! The stop signal: SIGTERM and SIGINT set one flag that the service's loops poll.
//!
//! The handler only stores an atomic (async-signal-safe), so a real-time loop can poll the flag
//! without a lock, and a blocking wait that the signal interrupts sees it on waking.

use std::sync::atomic::{AtomicBool, Ordering};

static REQUESTED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    REQUESTED.store(true, Ordering::SeqCst);
}

/// Installing a signal handler failed.
#[derive(Debug, thiserror::Error)]
#[error("cannot install the handler of signal {signal}")]
pub struct StopError {
    signal: libc::c_int,
    #[source]
    source: std::io::Error,
}

/// The process's stop flag; copies share it.
#[derive(Debug, Clone, Copy)]
pub struct Stop(());

impl Stop {
    /// Routes SIGTERM and SIGINT to the flag.
    pub fn install() -> Result<Self, StopError> {
        for signal in [libc::SIGTERM, libc::SIGINT] {
            // SAFETY: a zeroed sigaction is a valid empty one; the handler only stores an atomic.
            let rc = unsafe {
                let mut action: libc::sigaction = std::mem::zeroed();
                action.sa_sigaction = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
                libc::sigemptyset(&mut action.sa_mask);
                libc::sigaction(signal, &action, std::ptr::null_mut())
            };
            if rc != 0 {
                return Err(StopError {
                    signal,
                    source: std::io::Error::last_os_error(),
                });
            }
        }
        Ok(Self(()))
    }

    /// Whether a stop was asked for.
    pub fn requested(self) -> bool {
        REQUESTED.load(Ordering::SeqCst)
    }

    /// A bus wait's result, where an interruption by SIGTERM or SIGINT is the wake-up it is (the
    /// loop then sees [`Stop::requested`]) rather than an error.
    pub fn unless_stopping(
        self,
        waited: Result<bool, crate::bus::BusError>,
    ) -> Result<(), crate::bus::BusError> {
        match waited {
            Err(_) if self.requested() => Ok(()),
            other => other.map(drop),
        }
    }

    /// The flag itself, for loops that take an `&AtomicBool`.
    pub fn flag(self) -> &'static AtomicBool {
        &REQUESTED
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sigterm_sets_the_flag() {
        let stop = Stop::install().unwrap();
        // SAFETY: raise(2) delivers the signal to this thread; the handler only stores.
        unsafe { libc::raise(libc::SIGTERM) };
        assert!(stop.requested());
        REQUESTED.store(false, Ordering::SeqCst);
    }
}
