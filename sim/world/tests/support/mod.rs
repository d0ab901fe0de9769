//! Scripted tool motions shared by the world's tests.

#![allow(dead_code)] // each test file uses its own subset

use flowrt_world::{ObjectState, TcpPose, World, WorldConfig};

/// The camera period the camera service steps the world with.
pub const DT_S: f64 = 1.0 / 30.0;
/// Tool speed of the scripted pushes: a moderate human-demo pace.
pub const SPEED_M_S: f64 = 0.08;
/// Gripper opening for pushing a box's 6 cm face with both fingers.
pub const PUSH_WIDTH_M: f64 = 0.03;

pub fn world(task: u32, seed: u64) -> World {
    World::new(&WorldConfig {
        task,
        seed,
        ..WorldConfig::default()
    })
    .expect("valid config")
}

/// Moves the pointing-down tool in a straight line from `from` to `to` (x, y, z in metres) at
/// [`SPEED_M_S`], calling `each` after every step.
pub fn move_tool(
    world: &mut World,
    from: [f64; 3],
    to: [f64; 3],
    width_m: f64,
    mut each: impl FnMut(&mut World),
) {
    let length_m =
        ((to[0] - from[0]).powi(2) + (to[1] - from[1]).powi(2) + (to[2] - from[2]).powi(2)).sqrt();
    let steps = ((length_m / (SPEED_M_S * DT_S)).ceil() as usize).max(1);
    for k in 1..=steps {
        let t = k as f64 / steps as f64;
        let p = [0, 1, 2].map(|i| from[i] + (to[i] - from[i]) * t);
        world
            .step(&TcpPose::pointing_down(p), width_m, DT_S)
            .expect("valid step");
        each(world);
    }
}

/// Holds the tool still at `at` for `seconds`.
pub fn hold_tool(world: &mut World, at: [f64; 3], width_m: f64, seconds: f64) {
    for _ in 0..(seconds / DT_S).ceil() as usize {
        world
            .step(&TcpPose::pointing_down(at), width_m, DT_S)
            .expect("valid step");
    }
}

/// The planar point `distance_m` before `object` along the unit direction `dir`, at height `z_m`.
pub fn behind(object: &ObjectState, dir: [f64; 2], distance_m: f64, z_m: f64) -> [f64; 3] {
    [
        object.x_m as f64 - dir[0] * distance_m,
        object.y_m as f64 - dir[1] * distance_m,
        z_m,
    ]
}

pub fn unit(from: [f64; 2], to: [f64; 2]) -> [f64; 2] {
    let (dx, dy) = (to[0] - from[0], to[1] - from[1]);
    let n = dx.hypot(dy);
    [dx / n, dy / n]
}

pub fn moved_m(a: &ObjectState, b: &ObjectState) -> f32 {
    (a.x_m - b.x_m).hypot(a.y_m - b.y_m)
}
