//! Where the table and its printed marks sit in the UR base frame, so the servo's workspace can match.
//!
//! The robot stands at the base-frame origin behind the table's near edge (y = -0.30 m); the table
//! extends away from it along -y. The table surface is the plane z = 0 of the base frame, so a TCP
//! height is directly its height above the table. Every point of the surface lies within 0.9 m of
//! the base, inside a UR5e's 0.85 m reach for the marks and start area that matter.

/// Table surface height in the base frame.
pub const TABLE_Z_M: f32 = 0.0;
/// Table edges in the base frame: x from -0.35 to 0.35 m, y from -0.80 to -0.30 m.
pub const TABLE_MIN_X_M: f32 = -0.35;
pub const TABLE_MAX_X_M: f32 = 0.35;
pub const TABLE_MIN_Y_M: f32 = -0.80;
pub const TABLE_MAX_Y_M: f32 = -0.30;
/// Thickness of the table top, drawn below the surface so its front edge is visible.
pub const TABLE_THICKNESS_M: f32 = 0.03;

/// The region the servo config's workspace box should cover: the table surface plus a margin.
pub const WORKSPACE_MIN_X_M: f32 = -0.40;
pub const WORKSPACE_MAX_X_M: f32 = 0.40;
pub const WORKSPACE_MIN_Y_M: f32 = -0.80;
pub const WORKSPACE_MAX_Y_M: f32 = -0.30;
pub const WORKSPACE_MIN_Z_M: f32 = 0.0;
pub const WORKSPACE_MAX_Z_M: f32 = 0.40;

/// The eight black start markers: two rows of four in the middle of the table.
pub const MARKERS_XY_M: [[f32; 2]; 8] = [
    [-0.075, -0.50],
    [-0.025, -0.50],
    [0.025, -0.50],
    [0.075, -0.50],
    [-0.075, -0.60],
    [-0.025, -0.60],
    [0.025, -0.60],
    [0.075, -0.60],
];
pub const MARKER_RADIUS_M: f32 = 0.01;

/// The red (left, -x) and blue (right, +x) goal points; "left" is left in the agent view too.
pub const RED_GOAL_XY_M: [f32; 2] = [-0.25, -0.55];
pub const BLUE_GOAL_XY_M: [f32; 2] = [0.25, -0.55];
pub const GOAL_RADIUS_M: f32 = 0.015;
/// A box whose centre is this close to its goal point has reached it.
pub const SUCCESS_RADIUS_M: f32 = 0.03;

/// Whether a point of the base frame's xy plane lies over the table top.
pub fn on_table(xy_m: [f32; 2]) -> bool {
    (TABLE_MIN_X_M..=TABLE_MAX_X_M).contains(&xy_m[0])
        && (TABLE_MIN_Y_M..=TABLE_MAX_Y_M).contains(&xy_m[1])
}

/// How far a point over the table is from the nearest edge (0 when off the table).
pub fn distance_to_edge_m(xy_m: [f32; 2]) -> f32 {
    if !on_table(xy_m) {
        return 0.0;
    }
    let [x, y] = xy_m;
    (x - TABLE_MIN_X_M)
        .min(TABLE_MAX_X_M - x)
        .min(y - TABLE_MIN_Y_M)
        .min(TABLE_MAX_Y_M - y)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn marks_lie_on_the_table_within_reach() {
        let ur5e_reach_m = 0.85;
        for xy in MARKERS_XY_M.iter().chain([&RED_GOAL_XY_M, &BLUE_GOAL_XY_M]) {
            assert!(on_table(*xy));
            assert!(xy[0].hypot(xy[1]) < ur5e_reach_m, "{xy:?} out of reach");
        }
    }

    #[test]
    fn edge_distance_is_zero_off_the_table_and_positive_on_it() {
        assert_eq!(distance_to_edge_m([TABLE_MIN_X_M - 0.01, -0.5]), 0.0);
        assert!((distance_to_edge_m([TABLE_MIN_X_M + 0.05, -0.55]) - 0.05).abs() < 1e-6);
    }
}
