//! The end-to-end latency harness, briefly, on a deployment of its own: it measures the running
//! loop (chunks accepted, every stage sampled) and writes the JSON keys and the plot the
//! performance table of docs/performance.md is made from.

use flowrt_tests::{command, free_port};

#[test]
fn the_harness_measures_every_stage_and_writes_json_and_plot() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("flowrt.toml");
    std::fs::write(
        &cfg,
        format!(
            "[robot]\nrtde_port = {}\ndashboard_port = {}\nscript_port = {}\n\
             [ursim]\nprimary_port = 0\nrealtime_port = 0\n",
            free_port(),
            free_port(),
            free_port()
        ),
    )
    .unwrap();
    let (json, png) = (dir.path().join("e2e.json"), dir.path().join("e2e.png"));
    // The harness bounds its own run (its flowrt up stops by itself past start-up + --seconds).
    let out = command("e2e")
        .args(["--seconds", "6", "--config"])
        .arg(&cfg)
        .arg("--json")
        .arg(&json)
        .arg("--plot")
        .arg(&png)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );

    let report: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    for stage in [
        "capture_to_predictor_start",
        "predictor",
        "policy",
        "chunk_publish_to_servo_accept",
        "action_due_to_rtde_send",
        "servo_wake_up",
        "rtde_round_trip",
    ] {
        let p = &report["stages_ns"][stage];
        assert!(p["samples"].as_u64().unwrap() > 0, "{stage}: {p}");
        let (p50, p99, p999, max) = (
            p["p50_ns"].as_u64().unwrap(),
            p["p99_ns"].as_u64().unwrap(),
            p["p999_ns"].as_u64().unwrap(),
            p["max_ns"].as_u64().unwrap(),
        );
        assert!(
            0 < p50 && p50 <= p99 && p99 <= p999 && p999 <= max,
            "{stage}: {p}"
        );
    }
    let counts = &report["counts"];
    assert!(counts["Accepted"].as_u64().unwrap() > 0, "{counts}");
    for key in [
        "Late",
        "Starved",
        "Rejected",
        "missed_periods",
        "servo_ticks",
    ] {
        assert!(counts[key].is_u64(), "{key} missing: {counts}");
    }
    let png = std::fs::read(&png).unwrap();
    assert_eq!(&png[1..4], b"PNG");
}
