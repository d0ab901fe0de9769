//! A fixed-size history of timed samples (measured TCP poses, or poses with the gripper), to find
//! where the arm was when a frame was taken: the servo anchors each chunk at its `t_obs`, the
//! policy reads proprioception at each frame's capture time.

use crate::motion::TcpPose;

/// A sample that can be blended with a later one: `blend(later, s)` is this at `s = 0` and
/// `later` at `s = 1`.
pub trait Interpolate: Copy {
    /// The sample a fraction `s` of the way to `later`.
    fn blend(&self, later: &Self, s: f64) -> Self;
    /// Whether every value is finite (a non-finite sample is never recorded).
    fn is_finite(&self) -> bool;
}

impl Interpolate for TcpPose {
    /// Linear in position, slerp in orientation.
    fn blend(&self, later: &Self, s: f64) -> Self {
        TcpPose {
            position_m: self.position_m.lerp(later.position_m, s),
            orientation: self.orientation.slerp(later.orientation, s),
        }
    }

    fn is_finite(&self) -> bool {
        self.position_m.is_finite() && self.orientation.is_finite()
    }
}

/// Ring buffer of `(time, sample)`, strictly increasing in time; allocates only in `new`.
#[derive(Debug, Clone)]
pub struct History<T> {
    /// In time order from `head`, wrapping; fills up to its capacity, then overwrites.
    samples: Vec<(u64, T)>,
    /// Index of the oldest sample once full.
    head: usize,
    /// How far past the newest sample a lookup may reach and get that sample `[ns]`.
    tolerance_ns: u64,
}

/// The history the servo's scheduler keeps: measured TCP poses, each with where the chunk
/// timeline stood.
pub type StateHistory = History<super::Anchor>;

impl<T: Interpolate> History<T> {
    /// Room for `capacity` samples (at least 2); a lookup up to `tolerance_ns` after the newest
    /// gets the newest (a frame may be newer than the last package read).
    pub fn new(capacity: usize, tolerance_ns: u64) -> Self {
        Self {
            samples: Vec::with_capacity(capacity.max(2)),
            head: 0,
            tolerance_ns,
        }
    }

    /// Records the sample taken at `t_ns`; ignores one that is not newer than the newest or not
    /// finite. Returns whether it was recorded.
    pub fn push(&mut self, t_ns: u64, sample: T) -> bool {
        if !sample.is_finite() || self.newest().is_some_and(|(t, _)| t_ns <= t) {
            return false;
        }
        if self.samples.len() < self.samples.capacity() {
            self.samples.push((t_ns, sample));
        } else {
            self.samples[self.head] = (t_ns, sample);
            self.head = (self.head + 1) % self.samples.len();
        }
        true
    }

    /// Forgets every sample (a source that restarted its clock).
    pub fn clear(&mut self) {
        self.samples.clear();
        self.head = 0;
    }

    /// Whether nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// The newest sample.
    pub fn newest(&self) -> Option<(u64, T)> {
        (!self.samples.is_empty()).then(|| self.get(self.samples.len() - 1))
    }

    /// The sample at `t_ns`, interpolated between the samples around it; `None` before the oldest
    /// or beyond the tolerance after the newest.
    pub fn at(&self, t_ns: u64) -> Option<T> {
        let (newest_ns, newest) = self.newest()?;
        if t_ns >= newest_ns {
            return (t_ns - newest_ns <= self.tolerance_ns).then_some(newest);
        }
        if t_ns < self.get(0).0 {
            return None;
        }
        Some(self.between(t_ns))
    }

    /// The sample at `t_ns` as [`History::at`], but held at the oldest or newest outside the
    /// history; `None` only when it is empty.
    pub fn at_or_nearest(&self, t_ns: u64) -> Option<T> {
        let (newest_ns, newest) = self.newest()?;
        let (oldest_ns, oldest) = self.get(0);
        Some(if t_ns >= newest_ns {
            newest
        } else if t_ns <= oldest_ns {
            oldest
        } else {
            self.between(t_ns)
        })
    }

    /// Interpolated strictly inside the history (oldest <= t_ns < newest).
    fn between(&self, t_ns: u64) -> T {
        // Last sample at or before t_ns: binary search over the logical order.
        let (mut lo, mut hi) = (0, self.samples.len() - 1);
        while hi - lo > 1 {
            let mid = (lo + hi) / 2;
            if self.get(mid).0 <= t_ns {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let ((ta, a), (tb, b)) = (self.get(lo), self.get(hi));
        a.blend(&b, (t_ns - ta) as f64 / (tb - ta) as f64)
    }

    fn get(&self, i: usize) -> (u64, T) {
        self.samples[(self.head + i) % self.samples.len()]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    fn pose(x: f64, rz: f64) -> TcpPose {
        TcpPose::from_ur([x, 0.0, 0.0, 0.0, 0.0, rz])
    }

    #[test]
    fn interpolates_between_samples_and_forgets_the_oldest() {
        let mut h = History::<TcpPose>::new(4, 2);
        for k in 0..6u64 {
            assert!(h.push(k * 10, pose(k as f64, 0.1 * k as f64)));
        }
        assert!(!h.push(50, pose(9.0, 0.0)), "not newer");
        // Holds t = 20..=50 now.
        assert_eq!(h.at(15), None);
        let p = h.at(25).unwrap();
        assert!((p.position_m - DVec3::new(2.5, 0.0, 0.0)).length() < 1e-12);
        assert!((crate::motion::rotation::log(p.orientation).z - 0.25).abs() < 1e-12);
        assert_eq!(h.at(20).unwrap().position_m.x, 2.0);
        assert_eq!(
            h.at(52).unwrap().position_m.x,
            5.0,
            "within tolerance of the newest"
        );
        assert_eq!(h.at(53), None);
    }

    #[test]
    fn the_nearest_sample_holds_outside_the_history() {
        let mut h = History::<TcpPose>::new(2, 0);
        assert_eq!(h.at_or_nearest(5), None);
        for (t, x) in [(10, 0.1), (20, 0.2), (30, 0.3)] {
            h.push(t, pose(x, 0.0));
        }
        let x = |t| h.at_or_nearest(t).unwrap().position_m.x;
        assert!((x(0) - 0.2).abs() < 1e-12, "the oldest was dropped");
        assert!((x(25) - 0.25).abs() < 1e-12);
        assert!((x(99) - 0.3).abs() < 1e-12);
        h.clear();
        assert!(h.is_empty() && h.push(1, pose(0.0, 0.0)));
    }

    #[test]
    fn a_non_finite_sample_is_never_recorded() {
        let mut h = History::<TcpPose>::new(4, 0);
        assert!(!h.push(1, pose(f64::NAN, 0.0)));
        assert!(h.is_empty());
    }
}
