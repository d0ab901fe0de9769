//! The events of a run that matter to the person watching `flowrt up`, found by comparing each
//! service's newest STATUS line with the one before: a servo fault, a rejected chunk, a burst of
//! missed periods (at most one line in ten seconds), the synthetic task done. Restarts are
//! reported where they happen.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use super::status::{ServiceStatus, field};

/// Missed servo periods since the last report that make a burst worth a line (100 ms at 500 Hz).
pub const MISSED_BURST: u64 = 50;
/// Least time between two lines about missed periods: a machine that keeps missing gets a line
/// every so often, not one a second (the status line carries the running count).
pub const MISSED_EVERY: Duration = Duration::from_secs(10);

/// The servo's counters that each get a line when they grow: (STATUS key, what it says).
const COUNTERS: [(&str, &str); 3] = [
    ("faults", "servo fault"),
    ("rejected", "chunk rejected"),
    (
        "starved",
        "servo starved (no chunk: the arm decelerates to a stop)",
    ),
];

/// What was seen at the last look.
#[derive(Debug, Default)]
pub struct Events {
    counters: BTreeMap<&'static str, u64>,
    /// The missed-period count last reported, and when.
    missed_reported: (u64, Option<Instant>),
    task_done: bool,
}

impl Events {
    /// The lines to print for what changed since the last call, at `now`.
    pub fn update(&mut self, services: &[ServiceStatus<'_>], now: Instant) -> Vec<String> {
        let status = |name: &str| {
            services
                .iter()
                .find(|s| s.name == name)
                .and_then(|s| s.status)
        };
        let mut lines = Vec::new();
        let servo = status("servo");
        let count = |key| field(servo, key).and_then(|v| v.parse::<u64>().ok());
        for (key, what) in COUNTERS {
            let Some(total) = count(key) else { continue };
            // A restarted servo counts from zero again.
            let before = self.counters.insert(key, total).unwrap_or(0).min(total);
            if total > before {
                lines.push(format!("{what}: {} more ({total} in all)", total - before));
            }
        }
        if let Some(total) = count("missed") {
            let (reported, at) = self.missed_reported;
            let reported = reported.min(total);
            let due = at.is_none_or(|t| now.duration_since(t) >= MISSED_EVERY);
            if total - reported >= MISSED_BURST && due {
                lines.push(format!(
                    "missed servo periods: {} more ({total} in all)",
                    total - reported
                ));
                self.missed_reported = (total, Some(now));
            } else {
                self.missed_reported.0 = reported;
            }
        }
        let done = field(status("camera"), "success") == Some("1");
        if done && !self.task_done {
            lines.push("task done: the box is at its goal".to_owned());
        }
        self.task_done = done;
        lines
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn servo(status: &str) -> ServiceStatus<'_> {
        ServiceStatus {
            name: "servo",
            state: "up",
            restarts: 0,
            status: Some(status),
        }
    }

    fn camera(status: &str) -> ServiceStatus<'_> {
        ServiceStatus {
            name: "camera",
            state: "up",
            restarts: 0,
            status: Some(status),
        }
    }

    #[test]
    fn a_counter_that_grows_is_an_event_and_a_steady_one_is_not() {
        let mut events = Events::default();
        let now = Instant::now();
        let first = events.update(&[servo("chunks=3 rejected=0 faults=0 missed=2")], now);
        assert!(first.is_empty());
        let lines = events.update(&[servo("chunks=9 rejected=2 faults=0 missed=5")], now);
        assert_eq!(lines, ["chunk rejected: 2 more (2 in all)"]);
        let steady = events.update(&[servo("chunks=12 rejected=2 faults=0 missed=9")], now);
        assert!(steady.is_empty());
    }

    #[test]
    fn missed_periods_are_said_in_bursts_at_most_every_ten_seconds() {
        let mut events = Events::default();
        let t0 = Instant::now();
        let at = |s: u64| t0 + Duration::from_secs(s);
        assert!(events.update(&[servo("missed=49")], at(0)).is_empty());
        let lines = events.update(&[servo("missed=60")], at(1));
        assert_eq!(lines, ["missed servo periods: 60 more (60 in all)"]);
        // Another burst within ten seconds waits; then it is said with all it gathered.
        assert!(events.update(&[servo("missed=200")], at(5)).is_empty());
        let lines = events.update(&[servo("missed=230")], at(11));
        assert_eq!(lines, ["missed servo periods: 170 more (230 in all)"]);
        let small = events.update(&[servo("missed=260")], at(30));
        assert!(small.is_empty(), "30 more is no burst: {small:?}");
    }

    #[test]
    fn a_fault_and_the_task_done_are_said_once() {
        let mut events = Events::default();
        let now = Instant::now();
        events.update(&[servo("faults=0"), camera("ok goal_m=0.2 success=0")], now);
        let done = [servo("faults=1"), camera("ok goal_m=0.02 success=1")];
        assert_eq!(
            events.update(&done, now),
            [
                "servo fault: 1 more (1 in all)",
                "task done: the box is at its goal"
            ]
        );
        assert!(events.update(&done, now).is_empty());
    }

    #[test]
    fn a_restarted_servo_counting_from_zero_is_no_event() {
        let mut events = Events::default();
        let now = Instant::now();
        events.update(&[servo("rejected=5")], now);
        assert!(events.update(&[servo("rejected=0")], now).is_empty());
        assert_eq!(events.update(&[servo("rejected=1")], now).len(), 1);
    }
}
