//! The inference harness runs end to end and writes exactly the JSON docs/performance-inference.md
//! compares with PyTorch's. Timing itself is not asserted (a shared CI machine).

use flowrt_tests::command;

#[test]
fn inference_harness_writes_the_documented_json() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("inference.json");
    let out = command("inference")
        .args([
            "--preset",
            "tiny",
            "--samples",
            "3",
            "--ddim-steps",
            "4",
            "--json",
        ])
        .arg(&json)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&json).unwrap();
    let doc: serde_json::Value = serde_json::from_str(&text).unwrap();
    let keys: Vec<&str> = doc
        .as_object()
        .unwrap()
        .keys()
        .map(String::as_str)
        .collect();
    let mut want = [
        "preset",
        "predictor_ms",
        "policy_ms",
        "unet_call_ms",
        "ddim_steps",
        "threads",
    ];
    want.sort_unstable();
    let mut keys = keys;
    keys.sort_unstable();
    assert_eq!(keys, want, "{text}");
    assert_eq!(doc["preset"], "tiny");
    assert_eq!(doc["ddim_steps"], 4);
    assert!(doc["threads"].as_u64().unwrap() >= 1);
    for part in ["predictor_ms", "policy_ms"] {
        let (p50, p99) = (
            doc[part]["p50"].as_f64().unwrap(),
            doc[part]["p99"].as_f64().unwrap(),
        );
        assert!(0.0 < p50 && p50 <= p99, "{part}: {text}");
    }
    assert!(doc["unet_call_ms"]["p50"].as_f64().unwrap() > 0.0, "{text}");
}
