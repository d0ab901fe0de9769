//! `flowrt up` as a user runs it: on the embedded default deployment it starts the whole loop
//! (simulator, servo, camera, predictor, policy, recorder), executes chunks of the shipped task-1
//! policy with none rejected and exits 0 after `--seconds`; the recording of that run holds every
//! topic and `flowrt episode metrics` reads jerkiness and cadence from it. A child killed mid-run is
//! restarted (and reported) while the run still ends cleanly.

use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{ExitStatus, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use flowrt_tests::{KillOnDrop, command, free_port, unique_namespace};

/// One deployment at a time: two on the CI's two cores would starve each other's servo.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());
/// Longest a run may take: model warm-up and start-up on loaded cores, then `--seconds`.
const RUN_LIMIT: Duration = Duration::from_secs(240);

/// The embedded default, moved onto its own bus namespace, free robot ports and a recording
/// directory in the temp dir.
fn config_file(test: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("flowrt.toml");
    let text = format!(
        "[bus]\nnamespace = \"{}\"\n[robot]\nrtde_port = {}\ndashboard_port = {}\nscript_port = {}\n\
         [ursim]\nprimary_port = 0\nrealtime_port = 0\n[recorder]\ndirectory = \"{}\"\n",
        unique_namespace(test),
        free_port(),
        free_port(),
        free_port(),
        dir.path().join("rec").display()
    );
    std::fs::write(&path, text).unwrap();
    (dir, path)
}

/// Runs `flowrt up --seconds N` on `cfg` with its service logs in `logs/` beside it, handing each
/// stderr line to `on_line`; its exit status.
fn run_up(cfg: &Path, seconds: u32, mut on_line: impl FnMut(&str)) -> ExitStatus {
    let mut child = command("flowrt")
        .args(["up", "--seconds", &seconds.to_string(), "--config"])
        .arg(cfg)
        .arg("--log-dir")
        .arg(cfg.with_file_name("logs"))
        .env("RUST_LOG", "warn")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = BufReader::new(child.stderr.take().unwrap());
    let mut guard = KillOnDrop(child);
    let started = Instant::now();
    for line in stderr.lines() {
        assert!(started.elapsed() < RUN_LIMIT, "flowrt up did not finish");
        on_line(&line.unwrap());
    }
    guard.0.wait().unwrap()
}

fn pid_of(line: &str) -> i32 {
    line.rsplit("pid ")
        .next()
        .unwrap()
        .trim_end_matches(')')
        .parse()
        .unwrap()
}

/// The number after `label ` in a status line.
fn number_after(line: &str, label: &str) -> u64 {
    let rest = &line[line
        .find(label)
        .unwrap_or_else(|| panic!("no {label:?}: {line}"))
        + label.len()..];
    let digits: String = rest
        .trim_start()
        .chars()
        .take_while(char::is_ascii_digit)
        .collect();
    digits
        .parse()
        .unwrap_or_else(|_| panic!("no number after {label:?}: {line}"))
}

#[test]
fn the_default_deployment_executes_chunks_rejects_none_and_records_every_topic() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (dir, cfg) = config_file("up_default");
    let mut last_status = None;
    let mut lines = Vec::new();
    let status = run_up(&cfg, 20, |line| {
        if line.starts_with('[') && line.contains("] chunks ") {
            last_status = Some(line.to_owned());
        }
        lines.push(line.to_owned());
    });
    assert!(status.success(), "flowrt up exited with {status}");
    // Piped, flowrt up prints plain lines: its own start, stop and status lines, a few events;
    // each service's log goes to its file in the log directory the first line names.
    let text = lines.join("\n");
    assert!(
        !text.contains('\x1b') && !text.contains('\r'),
        "escape codes: {text}"
    );
    assert!(lines.len() < 40, "{} lines for 20 s:\n{text}", lines.len());
    let logs = dir.path().join("logs");
    assert!(
        lines[0].contains(&logs.display().to_string()),
        "{}",
        lines[0]
    );
    for service in [
        "ursim",
        "servo",
        "camera",
        "predictor",
        "policy",
        "recorder",
    ] {
        let log = std::fs::read_to_string(logs.join(format!("{service}.log")))
            .unwrap_or_else(|e| panic!("{service}.log: {e}"));
        let ready = format!("flowrt-{service} ready");
        assert!(
            log.contains(&ready),
            "{service}.log lacks {ready:?}:\n{log}"
        );
        let summary = format!("flowrt-{service} summary");
        assert!(
            log.contains(&summary),
            "{service}.log lacks {summary:?}:\n{log}"
        );
        assert!(!log.contains('\x1b'), "escape codes in {service}.log");
    }
    // The final status line comes right before the stop.
    let last = last_status.expect("flowrt up printed no status line");
    assert!(number_after(&last, "chunks") > 0, "{last}");
    assert_eq!(number_after(&last, "rejected"), 0, "{last}");
    assert!(
        last.contains("inference p50 predictor ") && !last.contains("policy - ms"),
        "{last}"
    );
    // The synthetic world's progress, from the camera that steps it.
    assert!(
        last.contains(" m from its goal") || last.ends_with(" | task done"),
        "{last}"
    );

    let files: Vec<PathBuf> = std::fs::read_dir(dir.path().join("rec"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(files.len(), 1, "one episode per run: {files:?}");
    let bytes = std::fs::read(&files[0]).unwrap();
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a cleanly stopped recorder writes the summary");
    let stats = summary.stats.expect("the summary has statistics");
    let mut messages: BTreeMap<String, u64> = BTreeMap::new();
    for (id, ch) in &summary.channels {
        messages.insert(
            ch.topic.clone(),
            stats.channel_message_counts.get(id).copied().unwrap_or(0),
        );
    }
    let topics: BTreeSet<&str> = messages.keys().map(String::as_str).collect();
    let every = [
        "/actions",
        "/flow",
        "/flow/annotations",
        "/frames/agent",
        "/frames/hand",
        "/infer/request",
        "/robot/state",
        "/servo/events",
        "/tf",
        "/world/masks",
    ];
    assert_eq!(topics, BTreeSet::from(every));
    assert!(
        messages.values().all(|&n| n > 0),
        "a topic without messages: {messages:?}"
    );
    // The servo's own word, as recorded: chunks accepted, none rejected.
    let mut kinds: BTreeMap<String, u64> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == "/servo/events" {
            let event: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            *kinds
                .entry(event["kind"].as_str().unwrap().to_owned())
                .or_default() += 1;
        }
    }
    assert!(kinds.get("Accepted").is_some_and(|&n| n > 0), "{kinds:?}");
    assert_eq!(kinds.get("Rejected"), None, "{kinds:?}");

    let metrics = command("flowrt")
        .args(["episode", "metrics"])
        .arg(&files[0])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&metrics.stdout);
    assert!(metrics.status.success(), "{text}");
    let jerk = text
        .lines()
        .find(|l| l.starts_with("jerkiness: "))
        .unwrap_or_else(|| panic!("{text}"));
    let value: f64 = jerk["jerkiness: ".len()..]
        .split_whitespace()
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(value.is_finite() && value > 0.0, "{jerk}");
    assert!(number_after(jerk, "over") > 0, "{jerk}");
    let cadence = text
        .lines()
        .find(|l| l.starts_with("cadence: "))
        .unwrap_or_else(|| panic!("{text}"));
    assert!(
        number_after(cadence, "cadence:") > 0 && cadence.contains("(p50)"),
        "{cadence}"
    );
    assert!(text.contains("rejected 0"), "{text}");
}

#[test]
fn up_runs_restarts_a_killed_child_and_exits_cleanly() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (_dir, cfg) = config_file("up_kill");
    let mut ready = Vec::new();
    let mut camera = None;
    let mut killed = false;
    let mut restarted = false;
    let status = run_up(&cfg, 12, |line| {
        let Some(rest) = line.strip_prefix("flowrt up: ") else {
            return;
        };
        if let Some((name, _)) = rest.split_once(" ready after") {
            ready.push(name.to_owned());
            if name == "camera" {
                camera = Some(pid_of(line));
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
    });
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
