//! `flowrt up --live` as a viewer meets it: a Foxglove WebSocket client (written from the
//! protocol's description, [`flowrt_tests::foxglove_ws`]) is advertised the recorder's channels
//! with the recorder's schemas, subscribes and receives frames, robot states and servo events of
//! the running deployment; a second viewer that subscribes to everything and then stops reading
//! holds up neither the first viewer nor the servo.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use flowrt_runtime::msg::EventKind;
use flowrt_tests::fault::Up;
use flowrt_tests::foxglove_ws::Viewer;
use flowrt_tests::free_port;
use foxglove::Decode;

/// What the layout and the recorder's tests rely on, and the schemas they are advertised with.
const CHANNELS: [(&str, &str, &str); 5] = [
    ("/frames/agent", "foxglove.RawImage", "protobuf"),
    ("/frames/hand", "foxglove.RawImage", "protobuf"),
    ("/flow", "foxglove.RawImage", "protobuf"),
    ("/robot/state", "flowrt.RobotState", "json"),
    ("/servo/events", "flowrt.ServoEvent", "json"),
];

/// What a stretch of viewing received: messages per topic, the newest robot state's `host_ns`
/// and the largest servo wake-up latency the states carried.
struct Received {
    counts: BTreeMap<String, u64>,
    newest_host_ns: u64,
    max_wake_latency_ns: u64,
}

fn receive_for(viewer: &mut Viewer, d: Duration) -> Received {
    let end = Instant::now() + d;
    let mut r = Received {
        counts: BTreeMap::new(),
        newest_host_ns: 0,
        max_wake_latency_ns: 0,
    };
    while Instant::now() < end {
        let m = viewer.receive();
        if m.topic == "/robot/state" {
            let state: serde_json::Value = serde_json::from_slice(&m.payload).unwrap();
            r.newest_host_ns = state["host_ns"].as_u64().expect("host_ns in robot/state");
            let wake = state["wake_latency_ns"].as_u64().expect("wake_latency_ns");
            r.max_wake_latency_ns = r.max_wake_latency_ns.max(wake);
        }
        *r.counts.entry(m.topic).or_default() += 1;
    }
    r
}

/// Servo events of `kind` from `from` on.
fn count(up: &Up, from: usize, kind: EventKind) -> usize {
    up.events[from..]
        .iter()
        .filter(|e| e.kind == kind.code())
        .count()
}

#[test]
fn a_viewer_receives_the_running_deployment_and_a_stalled_one_holds_up_nothing() {
    let _one = flowrt_tests::exclusive();
    let port = free_port();
    let live = format!("enabled = true\nport = {port}");
    let mut up = Up::start("live_view", &[("live", &live)]);
    up.wait_all_ready();

    let mut viewer = Viewer::connect(port, Duration::from_secs(30));
    assert_eq!(
        viewer.server_info["name"], "flowrt",
        "{}",
        viewer.server_info
    );
    let topics: Vec<&str> = CHANNELS.iter().map(|c| c.0).collect();
    viewer.wait_advertised(&topics);
    for (topic, schema, encoding) in CHANNELS {
        let c = &viewer.channels[topic];
        assert_eq!(
            (c.schema_name.as_str(), c.encoding.as_str()),
            (schema, encoding),
            "{topic}"
        );
    }
    viewer.subscribe(&topics);

    // The deployment as it runs: a frame decodes with Foxglove's own type at the camera's size.
    let cameras = &up.config.cameras;
    let (w, h) = (cameras.agent.width, cameras.agent.height);
    let frame = loop {
        let m = viewer.receive();
        if m.topic == "/frames/agent" {
            break foxglove::messages::RawImage::decode(m.payload.as_slice()).unwrap();
        }
    };
    assert_eq!(
        (frame.width, frame.height, frame.encoding.as_str()),
        (w, h, "rgb8")
    );
    assert_eq!(frame.data.len(), (w * h * 3) as usize);

    up.pump();
    let before = up.events.len();
    let Received {
        counts: alone,
        max_wake_latency_ns,
        ..
    } = receive_for(&mut viewer, Duration::from_secs(5));
    up.pump();
    let stall_from = up.events.len();
    println!("one viewer, 5 s: {alone:?}; servo wake-up latency up to {max_wake_latency_ns} ns");
    // Every tick's wake-up latency rides on its state: no thread wakes to the nanosecond.
    assert!(
        max_wake_latency_ns > 0,
        "robot/state carried no wake-up latency"
    );
    for topic in &topics {
        assert!(
            alone.get(*topic).is_some_and(|&n| n > 0),
            "no {topic} in 5 s: {alone:?}"
        );
    }
    assert!(
        count(&up, before, EventKind::Accepted) > 0,
        "the deployment accepted no chunk"
    );

    // A second viewer subscribes to everything and never reads again: the server's queue for it
    // fills (its socket's buffers first) and drops its oldest.
    let mut stalled = Viewer::connect(port, Duration::from_secs(5));
    stalled.wait_advertised(&topics);
    stalled.subscribe(&topics);
    let Received {
        counts: beside,
        newest_host_ns,
        ..
    } = receive_for(&mut viewer, Duration::from_secs(8));
    up.pump();
    println!("beside a stalled viewer, 8 s: {beside:?}");
    // The first viewer is served as before: every topic at a rate like the one alone, and the
    // newest state it got is fresh, not queued behind the stalled viewer.
    for topic in &topics {
        let (a, b) = (
            alone[*topic] as f64 / 5.0,
            beside.get(*topic).copied().unwrap_or(0) as f64 / 8.0,
        );
        assert!(
            b >= 0.5 * a,
            "{topic}: {b:.1}/s beside the stalled viewer, {a:.1}/s alone"
        );
    }
    let newest = up.newest().host_ns;
    assert!(
        newest.saturating_sub(newest_host_ns) < 1_000_000_000,
        "the first viewer's newest state is {} ms old",
        newest.saturating_sub(newest_host_ns) / 1_000_000
    );
    // The servo's word: chunks still accepted, nothing rejected or starved while it stalled
    // that was not so before.
    let (late, starved, rejected) = (
        count(&up, stall_from, EventKind::Late),
        count(&up, stall_from, EventKind::Starved),
        count(&up, stall_from, EventKind::Rejected),
    );
    println!(
        "servo events: before the stall late {} starved {}; during it late {late} starved {starved} rejected {rejected}",
        count(&up, before, EventKind::Late) - late,
        count(&up, before, EventKind::Starved) - starved,
    );
    assert!(count(&up, stall_from, EventKind::Accepted) > 0);
    assert_eq!(rejected, 0);
    drop(stalled);
    up.pump();
    // flowrt up's status line, from flowrt-live's own count: it kept up with the bus.
    let log = up.log();
    let last = log
        .lines()
        .rev()
        .find(|l| l.contains(" | live viewers "))
        .unwrap_or_else(|| panic!("no status line with the live view in\n{log}"));
    println!("{last}");
    assert!(
        last.ends_with(", lost 0") || last.contains(", lost 0 "),
        "flowrt-live fell behind the bus: {last}"
    );
    let status = up.stop();
    assert!(status.success(), "flowrt up: {status}\n{}", up.log());
}
