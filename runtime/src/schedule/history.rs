//! A fixed-size history of measured TCP poses, to find where the arm was when a frame was taken.

use crate::motion::TcpPose;

/// Ring buffer of `(time, pose)`, strictly increasing in time; allocates only in `new`.
pub struct StateHistory {
    samples: Box<[(u64, TcpPose)]>,
    /// Index of the oldest sample.
    head: usize,
    len: usize,
    /// How far past the newest sample a lookup may reach and get that sample `[ns]`.
    tolerance_ns: u64,
}

impl StateHistory {
    /// Room for `capacity` states (at least 2); a lookup up to `tolerance_ns` after the newest state
    /// gets the newest state (a frame may be newer than the last package read).
    pub fn new(capacity: usize, tolerance_ns: u64) -> Self {
        let filler = (0, TcpPose::from_ur([0.0; 6]));
        Self {
            samples: vec![filler; capacity.max(2)].into_boxed_slice(),
            head: 0,
            len: 0,
            tolerance_ns,
        }
    }

    /// Records the pose measured at `t_ns`; ignores a sample that is not newer than the newest or
    /// not finite. Returns whether it was recorded.
    pub fn push(&mut self, t_ns: u64, pose: TcpPose) -> bool {
        let finite = pose.position_m.is_finite() && pose.orientation.is_finite();
        if !finite || self.newest().is_some_and(|(t, _)| t_ns <= t) {
            return false;
        }
        let cap = self.samples.len();
        if self.len < cap {
            self.samples[(self.head + self.len) % cap] = (t_ns, pose);
            self.len += 1;
        } else {
            self.samples[self.head] = (t_ns, pose);
            self.head = (self.head + 1) % cap;
        }
        true
    }

    /// The newest sample.
    pub fn newest(&self) -> Option<(u64, TcpPose)> {
        (self.len > 0).then(|| self.get(self.len - 1))
    }

    /// The pose at `t_ns`, interpolated between the samples around it (linear position, slerp
    /// orientation); `None` before the oldest sample or beyond the tolerance after the newest.
    pub fn at(&self, t_ns: u64) -> Option<TcpPose> {
        let (newest_ns, newest) = self.newest()?;
        if t_ns >= newest_ns {
            return (t_ns - newest_ns <= self.tolerance_ns).then_some(newest);
        }
        if t_ns < self.get(0).0 {
            return None;
        }
        // Last sample at or before t_ns: binary search over the logical order.
        let (mut lo, mut hi) = (0, self.len - 1);
        while hi - lo > 1 {
            let mid = (lo + hi) / 2;
            if self.get(mid).0 <= t_ns {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let ((ta, a), (tb, b)) = (self.get(lo), self.get(hi));
        let s = (t_ns - ta) as f64 / (tb - ta) as f64;
        Some(TcpPose {
            position_m: a.position_m.lerp(b.position_m, s),
            orientation: a.orientation.slerp(b.orientation, s),
        })
    }

    fn get(&self, i: usize) -> (u64, TcpPose) {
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
        let mut h = StateHistory::new(4, 2);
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
}
