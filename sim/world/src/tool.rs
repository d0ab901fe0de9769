//! The manipulator's tool: the TCP pose the world is driven by and the shapes drawn in the tool frame
//! (the robot's gripper, or a human hand or litter picker for human demonstrations).
//!
//! The tool frame is UR's TCP frame: its origin is between the fingertips and its z axis points out
//! of the flange, down at the table when the gripper points down. The fingers close along its y axis.
//! Every kind touches the objects with the same two fingertip boxes, so the physics is the same;
//! only what the cameras see differs, which is what the predictor must learn to ignore.

use glam::{Mat3, Quat, Vec3};

use crate::WorldError;

pub use flowrt_geometry::TcpPose;

/// Where the tool is before the first step: pointing down, 30 cm above the table's robot side.
pub const PARKED_TCP: TcpPose = TcpPose::pointing_down([0.0, -0.35, 0.30]);

/// Fully open gripper, like a Robotiq 2F-85.
pub const GRIPPER_MAX_WIDTH_M: f64 = 0.085;
/// Each finger is a box this big, its tip at the TCP.
pub const FINGER_HALF_X_M: f32 = 0.011;
pub const FINGER_HALF_Y_M: f32 = 0.006;
pub const FINGER_LENGTH_M: f32 = 0.045;
/// The palm above the fingers, and the round wrist above it.
pub const PALM_HALF_M: Vec3 = Vec3::new(0.02, 0.055, 0.015);
pub const WRIST_RADIUS_M: f32 = 0.035;
pub const WRIST_LENGTH_M: f32 = 0.10;

/// Which manipulator holds the tool frame, and so how it is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum ToolKind {
    /// The robot's two-finger gripper on its wrist.
    #[default]
    Gripper,
    /// A human hand: four fingers facing the thumb across the closing axis, the forearm behind.
    Hand,
    /// A litter picker: two long jaws at the end of a shaft held from above.
    Picker,
}

impl ToolKind {
    /// Its name in recordings and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            ToolKind::Gripper => "gripper",
            ToolKind::Hand => "hand",
            ToolKind::Picker => "picker",
        }
    }
}

/// The human hand, in the tool frame: fingers (the thumb opposite them) hang this long above the
/// fingertips, with this half thickness; the palm and the forearm sit above them.
pub const HAND_FINGER_LENGTH_M: f32 = 0.07;
pub const HAND_FINGER_HALF_M: f32 = 0.009;
pub const HAND_PALM_HALF_M: Vec3 = Vec3::new(0.045, 0.03, 0.04);
pub const FOREARM_RADIUS_M: f32 = 0.035;
pub const FOREARM_LENGTH_M: f32 = 0.30;
/// The litter picker: jaw length and half sizes, and the shaft above them.
pub const PICKER_JAW_LENGTH_M: f32 = 0.09;
pub const PICKER_JAW_HALF_M: [f32; 2] = [0.018, 0.004];
pub const PICKER_SHAFT_RADIUS_M: f32 = 0.011;
pub const PICKER_SHAFT_LENGTH_M: f32 = 0.60;

/// The tool's pose, ready for physics (planar) and rendering (3D).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToolPose {
    pub position_m: Vec3,
    pub rotation: Mat3,
    /// Heading of the tool's x axis projected onto the table.
    pub yaw_rad: f32,
    /// Gripper opening between the fingers' inner faces.
    pub width_m: f32,
    /// What is drawn at the pose.
    pub kind: ToolKind,
}

impl ToolPose {
    /// Validates a robot pose and gripper width and converts them.
    pub fn new(tcp: &TcpPose, gripper_width_m: f64) -> Result<Self, WorldError> {
        let pose = tcp.to_ur();
        if pose.iter().any(|v| !v.is_finite()) {
            return Err(WorldError::NonFiniteTcp { pose });
        }
        if !(0.0..=GRIPPER_MAX_WIDTH_M).contains(&gripper_width_m) {
            return Err(WorldError::GripperWidth {
                width_m: gripper_width_m,
                max_m: GRIPPER_MAX_WIDTH_M,
            });
        }
        let [x, y, z, rx, ry, rz] = pose.map(|v| v as f32);
        let rotation = Mat3::from_quat(Quat::from_scaled_axis(Vec3::new(rx, ry, rz)));
        let x_axis = rotation.x_axis;
        // A tool pointing its x axis straight down has no heading; keep the y axis's instead.
        let yaw_rad = if x_axis.x.hypot(x_axis.y) > 1e-3 {
            x_axis.y.atan2(x_axis.x)
        } else {
            let y_axis = rotation.y_axis;
            y_axis.y.atan2(y_axis.x) - std::f32::consts::FRAC_PI_2
        };
        Ok(ToolPose {
            position_m: Vec3::new(x, y, z),
            rotation,
            yaw_rad,
            width_m: gripper_width_m as f32,
            kind: ToolKind::Gripper,
        })
    }

    /// Height of the fingertips above the table.
    pub fn tip_z_m(&self) -> f32 {
        self.position_m.z
    }

    /// Centres of the two fingers in the tool frame.
    pub fn finger_centres_tool(&self) -> [Vec3; 2] {
        let y = self.width_m / 2.0 + FINGER_HALF_Y_M;
        let z = -FINGER_LENGTH_M / 2.0;
        [Vec3::new(0.0, y, z), Vec3::new(0.0, -y, z)]
    }

    /// A point of the tool frame in the base frame.
    pub fn to_base(&self, point_tool: Vec3) -> Vec3 {
        self.position_m + self.rotation * point_tool
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pointing_down_puts_tool_z_along_minus_base_z() {
        let tool = ToolPose::new(&TcpPose::pointing_down([0.1, -0.5, 0.2]), 0.0).unwrap();
        assert!((tool.rotation.z_axis - Vec3::NEG_Z).length() < 1e-6);
        assert!(tool.yaw_rad.abs() < 1e-6);
        assert!((tool.to_base(Vec3::new(0.0, 0.0, 0.05)).z - 0.15).abs() < 1e-6);
    }

    #[test]
    fn a_yawed_pose_keeps_pointing_down_and_reports_its_yaw() {
        for yaw in [-2.5f64, -0.4, 0.0, 0.7, 3.0] {
            let tcp = TcpPose::pointing_down_yawed([0.0, -0.5, 0.1], yaw);
            let tool = ToolPose::new(&tcp, 0.0).unwrap();
            assert!((tool.rotation.z_axis - Vec3::NEG_Z).length() < 1e-5);
            let turn = (tool.yaw_rad as f64 - yaw + std::f64::consts::PI)
                .rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            assert!(turn.abs() < 1e-5, "yaw {yaw} read back as {}", tool.yaw_rad);
        }
    }

    #[test]
    fn bad_poses_and_widths_are_errors() {
        let mut tcp = TcpPose::pointing_down([0.0, -0.5, 0.1]);
        tcp.position_m[2] = f64::NAN;
        assert!(matches!(
            ToolPose::new(&tcp, 0.0),
            Err(WorldError::NonFiniteTcp { .. })
        ));
        let tcp = TcpPose::pointing_down([0.0, -0.5, 0.1]);
        assert!(matches!(
            ToolPose::new(&tcp, 0.2),
            Err(WorldError::GripperWidth { .. })
        ));
        assert!(matches!(
            ToolPose::new(&tcp, -0.01),
            Err(WorldError::GripperWidth { .. })
        ));
    }
}
