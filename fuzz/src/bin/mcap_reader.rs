//! The episode reader on any file: `Recording::open` (the input is written to a file of this
//! process's own in the temp directory), then `info` (summary, counts, span, its report),
//! `messages`, `json` of every topic, `metrics`, and `recover` into a second file. None may panic;
//! a recovered file must read back complete, with the messages the recovery counted.

use std::path::{Path, PathBuf};

use flowrt_episode::{Recording, metrics};

fn main() {
    let dir = std::env::temp_dir();
    let pid = std::process::id();
    let input: PathBuf = dir.join(format!("flowrt-fuzz-mcap-{pid}.mcap"));
    let recovered: PathBuf = dir.join(format!("flowrt-fuzz-mcap-{pid}.recovered.mcap"));
    afl::fuzz!(|data: &[u8]| {
        std::fs::write(&input, data).expect("writing the input file");
        read(&input, &recovered);
        // Nothing is left behind but by a crash.
        let _ = std::fs::remove_file(&input);
        let _ = std::fs::remove_file(&recovered);
    });
}

fn read(input: &Path, recovered: &Path) {
    let Ok(rec) = Recording::open(input) else {
        return;
    };
    if let Ok(info) = rec.info() {
        let _ = std::hint::black_box(info.report(input).to_string());
        let _ = info.h_e();
        for topic in info.messages.keys() {
            let _ = std::hint::black_box(rec.json::<serde_json::Value>(topic));
        }
        if let Ok(messages) = rec.messages() {
            let n = messages.count() as u64;
            assert_eq!(
                n,
                info.messages.values().sum::<u64>(),
                "info counts every message"
            );
        }
    }
    let _ = std::hint::black_box(metrics(&rec, 4));
    if let Ok(stats) = rec.recover(recovered) {
        let back = Recording::open(recovered).expect("the recovered file opens");
        let info = back.info().expect("the recovered file reads");
        assert!(info.complete, "a recovered file has its summary");
        let n: u64 = info.messages.values().sum();
        assert_eq!(
            n, stats.messages,
            "the recovered file holds what was counted"
        );
        assert_eq!(
            info.summary.get("messages").map(String::as_str),
            Some(stats.messages.to_string().as_str())
        );
    }
}
