//! A [`Supervisor`] in a thread of its own, so the evaluation watches the world while it runs.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::error::EvalError;
use flowrt_up::{Outcome, Plan, Supervisor, SupervisorOptions, own_dir};

/// How often readiness and liveness are looked at.
const POLL: Duration = Duration::from_millis(20);

/// Services started by a supervisor thread.
pub struct Running {
    stage: String,
    stop: Arc<AtomicBool>,
    ready: Arc<AtomicBool>,
    thread: JoinHandle<anyhow::Result<Outcome>>,
}

impl Running {
    /// Starts `plan`'s services on `config` (their notify sockets in `run_dir`) and waits until
    /// all reported ready; `stage` names them in errors. Returns them and the start-up time.
    pub fn start(
        stage: String,
        plan: &Plan,
        config: &Path,
        run_dir: &Path,
        interrupted: &AtomicBool,
    ) -> Result<(Self, Duration), EvalError> {
        let stop = Arc::new(AtomicBool::new(false));
        let ready = Arc::new(AtomicBool::new(false));
        let options = SupervisorOptions {
            config: config.to_owned(),
            bin_dir: own_dir().map_err(EvalError::io(Path::new("the flowrt binary")))?,
            run_dir: run_dir.to_owned(),
            duration: None,
            logs: None,
            status_line: true,
        };
        let flag = Arc::clone(&stop);
        let supervisor = Supervisor::new(plan, options, move || flag.load(Ordering::Relaxed))
            .map_err(|e| EvalError::Services {
                stage: stage.clone(),
                message: format!("{e:#}"),
            })?;
        let flag = Arc::clone(&ready);
        let thread = std::thread::Builder::new()
            .name(format!("supervise {stage}"))
            .spawn(move || supervisor.run_signalling(&flag))
            .map_err(EvalError::io(Path::new("a supervisor thread")))?;
        let running = Self {
            stage,
            stop,
            ready,
            thread,
        };
        let since = Instant::now();
        while !running.ready.load(Ordering::Acquire) {
            if running.thread.is_finished() || interrupted.load(Ordering::Relaxed) {
                running.stop()?;
                return Err(EvalError::Services {
                    stage: "flowrt eval".into(),
                    message: "interrupted during start-up".into(),
                });
            }
            std::thread::sleep(POLL);
        }
        Ok((running, since.elapsed()))
    }

    /// Whether the supervisor still runs (it ends only on a failed start, or when stopped).
    pub fn alive(&self) -> bool {
        !self.thread.is_finished()
    }

    /// Stops the services (the servo first) and says how it went.
    pub fn stop(self) -> Result<Outcome, EvalError> {
        self.stop.store(true, Ordering::Relaxed);
        let stage = self.stage;
        match self.thread.join() {
            Ok(Ok(outcome)) => Ok(outcome),
            Ok(Err(e)) => Err(EvalError::Services {
                stage,
                message: format!("{e:#}"),
            }),
            Err(_) => Err(EvalError::Services {
                stage,
                message: "its supervisor thread panicked".into(),
            }),
        }
    }
}
