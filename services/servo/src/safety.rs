//! The servo's safety checks over plain values: what the controller reports, how far the arm is
//! from where it was told to be, and whether a commanded pose leaves the workspace box.

use flowrt_runtime::motion::{TcpPose, rotation};
use flowrt_runtime::msg::{Reason, RobotState};
use flowrt_runtime::rtde::modes::{
    RobotMode, RuntimeState, SAFETY_BIT_EMERGENCY_STOPPED, SAFETY_BIT_PROTECTIVE_STOPPED,
    SafetyMode,
};
use glam::DVec3;

/// Speed below which the arm counts as at rest (a fault clears only then) `[m/s]`, `[rad/s]`.
const AT_REST_M_S: f64 = 2e-3;
const AT_REST_RAD_S: f64 = 1e-2;

/// Why the controller will not execute motion now, from its robot, safety and program states.
pub fn controller_fault(s: &RobotState) -> Option<Reason> {
    let bits = s.safety_status_bits;
    let safety = SafetyMode::from_code(s.safety_mode);
    if bits & SAFETY_BIT_EMERGENCY_STOPPED != 0
        || matches!(
            safety,
            Some(SafetyMode::RobotEmergencyStop | SafetyMode::SystemEmergencyStop)
        )
    {
        return Some(Reason::EmergencyStop);
    }
    if bits & SAFETY_BIT_PROTECTIVE_STOPPED != 0 || safety.is_some_and(|m| !m.allows_motion()) {
        return Some(Reason::ProtectiveStop);
    }
    let running = RobotMode::from_code(s.robot_mode) == Some(RobotMode::Running);
    let playing = RuntimeState::from_code(s.runtime_state) == Some(RuntimeState::Playing);
    if safety.is_none() || !running || !playing {
        return Some(Reason::RobotNotRunning);
    }
    None
}

/// Whether the arm is powered, running and in a safety mode that allows motion, with only the
/// servo program missing (it then has to be started again).
pub fn program_missing(s: &RobotState) -> bool {
    let running = RobotMode::from_code(s.robot_mode) == Some(RobotMode::Running);
    let safe = SafetyMode::from_code(s.safety_mode).is_some_and(SafetyMode::allows_motion);
    let playing = RuntimeState::from_code(s.runtime_state) == Some(RuntimeState::Playing);
    running && safe && !playing
}

/// Whether the measured TCP speed is below the at-rest thresholds.
pub fn at_rest(s: &RobotState) -> bool {
    let v = &s.tcp_speed;
    DVec3::new(v[0], v[1], v[2]).length() < AT_REST_M_S
        && DVec3::new(v[3], v[4], v[5]).length() < AT_REST_RAD_S
}

/// The workspace box and the following-error limits of `[servo]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Envelope {
    /// Lower corner of the box, base frame `[m]`.
    pub workspace_min_m: DVec3,
    /// Upper corner `[m]`.
    pub workspace_max_m: DVec3,
    /// Largest distance between commanded and measured TCP position `[m]`.
    pub following_error_m: f64,
    /// Largest angle between commanded and measured TCP orientation `[rad]`.
    pub following_error_rad: f64,
    /// Per-axis deceleration and jerk of a controlled stop (Ruckig's share of the norm limits)
    /// `[m/s²]`, `[m/s³]`.
    pub stop_acc_m_s2: f64,
    pub stop_jerk_m_s3: f64,
}

impl Envelope {
    /// From `[servo]`.
    pub fn from_config(s: &rt_config::Servo) -> Self {
        Self {
            workspace_min_m: DVec3::from_array(s.workspace_min_m),
            workspace_max_m: DVec3::from_array(s.workspace_max_m),
            following_error_m: s.following_error_m,
            following_error_rad: s.following_error_rad,
            stop_acc_m_s2: s.max_lin_acc_m_s2 / 3f64.sqrt(),
            stop_jerk_m_s3: s.max_lin_jerk_m_s3 / 3f64.sqrt(),
        }
    }

    /// The offending coordinate when `p`, or where a controlled stop from velocity `v` would end,
    /// lies outside the box (or is not finite) `[m]`: a stop begun at the edge must not carry
    /// the arm out.
    pub fn outside_workspace(&self, p: DVec3, v: DVec3) -> Option<f64> {
        if let Some(x) = p.to_array().into_iter().find(|x| !x.is_finite()) {
            return Some(x);
        }
        let end = p + self.stopping_distance(v);
        let inside =
            |i: usize, x: f64| (self.workspace_min_m[i]..=self.workspace_max_m[i]).contains(&x);
        (0..3).find_map(|i| match (inside(i, p[i]), inside(i, end[i])) {
            (false, _) => Some(p[i]),
            (true, false) => Some(end[i]),
            (true, true) => None,
        })
    }

    /// How far a jerk-limited stop from `v` travels per axis (an upper bound: v²/2a for the
    /// deceleration, plus v·a/2j while it ramps up) `[m]`.
    pub fn stopping_distance(&self, v: DVec3) -> DVec3 {
        let (a, j) = (self.stop_acc_m_s2, self.stop_jerk_m_s3);
        v * (v.abs() / (2.0 * a) + a / (2.0 * j))
    }

    /// The distance `[m]` or angle `[rad]` by which `measured` is farther from `commanded` than
    /// the limits allow.
    pub fn following_error(&self, commanded: &TcpPose, measured: &TcpPose) -> Option<f64> {
        let d_m = (commanded.position_m - measured.position_m).length();
        let d_rad = rotation::log(commanded.orientation * measured.orientation.inverse()).length();
        if !(d_m <= self.following_error_m) {
            Some(d_m)
        } else if !(d_rad <= self.following_error_rad) {
            Some(d_rad)
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn running() -> RobotState {
        RobotState {
            robot_mode: 7,
            safety_mode: 1,
            runtime_state: 2,
            safety_status_bits: 1,
            ..RobotState::default()
        }
    }

    #[test]
    fn modes_map_to_the_reasons_of_a_fault() {
        assert_eq!(controller_fault(&running()), None);
        let with = |f: fn(&mut RobotState)| {
            let mut s = running();
            f(&mut s);
            controller_fault(&s)
        };
        assert_eq!(with(|s| s.safety_mode = 3), Some(Reason::ProtectiveStop));
        assert_eq!(
            with(|s| s.safety_status_bits = 1 << 2),
            Some(Reason::ProtectiveStop)
        );
        assert_eq!(with(|s| s.safety_mode = 7), Some(Reason::EmergencyStop));
        assert_eq!(
            with(|s| s.safety_status_bits = 1 << 7),
            Some(Reason::EmergencyStop)
        );
        assert_eq!(with(|s| s.robot_mode = 3), Some(Reason::RobotNotRunning));
        assert_eq!(with(|s| s.runtime_state = 1), Some(Reason::RobotNotRunning));
        assert_eq!(with(|s| s.safety_mode = 0), Some(Reason::RobotNotRunning));
        let mut s = running();
        s.runtime_state = 1;
        assert!(program_missing(&s));
        s.safety_mode = 3;
        assert!(!program_missing(&s));
    }

    #[test]
    fn the_envelope_names_the_offending_value() {
        let e = Envelope::from_config(&rt_config::Config::embedded().servo);
        let rest = DVec3::ZERO;
        assert_eq!(e.outside_workspace(DVec3::new(0.0, -0.5, 0.3), rest), None);
        assert_eq!(
            e.outside_workspace(DVec3::new(0.0, -0.5, 0.7), rest),
            Some(0.7)
        );
        assert!(
            e.outside_workspace(DVec3::new(f64::NAN, -0.5, 0.3), rest)
                .unwrap()
                .is_nan()
        );
        let a = TcpPose::from_ur([0.0, -0.5, 0.3, 0.0, 3.1, 0.0]);
        let mut b = a;
        b.position_m.x += 0.01;
        assert_eq!(e.following_error(&a, &b), None);
        b.position_m.x += 0.1;
        assert!((e.following_error(&a, &b).unwrap() - 0.11).abs() < 1e-12);
    }

    #[test]
    fn a_stop_begun_inside_must_end_inside() {
        let e = Envelope::from_config(&rt_config::Config::embedded().servo);
        // 5 mm inside the top (z <= 0.6), rising at the 0.25 m/s limit: a stop takes ~19 mm.
        let p = DVec3::new(0.0, -0.5, 0.595);
        let up = DVec3::new(0.0, 0.0, 0.25);
        let stop = e.stopping_distance(up).z;
        assert!((0.015..0.03).contains(&stop), "stopping distance {stop} m");
        let end = e
            .outside_workspace(p, up)
            .expect("the stop would end outside");
        assert!((end - (0.595 + stop)).abs() < 1e-12, "{end}");
        // The same place moving down, sideways within the box, or at rest: fine.
        assert_eq!(e.outside_workspace(p, -up), None);
        assert_eq!(e.outside_workspace(p, DVec3::new(0.1, 0.0, 0.0)), None);
        assert_eq!(e.outside_workspace(p, DVec3::ZERO), None);
        // Slow moves toward the edge lose under a millimetre of the box.
        assert!(e.stopping_distance(DVec3::new(0.02, 0.0, 0.0)).x < 1e-3);
    }
}
