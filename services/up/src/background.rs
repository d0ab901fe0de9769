//! A [`Supervisor`] on a thread of its own, for a front end that runs beside its services and
//! talks to them over the bus (`flowrt demos`, `flowrt teleop`, `flowrt record`).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;

use super::plan::Plan;
use super::supervisor::{Outcome, Supervisor, SupervisorOptions};

/// Services supervised on a background thread; dropping it stops them (the servo first).
pub struct Background {
    stop: Arc<AtomicBool>,
    ready: Arc<AtomicBool>,
    thread: Option<JoinHandle<anyhow::Result<Outcome>>>,
}

impl Background {
    /// Starts `plan`'s services in order on a new thread.
    pub fn start(plan: &Plan, options: SupervisorOptions) -> anyhow::Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let ready = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        let supervisor = Supervisor::new(plan, options, move || flag.load(Ordering::Relaxed))?;
        let flag = Arc::clone(&ready);
        let thread = std::thread::Builder::new()
            .name("supervisor".into())
            .spawn(move || supervisor.run_signalling(&flag))?;
        Ok(Self {
            stop,
            ready,
            thread: Some(thread),
        })
    }

    /// Whether every service has reported ready.
    pub fn ready(&self) -> bool {
        self.ready.load(Ordering::Acquire)
    }

    /// Whether the supervisor has ended (it ends early only when a service failed to start).
    pub fn ended(&self) -> bool {
        self.thread.as_ref().is_none_or(JoinHandle::is_finished)
    }

    /// Why the supervisor ended early, `during` what.
    pub fn failure(mut self, during: &str) -> anyhow::Error {
        let cause = match self.thread.take().map(JoinHandle::join) {
            Some(Ok(Err(e))) => format!("{e:#}"),
            Some(Ok(Ok(_))) => "the supervisor stopped".to_owned(),
            _ => "the supervisor thread panicked".to_owned(),
        };
        anyhow::anyhow!("the services failed {during}: {cause}")
    }

    /// Stops every service (the servo first) and says how they ended.
    pub fn stop(mut self) -> anyhow::Result<Outcome> {
        self.stop.store(true, Ordering::Relaxed);
        match self.thread.take().map(JoinHandle::join) {
            Some(Ok(outcome)) => outcome,
            Some(Err(_)) => anyhow::bail!("the supervisor thread panicked"),
            None => anyhow::bail!("the services were already stopped"),
        }
    }
}

impl Drop for Background {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
