//! Fault injection on the processes of a `flowrt up` deployment: a service SIGKILLed mid-run.
//!
//! The chunks come from a scripted policy on the bus (`[policy] backend = "external"`) that
//! answers a request only once the real predictor published the flow for it, so the chain
//! camera -> predictor -> chunk is real and a dead camera or predictor starves the servo.
//! Each test prints and logs (target/fault-reactions.jsonl) the time from the kill to the servo's
//! `starved` event (the controlled stop begins), from message timestamps; nothing asserts on
//! durations.

use std::cell::Cell;
use std::rc::Rc;
use std::time::{Duration, Instant};

use flowrt_runtime::bus::Bus;
use flowrt_runtime::msg::{EventKind, FlowHeader, Reason, topic};
use flowrt_runtime::time::now_ns;
use flowrt_tests::fault::{
    ArmWatch, Reaction, STREAM_ACTION, UP_WAIT, Up, assert_holds_where_it_stands, first_after,
    moving_after, nodes, one_at_a_time, rest_start, state_speeds, stopj_braking_ns,
};
use flowrt_tests::servo::{Observer, Producer, distance, velocities};

/// Fastest the arm may creep while a restarted servo holds it `[m/s]`.
const HOLD_M_S: f64 = 0.01;
/// Long enough to see the chunks of a running pipeline executed.
const RUN: Duration = Duration::from_secs(3);

/// A scripted policy that answers a request once the real predictor's flow for it arrived, as
/// observed at that flow's frame (so stale frames make stale chunks, as with flowrt-policy).
fn flow_gated_policy(namespace: &str) -> Producer {
    let bus = Bus::builder()
        .namespace(namespace)
        .name("fault-policy")
        .create()
        .expect("the policy's bus");
    let flows = bus
        .slice_subscriber::<FlowHeader>(topic::FLOW)
        .create()
        .expect("flow");
    // The newest flow: (request it answers, capture time of its frame).
    let newest = Rc::new(Cell::new((0u64, 0u64)));
    let mut policy = Producer::new(Duration::from_millis(30), STREAM_ACTION);
    // h_e actions and no spare ones: a dead predictor's restart (backoff, start-up, first
    // inference) outlasts what the servo holds, so the arm must stop, not ride through.
    policy.len = 4;
    policy.gated(move |request_seq| {
        let _bus = &bus;
        while let Ok(Some(f)) = flows.receive() {
            newest.set((f.header().request_seq, f.header().t_obs_ns));
        }
        let (answered, t_obs_ns) = newest.get();
        (answered >= request_seq).then_some(t_obs_ns)
    })
}

/// Where the chunks of a run come from.
enum Chunks {
    /// The flow-gated scripted policy ([`flow_gated_policy`]).
    Scripted,
    /// The real flowrt-policy with its seeded random weights.
    Real,
}

/// What a killed camera, predictor or policy must lead to.
const STARVES_AND_RESUMES: &str = "late, then starved: braking to zero within the limits; resumed on the first fresh chunk after the restart (a camera back before the chunks ran out rides through)";

/// Runs the deployment, SIGKILLs `service` mid-run and checks the whole story: late, starved,
/// at rest within the limits, the service restarted by `flowrt up`, motion resumed on a fresh
/// chunk, the dead process's iceoryx2 registrations reclaimed.
fn kill_mid_run(service: &'static str, test: &'static str, chunks: Chunks) {
    let _one = one_at_a_time();
    let backend = match chunks {
        Chunks::Scripted => "backend = \"external\"",
        Chunks::Real => "backend = \"rust\"",
    };
    let mut up = Up::start(
        service,
        &[
            ("policy", backend),
            ("recorder", "enabled = false"),
            // Frame to chunk takes long on 2 loaded cores; a dead camera's last frames are stale
            // after this.
            ("cadence", "max_obs_age_ms = 1500.0"),
        ],
    );
    up.wait_all_ready();
    let namespace = up.config.bus.namespace.clone();
    let mut scripted = match chunks {
        Chunks::Scripted => Some(flow_gated_policy(&namespace)),
        Chunks::Real => None,
    };
    up.run_for(RUN, scripted.as_mut());
    assert!(
        moving_after(&up, 0),
        "no chunk executed before the kill; events {:?}; log:\n{}",
        up.kinds(),
        up.log()
    );
    let before = nodes(&namespace);

    let from_line = up.log_len();
    let t0 = up.kill9(service);
    // A camera is back within about 0.3 s (restart backoff 0.2 s, a synthetic camera starts
    // fast); when its last frames and the chunk in hand bridge that gap the arm rides through
    // without starving, which is as safe. That case is checked (restart reported, motion on
    // fresh chunks, no starvation) and recorded as such; every other path must starve.
    if service == "camera" {
        let killed = Instant::now();
        loop {
            up.run_for(Duration::from_millis(200), scripted.as_mut());
            if first_after(&up, t0, EventKind::Starved).is_some() {
                break;
            }
            // Three seconds after the kill, restarted and never starved: riding through.
            if up.restarted_since(service, from_line) && killed.elapsed() >= Duration::from_secs(3)
            {
                let t = now_ns();
                up.run_for(Duration::from_secs(1), scripted.as_mut());
                if first_after(&up, t0, EventKind::Starved).is_some() {
                    break;
                }
                assert!(
                    moving_after(&up, t),
                    "the arm stopped moving after the camera restart"
                );
                println!("{service}: rode through its restart without starving");
                Reaction::new(service_fault(service), test)
                    .expected(STARVES_AND_RESUMES)
                    .detail("rode through: the restarted camera was back before the chunks ran out")
                    .append();
                assert!(up.stop().success(), "flowrt up failed; log:\n{}", up.log());
                return;
            }
            assert!(
                killed.elapsed() < Duration::from_secs(20),
                "neither starved nor restarted: {:?}",
                up.kinds()
            );
        }
    }
    up.until(Duration::from_secs(20), "starved", scripted.as_mut(), |o| {
        first_after(o, t0, EventKind::Starved).is_some()
    });
    let starved = first_after(&up, t0, EventKind::Starved).expect("starved");
    let starved_ns = up.events[starved].t_ns;
    // Starved once the chunk that ran out has run all its actions: h_a of them, due from its
    // observation (the scripted policy's record, else no later than the kill), one period to
    // notice. On top only the longest overrun this run's servo reported.
    let starved_chunk = up.events[starved].chunk_id;
    let observed_ns = scripted
        .as_ref()
        .and_then(|p| p.sent.iter().find(|c| c.chunk_id == starved_chunk))
        .map_or(t0, |c| c.t_obs_ns);
    let (c, period_ns) = (&up.config.cadence, up.config.servo.period_ns());
    let starve_budget_ns = u64::from(c.h_a) * c.action_dt_ns() + period_ns;
    let overrun_ns = up
        .of(EventKind::Overrun)
        .iter()
        .filter(|e| e.t_ns >= observed_ns && e.t_ns <= starved_ns)
        .map(|e| (e.value * period_ns as f64) as u64)
        .max()
        .unwrap_or(0);
    assert!(
        starved_ns - observed_ns <= starve_budget_ns + overrun_ns,
        "starved {:.1} ms after the observation of its last chunk: budget {:.1} ms + longest \
         overrun {:.1} ms",
        (starved_ns - observed_ns) as f64 * 1e-6,
        starve_budget_ns as f64 * 1e-6,
        overrun_ns as f64 * 1e-6
    );
    // Late (the h_e actions ran out) comes no later than Starved; with chunks of h_e actions
    // both fall on the same tick.
    let late = first_after(&up, t0, EventKind::Late).expect("a late event after the kill");
    assert!(
        up.events[late].t_ns <= starved_ns,
        "late after starved: {:?}",
        up.kinds()
    );
    // Braking: the speed the arm had when it starved only grows by what the jerk limit forces
    // while the acceleration ramps down, until it stands or a fresh chunk resumes it.
    up.until(
        Duration::from_secs(10),
        "the arm at rest or resumed",
        scripted.as_mut(),
        |o| {
            rest_start(&state_speeds(&o.states), starved_ns).is_some()
                || first_after(o, starved_ns, EventKind::Resumed).is_some()
        },
    );
    let resumed_ns = first_after(&up, starved_ns, EventKind::Resumed).map(|i| up.events[i].t_ns);
    // The reaction is measured to the controlled state: the arm at rest, or (when a fresh chunk
    // resumed it first) to `starved`, where braking began.
    let reaction = Reaction::new(service_fault(service), test).expected(STARVES_AND_RESUMES);
    match rest_start(&state_speeds(&up.states), starved_ns) {
        Some(rest) if resumed_ns.is_none_or(|r| rest < r) => {
            println!(
                "{service}: starved {:.0} ms and at rest {:.0} ms after the kill",
                (starved_ns - t0) as f64 * 1e-6,
                (rest - t0) as f64 * 1e-6
            );
            reaction.measured(t0, rest).append();
        }
        _ => {
            println!("{service}: resumed before the arm stood");
            reaction
                .measured(t0, starved_ns)
                .budget((observed_ns + starve_budget_ns).saturating_sub(t0))
                .allowance(overrun_ns)
                .detail("to starved: resumed before at rest")
                .append();
        }
    }
    assert_brakes(&up, starved_ns, resumed_ns.unwrap_or(u64::MAX));

    // flowrt up restarts it; the first fresh chunk resumes the motion.
    up.wait_up(service, from_line, scripted.as_mut());
    up.until(UP_WAIT, "resumed", scripted.as_mut(), |o| {
        first_after(o, t0, EventKind::Resumed).is_some()
    });
    let resumed = up.events[first_after(&up, t0, EventKind::Resumed).expect("resumed")].t_ns;
    // The restarted publisher numbers its chunks from 1 again: the servo orders chunks by the
    // requests it issued, so the first fresh chunk is taken within one request period (h_e
    // actions), not after as many chunks as ran before the kill.
    let out_of_order: Vec<_> = up
        .of(EventKind::Rejected)
        .into_iter()
        .filter(|e| e.t_ns > t0 && e.reason == Reason::OutOfOrder.code())
        .collect();
    assert!(
        out_of_order.is_empty(),
        "fresh chunks rejected as out of order after the restart: {out_of_order:?}"
    );
    let accepted =
        up.events[first_after(&up, starved_ns, EventKind::Accepted).expect("accepted")].t_ns;
    let request_period_ns = up.config.cadence.h_e as u64 * up.config.cadence.action_dt_ns();
    assert!(
        resumed.saturating_sub(accepted) <= request_period_ns,
        "resumed {} ms after the first fresh chunk was accepted",
        (resumed - accepted) as f64 * 1e-6
    );
    up.run_for(Duration::from_secs(1), scripted.as_mut());
    assert!(moving_after(&up, resumed), "no motion after the resume");
    // A fault (the random-weights policy may aim outside the workspace) re-anchors the published
    // target at the measured pose while the program stops the arm: no servoL path to check then.
    let faults: Vec<u32> = up.of(EventKind::Fault).iter().map(|e| e.reason).collect();
    if faults.is_empty() {
        up.assert_within_limits();
    } else {
        println!("{service}: faults {faults:?}; the whole-run limit check is left out");
    }

    let after = nodes(&namespace);
    println!("{service}: iceoryx2 registrations before the kill {before:?}, after {after:?}");
    assert_eq!(
        after.dead, 0,
        "the dead {service}'s ports were not reclaimed"
    );
    assert_eq!(
        after, before,
        "registrations accumulated across the restart of {service}"
    );
    let status = up.stop();
    assert!(
        status.success(),
        "flowrt up exited {status}; log:\n{}",
        up.log()
    );
}

/// The commanded speed between `from_ns` and `to_ns` never exceeds the speed at `from_ns` by more
/// than the jerk-limited ramp-down of the acceleration (a^2 / 2j), with a margin.
fn assert_brakes(up: &Observer, from_ns: u64, to_ns: u64) {
    let s = &up.config.servo;
    let dt_s = s.period_ns() as f64 * 1e-9;
    let window: Vec<_> = up
        .states
        .iter()
        .filter(|p| p.publish_ns >= from_ns && p.publish_ns < to_ns)
        .copied()
        .collect();
    let speeds: Vec<f64> = velocities(&window, dt_s)
        .iter()
        .map(|(_, v)| distance(*v, [0.0; 3]))
        .collect();
    let Some(&first) = speeds.first() else {
        return;
    };
    let ramp = s.max_lin_acc_m_s2.powi(2) / (2.0 * s.max_lin_jerk_m_s3);
    let max = speeds.iter().copied().fold(0.0, f64::max);
    assert!(
        max <= (first + ramp) * 1.05 + 1e-6,
        "the arm sped up to {max} m/s after starving at {first} m/s"
    );
}

fn service_fault(service: &str) -> &'static str {
    match service {
        "predictor" => "kill -9 flowrt-predictor",
        "camera" => "kill -9 flowrt-camera",
        "policy" => "kill -9 flowrt-policy",
        other => panic!("no fault named for {other}"),
    }
}

#[test]
fn a_killed_predictor_starves_the_servo_to_a_stop_and_its_restart_resumes_the_arm() {
    kill_mid_run(
        "predictor",
        "faults/processes.rs: a_killed_predictor_starves_the_servo_to_a_stop_and_its_restart_resumes_the_arm",
        Chunks::Scripted,
    );
}

#[test]
fn a_killed_camera_starves_the_servo_to_a_stop_and_its_restart_resumes_the_arm() {
    kill_mid_run(
        "camera",
        "faults/processes.rs: a_killed_camera_starves_the_servo_to_a_stop_and_its_restart_resumes_the_arm",
        Chunks::Scripted,
    );
}

#[test]
fn a_killed_policy_starves_the_servo_to_a_stop_and_its_restart_resumes_the_arm() {
    kill_mid_run(
        "policy",
        "faults/processes.rs: a_killed_policy_starves_the_servo_to_a_stop_and_its_restart_resumes_the_arm",
        Chunks::Real,
    );
}

/// Fault: kill -9 of flowrt-servo while the arm moves. Expected: the robot program's watchdog
/// (no fresh sequence number for `servo.watchdog_ms`) stops the arm; `flowrt up` restarts the
/// servo, which reconnects, uploads its program again and holds the pose it finds (Ready, no
/// motion without a chunk), then moves on fresh chunks. Measured: kill -> the arm at rest, as
/// the controller (flowrt-ursim's control channel) sees it, since no servo publishes meanwhile.
#[test]
fn a_killed_servo_is_stopped_by_the_robot_watchdog_and_its_restart_holds_the_pose() {
    let test = "faults/processes.rs: a_killed_servo_is_stopped_by_the_robot_watchdog_and_its_restart_holds_the_pose";
    let _one = one_at_a_time();
    let mut up = Up::start(
        "servo_kill",
        &[
            ("policy", "backend = \"external\""),
            ("recorder", "enabled = false"),
        ],
    );
    up.wait_all_ready();
    let arm = ArmWatch::start(up.control);
    let mut policy = Producer::new(Duration::from_millis(30), STREAM_ACTION);
    up.run_for(RUN, Some(&mut policy));
    // Kill it while the arm moves (on a loaded machine the stream of chunks has gaps).
    up.until(
        Duration::from_secs(30),
        "the arm moving",
        Some(&mut policy),
        |o| {
            let t = now_ns();
            o.newest().action_index != u32::MAX
                && arm.max_speed(t.saturating_sub(100_000_000), t) > 0.005
        },
    );
    let ready_before = up.of(EventKind::Ready).len();

    let from_line = up.log_len();
    let t0 = up.kill9("servo");
    let rest = arm.at_rest_after(t0, Duration::from_secs(20));
    let at_kill = arm.max_speed(t0.saturating_sub(300_000_000), t0);
    assert!(
        at_kill > 0.005,
        "the arm was not moving at the kill: {at_kill} m/s"
    );
    // At rest once the program's watchdog (`servo.watchdog_ms`) expired, one controller period
    // noticed it and stopj braked the joints; beyond that only the test's polls may add.
    let s = &up.config.servo;
    let budget_ns = (s.watchdog_ms * 1e6) as u64 + 2 * s.period_ns() + stopj_braking_ns(&up, t0);
    let poll_gap_ns = arm.max_poll_gap_ns(t0, rest);
    let ms = |ns: u64| ns as f64 * 1e-6;
    assert!(
        rest - t0 <= budget_ns + 2 * poll_gap_ns,
        "at rest {:.1} ms after the kill: budget {:.1} ms + 2 x poll gap {:.1} ms",
        ms(rest - t0),
        ms(budget_ns),
        ms(poll_gap_ns)
    );
    Reaction::new("kill -9 flowrt-servo", test)
        .expected("the robot program's watchdog stops the arm; the restarted servo reconnects, uploads its program, holds the pose")
        .measured(t0, rest)
        .budget(budget_ns)
        .allowance(2 * poll_gap_ns)
        .append();

    // Restarted by flowrt up: connected, program running, holding where the arm stands.
    policy.answering = false;
    up.wait_up("servo", from_line, Some(&mut policy));
    up.until(
        Duration::from_secs(30),
        "the restarted servo's Ready",
        Some(&mut policy),
        |o| o.of(EventKind::Ready).len() > ready_before,
    );
    let ready_ns = up.of(EventKind::Ready)[ready_before].t_ns;
    up.run_for(Duration::from_secs(1), Some(&mut policy));
    let held = arm.max_speed(ready_ns, now_ns());
    println!("the restarted servo holds: arm speed at most {held} m/s");
    // servoL settles its own lag onto the held pose (mm/s); a servo resuming the old motion
    // would move at the chunk's pace (20 mm/s and more).
    assert!(
        held < HOLD_M_S,
        "the restarted servo moved the arm: {held} m/s"
    );
    assert_holds_where_it_stands(&up, ready_ns);

    // And it takes chunks again.
    policy.answering = true;
    up.until(
        Duration::from_secs(30),
        "motion on fresh chunks",
        Some(&mut policy),
        |o| moving_after(o, ready_ns),
    );
    let status = up.stop();
    assert!(
        status.success(),
        "flowrt up exited {status}; log:\n{}",
        up.log()
    );
}

/// Fault: SIGSTOP of flowrt-camera under `flowrt up`: a hung process, alive and silent.
/// Expected: `flowrt up` gives each child its unit's `WATCHDOG_USEC` (the camera's 2 s); with no
/// ping for that long it kills the camera and restarts it, as systemd does on `WatchdogSec=`,
/// and the new camera comes up. Measures: SIGSTOP -> the kill, against the watchdog period plus
/// the launcher's poll.
#[test]
fn a_hung_service_that_stops_pinging_its_watchdog_is_killed_and_restarted() {
    let test = "faults/processes.rs: a_hung_service_that_stops_pinging_its_watchdog_is_killed_and_restarted";
    let _one = one_at_a_time();
    let mut up = Up::start(
        "hung_camera",
        &[
            ("policy", "backend = \"external\""),
            ("recorder", "enabled = false"),
        ],
    );
    up.wait_all_ready();
    let pid = up.pid("camera");
    let from_line = up.log_len();
    let t0 = now_ns();
    // SAFETY: kill(2) on a pid flowrt up reported for its child.
    assert_eq!(
        unsafe { libc::kill(pid, libc::SIGSTOP) },
        0,
        "SIGSTOP {pid}"
    );
    let line = up.until_log(Duration::from_secs(20), from_line, None, |l| {
        l.starts_with("flowrt up: camera sent no watchdog ping")
    });
    let killed = now_ns();
    println!("{line}");
    let new_pid = up.wait_up("camera", from_line, None);
    assert_ne!(new_pid, pid, "the hung camera was not replaced");
    // The unit's 2 s counts from the last ping, which a service sends every half period (1903 ms
    // seen after a ping 97 ms before the SIGSTOP); the launcher polls its children every few ms,
    // and a quarter period covers that and this test's read of its log.
    let period_ms = 2_000.0;
    let reaction_ms = (killed - t0) as f64 * 1e-6;
    assert!(
        (period_ms / 2.0..period_ms * 1.25).contains(&reaction_ms),
        "killed {reaction_ms:.0} ms after the SIGSTOP, not within its 2 s watchdog of the last ping"
    );
    Reaction::new("SIGSTOP flowrt-camera (hung, no watchdog ping)", test)
        .expected("killed after its WATCHDOG_USEC (2 s) from the last ping and restarted, as systemd would")
        .measured(t0, killed)
        .budget((period_ms * 1.25 * 1e6) as u64)
        .append();
    let status = up.stop();
    assert!(
        status.success(),
        "flowrt up exited {status}; log:\n{}",
        up.log()
    );
}
