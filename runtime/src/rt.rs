//! Real-time process setup: locked memory, SCHED_FIFO, CPU affinity, a prefaulted stack.
//!
//! Each step fails with a message that says which limit or capability is missing (LimitRTPRIO,
//! LimitMEMLOCK, CAP_SYS_NICE) and how to grant it. With `required = false` in `[rt.<service>]`
//! the failures are returned as warnings instead, so a laptop or CI runs on without privileges.
//!
//! ```no_run
//! let settings = rt_config::Config::embedded().rt.servo;
//! let report = flowrt_runtime::rt::apply(&settings).expect("real-time setup");
//! for warning in &report.warnings {
//!     eprintln!("warning: {warning}");
//! }
//! ```

use rt_config::RtService;

/// A real-time setting that could not be applied.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RtError {
    /// mlockall failed.
    #[error(
        "cannot lock memory (mlockall: {errno}): raise the memlock limit (systemd LimitMEMLOCK=infinity, or `ulimit -l unlimited`), or set mlock = false"
    )]
    Mlock {
        /// The OS error.
        errno: String,
    },
    /// sched_setscheduler failed.
    #[error(
        "cannot switch to SCHED_FIFO priority {priority} ({errno}): grant CAP_SYS_NICE or raise the rtprio limit (systemd LimitRTPRIO={priority}, or /etc/security/limits.conf rtprio), or set priority = 0"
    )]
    Fifo {
        /// The requested priority.
        priority: u32,
        /// The OS error.
        errno: String,
    },
    /// sched_setaffinity failed.
    #[error(
        "cannot pin to CPUs {cpus:?} ({errno}): check that they exist and are in this process's cpuset (systemd CPUAffinity=, isolcpus=)"
    )]
    Affinity {
        /// The requested CPUs.
        cpus: Vec<u64>,
        /// The OS error.
        errno: String,
    },
}

/// What [`apply`] did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RtReport {
    /// Memory is locked.
    pub mlocked: bool,
    /// The SCHED_FIFO priority in effect (0: the normal scheduler).
    pub fifo_priority: u32,
    /// The CPUs the process is pinned to (empty: not pinned).
    pub cpus: Vec<u64>,
    /// Settings that failed while not required.
    pub warnings: Vec<RtError>,
}

fn errno() -> String {
    std::io::Error::last_os_error().to_string()
}

/// Locks current and future pages in RAM, so the loop never waits on a page fault.
pub fn lock_memory() -> Result<(), RtError> {
    // SAFETY: mlockall has no memory-safety preconditions.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
        Ok(())
    } else {
        Err(RtError::Mlock { errno: errno() })
    }
}

/// Switches the calling thread to SCHED_FIFO at `priority` (1..=99).
pub fn set_fifo(priority: u32) -> Result<(), RtError> {
    let param = libc::sched_param {
        sched_priority: priority as libc::c_int,
    };
    // SAFETY: param is a valid sched_param; pid 0 is the calling thread.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0 {
        Ok(())
    } else {
        Err(RtError::Fifo {
            priority,
            errno: errno(),
        })
    }
}

/// Pins the calling thread to `cpus`.
pub fn set_affinity(cpus: &[u64]) -> Result<(), RtError> {
    let fail = |errno| RtError::Affinity {
        cpus: cpus.to_vec(),
        errno,
    };
    // SAFETY: an all-zero cpu_set_t is a valid empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    for &cpu in cpus {
        if cpu as usize >= libc::CPU_SETSIZE as usize {
            return Err(fail(format!("CPU {cpu} is beyond CPU_SETSIZE")));
        }
        // SAFETY: cpu is below CPU_SETSIZE, checked above.
        unsafe { libc::CPU_SET(cpu as usize, &mut set) };
    }
    // SAFETY: set is a valid cpu_set_t of the size passed.
    if unsafe { libc::sched_setaffinity(0, size_of::<libc::cpu_set_t>(), &set) } == 0 {
        Ok(())
    } else {
        Err(fail(errno()))
    }
}

/// Touches `bytes` of stack so its pages are mapped (and, with mlockall, locked) before the loop
/// starts, instead of faulting in on the first deep call.
#[inline(never)]
pub fn prefault_stack(bytes: usize) {
    const CHUNK: usize = 4096;
    fn touch(remaining: usize) {
        let mut page = [0u8; CHUNK];
        // black_box: keep the page from being optimised away.
        std::hint::black_box(&mut page);
        if remaining > CHUNK {
            touch(remaining - CHUNK);
        }
    }
    touch(bytes);
}

/// Applies `[rt.<service>]` to the calling thread (and, for mlock, the whole process).
///
/// Call it on the thread that will run the loop, before spawning its helpers' threads if they
/// should not inherit the real-time priority. Failures are errors when `settings.required`, and
/// warnings in the report otherwise.
pub fn apply(settings: &RtService) -> Result<RtReport, RtError> {
    let mut report = RtReport::default();
    let outcome = |result: Result<(), RtError>, report: &mut RtReport| match result {
        Ok(()) => Ok(true),
        Err(e) if settings.required => Err(e),
        Err(e) => {
            report.warnings.push(e);
            Ok(false)
        }
    };
    if settings.mlock {
        report.mlocked = outcome(lock_memory(), &mut report)?;
        if report.mlocked {
            prefault_stack(256 * 1024);
        }
    }
    if !settings.cpus.is_empty() && outcome(set_affinity(&settings.cpus), &mut report)? {
        report.cpus = settings.cpus.clone();
    }
    if settings.priority > 0 && outcome(set_fifo(settings.priority), &mut report)? {
        report.fifo_priority = settings.priority;
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings(priority: u32, required: bool) -> RtService {
        RtService {
            priority,
            cpus: vec![],
            mlock: false,
            required,
        }
    }

    #[test]
    fn impossible_affinity_is_an_error_naming_the_cpus() {
        let err = set_affinity(&[100_000]).unwrap_err();
        assert!(err.to_string().contains("100000"), "{err}");
    }

    #[test]
    fn pinning_to_cpu_0_works_and_is_reported() {
        let s = RtService {
            cpus: vec![0],
            ..settings(0, true)
        };
        let report = std::thread::spawn(move || apply(&s))
            .join()
            .unwrap()
            .unwrap();
        assert_eq!(report.cpus, vec![0]);
    }

    #[test]
    fn unprivileged_fifo_is_a_warning_when_not_required_and_an_error_when_required() {
        // Probe once: as root (or with CAP_SYS_NICE) FIFO succeeds and there is nothing to test.
        let granted = std::thread::spawn(|| set_fifo(1).is_ok()).join().unwrap();
        if granted {
            eprintln!("SCHED_FIFO is permitted here; the refusal path is not exercised");
            return;
        }
        let report = std::thread::spawn(|| apply(&settings(50, false)))
            .join()
            .unwrap()
            .unwrap();
        assert_eq!(report.fifo_priority, 0);
        assert!(matches!(
            report.warnings[0],
            RtError::Fifo { priority: 50, .. }
        ));
        let err = std::thread::spawn(|| apply(&settings(50, true)))
            .join()
            .unwrap()
            .unwrap_err();
        assert!(err.to_string().contains("LimitRTPRIO"), "{err}");
    }

    #[test]
    fn the_error_messages_name_the_missing_limit() {
        assert!(
            RtError::Mlock { errno: "x".into() }
                .to_string()
                .contains("LimitMEMLOCK")
        );
        let fifo = RtError::Fifo {
            priority: 80,
            errno: "x".into(),
        }
        .to_string();
        assert!(fifo.contains("CAP_SYS_NICE") && fifo.contains("LimitRTPRIO=80"));
    }

    #[test]
    fn stack_prefault_returns() {
        prefault_stack(64 * 1024);
    }
}
