//! One clock for every process on the host, and the periodic timer real-time loops sleep on.
//!
//! All flowrt times are `CLOCK_MONOTONIC` nanoseconds: immune to NTP steps, shared by every process
//! on the machine, so a frame's capture time means the same thing in the camera, the policy and the
//! servo.
//!
//! ```
//! use flowrt_runtime::time::{PeriodicTimer, now_ns};
//! let mut timer = PeriodicTimer::new(1_000_000); // 1 kHz
//! let tick = timer.wait();
//! assert!(tick.woke_ns >= tick.deadline_ns);
//! assert!(now_ns() >= tick.woke_ns);
//! ```

/// Nanoseconds per second.
pub const NS_PER_S: u64 = 1_000_000_000;

/// `CLOCK_MONOTONIC` now, in nanoseconds.
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: ts is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * NS_PER_S + ts.tv_nsec as u64
}

/// Sleeps until the absolute `CLOCK_MONOTONIC` time `deadline_ns` (returns at once if it passed).
///
/// Absolute sleeps do not accumulate drift the way `sleep(period)` does: a late wake-up shortens
/// the next sleep instead of shifting every later one.
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / NS_PER_S) as libc::time_t,
        tv_nsec: (deadline_ns % NS_PER_S) as libc::c_long,
    };
    // SAFETY: ts is a valid timespec; the remainder pointer may be null with TIMER_ABSTIME.
    while unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        )
    } == libc::EINTR
    {}
}

/// One wake-up of a [`PeriodicTimer`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tick {
    /// The deadline this wake-up was for.
    pub deadline_ns: u64,
    /// When the thread actually ran again.
    pub woke_ns: u64,
    /// Whole periods skipped because the previous cycle overran them (0 normally).
    pub missed: u64,
}

impl Tick {
    /// Wake-up latency: how late after its deadline the thread ran.
    pub const fn latency_ns(&self) -> u64 {
        self.woke_ns - self.deadline_ns
    }
}

/// A fixed-rate timer on absolute deadlines that skips missed periods instead of bursting.
///
/// When a cycle overruns by more than a period, the missed deadlines are counted and dropped: the
/// loop resumes on the next deadline still ahead, so a servo never sends a burst of stale commands
/// to catch up. Allocation-free, lock-free.
#[derive(Debug, Clone)]
pub struct PeriodicTimer {
    period_ns: u64,
    next_ns: u64,
    missed_total: u64,
}

impl PeriodicTimer {
    /// A timer whose first deadline is one period from now.
    pub fn new(period_ns: u64) -> Self {
        Self::starting_at(now_ns() + period_ns, period_ns)
    }

    /// A timer whose first deadline is `first_deadline_ns`.
    pub fn starting_at(first_deadline_ns: u64, period_ns: u64) -> Self {
        assert!(period_ns > 0, "a periodic timer needs a period above zero");
        Self {
            period_ns,
            next_ns: first_deadline_ns,
            missed_total: 0,
        }
    }

    /// The period, ns.
    pub const fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// The next deadline, ns.
    pub const fn next_deadline_ns(&self) -> u64 {
        self.next_ns
    }

    /// Periods missed since the timer started.
    pub const fn missed_total(&self) -> u64 {
        self.missed_total
    }

    /// Sleeps until the next deadline and schedules the one after it.
    pub fn wait(&mut self) -> Tick {
        sleep_until_ns(self.next_ns);
        self.advance(now_ns())
    }

    /// Books a wake-up at `woke_ns` against the pending deadline (the clock-free half of
    /// [`Self::wait`], for tests and for loops clocked by something else).
    pub fn advance(&mut self, woke_ns: u64) -> Tick {
        let deadline_ns = self.next_ns;
        let late_periods = woke_ns.saturating_sub(deadline_ns) / self.period_ns;
        self.missed_total += late_periods;
        self.next_ns = deadline_ns + (late_periods + 1) * self.period_ns;
        Tick {
            deadline_ns: deadline_ns + late_periods * self.period_ns,
            woke_ns: woke_ns.max(deadline_ns),
            missed: late_periods,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn on_time_wakeups_miss_nothing() {
        let mut t = PeriodicTimer::starting_at(1_000, 100);
        for k in 0..10 {
            let tick = t.advance(1_000 + k * 100 + 7);
            assert_eq!(tick.missed, 0);
            assert_eq!(tick.deadline_ns, 1_000 + k * 100);
            assert_eq!(tick.latency_ns(), 7);
        }
        assert_eq!(t.next_deadline_ns(), 2_000);
    }

    #[test]
    fn an_overrun_skips_missed_periods_instead_of_bursting() {
        let mut t = PeriodicTimer::starting_at(1_000, 100);
        // Woke 3.5 periods late: 3 deadlines are gone, the next one is still ahead.
        let tick = t.advance(1_350);
        assert_eq!(tick.missed, 3);
        assert_eq!(tick.deadline_ns, 1_300);
        assert_eq!(t.next_deadline_ns(), 1_400);
        assert_eq!(t.missed_total(), 3);
        let tick = t.advance(1_401);
        assert_eq!(tick.missed, 0);
    }

    #[test]
    fn real_waits_never_return_before_their_deadline() {
        let mut t = PeriodicTimer::new(200_000);
        for _ in 0..20 {
            let tick = t.wait();
            assert!(tick.woke_ns >= tick.deadline_ns);
            assert!(t.next_deadline_ns() > tick.deadline_ns);
        }
    }
}
