//! Starts the real `flowrt-camera` on a temp config with a bus namespace of its own, waits until
//! it is ready, and collects frames from its topics in the test's process.

use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::Stdio;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use flowrt_runtime::bus::{Bus, SliceSubscriber};
use flowrt_runtime::msg::{FrameHeader, topic};

use crate::{KillOnDrop, command, unique_namespace};

/// Longest wait for a line or a frame; generous, the machine is shared.
pub const WAIT: Duration = Duration::from_secs(30);

/// A running flowrt-camera; killed on drop.
pub struct Camera {
    child: KillOnDrop,
    lines: mpsc::Receiver<String>,
    stderr: PathBuf,
    /// The bus namespace it publishes in.
    pub namespace: String,
    /// Holds the config and the log.
    pub dir: tempfile::TempDir,
}

/// One received frame: its header and a copy of its bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub header: FrameHeader,
    pub bytes: Vec<u8>,
}

/// The three topics of the camera, subscribed in the test's process.
pub struct Views {
    pub agent: SliceSubscriber<FrameHeader>,
    pub hand: SliceSubscriber<FrameHeader>,
    pub masks: SliceSubscriber<FrameHeader>,
    _bus: Bus,
}

impl Views {
    /// Subscribes to `frames/agent`, `frames/hand` and `world/masks` of `namespace` (before the
    /// camera starts, so no frame is published before the test listens).
    pub fn subscribe(namespace: &str) -> Views {
        let bus = Bus::builder()
            .namespace(namespace)
            .name("camera_test")
            .create()
            .expect("the test's bus node");
        let sub = |t| {
            bus.slice_subscriber::<FrameHeader>(t)
                .create()
                .expect("a frame subscriber")
        };
        Views {
            agent: sub(topic::FRAMES_AGENT),
            hand: sub(topic::FRAMES_HAND),
            masks: sub(topic::WORLD_MASKS),
            _bus: bus,
        }
    }
}

/// Every frame waiting on `sub`, copied out.
pub fn drain(sub: &SliceSubscriber<FrameHeader>) -> Vec<Frame> {
    let mut frames = Vec::new();
    while let Some(s) = sub.receive().expect("receiving a frame") {
        frames.push(Frame {
            header: *s.header(),
            bytes: s.payload().to_vec(),
        });
    }
    frames
}

impl Camera {
    /// A fresh namespace and its subscribers, then flowrt-camera on `[bus] namespace` plus
    /// `config` (TOML), once it printed `flowrt-camera ready`.
    pub fn start(test: &str, config: &str) -> (Camera, Views) {
        let namespace = unique_namespace(test);
        let views = Views::subscribe(&namespace);
        (Camera::start_in(&namespace, config), views)
    }

    /// flowrt-camera on `namespace`, without subscribing.
    pub fn start_in(namespace: &str, config: &str) -> Camera {
        let dir = tempfile::tempdir().expect("a temp dir");
        let path = dir.path().join("flowrt.toml");
        std::fs::write(
            &path,
            format!("[bus]\nnamespace = \"{namespace}\"\n{config}"),
        )
        .expect("writing the config");
        let stderr = dir.path().join("camera.log");
        let mut child = command("flowrt-camera")
            .arg("--config")
            .arg(&path)
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(&stderr).expect("the log file"))
            .spawn()
            .expect("flowrt-camera starts");
        let stdout = child.stdout.take().expect("piped stdout");
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        let camera = Camera {
            child: KillOnDrop(child),
            lines,
            stderr,
            namespace: namespace.to_owned(),
            dir,
        };
        camera.expect_line("flowrt-camera ready");
        camera
    }

    /// What the camera logged so far.
    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }

    fn expect_line(&self, prefix: &str) -> String {
        let end = Instant::now() + WAIT;
        while let Some(left) = end.checked_duration_since(Instant::now()) {
            match self.lines.recv_timeout(left) {
                Ok(line) if line.starts_with(prefix) => return line,
                Ok(_) => {}
                Err(_) => break,
            }
        }
        panic!(
            "flowrt-camera never printed {prefix:?}; its log:\n{}",
            self.log()
        );
    }

    /// SIGTERM; checks it exits 0 and returns the counters of its summary line.
    pub fn stop(mut self) -> HashMap<String, u64> {
        // SAFETY: kill(2) on our own child's pid.
        unsafe { libc::kill(self.child.0.id() as i32, libc::SIGTERM) };
        let line = self.expect_line("flowrt-camera summary");
        let status = self.child.0.wait().expect("waiting for flowrt-camera");
        assert!(
            status.success(),
            "flowrt-camera exited {status}; log:\n{}",
            self.log()
        );
        line.split_whitespace()
            .filter_map(|kv| kv.split_once('='))
            .filter_map(|(k, v)| Some((k.to_owned(), v.parse().ok()?)))
            .collect()
    }
}
