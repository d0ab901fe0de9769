//! The RTDE client against the real flowrt-ursim binary on loopback (issue 3's checks).

use flowrt_runtime::kinematics::Pose;
use flowrt_runtime::robot_program::{self, ProgramState, ServoCommand, ServoMode};
use flowrt_runtime::rtde::dashboard::{Dashboard, DashboardError};
use flowrt_runtime::rtde::modes::SafetyMode;
use flowrt_runtime::rtde::{
    Client, ClientConfig, ConnectError, Message, SendError, Sender, SetupError, decode,
};
use flowrt_tests::ursim::Ursim;
use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

const TIMEOUT: Duration = Duration::from_secs(2);

fn connect(sim: &Ursim) -> Client {
    Client::connect(ClientConfig::new(sim.rtde)).expect("the client connects to flowrt-ursim")
}

/// Polls until `done` holds for the newest sample; panics after `limit` (a bound, not a timing check).
fn poll_until(
    client: &mut Client,
    limit: Duration,
    what: &str,
    mut done: impl FnMut(&Client) -> bool,
) {
    let end = Instant::now() + limit;
    while Instant::now() < end {
        client.poll().expect("the link stays up");
        if client.samples() > 0 && done(client) {
            return;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    panic!(
        "{what} did not happen within {limit:?}; newest sample: {:?}",
        client.sample()
    );
}

/// Uploads the servo program and waits until it runs.
fn start_program(sim: &Ursim, client: &mut Client) {
    robot_program::upload(sim.script, TIMEOUT).expect("the servo program uploads");
    poll_until(
        client,
        Duration::from_secs(5),
        "the servo program starting",
        |c| {
            c.sample().runtime_state == 2
                && c.sample()
                    .program
                    .state
                    .is_some_and(|s| s != ProgramState::NotRunning)
        },
    );
}

/// Streams `cmd` every 2 ms with a fresh sequence number until `done` holds for the newest sample.
fn servo_until(
    client: &mut Client,
    mut cmd: ServoCommand,
    limit: Duration,
    what: &str,
    done: impl Fn(&Client) -> bool,
) {
    let end = Instant::now() + limit;
    while Instant::now() < end {
        client.poll().expect("the link stays up");
        if done(client) {
            return;
        }
        cmd.seq = cmd.seq.wrapping_add(1);
        client.send(&cmd).expect("the command is sent");
        std::thread::sleep(Duration::from_millis(2));
    }
    panic!(
        "{what} did not happen within {limit:?}; newest sample: {:?}",
        client.sample()
    );
}

#[test]
fn negotiation_picks_the_rate_of_the_controller_generation_and_inputs_are_exclusive() {
    let e_series = Ursim::start(&[]);
    let client = connect(&e_series);
    assert_eq!(client.controller_version().major, 5);
    assert_eq!(client.frequency_hz(), 500.0);
    assert_eq!(
        (client.output_recipe_id(), client.input_recipe_id()),
        (1, 1)
    );
    match Client::connect(ClientConfig::new(e_series.rtde)) {
        Err(ConnectError::Setup {
            source: SetupError::InUse { name },
            ..
        }) => {
            assert_eq!(name, "input_int_register_24");
        }
        Err(e) => panic!("a second client must get IN_USE for the servo registers, got {e}"),
        Ok(_) => panic!("a second client must get IN_USE for the servo registers"),
    }
    drop(client);

    let cb3 = Ursim::start(&["--model", "ur5"]);
    let client = connect(&cb3);
    assert_eq!(client.controller_version().major, 3);
    assert_eq!(client.frequency_hz(), 125.0);
}

#[test]
fn two_seconds_at_500_hz_step_the_timestamp_by_exactly_2_ms() {
    let sim = Ursim::start(&[]);
    let mut client = connect(&sim);
    let mut stamps = Vec::with_capacity(2000);
    let end = Instant::now() + Duration::from_secs(30);
    while stamps.len() < 1001 && Instant::now() < end {
        client
            .poll_each(|s| stamps.push(s.timestamp_s))
            .expect("the link stays up");
        std::thread::sleep(Duration::from_millis(1));
    }
    assert!(
        stamps.len() >= 1001,
        "only {} packages arrived",
        stamps.len()
    );
    let span_s = stamps[1000] - stamps[0];
    assert!((span_s - 2.0).abs() < 1e-9, "1000 periods span {span_s} s");
    for (i, pair) in stamps.windows(2).enumerate() {
        let step = pair[1] - pair[0];
        assert!(
            (step - 0.002).abs() < 1e-9,
            "package {i}: timestamp step {step} s (missing or repeated package)"
        );
    }
    assert_eq!(client.counters().decode.total(), 0);
}

#[test]
fn servol_reaches_a_pose_10_cm_away() {
    let sim = Ursim::start(&[]);
    let mut client = connect(&sim);
    start_program(&sim, &mut client);
    let start = client.sample().actual_tcp_pose;
    let mut target = start;
    target[0] += 0.06;
    target[2] += 0.08;
    let goal = Pose::from_ur(&target);
    let cmd = ServoCommand {
        mode: ServoMode::ServoL,
        target,
        watchdog_s: 0.1,
        ..ServoCommand::default()
    };
    servo_until(
        &mut client,
        cmd,
        Duration::from_secs(10),
        "reaching the servoL target",
        |c| {
            let (dp_m, dr_rad) = Pose::from_ur(&c.sample().actual_tcp_pose).distance(&goal);
            dp_m < 1e-3 && dr_rad < 0.01
        },
    );
    let moved_m = Pose::from_ur(&client.sample().actual_tcp_pose)
        .distance(&Pose::from_ur(&start))
        .0;
    assert!((moved_m - 0.1).abs() < 1e-3, "moved {moved_m} m");
    assert_eq!(client.sample().program.state, Some(ProgramState::Servoing));
}

#[test]
fn the_watchdog_stops_the_arm_when_commands_stop() {
    let sim = Ursim::start(&[]);
    let mut client = connect(&sim);
    start_program(&sim, &mut client);
    let mut target = client.sample().actual_q_rad;
    target[0] += 1.0;
    let cmd = ServoCommand {
        mode: ServoMode::ServoJ,
        target,
        watchdog_s: 0.05,
        ..ServoCommand::default()
    };
    servo_until(
        &mut client,
        cmd,
        Duration::from_secs(5),
        "the arm moving",
        |c| c.sample().actual_qd_rad_s[0] > 0.2,
    );
    // No more commands: the sequence number stands still.
    poll_until(
        &mut client,
        Duration::from_secs(5),
        "the watchdog stop",
        |c| {
            c.sample().program.state == Some(ProgramState::WatchdogStopped)
                && c.sample().actual_qd_rad_s == [0.0; 6]
        },
    );
    let q_stopped = client.sample().actual_q_rad;
    assert!(
        q_stopped[0] < target[0] - 0.1,
        "the arm ran on to the target: {q_stopped:?}"
    );
    std::thread::sleep(Duration::from_millis(100));
    client.poll().expect("the link stays up");
    assert_eq!(
        client.sample().actual_q_rad,
        q_stopped,
        "the arm moved after the watchdog stop"
    );
}

#[test]
fn a_protective_stop_refuses_motion_until_unlocked_through_the_dashboard() {
    let sim = Ursim::start(&["--unlock-delay-s", "0.2"]);
    let mut client = connect(&sim);
    start_program(&sim, &mut client);
    assert_eq!(sim.control("protective-stop"), "ok");
    poll_until(
        &mut client,
        Duration::from_secs(5),
        "the protective stop",
        |c| c.sample().safety_mode == SafetyMode::ProtectiveStop.code(),
    );
    let cmd = ServoCommand {
        seq: 1,
        mode: ServoMode::ServoJ,
        target: client.sample().actual_q_rad,
        ..ServoCommand::default()
    };
    assert!(matches!(
        client.send(&cmd),
        Err(SendError::MotionRefused { safety_mode: 3, .. })
    ));
    assert_eq!(client.counters().commands_refused, 1);
    let stop = ServoCommand {
        mode: ServoMode::Stop,
        ..cmd
    };
    client.send(&stop).expect("a stop command is never refused");

    let mut dash = Dashboard::connect(sim.dashboard, TIMEOUT).expect("the dashboard accepts");
    assert_eq!(
        dash.safety_mode().expect("safetymode answers"),
        SafetyMode::ProtectiveStop
    );
    let end = Instant::now() + Duration::from_secs(5);
    loop {
        match dash.unlock_protective_stop() {
            Ok(()) => break,
            // UR refuses to unlock right after the stop; the simulator was told 0.2 s.
            Err(DashboardError::Refused { answer, .. })
                if answer.starts_with("Cannot unlock") && Instant::now() < end =>
            {
                std::thread::sleep(Duration::from_millis(50));
            }
            Err(e) => panic!("unlocking failed: {e}"),
        }
    }
    assert_eq!(
        dash.safety_mode().expect("safetymode answers"),
        SafetyMode::Normal
    );
    poll_until(
        &mut client,
        Duration::from_secs(5),
        "the unlock reaching the client",
        |c| c.sample().motion_allowed(),
    );
    client
        .send(&ServoCommand { seq: 2, ..cmd })
        .expect("motion is accepted again once unlocked");
}

#[test]
fn garbage_is_answered_and_counted_while_other_clients_are_served() {
    let sim = Ursim::start(&[]);
    let mut good = connect(&sim);
    poll_until(
        &mut good,
        Duration::from_secs(5),
        "the first package",
        |_| true,
    );

    let mut bad = TcpStream::connect(sim.rtde).expect("a raw connection");
    bad.set_read_timeout(Some(TIMEOUT))
        .expect("setting a timeout");
    // A well-framed package of an unknown type, then bytes whose header announces 26,725 bytes.
    bad.write_all(&[0, 3, b'x']).expect("sending");
    bad.write_all(b"hello, this is not RTDE").expect("sending");
    let mut reply = Vec::new();
    bad.read_to_end(&mut reply)
        .expect("the server answers and hangs up");
    let size = u16::from_be_bytes([reply[0], reply[1]]) as usize;
    match decode(&reply[..size], Sender::Controller) {
        Ok(Message::Text { message, level, .. }) => {
            assert_eq!(level, 1, "an error-level text message");
            assert!(message.contains("not one of"), "{message}");
        }
        other => panic!("expected a text message, got {other:?}"),
    }
    assert_eq!(sim.counter("garbage"), 2);

    let before = good.samples();
    poll_until(
        &mut good,
        Duration::from_secs(5),
        "more packages for the good client",
        |c| c.samples() > before + 50,
    );
    assert_eq!(good.counters().decode.total(), 0);
}
