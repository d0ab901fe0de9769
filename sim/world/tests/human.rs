//! Human demonstrations: the hand and picker are drawn where the gripper would be, and each
//! behaviour moves the box the way it says (carried in the air, flicked free, slid in strokes,
//! pushed fast) to its goal.

mod support;

use flowrt_world::human::HumanDemo;
use flowrt_world::{Behavior, ObjectState, TcpPose, ToolKind, World, WorldConfig, WorldError};
use support::{DT_S, world};

/// One frame of a demonstration: the box and the fingertips after the step.
#[derive(Clone, Copy)]
struct Frame {
    object: ObjectState,
    tip_m: [f32; 3],
}

/// Runs a whole demonstration, recording every frame.
fn demonstrate(
    task: u32,
    seed: u64,
    behavior: Behavior,
    tool: ToolKind,
) -> (HumanDemo, Vec<Frame>) {
    let config = WorldConfig {
        task,
        seed,
        ..WorldConfig::default()
    };
    let mut demo = HumanDemo::new(&config, behavior, tool).unwrap();
    let mut frames = Vec::new();
    while demo.step(DT_S).unwrap() {
        let world = demo.world();
        frames.push(Frame {
            object: world.objects()[0],
            tip_m: world.tool().position_m.to_array(),
        });
    }
    (demo, frames)
}

fn speed_m_s(a: &Frame, b: &Frame) -> f32 {
    (b.object.x_m - a.object.x_m).hypot(b.object.y_m - a.object.y_m) / DT_S as f32
}

#[test]
fn every_behaviour_and_tool_takes_the_box_to_its_goal_faster_than_the_robot() {
    let mut durations = Vec::new();
    for behavior in Behavior::ALL {
        for &tool in behavior.tools() {
            for task in [1u32, 2, 3, 4] {
                for seed in 0..3 {
                    let (demo, _) = demonstrate(task, seed, behavior, tool);
                    assert!(
                        demo.world().success(),
                        "{behavior} with the {} failed task {task} seed {seed}: box at {:?} after {:.2} s",
                        tool.name(),
                        demo.world().objects()[0],
                        demo.elapsed_s()
                    );
                    durations.push(demo.elapsed_s());
                }
            }
        }
    }
    let mean_s = durations.iter().sum::<f64>() / durations.len() as f64;
    // The paper's robot demos average 6.61 s, its human ones 2.42 s.
    assert!(mean_s < 5.0, "human demos take {mean_s:.2} s on average");
}

#[test]
fn a_grasped_box_rises_with_the_hand_and_keeps_its_place_in_it() {
    let (_, frames) = demonstrate(1, 4, Behavior::GraspCarry, ToolKind::Hand);
    let lifted: Vec<&Frame> = frames.iter().filter(|f| f.object.base_z_m > 0.03).collect();
    assert!(lifted.len() > 5, "the box was never carried off the table");
    let offset = |f: &Frame| [f.object.x_m - f.tip_m[0], f.object.y_m - f.tip_m[1]];
    let first = offset(lifted[0]);
    for f in &lifted {
        let o = offset(f);
        // The hand turns while carrying, so the offset turns with it; the box stays in the hand.
        assert!(o[0].hypot(o[1]) < first[0].hypot(first[1]) + 0.005);
        assert!(
            (f.tip_m[2] - f.object.base_z_m) < 0.02,
            "box below the fingertips: {:?}",
            f.object
        );
    }
    let travelled = (lifted[lifted.len() - 1].object.x_m - lifted[0].object.x_m).abs();
    assert!(
        travelled > 0.1,
        "the box was lifted but not carried ({travelled} m)"
    );
    assert!(
        frames.last().unwrap().object.base_z_m == 0.0,
        "the box was not set down"
    );
}

#[test]
fn a_flicked_box_slides_on_with_the_hand_away_from_it() {
    let (_, frames) = demonstrate(3, 2, Behavior::Flick, ToolKind::Hand);
    let free_sliding = frames.windows(2).filter(|w| {
        let f = &w[1];
        let gap_m = (f.object.x_m - f.tip_m[0]).hypot(f.object.y_m - f.tip_m[1]);
        speed_m_s(&w[0], f) > 0.2 && (gap_m > 0.1 || f.tip_m[2] > 0.04)
    });
    assert!(
        free_sliding.count() >= 3,
        "the box never slid on its own after a flick"
    );
}

#[test]
fn slides_come_in_strokes_with_the_box_at_rest_between_them() {
    let (_, frames) = demonstrate(1, 0, Behavior::Slide, ToolKind::Hand);
    let moving: Vec<bool> = frames
        .windows(2)
        .map(|w| speed_m_s(&w[0], &w[1]) > 0.01)
        .collect();
    let strokes = moving.windows(2).filter(|w| !w[0] && w[1]).count();
    assert!(
        strokes >= 3,
        "{strokes} strokes: the box should move, stop and move again"
    );
    assert!(
        frames.iter().all(|f| f.object.base_z_m == 0.0),
        "a slid box stays on the table"
    );
}

#[test]
fn fast_pushes_move_the_box_several_times_faster_than_the_robot_pushes() {
    let (_, frames) = demonstrate(3, 1, Behavior::FastPush, ToolKind::Picker);
    let peak = frames
        .windows(2)
        .map(|w| speed_m_s(&w[0], &w[1]))
        .fold(0.0, f32::max);
    // The robot's expert and the world's tests push at about 0.08 m/s.
    assert!(peak > 0.3, "peak box speed {peak} m/s");
}

/// The agent view with `tool` at a pose beside the box.
fn view_with(tool: ToolKind) -> Vec<u8> {
    let mut w = world(1, 0);
    w.set_tool_kind(tool);
    let b = w.objects()[0];
    let tcp = TcpPose::pointing_down([b.x_m as f64 + 0.1, b.y_m as f64, 0.05]);
    w.step(&tcp, 0.04, DT_S).unwrap();
    let mut rgb = vec![0u8; w.agent_rgb_len()];
    w.render_agent_view(&mut rgb).unwrap();
    rgb
}

/// Pixels of `rgb` whose colour appears nowhere in `other`: what a new material adds.
fn new_colours(rgb: &[u8], other: &[u8]) -> usize {
    let known: std::collections::HashSet<&[u8]> = other.chunks_exact(3).collect();
    rgb.chunks_exact(3).filter(|p| !known.contains(p)).count()
}

#[test]
fn hand_and_picker_are_drawn_unlike_the_gripper() {
    let gripper = view_with(ToolKind::Gripper);
    let hand = view_with(ToolKind::Hand);
    let picker = view_with(ToolKind::Picker);
    let differ = |a: &[u8], b: &[u8]| {
        a.chunks_exact(3)
            .zip(b.chunks_exact(3))
            .filter(|(x, y)| x != y)
            .count()
    };
    assert!(
        differ(&gripper, &hand) > 2000
            && differ(&gripper, &picker) > 1000
            && differ(&hand, &picker) > 1000
    );
    // Skin and sleeve, the picker's jaws and shaft: colours the gripper never shows.
    assert!(new_colours(&hand, &gripper) > 300 && new_colours(&picker, &gripper) > 100);
}

#[test]
fn grasps_out_of_reach_and_wild_flicks_are_errors_that_say_why() {
    let mut w: World = world(1, 0);
    let b = w.objects()[0];
    w.step(
        &TcpPose::pointing_down([b.x_m as f64, b.y_m as f64, 0.2]),
        0.08,
        DT_S,
    )
    .unwrap();
    let err = w.grasp(0).unwrap_err();
    assert!(
        matches!(err, WorldError::OutOfReach { index: 0, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("above its top"));
    assert!(matches!(
        w.grasp(3),
        Err(WorldError::NoSuchObject { index: 3, .. })
    ));
    let err = w.flick(0, [5.0, 0.0]).unwrap_err();
    assert!(err.to_string().contains("at most"), "{err}");
    assert!(w.flick(0, [f32::NAN, 0.0]).is_err());
    assert_eq!(w.objects()[0], b, "a refused flick moved the box");
    let task5 = WorldConfig {
        task: 5,
        ..WorldConfig::default()
    };
    let err = HumanDemo::new(&task5, Behavior::Flick, ToolKind::Hand)
        .err()
        .unwrap();
    assert!(matches!(err, WorldError::HumanTask { task: 5 }), "{err}");
}

#[test]
fn a_seed_repeats_its_demonstration_exactly_and_another_seed_varies_it() {
    let run = |seed| {
        let (_, frames) = demonstrate(3, seed, Behavior::Slide, ToolKind::Hand);
        frames
            .iter()
            .map(|f| (f.object.xy_m(), f.tip_m))
            .collect::<Vec<_>>()
    };
    assert_eq!(run(7), run(7));
    assert_ne!(run(7), run(8));
}
