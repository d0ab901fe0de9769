//! Injected network faults, shared by the clock thread (streaming) and the RTDE sessions.

use std::time::Duration;

/// What the network between the controller and its RTDE clients is doing wrong.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Faults {
    /// Added to every outgoing RTDE package.
    pub delay: Duration,
    /// A uniformly random extra delay up to this much.
    pub jitter: Duration,
    /// Output data packages still to be dropped.
    pub drop_remaining: u64,
    /// No output data packages at all while set (the controller's clock keeps running).
    pub frozen: bool,
    /// New RTDE connections are closed at once while set.
    pub refuse: bool,
    /// Each output package goes out framed but under a recipe id no client set up: bytes that a
    /// framer splits fine and no decoder can use.
    pub garbage: bool,
}

impl Faults {
    /// Whether the next data package is to be dropped (and counts it).
    pub fn take_drop(&mut self) -> bool {
        if self.frozen {
            return true;
        }
        if self.drop_remaining > 0 {
            self.drop_remaining -= 1;
            return true;
        }
        false
    }

    /// The delay for the next package.
    pub fn next_delay(&self) -> Duration {
        if self.jitter.is_zero() {
            return self.delay;
        }
        let extra = rand::random_range(0.0..1.0) * self.jitter.as_secs_f64();
        self.delay + Duration::from_secs_f64(extra)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drops_exactly_n_then_passes() {
        let mut f = Faults {
            drop_remaining: 2,
            ..Faults::default()
        };
        assert_eq!(
            [f.take_drop(), f.take_drop(), f.take_drop()],
            [true, true, false]
        );
        f.frozen = true;
        assert!(f.take_drop());
    }

    #[test]
    fn jitter_stays_within_its_bound() {
        let f = Faults {
            delay: Duration::from_millis(5),
            jitter: Duration::from_millis(3),
            ..Faults::default()
        };
        for _ in 0..100 {
            let d = f.next_delay();
            assert!(
                d >= Duration::from_millis(5) && d < Duration::from_millis(8),
                "{d:?}"
            );
        }
    }
}
