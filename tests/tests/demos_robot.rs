//! `flowrt demos --embodiment robot` as a user runs it: one episode through the real flowrt-ursim,
//! flowrt-servo, synthetic camera and recorder with the scripted expert, then the dataset loader
//! reads it back: the summary describes the demo, the steps have the asked shapes, the mask
//! covers the box, and the loader's action labels are the actions the expert sent, as the servo
//! executed them.

use std::collections::BTreeMap;

use flowrt_services::learn::{Embodiment, LoadOptions, load};
use flowrt_services::recorder::{Recording, json};
use flowrt_tests::command;

#[test]
fn a_robot_demo_is_recorded_succeeds_and_loads_with_its_actions() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demos");
    let run = command("flowrt")
        .args(["demos", "--task", "3", "--count", "1", "--seed", "5"])
        .args([
            "--embodiment",
            "robot",
            "--behavior",
            "push",
            "--time-limit",
            "40",
        ])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "flowrt demos failed: {stdout}\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(stdout.contains("1/1 episodes succeeded"), "{stdout}");

    let episodes = load(&[out.clone()], &LoadOptions::tiny()).unwrap();
    assert_eq!(episodes.len(), 1);
    let ep = &episodes[0];
    let m = &ep.meta;
    assert_eq!((m.task, m.seed, m.embodiment), (3, 5, Embodiment::Robot));
    assert_eq!((m.scenario.as_str(), m.behavior.as_str()), ("seen", "push"));
    assert!(
        m.success && m.instruction.contains("right blue point"),
        "{m:?}"
    );
    assert_eq!((m.action_dt_ms, m.h_e), (100.0, 4));

    // A pushing episode of seconds, one step per 100 ms action.
    assert!(ep.steps.len() >= 30, "{} steps", ep.steps.len());
    for s in &ep.steps {
        assert_eq!(s.agent.len(), 3 * 96 * 96);
        assert_eq!(s.hand.as_ref().map(Vec::len), Some(3 * 56 * 56));
        assert_eq!(s.masks.len(), 1);
        assert_eq!(s.masks[0].len(), 48 * 48);
        assert!(s.proprio.is_some() && s.action.is_some());
    }
    // The box is in view (the gripper may hide part of it) in every step.
    assert!(
        ep.steps
            .iter()
            .all(|s| s.masks[0].iter().filter(|&&v| v == 1.0).count() >= 4)
    );
    // Steps are an action period apart (two where the recorder lost a frame or its labels).
    let gaps: Vec<f64> = ep
        .steps
        .windows(2)
        .map(|w| (w[1].t_unix_ns - w[0].t_unix_ns) as f64 / 1e6)
        .collect();
    assert!(gaps.iter().all(|g| (66.0..=210.0).contains(g)), "{gaps:?}");
    let regular = gaps.iter().filter(|g| (66.0..=134.0).contains(*g)).count();
    assert!(regular * 10 >= gaps.len() * 9, "{gaps:?}");

    // What the expert sent and the servo executed, in order: (chunk, action index) from the
    // robot states, the action from its chunk.
    let rec = Recording::open(&ep.meta.path).unwrap();
    let chunks: BTreeMap<u64, json::ActionChunk> = rec
        .json::<json::ActionChunk>("/actions")
        .unwrap()
        .into_iter()
        .map(|c| (c.chunk_id, c))
        .collect();
    let mut commanded: Vec<[f64; 7]> = Vec::new();
    let mut last = None;
    for s in rec.json::<json::RobotState>("/robot/state").unwrap() {
        if let Some(i) = s.action_index {
            if last != Some((s.chunk_id, i)) {
                last = Some((s.chunk_id, i));
                commanded.push(chunks[&s.chunk_id].actions[i as usize]);
            }
        }
    }
    // The loader labels each step with the action executing in its middle: one of the commanded
    // actions (or zero motion while the servo held), so the labels walk the commanded path, one
    // step per action period. (The measured motion covers about half of it: the servo composes
    // each chunk from the pose measured at its t_obs, which trails the command.)
    for (k, s) in ep.steps.iter().enumerate() {
        let a = s.action.unwrap();
        let held = a[..6].iter().all(|v| *v == 0.0);
        let sent = commanded
            .iter()
            .any(|c| (0..7).all(|j| c[j] as f32 == a[j]));
        assert!(held || sent, "step {k}: {a:?} was never commanded");
    }
    let path = |steps: &mut dyn Iterator<Item = [f64; 3]>| {
        let (mut len, mut net) = (0.0, [0.0; 3]);
        for d in steps {
            len += (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            (0..3).for_each(|j| net[j] += d[j]);
        }
        (len, net)
    };
    let (cmd_len, cmd_net) = path(&mut commanded.iter().map(|a| [a[0], a[1], a[2]]));
    let (exe_len, exe_net) = path(&mut ep.steps.iter().map(|s| {
        let a = s.action.unwrap();
        [f64::from(a[0]), f64::from(a[1]), f64::from(a[2])]
    }));
    eprintln!(
        "commanded {} actions: path {cmd_len:.3} m, net {cmd_net:.3?}; executed {} steps: path {exe_len:.3} m, net {exe_net:.3?}",
        commanded.len(),
        ep.steps.len()
    );
    assert!(cmd_len > 0.2, "the expert barely moved: {cmd_len} m");
    assert!(
        (0.8 * cmd_len..=1.2 * cmd_len).contains(&exe_len),
        "path {exe_len} m executed, {cmd_len} m commanded"
    );
    let dot: f64 = (0..3).map(|j| exe_net[j] * cmd_net[j]).sum();
    let norm = |v: [f64; 3]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    assert!(
        dot / (norm(exe_net) * norm(cmd_net)) > 0.95,
        "net displacement {exe_net:?} executed, {cmd_net:?} commanded"
    );
    // Every action kept the orientation; once the gripper closed to the pushing width (the
    // first second), it stayed there.
    for (k, s) in ep.steps.iter().enumerate() {
        let a = s.action.unwrap();
        assert!(a[3..6].iter().all(|r| r.abs() < 0.01), "{a:?}");
        assert!(
            k < 10 || (f64::from(a[6]) - 0.02).abs() < 0.005,
            "step {k}: {a:?}"
        );
    }
}
