//! Stall detection: a device that delivered no frame for `stall_ms` is reported and reopened.

/// Watches one camera's frame times.
#[derive(Debug, Clone)]
pub struct StallWatch {
    stall_ns: u64,
    last_frame_ns: u64,
    stalled: bool,
}

/// What [`StallWatch::check`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StallState {
    /// A frame arrived.
    Live,
    /// No frame, but for less than `stall_ms` since the last one (or the last reopen).
    Silent,
    /// No frame for `stall_ms`: reopen now (again every `stall_ms` while it lasts).
    Stalled,
    /// The first frame after a stall.
    Recovered,
}

impl StallWatch {
    /// A watch that counts from `now_ns` (the device was just opened).
    pub fn new(stall_ms: f64, now_ns: u64) -> Self {
        Self {
            stall_ns: (stall_ms * 1e6) as u64,
            last_frame_ns: now_ns,
            stalled: false,
        }
    }

    /// A frame arrived at `now_ns`.
    pub fn frame(&mut self, now_ns: u64) -> StallState {
        self.last_frame_ns = now_ns;
        if std::mem::take(&mut self.stalled) {
            StallState::Recovered
        } else {
            StallState::Live
        }
    }

    /// No frame this tick: whether the device has now been silent for `stall_ms`. A stall
    /// re-arms the watch, so a device that stays dead is reopened every `stall_ms`.
    pub fn idle(&mut self, now_ns: u64) -> StallState {
        if now_ns.saturating_sub(self.last_frame_ns) < self.stall_ns {
            return StallState::Silent;
        }
        self.last_frame_ns = now_ns;
        self.stalled = true;
        StallState::Stalled
    }

    /// Whether the last check found the device stalled (and no frame came since).
    pub fn is_stalled(&self) -> bool {
        self.stalled
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn silence_shorter_than_stall_ms_is_live() {
        let mut w = StallWatch::new(100.0, 0);
        assert_eq!(w.idle(99 * MS), StallState::Silent);
        assert_eq!(w.frame(99 * MS), StallState::Live);
        assert_eq!(w.idle(198 * MS), StallState::Silent);
        assert!(!w.is_stalled());
    }

    #[test]
    fn a_stall_repeats_every_stall_ms_until_a_frame_recovers_it() {
        let mut w = StallWatch::new(100.0, 0);
        assert_eq!(w.idle(100 * MS), StallState::Stalled);
        assert!(w.is_stalled());
        assert_eq!(w.idle(150 * MS), StallState::Silent);
        assert_eq!(w.idle(200 * MS), StallState::Stalled);
        assert_eq!(w.frame(210 * MS), StallState::Recovered);
        assert!(!w.is_stalled());
        assert_eq!(w.frame(240 * MS), StallState::Live);
    }
}
