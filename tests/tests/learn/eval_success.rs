//! `flowrt eval` can say yes: with the robot demos' scripted expert as an external policy node
//! (`--policy external`), the box reaches its goal and the episode ends on the world's success
//! flag, before its time limit, with the box within the success radius.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use flowrt_learn::demos::expert::Expert;
use flowrt_learn::eval::EvalReport;
use flowrt_runtime::bus::Bus;
use flowrt_runtime::msg::{ActionChunk, InferRequest, RobotState, WorldState, topic};
use flowrt_tests::{command, unique_namespace};

/// The world's success radius around the goal point (`flowrt_world::table::SUCCESS_RADIUS_M`).
const SUCCESS_RADIUS_M: f64 = 0.03;

/// Answers every request of the servo with the expert's next chunk, from the newest robot state
/// and world state, until `stop`.
fn expert_node(namespace: &str, stop: Arc<AtomicBool>) -> JoinHandle<u64> {
    let bus = Bus::builder()
        .namespace(namespace)
        .name("eval-test-expert")
        .create()
        .unwrap();
    std::thread::spawn(move || {
        let states = bus
            .subscriber::<RobotState>(topic::ROBOT_STATE)
            .create()
            .unwrap();
        let worlds = bus
            .subscriber::<WorldState>(topic::SIM_WORLD)
            .create()
            .unwrap();
        let requests = bus
            .subscriber::<InferRequest>(topic::INFER_REQUEST)
            .create()
            .unwrap();
        let actions = bus
            .publisher::<ActionChunk>(topic::ACTIONS)
            .create()
            .unwrap();
        let dt_ns = 100_000_000;
        let mut expert = Expert::new(true, 0, dt_ns as f64 * 1e-9, 4);
        let (mut state, mut world, mut pending) = (None, None, false);
        while !stop.load(Ordering::Relaxed) {
            requests.wait(Duration::from_millis(5)).unwrap();
            while requests.receive().unwrap().is_some() {
                pending = true;
            }
            if let Some(s) = states.latest().unwrap() {
                state = Some(*s);
            }
            if let Some(w) = worlds.latest().unwrap() {
                world = Some(*w);
            }
            // A request before the camera is up waits for the first world state.
            let (true, Some(s), Some(w)) = (pending, state, world) else {
                continue;
            };
            let mut chunk = ActionChunk {
                chunk_id: actions.sent() + 1,
                t_obs_ns: s.host_ns,
                dt_ns,
                ..ActionChunk::default()
            };
            for a in expert.plan([s.tcp_pose[0], s.tcp_pose[1], s.tcp_pose[2]], &w, 16) {
                chunk.push(a).unwrap();
            }
            actions.send(chunk).unwrap();
            pending = false;
        }
        actions.sent()
    })
}

#[test]
fn the_expert_as_an_external_policy_succeeds_and_the_episode_ends_on_success() {
    let dir = tempfile::tempdir().unwrap();
    let namespace = unique_namespace("eval_success");
    let config = dir.path().join("flowrt.toml");
    // A loaded machine stalls the simulator for tens of ms; the demos' watchdog rides that out.
    let text = format!("[bus]\nnamespace = \"{namespace}\"\n[servo]\nwatchdog_ms = 200.0\n");
    std::fs::write(&config, text).unwrap();
    let json = dir.path().join("report.json");
    let stop = Arc::new(AtomicBool::new(false));
    let node = expert_node(&namespace, Arc::clone(&stop));

    let out = command("flowrt")
        .args([
            "eval",
            "--policy",
            "external",
            "--task",
            "1",
            "--episodes",
            "1",
        ])
        .args(["--time-limit", "60", "--config"])
        .arg(&config)
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    stop.store(true, Ordering::Relaxed);
    let chunks = node.join().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "flowrt eval failed: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(chunks > 0, "the servo never asked the external node");

    let report: EvalReport =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(report.policy, "external");
    let e = &report.episodes[0];
    assert!(e.success && !e.timed_out, "{stdout}\n{e:?}");
    assert!(e.duration_s < report.time_limit_s, "{e:?}");
    let last = e.final_distance_m.expect("the box stays on the table");
    assert!(last <= SUCCESS_RADIUS_M, "{e:?}");
    assert!(e.start_distance_m.unwrap() > SUCCESS_RADIUS_M, "{e:?}");
    assert!(e.count("Accepted") > 0 && e.executed_actions > 0, "{e:?}");
    assert_eq!(report.totals.successes, 1);
    assert!(
        stdout.contains("task 1 seen: success 1/1 (100%)"),
        "{stdout}"
    );
}
