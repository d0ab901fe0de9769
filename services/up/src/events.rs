//! The events of a run that matter to the person watching `flowrt up`, found by comparing each
//! service's newest STATUS line with the one before: a servo fault, a rejected chunk, a burst of
//! missed periods, the synthetic task done. Restarts are reported where they happen.

use std::collections::BTreeMap;

use super::status::{ServiceStatus, field};

/// Missed servo periods between two looks that count as a burst worth a line.
pub const MISSED_BURST: u64 = 10;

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
    task_done: bool,
}

impl Events {
    /// The lines to print for what changed since the last call.
    pub fn update(&mut self, services: &[ServiceStatus<'_>]) -> Vec<String> {
        let status = |name: &str| {
            services
                .iter()
                .find(|s| s.name == name)
                .and_then(|s| s.status)
        };
        let mut lines = Vec::new();
        let servo = status("servo");
        let count = |key| field(servo, key).and_then(|v| v.parse::<u64>().ok());
        for (key, what) in COUNTERS
            .into_iter()
            .chain([("missed", "missed servo periods")])
        {
            let Some(now) = count(key) else { continue };
            // A restarted servo counts from zero again.
            let before = self.counters.insert(key, now).unwrap_or(0).min(now);
            let grown = now - before;
            let worth = if key == "missed" {
                grown >= MISSED_BURST
            } else {
                grown > 0
            };
            if worth {
                lines.push(format!("{what}: {grown} more ({now} in all)"));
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

    #[test]
    fn a_counter_that_grows_is_an_event_and_a_steady_one_is_not() {
        let mut events = Events::default();
        assert!(
            events
                .update(&[servo("chunks=3 rejected=0 faults=0 missed=2")])
                .is_empty()
        );
        let lines = events.update(&[servo("chunks=9 rejected=2 faults=0 missed=5")]);
        assert_eq!(lines, ["chunk rejected: 2 more (2 in all)"]);
        assert!(
            events
                .update(&[servo("chunks=12 rejected=2 faults=0 missed=9")])
                .is_empty()
        );
    }

    #[test]
    fn only_a_burst_of_missed_periods_is_an_event() {
        let mut events = Events::default();
        events.update(&[servo("missed=0")]);
        assert!(events.update(&[servo("missed=9")]).is_empty());
        let lines = events.update(&[servo("missed=40")]);
        assert_eq!(lines, ["missed servo periods: 31 more (40 in all)"]);
    }

    #[test]
    fn a_fault_and_the_task_done_are_said_once() {
        let mut events = Events::default();
        let camera = |status| ServiceStatus {
            name: "camera",
            state: "up",
            restarts: 0,
            status: Some(status),
        };
        events.update(&[servo("faults=0"), camera("ok goal_m=0.2 success=0")]);
        let lines = events.update(&[servo("faults=1"), camera("ok goal_m=0.02 success=1")]);
        assert_eq!(
            lines,
            [
                "servo fault: 1 more (1 in all)",
                "task done: the box is at its goal"
            ]
        );
        assert!(
            events
                .update(&[servo("faults=1"), camera("ok goal_m=0.02 success=1")])
                .is_empty()
        );
    }

    #[test]
    fn a_restarted_servo_counting_from_zero_is_no_event() {
        let mut events = Events::default();
        events.update(&[servo("rejected=5")]);
        assert!(events.update(&[servo("rejected=0")]).is_empty());
        assert_eq!(events.update(&[servo("rejected=1")]).len(), 1);
    }
}
