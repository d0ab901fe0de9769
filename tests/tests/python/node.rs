//! A Python policy node (python/examples/policy_node.py, on the iceoryx2 PyPI bindings) drives
//! the real servo: flowrt-ursim, flowrt-servo and the synthetic flowrt-camera run, the Python
//! node answers every InferRequest with a chunk from the observation window, and the servo
//! accepts and executes them with the h_e cadence; the chunk the node poisons with a NaN is
//! rejected whole with reason NonFinite.

use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufRead, BufReader};
use std::process::Stdio;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use flowrt_runtime::bus::Bus;
use flowrt_runtime::msg::{EventKind, Reason, RobotState, ServoEvent, topic};
use flowrt_tests::service::{Service, WAIT};
use flowrt_tests::ursim::Ursim;
use flowrt_tests::{KillOnDrop, command, python, unique_namespace};

/// The chunk the Python node fills with a NaN.
const NAN_CHUNK: u64 = 3;
const H_E: usize = 4;

#[test]
fn python_policy_chunks_are_accepted_executed_h_e_at_a_time_and_a_nan_is_rejected() {
    let sim = Ursim::start(&[]);
    let namespace = unique_namespace("python_node");
    let dir = tempfile::tempdir().expect("a temp dir");
    let config = dir.path().join("flowrt.toml");
    std::fs::write(
        &config,
        format!(
            "[robot]\nrtde_port = {}\ndashboard_port = {}\nscript_port = {}\n\n[bus]\nnamespace = \"{namespace}\"\n\n\
             [cadence]\nh_e = {H_E}\n\n[servo]\nwatchdog_ms = 200.0\n\n[rt.servo]\npriority = 0\nmlock = false\nrequired = false\n\n\
             [cameras.agent]\nwidth = 320\nheight = 240\n\n[cameras.hand]\nwidth = 320\nheight = 240\n\n[policy]\nbackend = \"external\"\n",
            sim.rtde.port(),
            sim.dashboard.port(),
            sim.script.port()
        ),
    )
    .expect("writing the test config");
    let bus = Bus::builder()
        .namespace(&namespace)
        .name("python_node_test")
        .create()
        .expect("the test's bus");
    let events = bus
        .subscriber::<ServoEvent>(topic::SERVO_EVENTS)
        .create()
        .expect("servo/events");
    let states = bus
        .subscriber::<RobotState>(topic::ROBOT_STATE)
        .create()
        .expect("robot/state");
    let mut seen_events: Vec<ServoEvent> = Vec::new();
    let mut seen_states: Vec<(u64, RobotState)> = Vec::new();
    let pump = |events_out: &mut Vec<ServoEvent>, states_out: &mut Vec<(u64, RobotState)>| {
        while let Ok(Some(e)) = events.receive() {
            events_out.push(*e);
        }
        while let Ok(Some(s)) = states.receive() {
            states_out.push((s.stamp().seq, *s));
        }
    };

    let camera = Service::start("flowrt-camera", &config);
    let _servo = KillOnDrop(
        command("flowrt-servo")
            .arg("--config")
            .arg(&config)
            .env("RUST_LOG", "error")
            .stdout(Stdio::null())
            .spawn()
            .expect("flowrt-servo starts"),
    );
    let end = Instant::now() + WAIT;
    while !seen_events
        .iter()
        .any(|e| e.kind == EventKind::Ready.code())
    {
        assert!(Instant::now() < end, "flowrt-servo never published Ready");
        pump(&mut seen_events, &mut seen_states);
        std::thread::sleep(Duration::from_millis(5));
    }

    let mut node = python::script("examples/policy_node.py")
        .args(["--namespace", &namespace, "--h-a", "16", "--dt-ms", "100"])
        .args(["--nan-chunk", &NAN_CHUNK.to_string()])
        .stdout(Stdio::piped())
        .spawn()
        .expect("the Python policy node starts");
    let stdout = node.stdout.take().expect("piped stdout");
    let node = KillOnDrop(node);
    let (tx, lines) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let ready = lines
        .recv_timeout(WAIT)
        .expect("the Python node prints its ready line");
    assert!(
        ready.contains("\"ready\": true"),
        "unexpected first line {ready:?}"
    );

    // Run until a dozen Python chunks were accepted (a 2-core CI box may need a while).
    let end = Instant::now() + Duration::from_secs(60);
    let accepted = |ev: &[ServoEvent]| {
        ev.iter()
            .filter(|e| e.kind == EventKind::Accepted.code())
            .count()
    };
    while accepted(&seen_events) < 12 {
        assert!(
            Instant::now() < end,
            "the servo accepted only {} Python chunks",
            accepted(&seen_events)
        );
        pump(&mut seen_events, &mut seen_states);
        std::thread::sleep(Duration::from_millis(5));
    }
    drop(node);
    pump(&mut seen_events, &mut seen_states);
    camera.stop();
    let published: Vec<String> = lines.try_iter().collect();

    let rejected: Vec<&ServoEvent> = seen_events
        .iter()
        .filter(|e| e.kind == EventKind::Rejected.code())
        .collect();
    assert_eq!(rejected.len(), 1, "rejections: {rejected:?}");
    assert_eq!(
        (rejected[0].chunk_id, rejected[0].reason),
        (NAN_CHUNK, Reason::NonFinite.code())
    );
    assert!(
        published
            .iter()
            .any(|l| l.contains(&format!("\"chunk_id\": {NAN_CHUNK},"))
                && l.contains("\"nan\": true")),
        "the node did not report its NaN chunk: {published:?}"
    );

    // Each chunk runs exactly h_e consecutive actions, except the newest (cut off by the end of
    // the run) and any whose successor came late (those run on past h_e by design).
    let late: BTreeSet<u64> = seen_events
        .iter()
        .filter(|e| e.kind == EventKind::Late.code() || e.kind == EventKind::Starved.code())
        .map(|e| e.chunk_id)
        .collect();
    let mut runs: BTreeMap<u64, BTreeSet<u32>> = BTreeMap::new();
    for (_, st) in seen_states
        .iter()
        .filter(|(_, st)| st.action_index != u32::MAX)
    {
        runs.entry(st.chunk_id).or_default().insert(st.action_index);
    }
    // A busy test process can lose robot/state samples (a gap in the stamp's seq): the chunks
    // running around a gap are not judged.
    let mut unseen: BTreeSet<u64> = BTreeSet::new();
    for w in seen_states.windows(2) {
        if w[1].0 != w[0].0 + 1 {
            unseen.extend([w[0].1.chunk_id, w[1].1.chunk_id]);
        }
    }
    assert!(
        !runs.contains_key(&NAN_CHUNK),
        "the rejected chunk was executed"
    );
    let last = *runs.keys().next_back().expect("some chunk ran");
    // Every judged chunk hands over to its successor after a window of exactly h_e actions; a
    // servo that overran on a loaded 2-core box may publish no tick of a middle action, so the
    // full count is required of most chunks, not all.
    let judged: Vec<(u64, &BTreeSet<u32>)> = runs
        .iter()
        .filter(|(id, _)| **id != last && !late.contains(id) && !unseen.contains(id))
        .map(|(id, actions)| (*id, actions))
        .collect();
    for (id, actions) in &judged {
        let (lo, hi) = (*actions.first().unwrap(), *actions.last().unwrap());
        assert_eq!(
            (hi - lo) as usize,
            H_E - 1,
            "chunk {id} ran {actions:?}, not a window of h_e"
        );
    }
    let on_cadence: Vec<u64> = judged
        .iter()
        .filter(|(_, actions)| actions.len() == H_E)
        .map(|(id, _)| *id)
        .collect();
    assert!(
        on_cadence.len() >= 5,
        "only chunks {on_cadence:?} ran on cadence (late: {late:?}, states lost around: {unseen:?})"
    );
}
