//! The counters flowrt-camera reports: in the health status line while it runs and in the summary
//! line it prints when stopped (`key=value` pairs, which tests parse).

use std::fmt;

/// One camera's counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct ViewStats {
    /// Frames published.
    pub frames: u64,
    /// Ticks at which the device had no new frame.
    pub empty: u64,
    /// Frames the device delivered but that were not published: superseded by a newer one before
    /// the tick, undecodable, or skipped by a replay behind its timing.
    pub dropped: u64,
    /// Times the device was found stalled (and reopened).
    pub stalls: u64,
}

/// Every counter of the service.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Stats {
    pub agent: ViewStats,
    pub hand: ViewStats,
    /// Label images published on `world/masks`.
    pub masks: u64,
    /// Deadlines served late, by a wake-up more than a period after them (published then, with
    /// their own capture time).
    pub late_ticks: u64,
    /// Deadlines the loop woke too late to serve at all: a frame of every camera lost each.
    pub dropped_ticks: u64,
    /// `robot/state` samples that could not drive the synthetic world.
    pub refused_states: u64,
}

impl ViewStats {
    fn write_named(&self, name: &str, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{name}_frames={} {name}_empty={} {name}_dropped={} {name}_stalls={}",
            self.frames, self.empty, self.dropped, self.stalls
        )
    }
}

impl fmt::Display for Stats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.agent.write_named("agent", f)?;
        f.write_str(" ")?;
        self.hand.write_named("hand", f)?;
        write!(
            f,
            " masks={} late_ticks={} dropped_ticks={} refused_states={}",
            self.masks, self.late_ticks, self.dropped_ticks, self.refused_states
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_summary_names_every_counter_once_per_camera() {
        let stats = Stats {
            agent: ViewStats {
                frames: 3,
                empty: 1,
                dropped: 2,
                stalls: 0,
            },
            hand: ViewStats {
                frames: 4,
                ..ViewStats::default()
            },
            masks: 3,
            late_ticks: 5,
            dropped_ticks: 7,
            refused_states: 6,
        };
        assert_eq!(
            stats.to_string(),
            "agent_frames=3 agent_empty=1 agent_dropped=2 agent_stalls=0 \
             hand_frames=4 hand_empty=0 hand_dropped=0 hand_stalls=0 \
             masks=3 late_ticks=5 dropped_ticks=7 refused_states=6"
        );
    }
}
