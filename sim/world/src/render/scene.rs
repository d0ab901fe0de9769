//! The tabletop as flat-shaded polygons: table, printed marks, objects and the manipulator (the
//! robot's gripper, a human hand or a litter picker).

use glam::{Mat3, Vec3};

use crate::objects::{Footprint, ObjectKind, ObjectState};
use crate::table;
use crate::tool::{
    FINGER_HALF_X_M, FINGER_HALF_Y_M, FINGER_LENGTH_M, FOREARM_LENGTH_M, FOREARM_RADIUS_M,
    HAND_FINGER_HALF_M, HAND_FINGER_LENGTH_M, HAND_PALM_HALF_M, PALM_HALF_M, PICKER_JAW_HALF_M,
    PICKER_JAW_LENGTH_M, PICKER_SHAFT_LENGTH_M, PICKER_SHAFT_RADIUS_M, ToolKind, ToolPose,
    WRIST_LENGTH_M, WRIST_RADIUS_M,
};

/// The floor, seen wherever the table is not.
pub const FLOOR_RGB: [u8; 3] = [70, 72, 78];
const TABLE_RGB: [u8; 3] = [186, 150, 104];
const MARKER_RGB: [u8; 3] = [15, 15, 15];
const RED_GOAL_RGB: [u8; 3] = [215, 35, 35];
const BLUE_GOAL_RGB: [u8; 3] = [35, 70, 215];
const FINGER_RGB: [u8; 3] = [170, 170, 176];
const PALM_RGB: [u8; 3] = [60, 60, 66];
const WRIST_RGB: [u8; 3] = [125, 125, 132];
const SKIN_RGB: [u8; 3] = [224, 172, 138];
const SLEEVE_RGB: [u8; 3] = [58, 88, 150];
const PICKER_JAW_RGB: [u8; 3] = [40, 120, 62];
const PICKER_HEAD_RGB: [u8; 3] = [28, 28, 30];
const PICKER_SHAFT_RGB: [u8; 3] = [190, 195, 205];
/// A human's forearm and a picker's shaft rise from the hand toward the demonstrator, who stands
/// on the robot's side of the table (+y), and upwards.
const ARM_DIRECTION: Vec3 = Vec3::new(0.0, 0.53, 0.848);
/// Fingers of the hand across the tool's x axis, their centres this far apart.
const HAND_FINGER_PITCH_M: f32 = 0.019;
/// Printed marks float this far above the table so depth testing keeps them on top of it.
const DECAL_LIFT_M: f32 = 0.001;
const DECAL_SIDES: usize = 16;
/// The pea is drawn as a prism of this many sides.
pub const PEA_SIDES: usize = 10;
const WRIST_SIDES: usize = 12;
/// Flat shading: a fixed light from above and to the robot's side.
const AMBIENT: f32 = 0.45;
const DIFFUSE: f32 = 0.55;
const LIGHT_DIR: Vec3 = Vec3::new(0.267, 0.356, 0.895);

/// The colour of an object's kind.
pub fn object_rgb(kind: ObjectKind) -> [u8; 3] {
    match kind {
        ObjectKind::BlackBox => [32, 32, 36],
        ObjectKind::RedBox => [190, 30, 35],
        ObjectKind::Towel => [235, 200, 40],
        ObjectKind::Pea => [60, 170, 50],
    }
}

/// A flat polygon: `count` points from `first` in the scene's point list.
#[derive(Debug, Clone, Copy)]
pub struct Face {
    first: usize,
    count: usize,
    pub normal: Vec3,
    /// Shaded colour for the RGB views.
    pub rgb: [u8; 3],
    /// Value in the label image (0 for everything that is not a task object).
    pub label: u8,
}

/// All polygons of one frame; rebuilt each frame into the same storage, so it stops allocating.
#[derive(Debug, Default)]
pub struct Scene {
    points_m: Vec<Vec3>,
    faces: Vec<Face>,
}

impl Scene {
    /// Rebuilds the scene from the objects' poses and the tool.
    pub fn build(&mut self, objects: &[ObjectState], tool: &ToolPose) {
        self.points_m.clear();
        self.faces.clear();
        self.table();
        for object in objects.iter().filter(|o| o.on_table) {
            self.object(object);
        }
        match tool.kind {
            ToolKind::Gripper => self.gripper(tool),
            ToolKind::Hand => self.hand(tool),
            ToolKind::Picker => self.picker(tool),
        }
    }

    /// Each face with its points.
    pub fn faces(&self) -> impl Iterator<Item = (&Face, &[Vec3])> {
        self.faces
            .iter()
            .map(|f| (f, &self.points_m[f.first..f.first + f.count]))
    }

    fn table(&mut self) {
        let centre = Vec3::new(
            (table::TABLE_MIN_X_M + table::TABLE_MAX_X_M) / 2.0,
            (table::TABLE_MIN_Y_M + table::TABLE_MAX_Y_M) / 2.0,
            table::TABLE_Z_M - table::TABLE_THICKNESS_M / 2.0,
        );
        let half = Vec3::new(
            (table::TABLE_MAX_X_M - table::TABLE_MIN_X_M) / 2.0,
            (table::TABLE_MAX_Y_M - table::TABLE_MIN_Y_M) / 2.0,
            table::TABLE_THICKNESS_M / 2.0,
        );
        self.cuboid(centre, Mat3::IDENTITY, half, TABLE_RGB, 0);
        for [x, y] in table::MARKERS_XY_M {
            self.decal(x, y, table::MARKER_RADIUS_M, MARKER_RGB);
        }
        let [rx, ry] = table::RED_GOAL_XY_M;
        self.decal(rx, ry, table::GOAL_RADIUS_M, RED_GOAL_RGB);
        let [bx, by] = table::BLUE_GOAL_XY_M;
        self.decal(bx, by, table::GOAL_RADIUS_M, BLUE_GOAL_RGB);
    }

    fn object(&mut self, object: &ObjectState) {
        let half_z_m = object.kind.height_m() / 2.0;
        let centre = Vec3::new(object.x_m, object.y_m, object.base_z_m + half_z_m);
        let axes = Mat3::from_rotation_z(object.yaw_rad);
        let (rgb, label) = (object_rgb(object.kind), object.kind.label());
        match object.kind.footprint() {
            Footprint::Rect { half_x_m, half_y_m } => self.cuboid(
                centre,
                axes,
                Vec3::new(half_x_m, half_y_m, half_z_m),
                rgb,
                label,
            ),
            Footprint::Disc { radius_m } => {
                self.prism(centre, axes, radius_m, half_z_m, PEA_SIDES, rgb, label)
            }
        }
    }

    /// Two fingers, the palm and the wrist above it, in the tool's frame.
    fn gripper(&mut self, tool: &ToolPose) {
        let axes = tool.rotation;
        for centre in tool.finger_centres_tool() {
            let half = Vec3::new(FINGER_HALF_X_M, FINGER_HALF_Y_M, FINGER_LENGTH_M / 2.0);
            self.cuboid(tool.to_base(centre), axes, half, FINGER_RGB, 0);
        }
        let palm_z_m = -FINGER_LENGTH_M - PALM_HALF_M.z;
        self.cuboid(
            tool.to_base(Vec3::new(0.0, 0.0, palm_z_m)),
            axes,
            PALM_HALF_M,
            PALM_RGB,
            0,
        );
        let wrist_z_m = palm_z_m - PALM_HALF_M.z - WRIST_LENGTH_M / 2.0;
        let wrist = tool.to_base(Vec3::new(0.0, 0.0, wrist_z_m));
        self.prism(
            wrist,
            axes,
            WRIST_RADIUS_M,
            WRIST_LENGTH_M / 2.0,
            WRIST_SIDES,
            WRIST_RGB,
            0,
        );
    }

    /// Four fingers on the tool's +y side facing the thumb on its -y side, their tips at the TCP,
    /// the palm above them and the sleeved forearm rising toward the demonstrator.
    fn hand(&mut self, tool: &ToolPose) {
        let axes = tool.rotation;
        let half_len = HAND_FINGER_LENGTH_M / 2.0;
        let side_y = tool.width_m / 2.0 + HAND_FINGER_HALF_M;
        for k in [-1.5f32, -0.5, 0.5, 1.5] {
            let centre = Vec3::new(k * HAND_FINGER_PITCH_M, side_y, -half_len);
            let half = Vec3::new(HAND_FINGER_HALF_M * 0.9, HAND_FINGER_HALF_M, half_len);
            self.cuboid(tool.to_base(centre), axes, half, SKIN_RGB, 0);
        }
        let thumb_half = Vec3::new(
            HAND_FINGER_HALF_M * 1.2,
            HAND_FINGER_HALF_M,
            half_len * 0.75,
        );
        let thumb = Vec3::new(0.0, -side_y, -thumb_half.z);
        self.cuboid(tool.to_base(thumb), axes, thumb_half, SKIN_RGB, 0);
        let palm_half = Vec3::new(
            HAND_PALM_HALF_M.x,
            HAND_PALM_HALF_M.y.max(side_y + HAND_FINGER_HALF_M),
            HAND_PALM_HALF_M.z,
        );
        let palm_z_m = -HAND_FINGER_LENGTH_M - palm_half.z;
        let palm = tool.to_base(Vec3::new(0.0, 0.0, palm_z_m));
        self.cuboid(palm, axes, palm_half, SKIN_RGB, 0);
        let wrist = tool.to_base(Vec3::new(0.0, 0.0, palm_z_m - palm_half.z));
        self.shaft(wrist, FOREARM_RADIUS_M, FOREARM_LENGTH_M, SLEEVE_RGB);
    }

    /// Two flat jaws closing along the tool's y axis, their tips at the TCP, under the head the
    /// shaft rises from.
    fn picker(&mut self, tool: &ToolPose) {
        let axes = tool.rotation;
        let [jaw_half_x, jaw_half_y] = PICKER_JAW_HALF_M;
        let half = Vec3::new(jaw_half_x, jaw_half_y, PICKER_JAW_LENGTH_M / 2.0);
        for side in [1.0, -1.0] {
            let centre = Vec3::new(0.0, side * (tool.width_m / 2.0 + jaw_half_y), -half.z);
            self.cuboid(tool.to_base(centre), axes, half, PICKER_JAW_RGB, 0);
        }
        let head_half = Vec3::new(
            jaw_half_x * 1.2,
            tool.width_m / 2.0 + 2.0 * jaw_half_y,
            0.015,
        );
        let head_z_m = -PICKER_JAW_LENGTH_M - head_half.z;
        let head = tool.to_base(Vec3::new(0.0, 0.0, head_z_m));
        self.cuboid(head, axes, head_half, PICKER_HEAD_RGB, 0);
        let top = tool.to_base(Vec3::new(0.0, 0.0, head_z_m - head_half.z));
        self.shaft(
            top,
            PICKER_SHAFT_RADIUS_M,
            PICKER_SHAFT_LENGTH_M,
            PICKER_SHAFT_RGB,
        );
    }

    /// A round bar from `base_m` along [`ARM_DIRECTION`]: a forearm or a picker's shaft.
    fn shaft(&mut self, base_m: Vec3, radius_m: f32, length_m: f32, rgb: [u8; 3]) {
        let z = ARM_DIRECTION.normalize();
        let x = Vec3::X.cross(z).normalize();
        let axes = Mat3::from_cols(x, z.cross(x), z);
        let centre = base_m + z * (length_m / 2.0);
        self.prism(centre, axes, radius_m, length_m / 2.0, WRIST_SIDES, rgb, 0);
    }

    /// A flat disc printed on the table.
    fn decal(&mut self, x_m: f32, y_m: f32, radius_m: f32, rgb: [u8; 3]) {
        let z_m = table::TABLE_Z_M + DECAL_LIFT_M;
        let points = (0..DECAL_SIDES).map(|i| {
            let (s, c) = (i as f32 / DECAL_SIDES as f32 * std::f32::consts::TAU).sin_cos();
            Vec3::new(x_m + radius_m * c, y_m + radius_m * s, z_m)
        });
        self.face(points, Vec3::Z, rgb, 0);
    }

    /// A box with unit axes `axes` (columns) and half extents `half_m` along them.
    fn cuboid(&mut self, centre: Vec3, axes: Mat3, half_m: Vec3, rgb: [u8; 3], label: u8) {
        let axis = [
            axes.x_axis * half_m.x,
            axes.y_axis * half_m.y,
            axes.z_axis * half_m.z,
        ];
        for i in 0..3 {
            let (u, v) = (axis[(i + 1) % 3], axis[(i + 2) % 3]);
            for sign in [1.0, -1.0] {
                let c = centre + axis[i] * sign;
                let corners = [c + u + v, c + u - v, c - u - v, c - u + v];
                self.face(corners, axis[i].normalize() * sign, rgb, label);
            }
        }
    }

    /// A regular `sides`-gon prism along the z column of `axes`.
    #[allow(clippy::too_many_arguments)]
    fn prism(
        &mut self,
        centre: Vec3,
        axes: Mat3,
        radius_m: f32,
        half_height_m: f32,
        sides: usize,
        rgb: [u8; 3],
        label: u8,
    ) {
        let up = axes.z_axis * half_height_m;
        let rim = |i: usize| {
            let (s, c) = (i as f32 / sides as f32 * std::f32::consts::TAU).sin_cos();
            (axes.x_axis * c + axes.y_axis * s) * radius_m
        };
        self.face(
            (0..sides).map(|i| centre + up + rim(i)),
            axes.z_axis,
            rgb,
            label,
        );
        self.face(
            (0..sides).map(|i| centre - up + rim(i)),
            -axes.z_axis,
            rgb,
            label,
        );
        for i in 0..sides {
            let (a, b) = (rim(i), rim((i + 1) % sides));
            let quad = [
                centre + up + a,
                centre + up + b,
                centre - up + b,
                centre - up + a,
            ];
            self.face(quad, (a + b).normalize(), rgb, label);
        }
    }

    fn face(
        &mut self,
        points_m: impl IntoIterator<Item = Vec3>,
        normal: Vec3,
        rgb: [u8; 3],
        label: u8,
    ) {
        let first = self.points_m.len();
        self.points_m.extend(points_m);
        let light = AMBIENT + DIFFUSE * normal.dot(LIGHT_DIR).max(0.0);
        let rgb = rgb.map(|c| (c as f32 * light).round().min(255.0) as u8);
        self.faces.push(Face {
            first,
            count: self.points_m.len() - first,
            normal,
            rgb,
            label,
        });
    }
}
