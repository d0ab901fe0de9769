//! The RTDE client against the real flowrt-ursim binary on loopback (issue 3's checks).

use flowrt_runtime::motion::TcpPose;
use flowrt_runtime::robot_program::{self, ProgramState, ServoCommand, ServoMode};
use flowrt_runtime::rtde::dashboard::{Dashboard, DashboardError};
use flowrt_runtime::rtde::modes::{RobotMode, SafetyMode};
use flowrt_runtime::rtde::{
    Client, ClientConfig, ConnectError, Message, SendError, Sender, SetupError, decode, encode,
};
use flowrt_tests::ursim::Ursim;
use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

const TIMEOUT: Duration = Duration::from_secs(2);

fn connect(sim: &Ursim) -> Client {
    Client::connect(ClientConfig::new(sim.rtde)).expect("the client connects to flowrt-ursim")
}

/// [`connect`], then waits for the first state package.
fn connected(sim: &Ursim) -> Client {
    let mut client = connect(sim);
    poll_until(
        &mut client,
        Duration::from_secs(5),
        "the first package",
        |_| true,
    );
    client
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
    let _one = flowrt_tests::exclusive();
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
    let mut too_fast = ClientConfig::new(e_series.rtde);
    too_fast.frequency_hz = Some(1000.0);
    assert!(matches!(
        Client::connect(too_fast),
        Err(ConnectError::Setup {
            source: SetupError::Refused { .. },
            ..
        })
    ));

    let cb3 = Ursim::start(&["--model", "ur5"]);
    let client = connect(&cb3);
    assert_eq!(client.controller_version().major, 3);
    assert_eq!(client.frequency_hz(), 125.0);
}

#[test]
fn two_seconds_at_500_hz_step_the_timestamp_by_exactly_2_ms() {
    let _one = flowrt_tests::exclusive();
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
    let _one = flowrt_tests::exclusive();
    let sim = Ursim::start(&[]);
    let mut client = connect(&sim);
    start_program(&sim, &mut client);
    let start = client.sample().actual_tcp_pose;
    let mut target = start;
    target[0] += 0.06;
    target[2] += 0.08;
    let goal = TcpPose::from_ur(target);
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
            let (dp_m, dr_rad) = TcpPose::from_ur(c.sample().actual_tcp_pose).distance(&goal);
            dp_m < 1e-3 && dr_rad < 0.01
        },
    );
    let moved_m = TcpPose::from_ur(client.sample().actual_tcp_pose)
        .distance(&TcpPose::from_ur(start))
        .0;
    assert!((moved_m - 0.1).abs() < 1e-3, "moved {moved_m} m");
    assert_eq!(client.sample().program.state, Some(ProgramState::Servoing));
}

#[test]
fn the_watchdog_stops_the_arm_when_commands_stop() {
    let _one = flowrt_tests::exclusive();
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
    let _one = flowrt_tests::exclusive();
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
    let _one = flowrt_tests::exclusive();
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

#[global_allocator]
static ALLOC: flowrt_runtime::alloc::CountingAllocator = flowrt_runtime::alloc::CountingAllocator;

#[test]
fn polling_and_sending_allocate_nothing() {
    let _one = flowrt_tests::exclusive();
    let sim = Ursim::start(&[]);
    let mut client = connect(&sim);
    start_program(&sim, &mut client);
    let mut cmd = ServoCommand {
        mode: ServoMode::ServoJ,
        target: client.sample().actual_q_rad,
        ..ServoCommand::default()
    };
    let (allocations, fresh) = flowrt_runtime::alloc::count_allocations(|| {
        let mut fresh = 0;
        for _ in 0..500 {
            fresh += client.poll().expect("the link stays up") as u32;
            cmd.seq = cmd.seq.wrapping_add(1);
            client.send(&cmd).expect("the command is sent");
            std::thread::sleep(Duration::from_millis(2));
        }
        fresh
    });
    assert_eq!(allocations, 0, "the servo's RTDE path allocated");
    assert!(fresh > 100, "only {fresh} polls saw a new package");
    poll_until(
        &mut client,
        Duration::from_secs(5),
        "the program seeing the last command",
        |c| c.sample().program.last_seq == cmd.seq,
    );
}

#[test]
fn a_silent_link_is_detected_and_the_client_reconnects_with_backoff() {
    let _one = flowrt_tests::exclusive();
    let sim = Ursim::start(&[]);
    let mut config = ClientConfig::new(sim.rtde);
    config.backoff_initial = Duration::from_millis(20);
    config.reconnect_attempts = 3;
    let mut client = Client::connect(config).expect("the client connects");
    poll_until(
        &mut client,
        Duration::from_secs(5),
        "the first package",
        |_| true,
    );
    assert!(!client.is_silent(Instant::now()));

    assert_eq!(sim.control("freeze on"), "ok");
    std::thread::sleep(Duration::from_millis(100));
    client.poll().expect("a frozen stream is not a closed link");
    let frozen_at = client.samples();
    std::thread::sleep(Duration::from_millis(100));
    client.poll().expect("a frozen stream is not a closed link");
    assert_eq!(client.samples(), frozen_at, "packages arrived while frozen");
    assert!(
        client.is_silent(Instant::now()),
        "10 periods without a package is a silent link"
    );
    // The silent session still holds the servo registers; reconnecting must free them first.
    client.reconnect().expect("reconnecting over a silent link");
    assert_eq!(client.counters().reconnects, 1);
    assert_eq!(sim.control("freeze off"), "ok");

    assert_eq!(sim.control("refuse on"), "ok");
    assert_eq!(sim.control("close"), "ok");
    let end = Instant::now() + Duration::from_secs(5);
    while client.poll().is_ok() {
        assert!(
            Instant::now() < end,
            "the closed connection was not noticed"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    match client.reconnect() {
        Err(ConnectError::GaveUp { attempts: 3, .. }) => {}
        other => panic!(
            "reconnecting to a refusing controller must give up, got {:?}",
            other.err()
        ),
    }
    assert_eq!(sim.control("refuse off"), "ok");
    client.reconnect().expect("the controller accepts again");
    assert_eq!(client.counters().reconnects, 2);
    let before = client.samples();
    poll_until(
        &mut client,
        Duration::from_secs(5),
        "packages after reconnecting",
        |c| c.samples() > before,
    );
    assert!(sim.counter("refused") >= 3);
}

#[test]
fn framed_garbage_does_not_keep_a_dead_link_alive() {
    let _one = flowrt_tests::exclusive();
    let sim = Ursim::start(&[]);
    let mut client = connected(&sim);
    assert_eq!(sim.control("garbage on"), "ok");
    std::thread::sleep(Duration::from_millis(50));
    client.poll().expect("garbage is not a closed link");
    let (samples, packages) = (client.samples(), client.counters().packages);
    std::thread::sleep(Duration::from_millis(100));
    client.poll().expect("garbage is not a closed link");
    assert!(
        client.counters().packages > packages + 20,
        "the controller kept sending framed packages"
    );
    assert_eq!(
        client.samples(),
        samples,
        "a foreign recipe decoded as state"
    );
    assert!(
        client.is_silent(Instant::now()),
        "100 ms of packages no decoder can use is a silent link"
    );
    assert_eq!(sim.control("garbage off"), "ok");
    poll_until(&mut client, Duration::from_secs(5), "state again", |c| {
        c.samples() > samples
    });
    assert!(!client.is_silent(Instant::now()));
}

#[test]
fn dropped_packages_leave_a_gap_of_exactly_that_many_periods() {
    let _one = flowrt_tests::exclusive();
    let sim = Ursim::start(&[]);
    let mut client = connected(&sim);
    // Every package from the newest one seen before the drop on.
    let mut stamps = vec![client.sample().timestamp_s];
    assert_eq!(sim.control("drop 25"), "ok");
    let end = Instant::now() + Duration::from_secs(10);
    while stamps.len() < 200 && Instant::now() < end {
        client
            .poll_each(|s| stamps.push(s.timestamp_s))
            .expect("the link stays up");
        std::thread::sleep(Duration::from_millis(2));
    }
    let gaps: Vec<_> = stamps
        .windows(2)
        .map(|w| ((w[1] - w[0]) / 0.002).round() as u64)
        .filter(|&periods| periods != 1)
        .collect();
    assert_eq!(gaps, [26], "25 dropped packages: one gap of 26 periods");
}

#[test]
fn a_powered_off_controller_refuses_programs_until_powered_on_through_the_dashboard() {
    let _one = flowrt_tests::exclusive();
    let sim = Ursim::start(&["--power-off"]);
    let mut client = connect(&sim);
    let mut dash = Dashboard::connect(sim.dashboard, TIMEOUT).expect("the dashboard accepts");
    assert_eq!(
        dash.robot_mode().expect("robotmode answers"),
        RobotMode::PowerOff
    );
    assert!(
        matches!(dash.play(), Err(DashboardError::Refused { .. })),
        "nothing to play yet"
    );

    robot_program::upload(sim.script, TIMEOUT).expect("the upload itself succeeds");
    poll_until(
        &mut client,
        Duration::from_secs(5),
        "the refusal's text message",
        |c| c.counters().text_messages > 0,
    );
    assert_eq!(
        client.sample().runtime_state,
        1,
        "the program must not run while powered off"
    );

    dash.power_on().expect("power on");
    assert_eq!(
        dash.robot_mode().expect("robotmode answers"),
        RobotMode::Idle
    );
    dash.brake_release().expect("brake release");
    assert_eq!(
        dash.robot_mode().expect("robotmode answers"),
        RobotMode::Running
    );
    dash.play()
        .expect("the uploaded program plays once the arm runs");
    poll_until(
        &mut client,
        Duration::from_secs(5),
        "the program running",
        |c| c.sample().runtime_state == 2,
    );
    dash.stop().expect("stop");
    poll_until(
        &mut client,
        Duration::from_secs(5),
        "the program stopping",
        |c| c.sample().runtime_state == 1,
    );
}

#[test]
fn other_programs_are_rejected_with_a_text_message() {
    let _one = flowrt_tests::exclusive();
    let sim = Ursim::start(&[]);
    let mut client = connect(&sim);
    let mut s = TcpStream::connect(sim.script).expect("the script port accepts");
    s.write_all(b"def other():\n  movej([0, 0, 0, 0, 0, 0])\nend\n")
        .expect("sending");
    s.shutdown(std::net::Shutdown::Write).expect("half-close");
    // The refusal comes as a text message (robot message type 0) in the port's package stream.
    let answer = secondary_packages(&mut s, Duration::from_secs(2))
        .into_iter()
        .find(|(kind, body)| *kind == 20 && body.get(9) == Some(&0))
        .map(|(_, body)| String::from_utf8_lossy(&body[10..]).into_owned())
        .expect("a text message on the script port");
    assert!(answer.starts_with("program rejected"), "{answer}");
    poll_until(
        &mut client,
        Duration::from_secs(5),
        "the rejection reaching RTDE clients",
        |c| c.counters().text_messages > 0,
    );
    assert_eq!(client.sample().runtime_state, 1);
}

/// The packages (type, body) the secondary interface sends on `s` within `d`.
fn secondary_packages(s: &mut TcpStream, d: Duration) -> Vec<(u8, Vec<u8>)> {
    s.set_read_timeout(Some(Duration::from_millis(50)))
        .expect("setting a timeout");
    let (end, mut bytes, mut buf) = (Instant::now() + d, Vec::new(), [0u8; 4096]);
    while Instant::now() < end {
        match s.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => bytes.extend_from_slice(&buf[..n]),
            Err(_) => {}
        }
    }
    let mut packages = Vec::new();
    let mut rest = &bytes[..];
    while rest.len() >= 5 {
        let len = u32::from_be_bytes(rest[..4].try_into().unwrap()) as usize;
        assert!(len >= 5, "bad length {len}");
        if len > rest.len() {
            break;
        }
        packages.push((rest[4], rest[5..len].to_vec()));
        rest = &rest[len..];
    }
    packages
}

#[test]
fn the_script_port_streams_state_as_the_controller_does_and_upload_returns() {
    let _one = flowrt_tests::exclusive();
    let sim = Ursim::start(&[]);
    let mut s = TcpStream::connect(sim.script).expect("the script port accepts");
    let packages = secondary_packages(&mut s, Duration::from_millis(550));
    // The version message first, then robot state at 10 Hz, and the port stays open.
    assert_eq!(packages[0].0, 20, "{:?}", packages[0]);
    assert_eq!(packages[0].1[9], 3, "robot message type VERSION");
    let states = packages.iter().filter(|p| p.0 == 16).count();
    assert!(
        (4..=7).contains(&states),
        "{states} state packages in 550 ms"
    );
    drop(s);
    // Against a port that never closes, the upload still returns, within its drain.
    let started = Instant::now();
    robot_program::upload(sim.script, TIMEOUT).expect("the upload");
    assert!(started.elapsed() < TIMEOUT, "{:?}", started.elapsed());
}

/// Sends one package and reads the one reply.
fn request(stream: &mut TcpStream, msg: &Message<'_>, reply: &mut [u8]) -> usize {
    let mut buf = [0u8; 4096];
    let n = encode(msg, &mut buf).expect("encoding a request");
    stream.write_all(&buf[..n]).expect("sending a request");
    stream
        .read_exact(&mut reply[..3])
        .expect("reading a reply header");
    let size = u16::from_be_bytes([reply[0], reply[1]]) as usize;
    stream
        .read_exact(&mut reply[3..size])
        .expect("reading a reply body");
    size
}

/// A raw RTDE connection to `sim` that has agreed on protocol version 2.
fn raw_session(sim: &Ursim) -> TcpStream {
    let mut s = TcpStream::connect(sim.rtde).expect("the RTDE port accepts");
    s.set_read_timeout(Some(TIMEOUT))
        .expect("setting a timeout");
    let mut reply = [0u8; 64];
    let n = request(
        &mut s,
        &Message::RequestProtocolVersion { version: 2 },
        &mut reply,
    );
    assert_eq!(
        decode(&reply[..n], Sender::Controller),
        Ok(Message::ProtocolVersionReply { accepted: true })
    );
    s
}

#[test]
fn the_server_tolerates_what_real_clients_do() {
    let _one = flowrt_tests::exclusive();
    let sim = Ursim::start(&[]);
    let mut s = raw_session(&sim);
    let mut reply = [0u8; 4096];
    // A trailing comma; a register in two recipes of one client; ids 1, 2 in setup order.
    let setup = Message::SetupInputs {
        names: "input_int_register_30,input_double_register_40,",
    };
    let n = request(&mut s, &setup, &mut reply);
    assert_eq!(
        decode(&reply[..n], Sender::Controller),
        Ok(Message::SetupInputsReply {
            recipe_id: 1,
            types: "INT32,DOUBLE"
        })
    );
    let n = request(
        &mut s,
        &Message::SetupInputs {
            names: "input_int_register_30",
        },
        &mut reply,
    );
    assert_eq!(
        decode(&reply[..n], Sender::Controller),
        Ok(Message::SetupInputsReply {
            recipe_id: 2,
            types: "INT32"
        })
    );
    let outputs = Message::SetupOutputs {
        frequency_hz: 125.0,
        names: "timestamp,actual_qq,input_int_register_30",
    };
    let n = request(&mut s, &outputs, &mut reply);
    assert_eq!(
        decode(&reply[..n], Sender::Controller),
        Ok(Message::SetupOutputsReply {
            recipe_id: 0,
            types: "DOUBLE,NOT_FOUND,INT32"
        })
    );
    let outputs = Message::SetupOutputs {
        frequency_hz: 125.0,
        names: "timestamp,input_int_register_30",
    };
    let n = request(&mut s, &outputs, &mut reply);
    assert_eq!(
        decode(&reply[..n], Sender::Controller),
        Ok(Message::SetupOutputsReply {
            recipe_id: 1,
            types: "DOUBLE,INT32"
        })
    );

    // Another client cannot take the register; it can read it.
    let mut other = TcpStream::connect(sim.rtde).expect("the RTDE port accepts");
    other
        .set_read_timeout(Some(TIMEOUT))
        .expect("setting a timeout");
    let n = request(
        &mut other,
        &Message::SetupInputs {
            names: "input_int_register_30",
        },
        &mut reply,
    );
    assert_eq!(
        decode(&reply[..n], Sender::Controller),
        Ok(Message::SetupInputsReply {
            recipe_id: 0,
            types: "IN_USE"
        })
    );

    // Write the register through recipe 2 and read it back in the 125 Hz stream.
    let mut data = [0u8; 8];
    data[4..].copy_from_slice(&(-7i32).to_be_bytes());
    let mut buf = [0u8; 64];
    let n = encode(
        &Message::Data {
            recipe_id: 2,
            payload: &data[4..],
        },
        &mut buf,
    )
    .expect("encoding data");
    s.write_all(&buf[..n]).expect("sending data");
    let n = request(&mut s, &Message::Start, &mut reply);
    assert_eq!(
        decode(&reply[..n], Sender::Controller),
        Ok(Message::StartReply { accepted: true })
    );
    let mut stamps = Vec::new();
    while stamps.len() < 3 {
        s.read_exact(&mut reply[..3])
            .expect("reading a data header");
        let size = u16::from_be_bytes([reply[0], reply[1]]) as usize;
        s.read_exact(&mut reply[3..size])
            .expect("reading a data body");
        let Ok(Message::Data {
            recipe_id: 1,
            payload,
        }) = decode(&reply[..size], Sender::Controller)
        else {
            continue;
        };
        assert_eq!(payload.len(), 12);
        assert_eq!(i32::from_be_bytes(payload[8..12].try_into().unwrap()), -7);
        stamps.push(f64::from_be_bytes(payload[..8].try_into().unwrap()));
    }
    assert!(
        (stamps[1] - stamps[0] - 0.008).abs() < 1e-9,
        "125 Hz on a 500 Hz controller: {stamps:?}"
    );
}

#[test]
fn the_config_file_sets_the_model_the_controller_version_and_the_start_state() {
    let _one = flowrt_tests::exclusive();
    let dir = tempfile::tempdir().expect("a temporary directory");
    let path = dir.path().join("flowrt.toml");
    let q = [1.0, -1.5, 1.4, -1.2, -1.57, 0.3];
    std::fs::write(
        &path,
        format!(
            "[robot]\nmodel = \"ur5\"\n[ursim]\ncontroller_version = [3, 14, 2, 9]\nstart_q_rad = {q:?}\npowered_off = true\n"
        ),
    )
    .expect("writing the config");
    let sim = Ursim::start(&["--config", path.to_str().expect("a UTF-8 temp path")]);
    let mut client = connect(&sim);
    let v = client.controller_version();
    assert_eq!((v.major, v.minor, v.bugfix, v.build), (3, 14, 2, 9));
    assert_eq!(client.frequency_hz(), 125.0);
    poll_until(
        &mut client,
        Duration::from_secs(5),
        "the first package",
        |_| true,
    );
    assert_eq!(client.sample().robot_mode, RobotMode::PowerOff.code());
    assert_eq!(client.sample().actual_q_rad, q);
}

#[test]
fn oversized_recipes_and_endless_lines_are_refused() {
    let _one = flowrt_tests::exclusive();
    let sim = Ursim::start(&[]);
    let mut s = TcpStream::connect(sim.rtde).expect("the RTDE port accepts");
    s.set_read_timeout(Some(TIMEOUT))
        .expect("setting a timeout");
    let mut reply = [0u8; 8192];
    // 200 x VECTOR6D is 9,600 bytes a package: over the package limit.
    let names = vec!["actual_q"; 200].join(",");
    let setup = Message::SetupOutputs {
        frequency_hz: 500.0,
        names: &names,
    };
    let n = request(&mut s, &setup, &mut reply);
    assert!(matches!(
        decode(&reply[..n], Sender::Controller),
        Ok(Message::SetupOutputsReply { recipe_id: 0, .. })
    ));

    let mut dash = TcpStream::connect(sim.dashboard).expect("the dashboard accepts");
    dash.set_read_timeout(Some(TIMEOUT))
        .expect("setting a timeout");
    dash.write_all(&[b'x'; 10_000]).expect("sending");
    let mut answer = String::new();
    let _ = dash.read_to_string(&mut answer);
    assert!(answer.contains("error: line longer than"), "{answer}");
    let mut fresh =
        Dashboard::connect(sim.dashboard, TIMEOUT).expect("the dashboard still accepts");
    assert_eq!(
        fresh.robot_mode().expect("robotmode answers"),
        RobotMode::Running
    );
}

#[test]
fn injected_delay_holds_every_package_back() {
    let _one = flowrt_tests::exclusive();
    let sim = Ursim::start(&[]);
    let mut client = connected(&sim);
    assert_eq!(sim.control("delay 200 20"), "ok");
    std::thread::sleep(Duration::from_millis(500));
    client.poll().expect("the link stays up");
    let answer = sim.control("state");
    let controller_time_s: f64 = answer
        .split_whitespace()
        .find_map(|w| w.strip_prefix("time_s="))
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no time_s in '{answer}'"));
    // A package cannot arrive before its 200 ms have passed; the margin covers a late clock tick.
    let lag_s = controller_time_s - client.sample().timestamp_s;
    assert!(lag_s >= 0.1, "the newest package is only {lag_s} s old");
}

/// The speed slider set over RTDE, as ur_rtde's `setSpeedSlider` does: `speed_slider_fraction`
/// takes effect only in a package whose `speed_slider_mask` has bit 0 set.
#[test]
fn the_speed_slider_follows_rtde_inputs_only_under_its_mask() {
    let _one = flowrt_tests::exclusive();
    let sim = Ursim::start(&[]);
    let mut s = raw_session(&sim);
    let mut reply = [0u8; 4096];
    let n = request(
        &mut s,
        &Message::SetupInputs {
            names: "speed_slider_mask,speed_slider_fraction",
        },
        &mut reply,
    );
    assert_eq!(
        decode(&reply[..n], Sender::Controller),
        Ok(Message::SetupInputsReply {
            recipe_id: 1,
            types: "UINT32,DOUBLE"
        })
    );
    let scaling = || {
        let state = sim.control("state");
        state
            .split_whitespace()
            .find_map(|w| w.strip_prefix("speed_scaling="))
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or_else(|| panic!("no speed_scaling in {state:?}"))
    };
    let mut send = |mask: u32, fraction: f64| {
        let mut payload = [0u8; 12];
        payload[..4].copy_from_slice(&mask.to_be_bytes());
        payload[4..].copy_from_slice(&fraction.to_be_bytes());
        let mut buf = [0u8; 64];
        let n = encode(
            &Message::Data {
                recipe_id: 1,
                payload: &payload,
            },
            &mut buf,
        )
        .expect("encoding data");
        s.write_all(&buf[..n]).expect("sending data");
        // The simulator applies a package as it reads it: give it a moment.
        std::thread::sleep(Duration::from_millis(50));
    };
    send(0, 0.3);
    assert_eq!(scaling(), 1.0, "the mask was clear");
    send(1, 0.25);
    assert_eq!(scaling(), 0.25);
    send(1, 1.5);
    assert_eq!(scaling(), 0.25, "a fraction outside 0..=1 is ignored");
}
