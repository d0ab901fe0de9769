//! The logging thread's view of the servo: HdrHistograms of wake-up latency and tick compute time
//! and event counters, built from the ring's records, summarised every second and at exit.

use std::fmt;

use flowrt_runtime::msg::{EventKind, ServoEvent};
use hdrhistogram::Histogram;
use serde::Serialize;

use super::record::{Record, TickTiming};

/// Percentiles of one distribution `[ns]`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Percentiles {
    /// Median.
    pub p50: u64,
    /// 99th percentile.
    pub p99: u64,
    /// 99.9th percentile.
    pub p999: u64,
    /// Largest sample.
    pub max: u64,
}

impl Percentiles {
    fn of(h: &Histogram<u64>) -> Self {
        Self {
            p50: h.value_at_quantile(0.5),
            p99: h.value_at_quantile(0.99),
            p999: h.value_at_quantile(0.999),
            max: h.max(),
        }
    }
}

/// Everything counted since start; written as JSON by `flowrt-servo --summary-json`.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Summary {
    /// Ticks run.
    pub ticks: u64,
    /// Periods the timer skipped because a tick ran late.
    pub missed_periods: u64,
    /// Deadline to wake-up.
    pub wake_latency_ns: Percentiles,
    /// Wake-up to the end of the tick's work.
    pub compute_ns: Percentiles,
    /// Chunks accepted.
    pub chunks: u64,
    /// Chunks rejected.
    pub rejected: u64,
    /// `late` events.
    pub late: u64,
    /// `starved` events.
    pub starved: u64,
    /// `resumed` events.
    pub resumed: u64,
    /// Inference requests sent.
    pub requests: u64,
    /// Faults raised.
    pub faults: u64,
    /// Records the servo thread could not hand over (ring full).
    pub dropped_records: u64,
    /// Heap allocations on the servo thread after start-up, link-down ticks left out.
    pub servo_thread_allocations: u64,
    /// Heap allocations on the servo thread during start-up (0 only if nothing counts them).
    pub servo_thread_startup_allocations: u64,
    /// The scheduling policy of the servo thread: `fifo` or `other`.
    pub sched: String,
}

impl fmt::Display for Summary {
    /// The one-line health status.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "ticks={} chunks={} late={} starved={} rejected={} faults={} missed={} allocs={} wake_p99_us={} compute_p99_us={}",
            self.ticks,
            self.chunks,
            self.late,
            self.starved,
            self.rejected,
            self.faults,
            self.missed_periods,
            self.servo_thread_allocations,
            self.wake_latency_ns.p99 / 1000,
            self.compute_ns.p99 / 1000,
        )
    }
}

/// Histograms and counters, fed one record at a time.
pub struct Stats {
    wake: Histogram<u64>,
    compute: Histogram<u64>,
    summary: Summary,
}

fn histogram() -> Histogram<u64> {
    // 1 ns .. 100 s at 3 significant digits.
    Histogram::new_with_bounds(1, 100_000_000_000, 3).expect("constant histogram bounds are valid")
}

impl Stats {
    /// Empty, for a servo thread running under `sched`.
    pub fn new(sched: &str) -> Self {
        Self {
            wake: histogram(),
            compute: histogram(),
            summary: Summary {
                sched: sched.to_owned(),
                ..Summary::default()
            },
        }
    }

    /// Names the scheduling policy the servo thread got.
    pub fn set_sched(&mut self, sched: &str) {
        sched.clone_into(&mut self.summary.sched);
    }

    /// Counts one record.
    pub fn record(&mut self, record: &Record) {
        match record {
            Record::Tick(t) => self.tick(t),
            Record::Event(e) => self.event(e),
            Record::Ready { allocations, .. } => {
                self.summary.servo_thread_startup_allocations = *allocations;
            }
            Record::ProgramNeeded | Record::Reconnected { .. } => {}
        }
    }

    /// Counts a record the ring had no room for.
    pub fn dropped(&mut self, n: u64) {
        self.summary.dropped_records += n;
    }

    fn tick(&mut self, t: &TickTiming) {
        let s = &mut self.summary;
        s.ticks += 1;
        s.missed_periods += t.missed;
        s.servo_thread_allocations += t.allocations;
        // saturating_record: a value beyond the bounds is clamped, never an error.
        self.wake
            .saturating_record(t.woke_ns.saturating_sub(t.deadline_ns).max(1));
        self.compute
            .saturating_record(t.done_ns.saturating_sub(t.woke_ns).max(1));
    }

    fn event(&mut self, e: &ServoEvent) {
        let s = &mut self.summary;
        let counter = match EventKind::try_from(e.kind) {
            Ok(EventKind::Accepted) => &mut s.chunks,
            Ok(EventKind::Rejected) => &mut s.rejected,
            Ok(EventKind::Late) => &mut s.late,
            Ok(EventKind::Starved) => &mut s.starved,
            Ok(EventKind::Resumed) => &mut s.resumed,
            Ok(EventKind::Requested) => &mut s.requests,
            Ok(EventKind::Fault) => &mut s.faults,
            _ => return,
        };
        *counter += 1;
    }

    /// The summary so far.
    pub fn summary(&self) -> Summary {
        Summary {
            wake_latency_ns: Percentiles::of(&self.wake),
            compute_ns: Percentiles::of(&self.compute),
            ..self.summary.clone()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use flowrt_runtime::msg::Reason;

    #[test]
    fn ticks_fill_the_histograms_and_events_the_counters() {
        let mut stats = Stats::new("other");
        for k in 0..1000u64 {
            stats.record(&Record::Tick(TickTiming {
                deadline_ns: k * 2_000_000,
                woke_ns: k * 2_000_000 + 50_000,
                done_ns: k * 2_000_000 + 50_000 + (k + 1) * 10,
                missed: u64::from(k == 500),
                allocations: u64::from(k == 7),
            }));
        }
        let late = ServoEvent::new(EventKind::Late, Reason::None, 1, 0, 0.0);
        stats.record(&Record::Event(late));
        let s = stats.summary();
        assert_eq!(
            (s.ticks, s.missed_periods, s.late, s.starved),
            (1000, 1, 1, 0)
        );
        assert_eq!(s.servo_thread_allocations, 1);
        assert!(s.wake_latency_ns.p50.abs_diff(50_000) < 100, "{s:?}");
        assert!(s.compute_ns.max.abs_diff(10_000) < 20, "{s:?}");
        assert!(s.to_string().contains("wake_p99_us=50"), "{s}");
    }
}
