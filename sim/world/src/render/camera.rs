//! Pinhole cameras: the fixed agent view over the table and the hand view mounted on the TCP.

use glam::{Mat3, Vec3};

use crate::tool::ToolPose;

/// Points nearer the camera than this are clipped away.
pub const NEAR_M: f32 = 0.01;

/// The agent camera stands beyond the table's far edge, looking back at the robot over the table,
/// so the red (-x) goal is on the image's left and the blue one on its right.
pub const AGENT_EYE_M: Vec3 = Vec3::new(0.0, -1.12, 0.55);
pub const AGENT_TARGET_M: Vec3 = Vec3::new(0.0, -0.54, 0.0);
pub const AGENT_VFOV_RAD: f32 = 50.0 * std::f32::consts::PI / 180.0;

/// The wrist camera sits beside the wrist on its +x side, off the fingers' closing axis so it
/// sees both fingers, and looks down at the table on that side, the gripper at the image's bottom
/// (tool frame). It sees what lies on the tool's +x side: yaw the tool to look ahead of a push.
pub const HAND_EYE_TOOL_M: Vec3 = Vec3::new(0.075, 0.0, -0.11);
pub const HAND_TARGET_TOOL_M: Vec3 = Vec3::new(0.03, 0.0, 0.10);
pub const HAND_VFOV_RAD: f32 = 65.0 * std::f32::consts::PI / 180.0;

/// A pinhole camera in OpenCV's convention: x right, y down, z forward.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub eye_m: Vec3,
    /// Rows are the camera's right, down and forward axes in the base frame.
    world_to_camera: Mat3,
    pub fx_px: f32,
    pub fy_px: f32,
    pub cx_px: f32,
    pub cy_px: f32,
}

impl Camera {
    /// A camera at `eye_m` looking at `target_m`, image-down as close to `down_hint` as it can be.
    pub fn look_at(
        eye_m: Vec3,
        target_m: Vec3,
        down_hint: Vec3,
        vfov_rad: f32,
        width_px: u32,
        height_px: u32,
    ) -> Self {
        let forward = (target_m - eye_m).normalize();
        let right = down_hint.cross(forward).normalize();
        let down = forward.cross(right);
        let f_px = height_px as f32 / 2.0 / (vfov_rad / 2.0).tan();
        Camera {
            eye_m,
            world_to_camera: Mat3::from_cols(right, down, forward).transpose(),
            fx_px: f_px,
            fy_px: f_px,
            cx_px: width_px as f32 / 2.0,
            cy_px: height_px as f32 / 2.0,
        }
    }

    /// The fixed agent-view camera.
    pub fn agent(width_px: u32, height_px: u32) -> Self {
        Camera::look_at(
            AGENT_EYE_M,
            AGENT_TARGET_M,
            Vec3::NEG_Z,
            AGENT_VFOV_RAD,
            width_px,
            height_px,
        )
    }

    /// The hand-view camera of a tool at `tool`; the gripper shows in the lower part of its image.
    pub fn hand(tool: &ToolPose, width_px: u32, height_px: u32) -> Self {
        let eye_m = tool.to_base(HAND_EYE_TOOL_M);
        let target_m = tool.to_base(HAND_TARGET_TOOL_M);
        let down_hint = tool.rotation * Vec3::NEG_Z;
        Camera::look_at(
            eye_m,
            target_m,
            down_hint,
            HAND_VFOV_RAD,
            width_px,
            height_px,
        )
    }

    /// A base-frame point in camera coordinates.
    pub fn to_camera(&self, point_m: Vec3) -> Vec3 {
        self.world_to_camera * (point_m - self.eye_m)
    }

    /// Pixel coordinates (x, y) and inverse depth of a camera-frame point in front of the camera.
    pub fn project(&self, p_cam: Vec3) -> Vec3 {
        let inv_z = 1.0 / p_cam.z;
        Vec3::new(
            self.fx_px * p_cam.x * inv_z + self.cx_px,
            self.fy_px * p_cam.y * inv_z + self.cy_px,
            inv_z,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::table;
    use crate::tool::{TcpPose, ToolPose};

    fn pixel(cam: &Camera, p: Vec3) -> (f32, f32) {
        let s = cam.project(cam.to_camera(p));
        (s.x, s.y)
    }

    #[test]
    fn agent_view_sees_the_whole_table_with_red_goal_on_the_left() {
        let cam = Camera::agent(640, 480);
        for x in [table::TABLE_MIN_X_M, table::TABLE_MAX_X_M] {
            for y in [table::TABLE_MIN_Y_M, table::TABLE_MAX_Y_M] {
                let (u, v) = pixel(&cam, Vec3::new(x, y, 0.0));
                assert!(
                    (0.0..640.0).contains(&u) && (0.0..480.0).contains(&v),
                    "corner ({x}, {y}) at ({u}, {v})"
                );
            }
        }
        let (red_u, _) = pixel(
            &cam,
            Vec3::new(table::RED_GOAL_XY_M[0], table::RED_GOAL_XY_M[1], 0.0),
        );
        let (blue_u, _) = pixel(
            &cam,
            Vec3::new(table::BLUE_GOAL_XY_M[0], table::BLUE_GOAL_XY_M[1], 0.0),
        );
        assert!(red_u < 320.0 && blue_u > 320.0);
        // The near edge of the table (robot side) is higher in the image than the far edge.
        let (_, near_v) = pixel(&cam, Vec3::new(0.0, table::TABLE_MAX_Y_M, 0.0));
        let (_, far_v) = pixel(&cam, Vec3::new(0.0, table::TABLE_MIN_Y_M, 0.0));
        assert!(near_v < far_v);
    }

    #[test]
    fn hand_view_sees_the_fingertips_below_the_image_centre() {
        let tool = ToolPose::new(&TcpPose::pointing_down([0.0, -0.5, 0.1]), 0.04).unwrap();
        let cam = Camera::hand(&tool, 640, 480);
        let (u, v) = pixel(&cam, tool.position_m);
        assert!(
            (u - 320.0).abs() < 2.0 && v > 240.0 && v < 480.0,
            "fingertips at ({u}, {v})"
        );
    }
}
