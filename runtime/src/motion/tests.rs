//! Behaviour of the Cartesian interpolator: due times, lag, limits, stops and rotation wrap.

use glam::{DQuat, DVec3};
use proptest::prelude::*;

use super::*;

const PERIOD_NS: u64 = 2_000_000;
const DT_S: f64 = 0.002;

fn limits() -> MotionLimits {
    MotionLimits {
        max_velocity_m_s: 0.25,
        max_acceleration_m_s2: 2.0,
        max_jerk_m_s3: 40.0,
        max_angular_velocity_rad_s: 1.0,
        max_angular_acceleration_rad_s2: 8.0,
        max_angular_jerk_rad_s3: 160.0,
    }
}

fn start() -> TcpPose {
    TcpPose::from_ur([0.4, -0.1, 0.3, 0.0, 3.0, 0.0])
}

fn target(pose: TcpPose, due_ns: u64) -> CartesianTarget {
    CartesianTarget {
        pose,
        twist: TcpTwist::default(),
        due_ns,
    }
}

/// Angle between two orientations `[rad]`.
fn angle(a: DQuat, b: DQuat) -> f64 {
    rotation::log(a * b.inverse()).length()
}

#[test]
fn waypoint_is_reached_at_its_due_time_not_before() {
    let mut interp = CartesianInterpolator::new(&limits(), PERIOD_NS, start()).unwrap();
    let mut goal = start();
    goal.position_m += DVec3::new(0.02, -0.01, 0.005);
    goal.orientation = rotation::exp(DVec3::new(0.05, 0.0, -0.1)) * goal.orientation;
    interp.track(&target(goal, 400_000_000), 0);
    for tick in 1..=200 {
        let step = interp.update();
        assert_eq!(step.lag_ns, 0);
        let dist = (step.pose.position_m - goal.position_m).length();
        if tick < 200 {
            assert_eq!(
                step.result,
                RuckigResult::Working,
                "reached early at tick {tick}"
            );
            if tick == 100 {
                assert!(dist > 1e-3, "only {dist} m left halfway");
            }
        } else {
            assert!(dist < 1e-9, "{dist} m off at the due time");
            assert!(angle(step.pose.orientation, goal.orientation) < 1e-9);
        }
    }
}

#[test]
fn unreachable_due_time_arrives_as_soon_as_limits_allow_and_reports_the_lag() {
    let mut interp = CartesianInterpolator::new(&limits(), PERIOD_NS, start()).unwrap();
    let mut goal = start();
    goal.position_m.x += 0.2; // >= 0.8 s at 0.25 m/s, due in 0.1 s
    interp.track(&target(goal, 100_000_000), 0);
    let first = interp.update();
    assert!(first.lag_ns > 700_000_000, "lag {} ns", first.lag_ns);
    let arrival_ns = 100_000_000 + first.lag_ns;
    let mut finished_ns = None;
    for tick in 2..2000u64 {
        if interp.update().result == RuckigResult::Finished {
            finished_ns = Some(tick * PERIOD_NS);
            break;
        }
    }
    let finished_ns = finished_ns.expect("never arrived");
    assert!(
        finished_ns.abs_diff(arrival_ns) <= 2 * PERIOD_NS,
        "{finished_ns} vs {arrival_ns}"
    );
}

#[test]
fn same_target_every_cycle_does_not_replan() {
    let mut interp = CartesianInterpolator::new(&limits(), PERIOD_NS, start()).unwrap();
    let mut goal = start();
    goal.position_m.z += 0.01;
    let t = target(goal, 300_000_000);
    let mut positions = Vec::new();
    for tick in 0..150u64 {
        interp.track(&t, tick * PERIOD_NS);
        positions.push(interp.update().pose.position_m);
    }
    let last = *positions.last().unwrap();
    assert!(
        (last - goal.position_m).length() < 1e-9,
        "due time drifted: {last}"
    );
}

#[test]
fn controlled_stop_ends_at_rest_within_limits() {
    let lim = limits();
    let mut interp = CartesianInterpolator::new(&lim, PERIOD_NS, start()).unwrap();
    let mut goal = start();
    goal.position_m.y += 0.5;
    interp.track(&target(goal, 0), 0);
    for _ in 0..500 {
        interp.update();
    }
    assert!(interp.twist().linear_m_s.y > 0.2, "not at speed");
    interp.stop();
    let mut prev = interp.twist().linear_m_s;
    let mut result = RuckigResult::Working;
    for _ in 0..1000 {
        let step = interp.update();
        let dv = (step.twist.linear_m_s - prev).abs().max_element();
        assert!(
            dv <= lim.max_acceleration_m_s2 * DT_S * (1.0 + 1e-9),
            "dv {dv}"
        );
        prev = step.twist.linear_m_s;
        result = step.result;
        if result == RuckigResult::Finished {
            break;
        }
    }
    assert_eq!(result, RuckigResult::Finished);
    assert!(interp.twist().linear_m_s.length() < 1e-12);
}

#[test]
fn rotation_across_pi_takes_the_short_way_without_a_jump() {
    let lim = limits();
    let z = DVec3::Z;
    let from = TcpPose {
        position_m: DVec3::new(0.4, 0.0, 0.3),
        orientation: rotation::exp(z * (std::f64::consts::PI - 0.05)),
    };
    let mut goal = from;
    goal.orientation = rotation::exp(z * (-std::f64::consts::PI + 0.05));
    let mut interp = CartesianInterpolator::new(&lim, PERIOD_NS, from).unwrap();
    interp.track(&target(goal, 300_000_000), 0);
    let mut prev = from.orientation;
    let mut travelled_rad = 0.0;
    for _ in 0..150 {
        let step = interp.update();
        let d = angle(step.pose.orientation, prev);
        assert!(
            d <= lim.max_angular_velocity_rad_s * 3f64.sqrt() * DT_S,
            "jump of {d} rad"
        );
        travelled_rad += d;
        prev = step.pose.orientation;
    }
    assert!(angle(prev, goal.orientation) < 1e-9);
    assert!(
        (travelled_rad - 0.1).abs() < 1e-6,
        "travelled {travelled_rad} rad"
    );
}

#[test]
fn spinning_through_several_turns_reanchors_without_velocity_steps() {
    let lim = limits();
    let mut interp = CartesianInterpolator::new(&lim, PERIOD_NS, start()).unwrap();
    let axis = DVec3::new(0.3, -0.5, 0.8).normalize();
    let mut goal = start();
    let mut prev_w = DVec3::ZERO;
    let mut prev_q = goal.orientation;
    let mut turned_rad = 0.0;
    let step_rad = 0.15; // 0.75 rad/s for 200 ms targets
    for k in 1..=80u64 {
        goal.orientation = rotation::exp(axis * step_rad) * goal.orientation;
        let twist = TcpTwist {
            linear_m_s: DVec3::ZERO,
            angular_rad_s: axis * (step_rad / 0.2),
        };
        let now_ns = (k - 1) * 100 * PERIOD_NS;
        interp.track(
            &CartesianTarget {
                pose: goal,
                twist,
                due_ns: now_ns + 100 * PERIOD_NS,
            },
            now_ns,
        );
        for _ in 0..100 {
            let step = interp.update();
            let w = step.twist.angular_rad_s;
            // |dw| per cycle: Ruckig's bound per component, plus the chart's curvature term.
            let dw = (w - prev_w).length();
            assert!(
                dw <= 3f64.sqrt() * lim.max_angular_acceleration_rad_s2 * DT_S * 1.2,
                "dw {dw} at {k}"
            );
            turned_rad += angle(step.pose.orientation, prev_q);
            prev_w = w;
            prev_q = step.pose.orientation;
        }
    }
    // Catching up with the late first target bends the path a little; no turn is lost or added.
    assert!(
        (turned_rad - 80.0 * step_rad).abs() < 0.02,
        "turned {turned_rad} rad"
    );
    assert!(angle(prev_q, goal.orientation) < 1e-6);
}

#[test]
fn reset_forgets_motion_and_holds_the_given_pose() {
    let mut interp = CartesianInterpolator::new(&limits(), PERIOD_NS, start()).unwrap();
    let mut goal = start();
    goal.position_m.x += 0.3;
    interp.track(&target(goal, 0), 0);
    for _ in 0..300 {
        interp.update();
    }
    assert!(interp.twist().linear_m_s.length() > 0.1);
    let measured = TcpPose::from_ur([0.35, 0.05, 0.25, 0.2, 2.9, 0.1]);
    interp.reset(measured);
    for _ in 0..10 {
        let step = interp.update();
        assert_eq!(step.result, RuckigResult::Finished);
        assert!((step.pose.position_m - measured.position_m).length() < 1e-12);
        assert!(angle(step.pose.orientation, measured.orientation) < 1e-12);
        assert_eq!(step.twist, TcpTwist::default());
    }
}

#[test]
fn invalid_limits_are_named() {
    let mut lim = limits();
    lim.max_jerk_m_s3 = f64::NAN;
    let err = CartesianInterpolator::new(&lim, PERIOD_NS, start())
        .err()
        .unwrap();
    assert!(matches!(
        err,
        MotionError::InvalidLimit {
            name: "max_jerk_m_s3",
            ..
        }
    ));
    assert!(matches!(
        Ruckig::new(0.0),
        Err(MotionError::InvalidCycle { .. })
    ));
}

#[test]
fn config_limits_bound_the_norms() {
    let servo = rt_config::Config::embedded().servo;
    let lim = MotionLimits::from_config(&servo);
    lim.validate().unwrap();
    let norm = |axis: f64| axis * 3f64.sqrt();
    assert!((norm(lim.max_velocity_m_s) - servo.max_lin_vel_m_s).abs() < 1e-12);
    assert!((norm(lim.max_angular_jerk_rad_s3) - servo.max_rot_jerk_rad_s3).abs() < 1e-12);
}

#[derive(Clone, Debug)]
enum Command {
    Target {
        dp_m: [f64; 3],
        dr_rad: [f64; 3],
        v_m_s: [f64; 3],
        due_in_ms: u64,
    },
    Stop,
}

fn command() -> impl Strategy<Value = Command> {
    let v3 = |m: f64| prop::array::uniform3(-m..m);
    prop_oneof![
        5 => (v3(0.1), v3(0.8), v3(0.3), 0u64..400)
            .prop_map(|(dp_m, dr_rad, v_m_s, due_in_ms)| Command::Target { dp_m, dr_rad, v_m_s, due_in_ms }),
        1 => Just(Command::Stop),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Whatever the targets and stops, per-axis linear velocity, acceleration and jerk stay within
    /// the limits, the angular speed within sqrt(3) * the per-component limit, and nothing errors.
    #[test]
    fn limits_hold_over_random_targets(cmds in prop::collection::vec((command(), 1usize..120), 1..25)) {
        let lim = limits();
        let mut interp = CartesianInterpolator::new(&lim, PERIOD_NS, start()).unwrap();
        let (mut prev_v, mut prev_a) = (DVec3::ZERO, DVec3::ZERO);
        let mut now_ns = 0u64;
        let tol = 1.0 + 1e-6;
        for (cmd, ticks) in cmds {
            match cmd {
                Command::Stop => interp.stop(),
                Command::Target { dp_m, dr_rad, v_m_s, due_in_ms } => {
                    let here = interp.pose();
                    let pose = TcpPose {
                        position_m: here.position_m + DVec3::from_array(dp_m),
                        orientation: rotation::exp(DVec3::from_array(dr_rad)) * here.orientation,
                    };
                    let twist = TcpTwist { linear_m_s: DVec3::from_array(v_m_s), angular_rad_s: DVec3::ZERO };
                    interp.track(&CartesianTarget { pose, twist, due_ns: now_ns + due_in_ms * 1_000_000 }, now_ns);
                }
            }
            for _ in 0..ticks {
                let step = interp.update();
                now_ns += PERIOD_NS;
                prop_assert!(!step.result.is_error(), "{:?}", step.result);
                let v = step.twist.linear_m_s;
                let a = (v - prev_v) / DT_S;
                prop_assert!(v.abs().max_element() <= lim.max_velocity_m_s * tol, "v {}", v);
                prop_assert!(a.abs().max_element() <= lim.max_acceleration_m_s2 * tol, "a {}", a);
                let j = (a - prev_a) / DT_S;
                prop_assert!(j.abs().max_element() <= lim.max_jerk_m_s3 * tol, "j {}", j);
                let w = step.twist.angular_rad_s.length();
                prop_assert!(w <= 3f64.sqrt() * lim.max_angular_velocity_rad_s * tol, "w {}", w);
                prev_v = v;
                prev_a = a;
            }
        }
    }
}
/// Ruckig 0.19.4 fails step 1 for a rest-to-rest move that just touches the acceleration limit
/// (`d = 2 a^3 / j^2`, here 0.01 m) plus a rounding error; the interpolator must still move.
#[test]
fn a_move_that_just_touches_the_acceleration_limit_still_arrives() {
    let mut interp = CartesianInterpolator::new(&limits(), PERIOD_NS, start()).unwrap();
    let mut goal = start();
    goal.position_m = DVec3::new(0.4, -0.1, 0.31);
    interp.track(&target(goal, 0), 0);
    let mut step = interp.update();
    assert_eq!(step.result, RuckigResult::Working);
    for _ in 0..200 {
        step = interp.update();
    }
    assert_eq!(step.result, RuckigResult::Finished);
    assert!((step.pose.position_m - goal.position_m).length() < 1e-9);
}
