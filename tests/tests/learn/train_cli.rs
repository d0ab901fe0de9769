//! `flowrt train` as a user runs it, on demos `flowrt demos` records in the test (human demos:
//! the world alone, seconds): the predictor trains and prints its report, its weights load in
//! flowrt-predictor's model construction, and wrong input is refused with the flag or the data
//! named.

use std::process::Output;

use flowrt_predictor::model::FlowModel;
use flowrt_tests::command;

fn run(args: &[&str]) -> Output {
    command("flowrt")
        .args(args)
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .expect("flowrt runs")
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn train_predictor_on_recorded_demos_and_refuse_what_cannot_train() {
    let dir = tempfile::tempdir().unwrap();
    let demos = dir.path().join("human");
    let demos_s = demos.to_str().unwrap();
    let o = run(&[
        "demos",
        "--task",
        "1",
        "--count",
        "2",
        "--embodiment",
        "human",
        "--behavior",
        "mixed",
        "--out",
        demos_s,
    ]);
    assert!(o.status.success(), "{}", text(&o));

    let out = dir.path().join("w/predictor.safetensors");
    let o = run(&[
        "train",
        "predictor",
        "--data",
        demos_s,
        "--out",
        out.to_str().unwrap(),
        "--steps",
        "3",
        "--batch",
        "2",
        "--held-out",
        "1",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(report["steps"], 3);
    assert_eq!(report["held_out"]["episodes"], 1);
    assert_eq!(
        report["held_out"]["iou_per_timestep"]
            .as_array()
            .unwrap()
            .len(),
        16
    );
    assert!(dir.path().join("w/predictor.report.json").exists());
    let mut cfg = rt_config::Config::embedded();
    cfg.predictor.model.weights = out.display().to_string();
    FlowModel::configure(&cfg).unwrap();

    // Human demos have no actions: the policy says so and names the episode.
    let o = run(&[
        "train",
        "policy",
        "--data",
        demos_s,
        "--flow",
        "ground-truth",
        "--out",
        dir.path().join("p.safetensors").to_str().unwrap(),
        "--steps",
        "1",
    ]);
    assert!(!o.status.success());
    assert!(
        text(&o).contains("no successful robot demo episodes"),
        "{}",
        text(&o)
    );
    // Predicted flow needs the predictor.
    let o = run(&[
        "train",
        "policy",
        "--data",
        demos_s,
        "--out",
        "p.safetensors",
        "--steps",
        "1",
    ]);
    assert!(!o.status.success());
    assert!(text(&o).contains("--predictor"), "{}", text(&o));
    let o = run(&[
        "train",
        "predictor",
        "--data",
        "/nonexistent/demos",
        "--out",
        "p.safetensors",
    ]);
    assert!(!o.status.success());
    assert!(text(&o).contains("/nonexistent/demos"), "{}", text(&o));
    let o = run(&[
        "train",
        "predictor",
        "--data",
        demos_s,
        "--out",
        "p.safetensors",
        "--device",
        "gpu",
    ]);
    assert!(
        text(&o).contains("--device") && text(&o).contains("cuda:N"),
        "{}",
        text(&o)
    );
}
