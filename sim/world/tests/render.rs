//! The rendered views look like the tabletop and the label image matches the rendered objects.

mod support;

use flowrt_world::objects::Footprint;
use flowrt_world::render::camera::Camera;
use flowrt_world::render::scene::PEA_SIDES;
use flowrt_world::{
    ObjectKind, ObjectState, Scenario, TcpPose, ViewSize, World, WorldConfig, WorldError,
};
use glam::Vec3;
use support::world;

const W: usize = 640;
const H: usize = 480;
/// A tool pose well away from the objects, so nothing occludes them in the agent view.
const AWAY: [f64; 3] = [0.30, -0.32, 0.35];

fn park(w: &mut World) {
    w.step(&TcpPose::pointing_down(AWAY), 0.0, 1.0 / 30.0)
        .unwrap();
}

/// The object's vertices as the world draws it: a box, or the pea's prism.
fn vertices(object: &ObjectState) -> Vec<Vec3> {
    let (z0, z1) = (object.base_z_m, object.base_z_m + object.kind.height_m());
    let (s, c) = object.yaw_rad.sin_cos();
    let at = |dx: f32, dy: f32, z: f32| {
        Vec3::new(
            object.x_m + c * dx - s * dy,
            object.y_m + s * dx + c * dy,
            z,
        )
    };
    let mut points = Vec::new();
    for z in [z0, z1] {
        match object.kind.footprint() {
            Footprint::Rect { half_x_m, half_y_m } => {
                for (sx, sy) in [(1.0, 1.0), (1.0, -1.0), (-1.0, -1.0), (-1.0, 1.0)] {
                    points.push(at(sx * half_x_m, sy * half_y_m, z));
                }
            }
            Footprint::Disc { radius_m } => {
                for i in 0..PEA_SIDES {
                    let (s, c) = (i as f32 / PEA_SIDES as f32 * std::f32::consts::TAU).sin_cos();
                    points.push(Vec3::new(
                        object.x_m + radius_m * c,
                        object.y_m + radius_m * s,
                        z,
                    ));
                }
            }
        }
    }
    points
}

/// Counter-clockwise convex hull (Andrew's monotone chain) of pixel points.
fn hull(mut points: Vec<(f32, f32)>) -> Vec<(f32, f32)> {
    points.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let cross = |o: (f32, f32), a: (f32, f32), b: (f32, f32)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut chain: Vec<(f32, f32)> = Vec::new();
    for pass in [points.clone(), points.into_iter().rev().collect()] {
        let floor = chain.len();
        for p in pass {
            while chain.len() >= floor + 2
                && cross(chain[chain.len() - 2], chain[chain.len() - 1], p) <= 0.0
            {
                chain.pop();
            }
            chain.push(p);
        }
        chain.pop();
    }
    chain
}

/// An independent label image: each object's projected convex silhouette, painted from the
/// bottom up (the pea on the towel covers it) and then from far to near.
fn silhouettes(camera: &Camera, objects: &[ObjectState]) -> Vec<u8> {
    let mut order: Vec<&ObjectState> = objects.iter().filter(|o| o.on_table).collect();
    let depth = |o: &ObjectState| camera.to_camera(Vec3::new(o.x_m, o.y_m, o.base_z_m)).z;
    order.sort_by(|a, b| {
        a.base_z_m
            .total_cmp(&b.base_z_m)
            .then(depth(b).total_cmp(&depth(a)))
    });
    let mut labels = vec![0u8; W * H];
    for object in order {
        let polygon = hull(
            vertices(object)
                .into_iter()
                .map(|p| camera.project(camera.to_camera(p)))
                .map(|s| (s.x, s.y))
                .collect(),
        );
        for (i, label) in labels.iter_mut().enumerate() {
            let (px, py) = ((i % W) as f32 + 0.5, (i / W) as f32 + 0.5);
            let inside = (0..polygon.len()).all(|k| {
                let (a, b) = (polygon[k], polygon[(k + 1) % polygon.len()]);
                (b.0 - a.0) * (py - a.1) - (b.1 - a.1) * (px - a.0) >= 0.0
            });
            if inside {
                *label = object.kind.label();
            }
        }
    }
    labels
}

fn iou(a: &[u8], b: &[u8], label: u8) -> (f64, usize) {
    let (mut both, mut either) = (0usize, 0usize);
    for (&x, &y) in a.iter().zip(b) {
        both += usize::from(x == label && y == label);
        either += usize::from(x == label || y == label);
    }
    (both as f64 / either.max(1) as f64, either)
}

/// Whether an RGB pixel has the colour of the object the label names, under any face's shading.
fn looks_like(kind: ObjectKind, [r, g, b]: [u8; 3]) -> bool {
    let (r, g, b) = (r as i32, g as i32, b as i32);
    match kind {
        ObjectKind::BlackBox => r.max(g).max(b) < 50,
        ObjectKind::RedBox => r > 2 * g && r > 2 * b,
        ObjectKind::Towel => r > 90 && g > 75 && b < r / 3,
        ObjectKind::Pea => g > r + 20 && g > b + 20,
    }
}

#[test]
fn masks_match_an_independent_rendering_and_the_rgb_colours() {
    for (task, scenario, seed) in [
        (2u32, Scenario::Seen, 0u64),
        (4, Scenario::Unseen, 5),
        (5, Scenario::Seen, 3),
        (5, Scenario::Unseen, 8),
    ] {
        let mut w = World::new(&WorldConfig {
            task,
            scenario,
            seed,
            ..WorldConfig::default()
        })
        .unwrap();
        park(&mut w);
        let mut labels = vec![0u8; w.labels_len()];
        w.render_agent_labels(&mut labels).unwrap();
        let expected = silhouettes(w.agent_camera(), w.objects());
        let mut rgb = vec![0u8; w.agent_rgb_len()];
        w.render_agent_view(&mut rgb).unwrap();
        for object in w.objects() {
            let label = object.kind.label();
            let (score, pixels) = iou(&labels, &expected, label);
            assert!(
                pixels > 50,
                "task {task}: {:?} covers only {pixels} pixels",
                object.kind
            );
            assert!(
                score > 0.95,
                "task {task} seed {seed}: {:?} mask IoU {score:.3}",
                object.kind
            );
            let mismatched = (0..W * H)
                .filter(|&i| {
                    labels[i] == label
                        && !looks_like(object.kind, [rgb[3 * i], rgb[3 * i + 1], rgb[3 * i + 2]])
                })
                .count();
            assert_eq!(
                mismatched, 0,
                "task {task}: {:?} label on pixels of another colour",
                object.kind
            );
        }
        let known: Vec<u8> = w.objects().iter().map(|o| o.kind.label()).collect();
        assert!(labels.iter().all(|l| *l == 0 || known.contains(l)));
    }
}

#[test]
fn the_gripper_occludes_the_mask() {
    let mut w = world(1, 0);
    let b = w.objects()[0];
    let mut clear = vec![0u8; w.labels_len()];
    park(&mut w);
    w.render_agent_labels(&mut clear).unwrap();
    // Hover between the agent camera and the box.
    w.step(
        &TcpPose::pointing_down([b.x_m as f64, b.y_m as f64 - 0.06, 0.12]),
        0.0,
        1.0 / 30.0,
    )
    .unwrap();
    let mut occluded = vec![0u8; w.labels_len()];
    w.render_agent_labels(&mut occluded).unwrap();
    let count = |l: &[u8]| l.iter().filter(|&&v| v == 1).count();
    assert!(
        count(&occluded) < count(&clear),
        "{} !< {}",
        count(&occluded),
        count(&clear)
    );
}

fn pixel(rgb: &[u8], u: usize, v: usize) -> [u8; 3] {
    let i = 3 * (v * W + u);
    [rgb[i], rgb[i + 1], rgb[i + 2]]
}

fn at(camera: &Camera, p: Vec3) -> (usize, usize) {
    let s = camera.project(camera.to_camera(p));
    (s.x as usize, s.y as usize)
}

fn is_table([r, g, b]: [u8; 3]) -> bool {
    r > g && g > b && r > 120
}

#[test]
fn agent_view_shows_floor_table_and_a_dark_box_where_expected() {
    let mut w = world(1, 4);
    park(&mut w);
    let mut rgb = vec![0u8; w.agent_rgb_len()];
    w.render_agent_view(&mut rgb).unwrap();
    let cam = *w.agent_camera();
    let b = w.objects()[0];
    let top = Vec3::new(b.x_m, b.y_m, b.kind.height_m());
    let (u, v) = at(&cam, top);
    assert!(
        looks_like(ObjectKind::BlackBox, pixel(&rgb, u, v)),
        "box top at ({u}, {v}) is {:?}",
        pixel(&rgb, u, v)
    );
    let (u, v) = at(&cam, Vec3::new(0.22, -0.70, 0.0));
    assert!(
        is_table(pixel(&rgb, u, v)),
        "table at ({u}, {v}) is {:?}",
        pixel(&rgb, u, v)
    );
    assert_eq!(
        pixel(&rgb, 2, 2),
        flowrt_world::render::scene::FLOOR_RGB,
        "top-left corner is the floor"
    );
    let (u, v) = at(&cam, Vec3::new(-0.25, -0.55, 0.0));
    let [r, g, bl] = pixel(&rgb, u, v);
    assert!(
        r > 150 && g < 60 && bl < 60,
        "red goal at ({u}, {v}) is {:?}",
        [r, g, bl]
    );
}

#[test]
fn hand_view_shows_the_table_below_the_tool_and_the_gripper_at_the_bottom() {
    let mut w = world(1, 4);
    let b = w.objects()[0];
    // The wrist camera looks at the table 3 cm on the tool's +x side when 10 cm above it.
    w.step(
        &TcpPose::pointing_down([b.x_m as f64 - 0.03, b.y_m as f64, 0.10]),
        0.04,
        1.0 / 30.0,
    )
    .unwrap();
    let mut rgb = vec![0u8; w.hand_rgb_len()];
    w.render_hand_view(&mut rgb).unwrap();
    assert!(
        looks_like(ObjectKind::BlackBox, pixel(&rgb, W / 2, H / 2)),
        "centre is {:?}",
        pixel(&rgb, W / 2, H / 2)
    );
    // Over bare table the centre is table, and the bottom rows show the gripper, grey.
    w.step(&TcpPose::pointing_down([0.2, -0.7, 0.10]), 0.04, 1.0 / 30.0)
        .unwrap();
    w.render_hand_view(&mut rgb).unwrap();
    assert!(
        is_table(pixel(&rgb, W / 2, H / 2)),
        "centre is {:?}",
        pixel(&rgb, W / 2, H / 2)
    );
    let grey = |[r, g, b]: [u8; 3]| r.abs_diff(g) < 10 && g.abs_diff(b) < 12 && r > 20;
    let bottom_grey = (H * 7 / 8..H)
        .flat_map(|v| (0..W).map(move |u| (u, v)))
        .filter(|&(u, v)| grey(pixel(&rgb, u, v)))
        .count();
    assert!(
        bottom_grey > W * H / 40,
        "only {bottom_grey} gripper pixels at the bottom"
    );
}

#[test]
fn buffers_of_the_wrong_size_are_refused_with_the_size_needed() {
    let mut w = world(3, 0);
    let mut short = vec![0u8; W * H * 3 - 1];
    let err = w.render_agent_view(&mut short).unwrap_err();
    assert!(matches!(err, WorldError::BufferSize { expected, .. } if expected == W * H * 3));
    assert!(err.to_string().contains("921600"));
    let mut rgb_sized = vec![0u8; W * H * 3];
    assert!(w.render_agent_labels(&mut rgb_sized).is_err());
    assert!(
        w.step(&TcpPose::pointing_down([0.0, -0.5, 0.1]), 0.0, 0.0)
            .is_err()
    );
}

#[test]
fn each_view_renders_at_its_own_size() {
    let small = ViewSize {
        width_px: 320,
        height_px: 240,
    };
    let config = WorldConfig {
        task: 5,
        hand: small,
        ..WorldConfig::default()
    };
    let mut w = World::new(&config).unwrap();
    w.step(&TcpPose::pointing_down([0.2, -0.7, 0.10]), 0.04, 1.0 / 30.0)
        .unwrap();
    assert_eq!(
        (w.agent_rgb_len(), w.hand_rgb_len(), w.labels_len()),
        (W * H * 3, 320 * 240 * 3, W * H)
    );
    let mut hand = vec![0u8; w.hand_rgb_len()];
    w.render_hand_view(&mut hand).unwrap();
    let centre = 3 * (120 * 320 + 160);
    assert!(is_table([hand[centre], hand[centre + 1], hand[centre + 2]]));
    let mut agent_sized = vec![0u8; w.agent_rgb_len()];
    assert!(w.render_hand_view(&mut agent_sized).is_err());
    w.render_agent_view(&mut agent_sized).unwrap();
}
