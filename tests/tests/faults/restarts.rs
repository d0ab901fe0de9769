//! Restart safety against what a real controller keeps: UR's RTDE input registers hold their last
//! values across RTDE sessions and programs, so a servo that died mid-motion leaves servoL and its
//! last target behind for whatever runs next.

use std::time::Duration;

use flowrt_runtime::msg::EventKind;
use flowrt_runtime::rtde::dashboard::Dashboard;
use flowrt_runtime::time::now_ns;
use flowrt_tests::fault::{
    Reaction, assert_holds_where_it_stands, moving_after, moving_rig, one_at_a_time,
};
use flowrt_tests::servo::{distance, position};

/// Fastest the arm may move while the restarted servo holds an arm at rest `[m/s]`: 0 measured
/// here; heading back toward the old target for one watchdog period it reached 0.018.
const HOLD_M_S: f64 = 0.002;

/// Fault: kill -9 of flowrt-servo while the arm moves, the program then stopped and the arm
/// jogged on the pendant (joint 0 by 0.1 rad, about 5 cm at the TCP), the servo started again.
/// Expected: the registers still say servoL toward the dead session's target, but the restarted
/// program starts with its watchdog expired and the servo writes `Stop` at the measured pose
/// before uploading it: the arm stays where it was jogged to until a fresh chunk moves it from
/// there. Measures: the fastest arm motion between the restart and the first fresh chunk.
#[test]
fn a_restarted_servo_never_moves_the_arm_toward_the_dead_sessions_target() {
    let _one = one_at_a_time();
    let (mut rig, mut producer, watch) = moving_rig("restart_jog", &[]);
    let before_kill = rig.newest().tcp_pose;
    let t0 = rig.kill9_servo();
    watch.at_rest_after(t0, Duration::from_secs(5));

    // At the pendant: stop the program, jog.
    Dashboard::connect(rig.sim.dashboard, Duration::from_secs(2))
        .and_then(|mut d| d.stop())
        .expect("stopping the program on the dashboard");
    assert_eq!(rig.sim.control("jog 0.1 0 0 0 0 0"), "ok");
    // Past the poll that saw the jog's jump.
    std::thread::sleep(Duration::from_millis(200));
    let restart_ns = now_ns();

    producer.answering = false;
    rig.start_servo();
    let ready_ns = rig.of(EventKind::Ready).last().unwrap().t_ns;
    rig.run_for(Duration::from_millis(1500), Some(&mut producer));
    let held = watch.max_speed(restart_ns, now_ns());
    println!("restart after a jog: arm speed at most {held} m/s until a fresh chunk");
    assert!(
        held < HOLD_M_S,
        "the restarted servo moved the arm at {held} m/s"
    );
    let holding = assert_holds_where_it_stands(&rig, ready_ns);
    let jogged_m = distance(position(&holding[0].state.tcp_pose), position(&before_kill));
    assert!(jogged_m > 0.03, "the jog moved the TCP only {jogged_m} m");
    Reaction::new(
        "kill -9 flowrt-servo, arm jogged, servo restarted",
        "faults/restarts.rs: a_restarted_servo_never_moves_the_arm_toward_the_dead_sessions_target",
    )
    .expected("no motion toward the dead session's target; the restarted servo holds the jogged pose until a fresh chunk")
    .detail(format!("held within {held:.4} m/s after a {:.0} mm jog", jogged_m * 1e3))
    .append();

    producer.answering = true;
    rig.until(
        Duration::from_secs(10),
        "motion on fresh chunks",
        Some(&mut producer),
        |o| moving_after(o, ready_ns),
    );
    assert!(rig.stop().success());
}
