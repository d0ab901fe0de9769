//! The tabletop's physics as the tasks need it: contact only when pushed, pushes carry the box,
//! the obstacle blocks, objects leave the table only over an edge, the towel carries the pea.

mod support;

use flowrt_world::table::{BLUE_GOAL_XY_M, RED_GOAL_XY_M, TABLE_MIN_X_M};
use support::{DT_S, PUSH_WIDTH_M, behind, hold_tool, move_tool, moved_m, unit, world};

/// Box half length along x plus finger half thickness: where the fingers touch its short face.
const CONTACT_OFFSET_M: f64 = 0.045 + 0.011;

#[test]
fn the_box_moves_only_when_the_tool_is_low_enough_to_touch_it() {
    let mut w = world(1, 3);
    let start = w.objects()[0];
    let (x, y) = (start.x_m as f64, start.y_m as f64);
    // Straight through the box, but above its 3.5 cm top: nothing moves.
    move_tool(
        &mut w,
        [x + 0.15, y, 0.05],
        [x - 0.15, y, 0.05],
        0.0,
        |_| {},
    );
    hold_tool(&mut w, [x - 0.15, y, 0.05], 0.0, 1.0);
    assert_eq!(w.objects()[0], start, "the box moved without contact");
    // Low, but passing 2 cm beside it: still nothing.
    move_tool(
        &mut w,
        [x + 0.15, y + 0.07, 0.01],
        [x - 0.15, y + 0.07, 0.01],
        0.0,
        |_| {},
    );
    assert_eq!(
        w.objects()[0],
        start,
        "the box moved when the tool passed beside it"
    );
    // Low and through it: it moves.
    move_tool(
        &mut w,
        [x + 0.15, y, 0.01],
        [x + 0.02, y, 0.01],
        PUSH_WIDTH_M,
        |_| {},
    );
    assert!(
        moved_m(&w.objects()[0], &start) > 0.05,
        "a push did not move the box: {:?}",
        w.objects()[0]
    );
}

#[test]
fn pushing_from_behind_carries_the_box_to_its_goal() {
    for (task, goal) in [(1u32, RED_GOAL_XY_M), (3, BLUE_GOAL_XY_M)] {
        for seed in 0..4 {
            let mut w = world(task, seed);
            let start = w.objects()[0];
            let dir = unit(
                [start.x_m as f64, start.y_m as f64],
                [goal[0] as f64, goal[1] as f64],
            );
            let goal_tool = [
                goal[0] as f64 - dir[0] * CONTACT_OFFSET_M,
                goal[1] as f64 - dir[1] * CONTACT_OFFSET_M,
                0.01,
            ];
            let approach = behind(&start, dir, CONTACT_OFFSET_M + 0.04, 0.05);
            move_tool(
                &mut w,
                approach,
                [approach[0], approach[1], 0.01],
                PUSH_WIDTH_M,
                |_| {},
            );
            let initial_m = w.distance_to_goal_m();
            let mut last_m = initial_m;
            let mut steps_closer = 0;
            move_tool(
                &mut w,
                [approach[0], approach[1], 0.01],
                goal_tool,
                PUSH_WIDTH_M,
                |w| {
                    let now_m = w.distance_to_goal_m();
                    steps_closer += usize::from(now_m < last_m);
                    last_m = now_m;
                },
            );
            // Lift off and let the box settle.
            move_tool(
                &mut w,
                goal_tool,
                [goal_tool[0], goal_tool[1], 0.1],
                PUSH_WIDTH_M,
                |_| {},
            );
            hold_tool(&mut w, [goal_tool[0], goal_tool[1], 0.1], PUSH_WIDTH_M, 0.5);
            let final_m = w.distance_to_goal_m();
            assert!(
                w.success(),
                "task {task} seed {seed}: box ended {final_m:.3} m from its goal (started {initial_m:.3} m): {:?}",
                w.objects()[0]
            );
            assert!(
                steps_closer > 20,
                "task {task} seed {seed}: only {steps_closer} steps brought it closer"
            );
        }
    }
}

#[test]
fn the_box_never_passes_through_the_red_box() {
    for seed in 0..4 {
        let mut w = world(2, seed);
        let (start, obstacle) = (w.objects()[0], w.objects()[1]);
        // Straight at the obstacle and on, as if it were not there.
        let dir = unit(
            [start.x_m as f64, start.y_m as f64],
            [obstacle.x_m as f64, obstacle.y_m as f64],
        );
        let from = behind(&start, dir, CONTACT_OFFSET_M + 0.03, 0.01);
        let to = [TABLE_MIN_X_M as f64 + 0.12, from[1] + dir[1] * 0.1, 0.01];
        let mut deepest_m = 0.0f32;
        move_tool(&mut w, from, to, PUSH_WIDTH_M, |w| {
            deepest_m = deepest_m.max(w.overlap_m(0, 1))
        });
        assert!(
            deepest_m < 0.004,
            "seed {seed}: the boxes overlapped by {deepest_m} m"
        );
        // The red box was in the way, so it was pushed too: the black one never got past it.
        let (black, red) = (w.objects()[0], w.objects()[1]);
        assert!(
            red.x_m < obstacle.x_m - 0.02,
            "seed {seed}: the red box did not block: {red:?}"
        );
        assert!(
            black.x_m > red.x_m,
            "seed {seed}: the black box passed the red box: {black:?} {red:?}"
        );
    }
}

#[test]
fn a_box_leaves_the_table_only_when_pushed_over_an_edge() {
    let mut w = world(1, 0);
    let start = w.objects()[0];
    let y = start.y_m as f64;
    // A hard push that stops short of the edge: the box slides on a little and stops on the table.
    let stop_x = TABLE_MIN_X_M as f64 + 0.15;
    move_tool(
        &mut w,
        [start.x_m as f64 + 0.09, y, 0.01],
        [stop_x, y, 0.01],
        PUSH_WIDTH_M,
        |_| {},
    );
    move_tool(
        &mut w,
        [stop_x, y, 0.01],
        [stop_x, y, 0.2],
        PUSH_WIDTH_M,
        |_| {},
    );
    hold_tool(&mut w, [stop_x, y, 0.2], PUSH_WIDTH_M, 3.0);
    let rested = w.objects()[0];
    assert!(
        rested.on_table,
        "the box fell without being pushed off: {rested:?}"
    );
    hold_tool(&mut w, [stop_x, y, 0.2], PUSH_WIDTH_M, 1.0);
    assert_eq!(
        w.objects()[0],
        rested,
        "the box kept sliding after the push"
    );
    // Pushed on over the edge: it falls and the task cannot succeed any more.
    let past_x = TABLE_MIN_X_M as f64 - 0.02;
    let from = [
        rested.x_m as f64 + CONTACT_OFFSET_M + 0.02,
        rested.y_m as f64,
        0.2,
    ];
    move_tool(&mut w, from, [from[0], from[1], 0.01], PUSH_WIDTH_M, |_| {});
    move_tool(
        &mut w,
        [from[0], from[1], 0.01],
        [past_x, from[1], 0.01],
        PUSH_WIDTH_M,
        |_| {},
    );
    assert!(
        !w.objects()[0].on_table,
        "the box stayed on the table past the edge: {:?}",
        w.objects()[0]
    );
    assert!(!w.success() && w.distance_to_goal_m().is_infinite());
}

#[test]
fn wiping_drags_the_towel_with_the_pea_on_it_off_the_table() {
    let mut w = world(5, 2);
    let (towel, pea) = (w.objects()[0], w.objects()[1]);
    let offset = (pea.x_m - towel.x_m, pea.y_m - towel.y_m);
    // Hovering over the towel or sliding just above it moves nothing.
    let grip = [towel.x_m as f64 + 0.06, towel.y_m as f64, 0.006];
    move_tool(&mut w, [grip[0], grip[1], 0.1], grip, 0.0, |_| {});
    move_tool(&mut w, grip, [grip[0], grip[1] + 0.04, 0.006], 0.0, |_| {});
    assert_eq!(
        (w.objects()[0], w.objects()[1]),
        (towel, pea),
        "the towel moved without being pressed"
    );
    // Press onto its +x side and wipe towards the -x edge.
    let pressed = [grip[0], grip[1] + 0.04, 0.002];
    move_tool(
        &mut w,
        [grip[0], grip[1] + 0.04, 0.006],
        pressed,
        0.0,
        |_| {},
    );
    let mut carried_within_m = 0.0f32;
    let target = [TABLE_MIN_X_M as f64 + 0.02, pressed[1], 0.002];
    move_tool(&mut w, pressed, target, 0.0, |w| {
        let (t, p) = (w.objects()[0], w.objects()[1]);
        if t.on_table && p.on_table {
            let drift = ((p.x_m - t.x_m) - offset.0).hypot((p.y_m - t.y_m) - offset.1);
            carried_within_m = carried_within_m.max(drift);
        }
    });
    assert!(
        carried_within_m < 0.002,
        "the pea slid {carried_within_m} m on the towel"
    );
    assert!(
        !w.objects()[1].on_table,
        "the pea is still on the table: {:?}",
        w.objects()
    );
    assert!(w.success());
    assert_eq!(w.distance_to_goal_m(), 0.0);
}

#[test]
fn nothing_moves_while_the_tool_waits_above_the_table() {
    for task in 1..=5 {
        let mut w = world(task, 7);
        let start = w.objects().to_vec();
        hold_tool(&mut w, [0.0, -0.55, 0.15], 0.085, 5.0);
        assert_eq!(w.objects(), start.as_slice(), "task {task}");
        assert!(!w.success(), "task {task} succeeded by itself");
    }
    let _ = DT_S;
}

#[test]
fn a_tool_jump_across_the_box_pushes_it_instead_of_passing_through() {
    for seed in 0..4 {
        let mut w = world(1, seed);
        let start = w.objects()[0];
        let (x, y) = (start.x_m as f64, start.y_m as f64);
        hold_tool(&mut w, [x + 0.2, y, 0.01], PUSH_WIDTH_M, DT_S);
        // 40 cm in one camera period: 12 m/s, a jump of the commanded pose.
        let end_x = x - 0.2;
        hold_tool(&mut w, [end_x, y, 0.01], PUSH_WIDTH_M, DT_S);
        let b = w.objects()[0];
        assert!(
            !b.on_table || (b.x_m as f64) < end_x - 0.04,
            "seed {seed}: the tool passed through the box: {b:?}"
        );
    }
}

#[test]
fn lowering_the_tool_onto_the_box_does_not_fling_it() {
    for seed in 0..4 {
        let mut w = world(1, seed);
        let start = w.objects()[0];
        let above = [start.x_m as f64 + 0.01, start.y_m as f64, 0.10];
        move_tool(
            &mut w,
            above,
            [above[0], above[1], 0.01],
            PUSH_WIDTH_M,
            |_| {},
        );
        hold_tool(&mut w, [above[0], above[1], 0.01], PUSH_WIDTH_M, 1.0);
        let b = w.objects()[0];
        assert!(
            b.on_table && moved_m(&b, &start) < 0.06,
            "seed {seed}: {b:?}"
        );
    }
}
