//! The evaluation's services on a [`Background`] supervisor, so the evaluation watches the world
//! while they run; failures become [`EvalError`]s naming the stage.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use super::error::EvalError;
use flowrt_up::{Background, Outcome, Plan, SupervisorOptions, own_dir};

/// How often readiness and liveness are looked at.
const POLL: Duration = Duration::from_millis(20);

/// Services started by a supervisor thread.
pub struct Running {
    stage: String,
    services: Background,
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
        let options = SupervisorOptions {
            config: config.to_owned(),
            bin_dir: own_dir().map_err(EvalError::io(Path::new("the flowrt binary")))?,
            run_dir: run_dir.to_owned(),
            duration: None,
            logs: None,
            status_line: true,
        };
        let services = Background::start(plan, options).map_err(|e| EvalError::Services {
            stage: stage.clone(),
            message: format!("{e:#}"),
        })?;
        let running = Self { stage, services };
        let since = Instant::now();
        while !running.services.ready() {
            if running.services.ended() || interrupted.load(Ordering::Relaxed) {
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
        !self.services.ended()
    }

    /// Stops the services (the servo first) and says how it went.
    pub fn stop(self) -> Result<Outcome, EvalError> {
        let stage = self.stage;
        self.services.stop().map_err(|e| EvalError::Services {
            stage,
            message: format!("{e:#}"),
        })
    }
}
