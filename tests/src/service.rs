//! A flowrt service binary run as `NAME --config FILE`: its stdout lines arrive on a channel, its
//! stderr goes to a file shown on failure; it is ready once it prints `NAME ready` and, stopped by
//! SIGTERM, prints `NAME summary key=value ...`.

use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use crate::{KillOnDrop, command};

/// Longest wait for a line; generous, the machine is shared.
pub const WAIT: Duration = Duration::from_secs(30);

/// A running service; killed on drop.
pub struct Service {
    name: &'static str,
    child: KillOnDrop,
    lines: mpsc::Receiver<String>,
    stderr: PathBuf,
}

impl Service {
    /// Starts `name` on `config` (its log lands next to it) and waits until it is ready.
    pub fn start(name: &'static str, config: &Path) -> Service {
        let stderr = config.with_file_name(format!("{name}.log"));
        let mut child = command(name)
            .arg("--config")
            .arg(config)
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(&stderr).expect("the log file"))
            .spawn()
            .unwrap_or_else(|e| panic!("{name} starts: {e}"));
        let stdout = child.stdout.take().expect("piped stdout");
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        let service = Service {
            name,
            child: KillOnDrop(child),
            lines,
            stderr,
        };
        service.expect_line(&format!("{name} ready"));
        service
    }

    /// The service's process id.
    pub fn pid(&self) -> u32 {
        self.child.0.id()
    }

    /// What the service logged so far.
    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }

    /// Waits for a stdout line starting with `prefix`.
    pub fn expect_line(&self, prefix: &str) -> String {
        let end = Instant::now() + WAIT;
        while let Some(left) = end.checked_duration_since(Instant::now()) {
            match self.lines.recv_timeout(left) {
                Ok(line) if line.starts_with(prefix) => return line,
                Ok(_) => {}
                Err(_) => break,
            }
        }
        panic!(
            "{} never printed {prefix:?}; its log:\n{}",
            self.name,
            self.log()
        );
    }

    /// SIGTERM; checks that it exits 0 and returns the `key=value` pairs of its summary line.
    pub fn stop(mut self) -> HashMap<String, f64> {
        // SAFETY: kill(2) on our own child's pid.
        unsafe { libc::kill(self.child.0.id() as i32, libc::SIGTERM) };
        let line = self.expect_line(&format!("{} summary", self.name));
        let status = self.child.0.wait().expect("waiting for the service");
        assert!(
            status.success(),
            "{} exited {status}; log:\n{}",
            self.name,
            self.log()
        );
        line.split_whitespace()
            .filter_map(|kv| kv.split_once('='))
            .map(|(k, v)| (k.to_owned(), v.parse().unwrap_or(f64::NAN)))
            .collect()
    }

    /// SIGKILL, as a crash would: no summary, nothing cleaned up.
    pub fn kill9(mut self) {
        // SAFETY: kill(2) on our own child's pid.
        unsafe { libc::kill(self.child.0.id() as i32, libc::SIGKILL) };
        let _ = self.child.0.wait();
    }
}
