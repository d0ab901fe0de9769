//! Turning one relative action into the next absolute TCP pose.

use glam::{DQuat, DVec3};
use rt_config::{ActionFrame, Rotation};

use crate::motion::{TcpPose, rotation};

/// The rotation of an action's three rotation values.
pub fn delta_rotation(r: [f64; 3], convention: Rotation) -> DQuat {
    match convention {
        // Extrinsic X, then Y, then Z: R = Rz * Ry * Rx.
        Rotation::EulerXyz => {
            DQuat::from_rotation_z(r[2])
                * DQuat::from_rotation_y(r[1])
                * DQuat::from_rotation_x(r[0])
        }
        Rotation::Rotvec => rotation::exp(DVec3::from_array(r)),
    }
}

/// `pose` moved by translation `d_m` and rotation `dq`, both in the base or the tool frame.
pub fn compose(pose: &TcpPose, d_m: DVec3, dq: DQuat, frame: ActionFrame) -> TcpPose {
    match frame {
        ActionFrame::Base => TcpPose {
            position_m: pose.position_m + d_m,
            orientation: (dq * pose.orientation).normalize(),
        },
        ActionFrame::Tool => TcpPose {
            position_m: pose.position_m + pose.orientation * d_m,
            orientation: (pose.orientation * dq).normalize(),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    fn angle(a: DQuat, b: DQuat) -> f64 {
        rotation::log(a * b.inverse()).length()
    }

    #[test]
    fn euler_xyz_is_extrinsic_x_then_y_then_z() {
        // Extrinsic X by 90 deg then Z by 90 deg sends the base Y axis to base Z and then stays.
        let q = delta_rotation([FRAC_PI_2, 0.0, FRAC_PI_2], Rotation::EulerXyz);
        assert!((q * DVec3::Y - DVec3::Z).length() < 1e-12);
        assert!((q * DVec3::X - DVec3::Y).length() < 1e-12);
        let v = delta_rotation([0.0, 0.0, 0.3], Rotation::Rotvec);
        assert!(angle(v, DQuat::from_rotation_z(0.3)) < 1e-12);
    }

    #[test]
    fn tool_frame_moves_along_the_tool_axes() {
        // Tool pointing down (rotated pi about X): tool +Z is base -Z.
        let down = TcpPose {
            position_m: DVec3::new(0.4, 0.0, 0.3),
            orientation: DQuat::from_rotation_x(std::f64::consts::PI),
        };
        let dq = DQuat::from_rotation_z(0.2);
        let tool = compose(&down, DVec3::new(0.0, 0.0, 0.01), dq, ActionFrame::Tool);
        assert!((tool.position_m - DVec3::new(0.4, 0.0, 0.29)).length() < 1e-12);
        assert!(angle(tool.orientation, down.orientation * dq) < 1e-12);
        let base = compose(&down, DVec3::new(0.0, 0.0, 0.01), dq, ActionFrame::Base);
        assert!((base.position_m - DVec3::new(0.4, 0.0, 0.31)).length() < 1e-12);
        assert!(angle(base.orientation, dq * down.orientation) < 1e-12);
    }
}
