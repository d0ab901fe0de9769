//! `flowrt record --embodiment human`: the cameras and the recorder alone record an episode on
//! command in the demo format, with the task and instruction and no robot actions, which the
//! predictor's training takes; robot demos are sent to `flowrt teleop`.

use flowrt_episode::Recording;
use flowrt_learn::{Embodiment, LoadOptions, load};
use flowrt_tests::{command, unique_namespace};

#[test]
fn a_human_recording_is_a_demo_episode_the_predictor_trains_on() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("record.toml");
    let namespace = unique_namespace("record_human");
    std::fs::write(&config, format!("[bus]\nnamespace = \"{namespace}\"\n")).unwrap();
    let out = dir.path().join("human");
    let run = command("flowrt")
        .args([
            "record",
            "--embodiment",
            "human",
            "--task",
            "3",
            "--start",
            "--seconds",
            "4",
        ])
        .arg("--out")
        .arg(&out)
        .arg("--config")
        .arg(&config)
        .arg("--log-dir")
        .arg(dir.path().join("logs"))
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stdout}\n{stderr}");
    let files: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    assert_eq!(files.len(), 1, "{stdout}\n{stderr}");
    let info = Recording::open(&files[0]).unwrap().info().unwrap();
    assert_eq!(
        info.summary.get("embodiment").map(String::as_str),
        Some("human")
    );
    assert_eq!(
        info.summary.get("instruction").map(String::as_str),
        Some("push the black box to the right blue point")
    );
    assert!(
        info.messages.get("/frames/agent").is_some_and(|n| *n >= 20),
        "{info:?}"
    );
    assert!(!info.messages.contains_key("/actions"), "{info:?}");
    // The staging directory of the raw recording is gone once its demo is written.
    assert_eq!(std::fs::read_dir(&out).unwrap().count(), 1);

    let episodes = load(&[out.clone()], &LoadOptions::tiny()).unwrap();
    assert_eq!(episodes.len(), 1);
    assert_eq!(episodes[0].meta.embodiment, Embodiment::Human);
    assert!(episodes[0].steps.len() >= 20);
    assert!(
        episodes[0]
            .steps
            .iter()
            .all(|s| s.chunk.is_none() && s.proprio.is_none())
    );

    crate::train_one_step(
        "predictor",
        &[],
        &out,
        &dir.path().join("predictor.safetensors"),
    );
}

#[test]
fn robot_demos_are_sent_to_teleop() {
    let dir = tempfile::tempdir().unwrap();
    let run = command("flowrt")
        .args(["record", "--embodiment", "robot", "--task", "1", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("flowrt teleop --task 1"), "{stderr}");
}
