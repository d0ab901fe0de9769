//! The same seed and the same robot motion give the same frames and masks, byte for byte.

mod support;

use support::{PUSH_WIDTH_M, move_tool, world};

/// Pushes through the task's first object along a scripted path (down, across, up), rendering
/// both views and the labels every third step; returns all of them concatenated.
fn record(task: u32, seed: u64) -> Vec<u8> {
    let mut w = world(task, seed);
    let start = w.objects()[0];
    let (x, y) = (start.x_m as f64, start.y_m as f64);
    let path = [
        [x + 0.10, y + 0.01, 0.10],
        [x + 0.10, y + 0.01, 0.003],
        [x - 0.20, y - 0.02, 0.003],
        [x - 0.20, y - 0.02, 0.10],
    ];
    let (mut frames, mut step) = (Vec::new(), 0);
    let mut agent = vec![0u8; w.agent_rgb_len()];
    let mut hand = vec![0u8; w.hand_rgb_len()];
    let mut labels = vec![0u8; w.labels_len()];
    for leg in path.windows(2) {
        move_tool(&mut w, leg[0], leg[1], PUSH_WIDTH_M, |w| {
            step += 1;
            if step % 3 == 0 {
                w.render_agent_view(&mut agent).unwrap();
                frames.extend_from_slice(&agent);
                w.render_hand_view(&mut hand).unwrap();
                frames.extend_from_slice(&hand);
                w.render_agent_labels(&mut labels).unwrap();
                frames.extend_from_slice(&labels);
            }
        });
    }
    assert_ne!(
        w.objects()[0],
        start,
        "task {task}: the scripted push missed"
    );
    frames
}

#[test]
fn same_seed_and_motion_give_identical_frames_and_masks() {
    for task in [2u32, 5] {
        let a = record(task, 11);
        let b = record(task, 11);
        assert_eq!(a.len(), b.len());
        let first_difference = a.iter().zip(&b).position(|(p, q)| p != q);
        assert_eq!(first_difference, None, "task {task}: two runs differ");
        assert_ne!(
            a,
            record(task, 12),
            "task {task}: another seed gave the same frames"
        );
    }
}
