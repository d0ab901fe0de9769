//! One supervised child process.

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use super::notify::{Notes, NotifySocket};
use super::plan::ServiceSpec;

/// When set, each service that can (the servo) writes its run summary at its stop into this
/// directory as `<name>.json`: how the e2e harness gets the servo's own wake-up percentiles.
pub const SUMMARY_DIR_ENV: &str = "FLOWRT_SUMMARY_DIR";

/// Restart backoff: the first restart waits this long, each further one twice as long.
const BACKOFF_START: Duration = Duration::from_millis(200);
/// The longest restart backoff.
const BACKOFF_MAX: Duration = Duration::from_secs(5);
/// A child that ran this long without dying gets its backoff reset.
const STABLE_AFTER: Duration = Duration::from_secs(30);

/// Where a child is in its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    /// Spawned, not ready yet.
    Starting { since: Instant },
    /// Reported ready.
    Running { since: Instant },
    /// Died; respawned at `at`.
    Backoff { at: Instant },
    /// Stopped on purpose.
    Stopped,
}

/// A supervised child.
#[derive(Debug)]
pub struct Supervised {
    pub spec: ServiceSpec,
    binary: PathBuf,
    config: PathBuf,
    /// Where its stdout and stderr go (None: the launcher's).
    log: Option<PathBuf>,
    socket: NotifySocket,
    child: Option<Child>,
    pub state: State,
    pub restarts: u32,
    backoff: Duration,
    pub status: Option<String>,
    /// The newest watchdog ping (or the spawn).
    last_ping: Instant,
}

impl Supervised {
    /// Prepares (does not start) `spec`, reading `config` and notifying on a socket in `run_dir`.
    pub fn new(
        spec: ServiceSpec,
        binary: PathBuf,
        config: &Path,
        run_dir: &Path,
        logs: Option<&Path>,
    ) -> std::io::Result<Self> {
        let socket = NotifySocket::bind(&run_dir.join(format!("{}.notify", spec.name)))?;
        let log = logs.map(|dir| dir.join(format!("{}.log", spec.name)));
        Ok(Self {
            spec,
            binary,
            config: config.to_owned(),
            log,
            socket,
            child: None,
            state: State::Stopped,
            restarts: 0,
            backoff: BACKOFF_START,
            status: None,
            last_ping: Instant::now(),
        })
    }

    /// Spawns the process.
    pub fn spawn(&mut self) -> std::io::Result<()> {
        let mut cmd = Command::new(&self.binary);
        cmd.arg("--config")
            .arg(&self.config)
            .env("NOTIFY_SOCKET", self.socket.path())
            .env("WATCHDOG_USEC", self.spec.watchdog.as_micros().to_string())
            .stdin(Stdio::null())
            .process_group(0);
        if let Some(path) = &self.log {
            // Appended: a restarted service's log follows its predecessor's.
            let log = std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(path)?;
            cmd.stdout(log.try_clone()?).stderr(log);
        }
        if let Some(dir) = std::env::var_os(SUMMARY_DIR_ENV).filter(|_| self.spec.summary_json) {
            cmd.arg("--summary-json")
                .arg(Path::new(&dir).join(format!("{}.json", self.spec.name)));
        }
        // SAFETY: prctl is async-signal-safe; the closure touches no memory of the parent.
        unsafe {
            cmd.pre_exec(|| {
                // Take the child down with the launcher, even on SIGKILL of the launcher.
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let child = cmd.spawn()?;
        self.child = Some(child);
        self.last_ping = Instant::now();
        self.state = State::Starting {
            since: Instant::now(),
        };
        Ok(())
    }

    /// The last `lines` lines of its log file, if it has one.
    pub fn log_tail(&self, lines: usize) -> Option<String> {
        let text = std::fs::read_to_string(self.log.as_ref()?).ok()?;
        let all: Vec<&str> = text.lines().collect();
        Some(all[all.len().saturating_sub(lines)..].join("\n"))
    }

    /// The child's pid while it runs.
    pub fn pid(&self) -> Option<u32> {
        self.child.as_ref().map(Child::id)
    }

    /// Reads its notifications and updates the state.
    pub fn poll_notes(&mut self) -> Notes {
        let notes = self.socket.poll();
        if notes.watchdog_pings > 0 {
            self.last_ping = Instant::now();
        }
        if let Some(s) = &notes.status {
            self.status = Some(s.clone());
        }
        if notes.ready {
            if let State::Starting { .. } = self.state {
                self.state = State::Running {
                    since: Instant::now(),
                };
            }
        }
        notes
    }

    /// How long a ready child has not pinged its watchdog, once that exceeds its period.
    pub fn watchdog_expired(&self, now: Instant) -> Option<Duration> {
        let silent = now.duration_since(self.last_ping);
        (matches!(self.state, State::Running { .. }) && silent > self.spec.watchdog)
            .then_some(silent)
    }

    /// SIGKILLs a hung child (a stopped one too, which SIGABRT would not reach) and reaps it.
    pub fn kill(&mut self) -> Option<ExitStatus> {
        let mut child = self.child.take()?;
        let _ = child.kill();
        child.wait().ok()
    }

    /// If the process has exited, reaps it and returns its status.
    pub fn exited(&mut self) -> Option<ExitStatus> {
        let status = self.child.as_mut()?.try_wait().ok()??;
        self.child = None;
        Some(status)
    }

    /// Schedules a restart after the current backoff, which then doubles.
    pub fn schedule_restart(&mut self, now: Instant) -> Duration {
        if let State::Running { since } = self.state {
            if now.duration_since(since) >= STABLE_AFTER {
                self.backoff = BACKOFF_START;
            }
        }
        let wait = self.backoff;
        self.backoff = (self.backoff * 2).min(BACKOFF_MAX);
        self.restarts += 1;
        self.state = State::Backoff { at: now + wait };
        wait
    }

    /// Sends SIGTERM, waits up to `grace` for the exit, then SIGKILLs. Returns the exit status.
    pub fn stop(&mut self, grace: Duration) -> Option<ExitStatus> {
        self.state = State::Stopped;
        let child = self.child.as_mut()?;
        // SAFETY: kill has no memory-safety preconditions.
        unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
        let deadline = Instant::now() + grace;
        loop {
            if let Ok(Some(status)) = child.try_wait() {
                self.child = None;
                return Some(status);
            }
            if Instant::now() >= deadline {
                let _ = child.kill();
                let status = child.wait().ok();
                self.child = None;
                return status;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Supervised {
    fn drop(&mut self) {
        if let Some(child) = self.child.as_mut() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}
