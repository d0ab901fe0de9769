//! The IPC harness runs end to end and writes the JSON docs/performance.md quotes:
//! 8 rows (2 transports x 4 sizes) with every percentile field. Timing itself is not asserted
//! here (a noisy CI machine); the harness's numbers are compared within one run in docs/performance.md.

use flowrt_tests::command;

#[test]
fn ipc_harness_writes_all_eight_rows() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("ipc.json");
    let out = command("ipc")
        .args(["--samples", "300", "--json"])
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
    let rows = doc["results"].as_array().expect("results array");
    assert_eq!(rows.len(), 8, "{text}");
    for transport in ["iceoryx2", "uds"] {
        for bytes in [64u64, 64 << 10, 1 << 20, 4 << 20] {
            let row = rows
                .iter()
                .find(|r| r["transport"] == transport && r["payload_bytes"] == bytes)
                .unwrap_or_else(|| panic!("no row for {transport} {bytes}: {text}"));
            assert!(row["samples"].as_u64().unwrap() >= 300);
            let p50 = row["p50_ns"].as_u64().unwrap();
            let p99 = row["p99_ns"].as_u64().unwrap();
            let p999 = row["p999_ns"].as_u64().unwrap();
            let max = row["max_ns"].as_u64().unwrap();
            assert!(0 < p50 && p50 <= p99 && p99 <= p999 && p999 <= max, "{row}");
        }
    }
}
