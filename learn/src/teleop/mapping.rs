//! A 6-DoF device's deflection into the tool's commanded velocity: deadband, per-axis gain,
//! scale to the configured speeds, and the frame the operator moves the tool in.

use glam::{DMat3, DVec3};

use flowrt_runtime::motion::{TcpPose, TcpTwist};
use rt_config::{ActionFrame, Teleop};

/// The mapping of `[teleop]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Mapping {
    frame: ActionFrame,
    /// Device axes (right, forward, up) into base axes, for `frame = "base"`.
    device_to_base: DMat3,
    deadband: f64,
    gain: [f64; 6],
    max_lin_m_s: f64,
    max_rot_rad_s: f64,
}

impl Mapping {
    pub fn new(cfg: &Teleop) -> Self {
        let yaw = cfg.yaw_deg.to_radians();
        let forward = DVec3::new(yaw.cos(), yaw.sin(), 0.0);
        // Right of forward, seen from above with base z up.
        let right = DVec3::new(yaw.sin(), -yaw.cos(), 0.0);
        Self {
            frame: cfg.frame,
            device_to_base: DMat3::from_cols(right, forward, DVec3::Z),
            deadband: cfg.deadband,
            gain: cfg.axis_gain,
            max_lin_m_s: cfg.max_lin_m_s,
            max_rot_rad_s: cfg.max_rot_rad_s,
        }
    }

    /// The base-frame twist `axes` (each in [-1, 1], the device frame of
    /// [`super::input::AXES`]) asks for with the tool at `tool`.
    pub fn twist(&self, axes: &[f64; 6], tool: &TcpPose) -> TcpTwist {
        let a: [f64; 6] = std::array::from_fn(|i| self.gain[i] * self.shaped(axes[i]));
        let lin = DVec3::new(a[0], a[1], a[2]);
        let rot = DVec3::new(a[3], a[4], a[5]);
        // A diagonal push may not go faster than a straight one.
        let (lin, rot) = (lin.clamp_length_max(1.0), rot.clamp_length_max(1.0));
        let to_base = |v: DVec3| match self.frame {
            ActionFrame::Base => self.device_to_base * v,
            ActionFrame::Tool => tool.orientation * v,
        };
        TcpTwist {
            linear_m_s: to_base(lin) * self.max_lin_m_s,
            angular_rad_s: to_base(rot) * self.max_rot_rad_s,
        }
    }

    /// One axis past the deadband, rescaled so the response starts at 0 and still reaches 1
    /// (no jump at the deadband's edge).
    fn shaped(&self, v: f64) -> f64 {
        let v = if v.is_finite() {
            v.clamp(-1.0, 1.0)
        } else {
            0.0
        };
        let past = (v.abs() - self.deadband).max(0.0) / (1.0 - self.deadband);
        past.copysign(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> Teleop {
        rt_config::Config::default().teleop
    }

    #[test]
    fn the_deadband_swallows_rest_noise_and_full_deflection_is_full_speed() {
        let m = Mapping::new(&cfg());
        let tool = TcpPose::pointing_down([0.0, -0.5, 0.2]);
        let rest = m.twist(&[0.05, -0.08, 0.09, 0.0, 0.0, 0.0], &tool);
        assert_eq!(rest, TcpTwist::default());
        let full = m.twist(&[0.0, 1.0, 0.0, 0.0, 0.0, 0.0], &tool);
        assert!((full.linear_m_s.length() - cfg().max_lin_m_s).abs() < 1e-12);
        // Just past the deadband is just above zero: no jump.
        let edge = m.twist(&[0.0, 0.11, 0.0, 0.0, 0.0, 0.0], &tool);
        assert!(edge.linear_m_s.length() < 0.02 * cfg().max_lin_m_s);
    }

    #[test]
    fn forward_is_the_operators_forward_in_the_base_frame() {
        let mut c = cfg();
        let tool = TcpPose::pointing_down([0.0, -0.5, 0.2]);
        let forward = |m: &Mapping| m.twist(&[0.0, 1.0, 0.0, 0.0, 0.0, 0.0], &tool).linear_m_s;
        assert!((forward(&Mapping::new(&c)).normalize() - DVec3::X).length() < 1e-9);
        c.yaw_deg = 90.0;
        assert!((forward(&Mapping::new(&c)).normalize() - DVec3::Y).length() < 1e-9);
        // Right of forward is -y with forward along +x.
        c.yaw_deg = 0.0;
        let right = Mapping::new(&c).twist(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0], &tool);
        assert!((right.linear_m_s.normalize() + DVec3::Y).length() < 1e-9);
    }

    #[test]
    fn a_zero_gain_turns_an_axis_off_and_a_negative_one_inverts_it() {
        let mut c = cfg();
        c.axis_gain = [1.0, 1.0, -1.0, 0.0, 0.0, 0.0];
        let m = Mapping::new(&c);
        let tool = TcpPose::pointing_down([0.0, -0.5, 0.2]);
        let t = m.twist(&[0.0, 0.0, 1.0, 1.0, 1.0, 1.0], &tool);
        assert!(t.angular_rad_s.length() == 0.0);
        assert!(t.linear_m_s.z < 0.0);
    }

    #[test]
    fn in_the_tool_frame_up_on_the_device_is_along_the_tools_z() {
        let mut c = cfg();
        c.frame = ActionFrame::Tool;
        let m = Mapping::new(&c);
        // Pointing down: the tool's z axis is base -z.
        let tool = TcpPose::pointing_down([0.0, -0.5, 0.2]);
        let t = m.twist(&[0.0, 0.0, 1.0, 0.0, 0.0, 0.0], &tool);
        assert!((t.linear_m_s.normalize() + DVec3::Z).length() < 1e-9);
    }

    #[test]
    fn a_non_finite_axis_is_no_motion() {
        let m = Mapping::new(&cfg());
        let tool = TcpPose::pointing_down([0.0, -0.5, 0.2]);
        let t = m.twist(&[f64::NAN, f64::INFINITY, 0.0, 0.0, 0.0, 0.0], &tool);
        assert_eq!(t, TcpTwist::default());
    }
}
