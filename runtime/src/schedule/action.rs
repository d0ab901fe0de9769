//! The action that takes the arm from one pose to the next, in the servo's convention: the
//! inverse of [`compose`], so a recorded action can be re-expressed in the convention of another
//! deployment.

use super::compose::{compose, delta_rotation};
use crate::motion::{TcpPose, rotation};
use crate::msg::ACTION_DIM;
use glam::DVec3;
use glam::EulerRot;
use rt_config::{ActionFrame, Rotation};

/// `[dx, dy, dz, r1, r2, r3, gripper]` moving `from` to `to` (in `frame`, rotation as
/// `convention`), with the gripper at the absolute width `gripper_m`.
pub fn delta_action(
    from: &TcpPose,
    to: &TcpPose,
    gripper_m: f64,
    frame: ActionFrame,
    convention: Rotation,
) -> [f64; ACTION_DIM] {
    let (d, dq) = match frame {
        ActionFrame::Base => (
            to.position_m - from.position_m,
            to.orientation * from.orientation.inverse(),
        ),
        ActionFrame::Tool => {
            let inv = from.orientation.inverse();
            (
                inv * (to.position_m - from.position_m),
                inv * to.orientation,
            )
        }
    };
    let r = match convention {
        // Extrinsic X, Y, Z (R = Rz Ry Rx) is glam's intrinsic ZYX read backwards.
        Rotation::EulerXyz => {
            let (z, y, x) = dq.normalize().to_euler(EulerRot::ZYX);
            [x, y, z]
        }
        Rotation::Rotvec => rotation::log(dq.normalize()).to_array(),
    };
    [d.x, d.y, d.z, r[0], r[1], r[2], gripper_m]
}

/// The pose `action` (in convention `conv`) commands from `pose`.
pub fn apply(action: &[f64; ACTION_DIM], pose: &TcpPose, conv: (ActionFrame, Rotation)) -> TcpPose {
    let dq = delta_rotation([action[3], action[4], action[5]], conv.1);
    compose(
        pose,
        DVec3::new(action[0], action[1], action[2]),
        dq,
        conv.0,
    )
}

/// `chunk`, anchored at `pose` in convention `from`, in convention `to`: the same waypoints.
pub fn convert_chunk(
    chunk: &[[f64; ACTION_DIM]],
    pose: &TcpPose,
    from: (ActionFrame, Rotation),
    to: (ActionFrame, Rotation),
) -> Vec<[f64; ACTION_DIM]> {
    if from == to {
        return chunk.to_vec();
    }
    let mut at = *pose;
    chunk
        .iter()
        .map(|a| {
            let next = apply(a, &at, from);
            let converted = delta_action(&at, &next, a[6], to.0, to.1);
            at = next;
            converted
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DQuat;

    #[test]
    fn composing_the_delta_gives_back_the_target() {
        let from = TcpPose {
            position_m: DVec3::new(0.1, -0.5, 0.2),
            orientation: DQuat::from_rotation_x(3.0) * DQuat::from_rotation_z(0.2),
        };
        let to = TcpPose {
            position_m: DVec3::new(0.112, -0.493, 0.195),
            orientation: DQuat::from_rotation_y(0.05) * from.orientation,
        };
        for frame in [ActionFrame::Base, ActionFrame::Tool] {
            for convention in [Rotation::EulerXyz, Rotation::Rotvec] {
                let a = delta_action(&from, &to, 0.03, frame, convention);
                let dq = delta_rotation([a[3], a[4], a[5]], convention);
                let back = compose(&from, DVec3::new(a[0], a[1], a[2]), dq, frame);
                assert!((back.position_m - to.position_m).length() < 1e-12);
                let err = rotation::log(back.orientation * to.orientation.inverse()).length();
                assert!(err < 1e-9, "{frame:?} {convention:?}: {err}");
                assert_eq!(a[6], 0.03);
            }
        }
    }

    #[test]
    fn a_converted_chunk_reaches_the_same_waypoints() {
        let pose = TcpPose {
            position_m: DVec3::new(0.3, -0.2, 0.1),
            orientation: DQuat::from_rotation_x(std::f64::consts::PI),
        };
        let chunk = [
            [0.004, -0.002, 0.001, 0.0, 0.0, 0.01, 0.02],
            [0.003, 0.001, -0.002, 0.02, 0.0, -0.01, 0.03],
        ];
        let from = (ActionFrame::Base, Rotation::EulerXyz);
        let to = (ActionFrame::Tool, Rotation::Rotvec);
        let tool = convert_chunk(&chunk, &pose, from, to);
        // The tool points down: its y and z axes are the base's flipped.
        assert!((tool[0][0] - 0.004).abs() < 1e-12 && (tool[0][1] - 0.002).abs() < 1e-12);
        let (mut a, mut b) = (pose, pose);
        for (c, t) in chunk.iter().zip(&tool) {
            (a, b) = (apply(c, &a, from), apply(t, &b, to));
            assert!((a.position_m - b.position_m).length() < 1e-12);
            assert!(rotation::log(a.orientation * b.orientation.inverse()).length() < 1e-9);
        }
        let back = convert_chunk(&tool, &pose, to, from);
        for (x, y) in back.iter().zip(&chunk) {
            assert!(
                (0..ACTION_DIM).all(|k| (x[k] - y[k]).abs() < 1e-12),
                "{back:?}"
            );
        }
        assert_eq!(convert_chunk(&chunk, &pose, from, from), chunk);
    }
}
