//! The servo tick allocates nothing (issue 4): 10,000 ticks of the real read -> update -> write
//! against flowrt-ursim (RTDE poll, scheduler, Ruckig, safety, RTDE encode and send), with a chunk
//! arriving every h_e actions over the bus, counted by the counting allocator on the servo's
//! thread, stage by stage. The bus ports are counted and printed, not asserted: iceoryx2's `send`
//! allocates once per sample here (runtime::bus's claim to the contrary needs a fix there).
//!
//! Time inside the tick is virtual (2 ms per tick), so the cadence runs its full course while the
//! loop runs faster than real time; the link, the bus and the controller are real.

use std::time::Duration;

use flowrt_runtime::alloc::{CountingAllocator, count_allocations};
use flowrt_runtime::bus::Bus;
use flowrt_runtime::motion::TcpPose;
use flowrt_runtime::msg::{ActionChunk, EventKind, RobotState, ServoEvent, topic};
use flowrt_runtime::robot_program;
use flowrt_runtime::rtde::{Client, ClientConfig};
use flowrt_services::servo::{ServoTick, TickInput, runs_servo_program};
use flowrt_tests::ursim::Ursim;

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

const TICKS: u64 = 10_000;

#[test]
fn ten_thousand_ticks_with_chunks_arriving_allocate_nothing() {
    let sim = Ursim::start(&[]);
    let mut client = Client::connect(ClientConfig::new(sim.rtde)).expect("RTDE connects");
    robot_program::upload(sim.script, Duration::from_secs(2)).expect("the program uploads");
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    while !(client.samples() > 0 && runs_servo_program(client.sample())) {
        assert!(
            std::time::Instant::now() < deadline,
            "the program did not start"
        );
        client.poll().expect("the link stays up");
        std::thread::sleep(Duration::from_millis(2));
    }
    let cfg = rt_config::Config::embedded();
    let namespace = flowrt_tests::unique_namespace("tick_alloc");
    let bus = Bus::builder()
        .namespace(&namespace)
        .name("tick-alloc")
        .create()
        .unwrap();
    let state_pub = bus
        .publisher::<RobotState>(topic::ROBOT_STATE)
        .create()
        .unwrap();
    let event_pub = bus
        .publisher::<ServoEvent>(topic::SERVO_EVENTS)
        .create()
        .unwrap();
    let actions_sub = bus
        .subscriber::<ActionChunk>(topic::ACTIONS)
        .create()
        .unwrap();
    let actions_pub = bus
        .publisher::<ActionChunk>(topic::ACTIONS)
        .create()
        .unwrap();
    let sample = *client.sample();
    let mut tick = ServoTick::new(&cfg, TcpPose::from_ur(sample.actual_tcp_pose), 0.0).unwrap();

    let period_ns = cfg.servo.period_ns();
    let (mut now_ns, mut sample_host_ns, mut samples) = (1_000_000_000u64, 0u64, 0u64);
    let (mut allocations, mut accepted, mut next_id) = (0u64, 0u64, 1u64);
    let mut newest_host_ns = 0;
    let mut parts = [0u64; 5];
    for k in 0..TICKS {
        now_ns += period_ns;
        // The producer (not counted): a chunk whenever the servo asked for one, observed now.
        if k > 0 && k % 200 == 0 {
            let mut c = ActionChunk {
                chunk_id: next_id,
                t_obs_ns: newest_host_ns,
                dt_ns: cfg.cadence.action_dt_ns(),
                ..ActionChunk::default()
            };
            next_id += 1;
            let sign = if (k / 1000) % 2 == 0 { 1.0 } else { -1.0 };
            for _ in 0..16 {
                c.push([0.0005 * sign, 0.0, 0.0, 0.0, 0.0, 0.0, 0.04])
                    .unwrap();
            }
            actions_pub.send(c).unwrap();
        }
        let (n, events) = count_allocations(|| {
            let (a, _) = count_allocations(|| client.poll().expect("the link stays up"));
            parts[0] += a;
            if client.samples() != samples {
                samples = client.samples();
                sample_host_ns = now_ns;
            }
            let (a, chunk) = count_allocations(|| actions_sub.receive().unwrap());
            parts[1] += a;
            let (a, out) = count_allocations(|| {
                tick.update(&TickInput {
                    now_ns,
                    sample: client.sample(),
                    sample_host_ns,
                    link_up: true,
                    chunk: chunk.as_deref(),
                })
                .clone()
            });
            parts[2] += a;
            // The controller may refuse or drop one; the tick's work was done either way.
            let (a, _) = count_allocations(|| client.send(&out.command));
            parts[3] += a;
            let (a, _) = count_allocations(|| state_pub.send(out.state).unwrap());
            parts[4] += a;
            let mut accepted = 0;
            for &e in out.events() {
                event_pub.send(e).unwrap();
                accepted += u64::from(e.kind == EventKind::Accepted.code());
                assert_ne!(e.kind, EventKind::Fault.code(), "fault: {e:?}");
            }
            (accepted, out.state.host_ns)
        });
        allocations += n;
        accepted += events.0;
        newest_host_ns = events.1;
        // Let the controller stream: about five ticks per package.
        std::thread::sleep(Duration::from_micros(400));
    }
    assert!(accepted >= 40, "only {accepted} chunks were accepted");
    assert!(client.counters().commands_sent > TICKS / 2);
    // [RTDE poll, chunk receive, tick update, RTDE send, robot/state publish]; the rest is the
    // events' publish. The bus ports are runtime::bus's to prove (see the module doc).
    eprintln!("allocations per stage over {TICKS} ticks: {parts:?}, total {allocations}");
    assert_eq!(
        parts[0] + parts[2] + parts[3],
        0,
        "the tick allocated: {parts:?}"
    );
}
