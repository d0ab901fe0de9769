//! `flowrt up` as a user runs it: it starts the whole deployment (simulator, servo, camera,
//! predictor, policy, recorder), exits 0 after `--seconds`, and a child killed mid-run is
//! restarted (and reported) while the run still ends cleanly.

use std::io::{BufRead, BufReader};
use std::process::Stdio;
use std::time::{Duration, Instant};

use flowrt_tests::{KillOnDrop, command, unique_namespace};

/// A deployment on the embedded default with its own bus namespace and recording directory.
fn config_file(test: &str) -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("flowrt.toml");
    let text = format!(
        "[bus]\nnamespace = \"{}\"\n[recorder]\ndirectory = \"{}\"\n",
        unique_namespace(test),
        dir.path().join("rec").display()
    );
    std::fs::write(&path, text).unwrap();
    (dir, path)
}

fn pid_of(line: &str) -> i32 {
    line.rsplit("pid ")
        .next()
        .unwrap()
        .trim_end_matches(')')
        .parse()
        .unwrap()
}

#[test]
fn up_runs_restarts_a_killed_child_and_exits_cleanly() {
    let (_dir, cfg) = config_file("up");
    let mut child = command("flowrt")
        .args(["up", "--seconds", "12", "--config"])
        .arg(&cfg)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = BufReader::new(child.stderr.take().unwrap());
    let mut guard = KillOnDrop(child);

    let mut ready = Vec::new();
    let mut camera = None;
    let mut killed = false;
    let mut restarted = false;
    let started = Instant::now();
    for line in stderr.lines() {
        let line = line.unwrap();
        assert!(
            started.elapsed() < Duration::from_secs(240),
            "flowrt up did not finish"
        );
        if let Some(rest) = line.strip_prefix("flowrt up: ") {
            if let Some((name, _)) = rest.split_once(" ready after") {
                ready.push(name.to_owned());
                if name == "camera" {
                    camera = Some(pid_of(&line));
                }
            }
            // Once everything is up (the recorder starts last), kill the camera.
            if rest.starts_with("recorder ready") && !killed {
                let pid = camera.expect("the camera reported ready before the recorder");
                // SAFETY: kill has no memory-safety preconditions.
                unsafe { libc::kill(pid, libc::SIGKILL) };
                killed = true;
            }
            restarted |= rest.starts_with("camera restarted");
        }
    }
    let status = guard.0.wait().unwrap();
    assert_eq!(
        ready,
        [
            "ursim",
            "servo",
            "camera",
            "predictor",
            "policy",
            "recorder"
        ]
    );
    assert!(killed && restarted, "the killed camera was not restarted");
    assert!(status.success(), "flowrt up exited with {status}");
}
