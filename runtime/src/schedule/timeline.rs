//! The chunk timeline on scaled time. A UR controller slows all motion by its speed scaling (the
//! pendant's speed slider, Reduced mode); like the scaled joint trajectory controller of UR's
//! ROS 2 driver, the scheduler then runs its chunks on a clock that advances at that scaling, so
//! actions fall due later when the robot runs slower and "late" and "starved" count in the
//! robot's time. At full speed the timeline is CLOCK_MONOTONIC itself.

use super::history::Interpolate;
use crate::motion::TcpPose;

/// Below this speed scaling the robot counts as paused: the timeline stands and nothing is
/// commanded to move.
pub const MIN_SCALING: f64 = 0.01;

/// One moment on both clocks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Now {
    /// CLOCK_MONOTONIC `[ns]`.
    pub real_ns: u64,
    /// The chunk timeline `[ns]`: `real_ns` less the time the robot ran slower than full speed.
    pub scaled_ns: u64,
    /// The controller's speed scaling, 0..=1.
    pub scaling: f64,
}

impl Now {
    /// `real_ns` on a timeline that never ran slower.
    pub const fn full_speed(real_ns: u64) -> Self {
        Self {
            real_ns,
            scaled_ns: real_ns,
            scaling: 1.0,
        }
    }

    /// Whether the robot is paused (speed slider at zero): the timeline stands.
    pub fn paused(&self) -> bool {
        self.scaling < MIN_SCALING
    }

    /// Where the timeline stands at `real_ns` if the scaling holds.
    pub fn scaled_at(&self, real_ns: u64) -> u64 {
        let ahead_ns = real_ns as f64 - self.real_ns as f64;
        offset(self.scaled_ns, ahead_ns * self.scaling)
    }

    /// When the timeline reaches `scaled_ns` if the scaling holds (at least [`MIN_SCALING`]).
    pub fn real_at(&self, scaled_ns: u64) -> u64 {
        let ahead_ns = scaled_ns as f64 - self.scaled_ns as f64;
        offset(self.real_ns, ahead_ns / self.scaling.max(MIN_SCALING))
    }
}

/// `t_ns + by_ns`, saturating at both ends of u64.
fn offset(t_ns: u64, by_ns: f64) -> u64 {
    if by_ns >= 0.0 {
        t_ns.saturating_add(by_ns.round() as u64)
    } else {
        t_ns.saturating_sub((-by_ns).round() as u64)
    }
}

/// The timeline's clock: the speed scaling integrated over the servo's ticks.
#[derive(Clone, Copy, Debug, Default)]
pub struct ScaledClock {
    last: Option<Now>,
    /// How far the timeline trails CLOCK_MONOTONIC at the last tick `[ns]`.
    behind_ns: f64,
}

impl ScaledClock {
    /// Advances to `real_ns`, the robot having run at `scaling` since the last tick. A scaling
    /// that is not a number in 0..=1 is clamped, NaN read as paused.
    pub fn tick(&mut self, real_ns: u64, scaling: f64) -> Now {
        let scaling = if scaling.is_nan() {
            0.0
        } else {
            scaling.clamp(0.0, 1.0)
        };
        if let Some(last) = self.last {
            let elapsed_ns = real_ns.saturating_sub(last.real_ns) as f64;
            self.behind_ns += elapsed_ns * (1.0 - scaling);
        }
        let now = Now {
            real_ns,
            scaled_ns: offset(real_ns, -self.behind_ns),
            scaling,
        };
        self.last = Some(now);
        now
    }

    /// `real_ns` (at or after the last tick) on both clocks, the last scaling held: for a chunk
    /// offered between ticks.
    pub fn at(&self, real_ns: u64) -> Now {
        match self.last {
            Some(last) => Now {
                real_ns,
                scaled_ns: last.scaled_at(real_ns),
                scaling: last.scaling,
            },
            None => Now::full_speed(real_ns),
        }
    }

    /// How far the timeline trailed CLOCK_MONOTONIC at `real_ns`, a time near the last tick
    /// (a state's receive time), the last scaling held `[ns]`.
    pub fn behind_ns_at(&self, real_ns: u64) -> f64 {
        let Some(last) = self.last else {
            return 0.0;
        };
        let ahead_ns = real_ns as f64 - last.real_ns as f64;
        (self.behind_ns + ahead_ns * (1.0 - last.scaling)).max(0.0)
    }
}

/// What the scheduler's history holds per state: where the arm was, and how far the timeline
/// trailed then (so a chunk observed at `t_obs` starts where the timeline stood at `t_obs`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Anchor {
    /// The measured TCP pose.
    pub pose: TcpPose,
    /// How far the chunk timeline trailed CLOCK_MONOTONIC `[ns]`.
    pub behind_ns: f64,
}

impl Anchor {
    /// `t_ns` on the timeline.
    pub fn scaled_ns(&self, t_ns: u64) -> u64 {
        offset(t_ns, -self.behind_ns)
    }
}

impl From<TcpPose> for Anchor {
    /// A pose measured while the robot always ran at full speed.
    fn from(pose: TcpPose) -> Self {
        Self {
            pose,
            behind_ns: 0.0,
        }
    }
}

impl Interpolate for Anchor {
    fn blend(&self, later: &Self, s: f64) -> Self {
        Self {
            pose: self.pose.blend(&later.pose, s),
            behind_ns: self.behind_ns + (later.behind_ns - self.behind_ns) * s,
        }
    }

    fn is_finite(&self) -> bool {
        self.pose.is_finite() && self.behind_ns.is_finite()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn the_timeline_advances_at_the_speed_scaling() {
        let mut clock = ScaledClock::default();
        assert_eq!(clock.tick(1_000 * MS, 1.0), Now::full_speed(1_000 * MS));
        // 100 ms at half speed, then 100 ms at full speed.
        let half = clock.tick(1_100 * MS, 0.5);
        assert_eq!(half.scaled_ns, 1_050 * MS);
        assert_eq!(clock.tick(1_200 * MS, 1.0).scaled_ns, 1_150 * MS);
        // Paused: it stands, and what falls due later never comes while the pause lasts.
        let paused = clock.tick(1_300 * MS, 0.0);
        assert!(paused.paused());
        assert_eq!(paused.scaled_ns, 1_150 * MS);
        assert_eq!(clock.at(1_400 * MS).scaled_ns, 1_150 * MS);
        assert_eq!(paused.real_at(1_151 * MS), 1_400 * MS, "at MIN_SCALING");
        // Out-of-range and NaN scalings are clamped, NaN as a pause.
        assert_eq!(clock.tick(1_400 * MS, 7.0).scaled_ns, 1_250 * MS);
        assert_eq!(clock.tick(1_500 * MS, f64::NAN).scaled_ns, 1_250 * MS);
        assert_eq!(
            clock.tick(1_500 * MS, -1.0).scaled_ns,
            1_250 * MS,
            "no time passed"
        );
    }

    #[test]
    fn real_and_scaled_times_convert_both_ways_at_the_held_scaling() {
        let mut clock = ScaledClock::default();
        clock.tick(0, 1.0);
        let now = clock.tick(1_000 * MS, 0.25);
        assert_eq!(now.scaled_ns, 250 * MS);
        // 100 ms of timeline take 400 ms of real time at a quarter speed.
        assert_eq!(now.real_at(350 * MS), 1_400 * MS);
        assert_eq!(now.real_at(150 * MS), 600 * MS);
        assert_eq!(now.scaled_at(1_400 * MS), 350 * MS);
        assert_eq!(clock.at(1_400 * MS).scaled_ns, 350 * MS);
        // A state received 8 ms before the tick: the timeline trailed 6 ms less then.
        assert_eq!(clock.behind_ns_at(992 * MS), 744.0 * MS as f64);
        let anchor = Anchor {
            pose: TcpPose::IDENTITY,
            behind_ns: clock.behind_ns_at(992 * MS),
        };
        assert_eq!(anchor.scaled_ns(992 * MS), 248 * MS);
        assert_eq!(ScaledClock::default().behind_ns_at(5), 0.0);
    }
}
