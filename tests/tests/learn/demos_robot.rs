//! `flowrt demos --embodiment robot` as a user runs it: one episode through the real flowrt-ursim,
//! flowrt-servo, synthetic camera and recorder with the scripted expert, then the dataset loader
//! reads it back: the summary describes the demo, the steps have the asked shapes, the mask
//! covers the box, and the loader's labels are the chunks the expert sent, at the steps it
//! planned them from.

use flowrt_episode::{Recording, json};
use flowrt_learn::{Embodiment, LoadOptions, load};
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
        assert!(s.proprio.is_some());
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

    // The labels are the expert's chunks, each at the step nearest its t_obs, in the embedded
    // default's convention (the expert's own): exactly what it sent, about every h_e steps.
    let rec = Recording::open(&ep.meta.path).unwrap();
    let sent: Vec<json::ActionChunk> = rec.json::<json::ActionChunk>("/actions").unwrap();
    let planned: Vec<&Vec<[f32; 7]>> = ep.steps.iter().filter_map(|s| s.chunk.as_ref()).collect();
    eprintln!(
        "{} chunks sent, {} steps planned",
        sent.len(),
        planned.len()
    );
    assert!(
        planned.len() * 10 >= sent.len() * 9 && planned.len() <= sent.len(),
        "{} of {} chunks became labels",
        planned.len(),
        sent.len()
    );
    assert!(
        planned.len() * 3 <= ep.steps.len(),
        "chunks on more than a third of the steps"
    );
    for chunk in &planned {
        let same = |c: &json::ActionChunk| {
            c.actions.len() == chunk.len()
                && c.actions
                    .iter()
                    .zip(chunk.iter())
                    .all(|(a, b)| (0..7).all(|j| a[j] as f32 == b[j]))
        };
        assert!(sent.iter().any(same), "{chunk:?} was never sent");
    }
    // Every action kept the orientation; once the gripper closed to the pushing width (the
    // first second), it stayed there.
    let first_push = ep.steps.iter().position(|s| s.chunk.is_some()).unwrap();
    for (k, s) in ep.steps.iter().enumerate() {
        for a in s.chunk.iter().flatten() {
            assert!(a[3..6].iter().all(|r| r.abs() < 0.01), "{a:?}");
            assert!(
                k < first_push + 10 || (f64::from(a[6]) - 0.02).abs() < 0.005,
                "step {k}: {a:?}"
            );
        }
    }
}

/// The expert plans base-frame Euler-XYZ actions: a deployment that reads them otherwise is
/// refused by name before anything starts, not recorded as nonsense.
#[test]
fn demos_refuse_a_deployment_of_another_action_convention() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("tool.toml");
    std::fs::write(&config, "[robot]\naction_frame = \"tool\"\n").unwrap();
    let run = command("flowrt")
        .args(["demos", "--task", "1", "--count", "1", "--config"])
        .arg(&config)
        .arg("--out")
        .arg(dir.path().join("demos"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success(), "{stderr}");
    assert!(
        stderr.contains("robot.action_frame") && stderr.contains("Tool"),
        "{stderr}"
    );
    assert!(!dir.path().join("demos").exists(), "nothing was recorded");
}
