//! `flowrt up` as a user runs it: it starts the deployment, exits 0 after `--seconds`, and a
//! child killed mid-run is restarted (and reported) while the run still ends cleanly.

use std::io::{BufRead, BufReader};
use std::process::Stdio;
use std::time::{Duration, Instant};

use flowrt_tests::{KillOnDrop, command, unique_namespace};

/// A deployment on the embedded default with its own bus namespace.
fn config_file(test: &str) -> tempfile::NamedTempFile {
    let file = tempfile::NamedTempFile::new().unwrap();
    let text = format!("[bus]\nnamespace = \"{}\"\n", unique_namespace(test));
    std::fs::write(file.path(), text).unwrap();
    file
}

#[test]
fn up_runs_restarts_a_killed_child_and_exits_cleanly() {
    let cfg = config_file("up");
    let mut child = command("flowrt")
        .args(["up", "--seconds", "6", "--config"])
        .arg(cfg.path())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = BufReader::new(child.stderr.take().unwrap());
    let mut guard = KillOnDrop(child);

    let mut killed = None;
    let mut restarted = false;
    let started = Instant::now();
    for line in stderr.lines() {
        let line = line.unwrap();
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "flowrt up did not finish"
        );
        if killed.is_none() && line.starts_with("flowrt up: ursim ready") {
            let pid: i32 = line
                .rsplit("pid ")
                .next()
                .unwrap()
                .trim_end_matches(')')
                .parse()
                .unwrap();
            // SAFETY: kill has no memory-safety preconditions.
            unsafe { libc::kill(pid, libc::SIGKILL) };
            killed = Some(pid);
        }
        if line.starts_with("flowrt up: ursim restarted") {
            restarted = true;
        }
    }
    let status = guard.0.wait().unwrap();
    assert!(killed.is_some(), "ursim never reported ready");
    assert!(restarted, "the killed child was not restarted");
    assert!(status.success(), "flowrt up exited with {status}");
}
