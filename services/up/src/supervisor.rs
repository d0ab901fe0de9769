//! The supervision loop: start in order, watch, restart with backoff, stop in order.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use super::child::{State, Supervised};
use super::events::Events;
use super::plan::Plan;
use super::status::{self, ServiceStatus};

/// How long a stopping service may take before it is killed.
const STOP_GRACE: Duration = Duration::from_secs(5);
/// How often the loop looks at its children.
const POLL: Duration = Duration::from_millis(50);

/// Settings of one `flowrt up` run.
#[derive(Debug, Clone)]
pub struct SupervisorOptions {
    /// The effective configuration file every child reads.
    pub config: PathBuf,
    /// Where the binaries are.
    pub bin_dir: PathBuf,
    /// Directory for the notify sockets.
    pub run_dir: PathBuf,
    /// Stop after this long (None: until a signal).
    pub duration: Option<Duration>,
    /// Each service's stdout and stderr go to `NAME.log` here (None: they share the launcher's).
    pub logs: Option<PathBuf>,
    /// Whether the supervisor prints `flowrt up`'s status line (a front end with a line of its
    /// own, `flowrt teleop`, turns it off; events are printed either way).
    pub status_line: bool,
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Outcome {
    /// Restarts per service, in start order.
    pub restarts: Vec<(&'static str, u32)>,
    /// Whether every service stopped cleanly (exit 0 on SIGTERM).
    pub clean: bool,
}

/// Runs a plan.
pub struct Supervisor {
    children: Vec<Supervised>,
    stop: Box<dyn Fn() -> bool + Send>,
    options: SupervisorOptions,
    events: Events,
}

impl Supervisor {
    /// Prepares the children of `plan`; the run ends once `stop` says so (a signal arrived).
    pub fn new(
        plan: &Plan,
        options: SupervisorOptions,
        stop: impl Fn() -> bool + Send + 'static,
    ) -> anyhow::Result<Self> {
        let binaries = plan.binaries(&options.bin_dir).map_err(|missing| {
            let names: Vec<String> = missing.iter().map(|p| p.display().to_string()).collect();
            anyhow::anyhow!(
                "missing service binaries: {}; build them with `cargo build --release` (or run \
                 `cargo run --release -p flowrt -- up`, which builds them first)",
                names.join(", ")
            )
        })?;
        let mut children = Vec::new();
        for (spec, binary) in plan.services.iter().zip(binaries) {
            children.push(Supervised::new(
                spec.clone(),
                binary,
                &options.config,
                &options.run_dir,
                options.logs.as_deref(),
            )?);
        }
        Ok(Self {
            children,
            stop: Box::new(stop),
            options,
            events: Events::default(),
        })
    }

    /// Starts every service in order, supervises until the time is up or a signal arrives, and
    /// stops them in order.
    pub fn run(self) -> anyhow::Result<Outcome> {
        self.run_signalling(&AtomicBool::new(false))
    }

    /// [`Supervisor::run`], setting `ready` once every service has reported ready, so a caller
    /// in another thread (`flowrt eval`) knows when the deployment is complete.
    pub fn run_signalling(mut self, ready: &AtomicBool) -> anyhow::Result<Outcome> {
        let started = Instant::now();
        let deadline = self.options.duration.map(|d| started + d);
        for i in 0..self.children.len() {
            self.start_and_wait_ready(i)?;
            if self.stop_requested(deadline) {
                break;
            }
        }
        ready.store(!self.stop_requested(deadline), Ordering::Release);
        let terminal = std::io::stderr().is_terminal();
        let every = Duration::from_secs(if terminal { 1 } else { 5 });
        let mut last_line = Instant::now();
        while !self.stop_requested(deadline) {
            self.supervise_once();
            self.print_events();
            if self.options.status_line && last_line.elapsed() >= every {
                self.print_status(started, terminal);
                last_line = Instant::now();
            }
            std::thread::sleep(POLL);
        }
        // The last numbers before the stop, on a line of their own.
        self.supervise_once();
        self.print_events();
        if self.options.status_line {
            self.print_status(started, false);
        }
        Ok(self.shutdown())
    }

    fn stop_requested(&self, deadline: Option<Instant>) -> bool {
        (self.stop)() || deadline.is_some_and(|d| Instant::now() >= d)
    }

    fn start_and_wait_ready(&mut self, i: usize) -> anyhow::Result<()> {
        let timeout = self.children[i].spec.ready_timeout;
        let name = self.children[i].spec.name;
        self.children[i]
            .spawn()
            .map_err(|e| anyhow::anyhow!("cannot start flowrt-{name}: {e}"))?;
        let since = Instant::now();
        loop {
            self.children[i].poll_notes();
            if matches!(self.children[i].state, State::Running { .. }) {
                let pid = self.children[i].pid().unwrap_or(0);
                let secs = since.elapsed().as_secs_f64();
                say(&format!(
                    "flowrt up: {name} ready after {secs:.1} s (pid {pid})"
                ));
                return Ok(());
            }
            if let Some(status) = self.children[i].exited() {
                match self.children[i].log_tail(20) {
                    Some(tail) => anyhow::bail!(
                        "{name} exited during start-up ({status}); the end of its log:\n{tail}"
                    ),
                    None => anyhow::bail!(
                        "{name} exited during start-up ({status}); see its messages above"
                    ),
                }
            }
            if since.elapsed() > timeout {
                self.children[i].stop(STOP_GRACE);
                anyhow::bail!("{name} did not report ready within {} s", timeout.as_secs());
            }
            if (self.stop)() {
                return Ok(());
            }
            std::thread::sleep(POLL);
        }
    }

    fn supervise_once(&mut self) {
        let now = Instant::now();
        for child in &mut self.children {
            child.poll_notes();
            match child.state {
                State::Starting { .. } | State::Running { .. } => {
                    if let Some(silent) = child.watchdog_expired(now) {
                        child.kill();
                        let wait = child.schedule_restart(now);
                        say(&format!(
                            "flowrt up: {} sent no watchdog ping for {} ms (WATCHDOG_USEC {} ms): killed, as systemd would; restart {} in {} ms",
                            child.spec.name,
                            silent.as_millis(),
                            child.spec.watchdog.as_millis(),
                            child.restarts,
                            wait.as_millis()
                        ));
                    } else if let Some(status) = child.exited() {
                        let wait = child.schedule_restart(now);
                        say(&format!(
                            "flowrt up: {} exited ({status}); restart {} in {} ms",
                            child.spec.name,
                            child.restarts,
                            wait.as_millis()
                        ));
                    }
                }
                State::Backoff { at } if now >= at => match child.spawn() {
                    Ok(()) => say(&format!(
                        "flowrt up: {} restarted (restart {}, pid {})",
                        child.spec.name,
                        child.restarts,
                        child.pid().unwrap_or(0)
                    )),
                    Err(e) => {
                        let wait = child.schedule_restart(now);
                        say(&format!(
                            "flowrt up: cannot restart {}: {e}; next try in {} ms",
                            child.spec.name,
                            wait.as_millis()
                        ));
                    }
                },
                State::Backoff { .. } | State::Stopped => {}
            }
        }
    }

    /// The live status line: redrawn in place and cut to the width on a terminal, a plain line
    /// otherwise (and for the last one).
    fn print_status(&self, started: Instant, in_place: bool) {
        let line = status::line(started.elapsed().as_secs_f64(), &statuses(&self.children));
        if in_place {
            eprint!("\r\x1b[2K{}", status::fit(&line, terminal_width()));
        } else {
            say(&line);
        }
    }

    /// What changed since the last look and matters (a fault, a rejected chunk, a burst of
    /// missed periods, the task done), each on a line of its own above the status line.
    fn print_events(&mut self) {
        let events = self
            .events
            .update(&statuses(&self.children), Instant::now());
        for event in events {
            say(&format!("flowrt up: {event}"));
        }
    }

    /// Stops the `stops_first` services (the servo), then the rest in reverse start order.
    fn shutdown(mut self) -> Outcome {
        let order: Vec<usize> = {
            let first = (0..self.children.len()).filter(|&i| self.children[i].spec.stops_first);
            let rest = (0..self.children.len())
                .rev()
                .filter(|&i| !self.children[i].spec.stops_first);
            first.chain(rest).collect()
        };
        let mut clean = true;
        for i in order {
            let child = &mut self.children[i];
            if child.pid().is_none() {
                continue;
            }
            let status = child.stop(STOP_GRACE);
            let ok = status.is_some_and(|s| s.success());
            if !ok {
                eprintln!(
                    "flowrt up: {} did not stop cleanly ({status:?})",
                    child.spec.name
                );
            }
            clean &= ok;
        }
        Outcome {
            restarts: self
                .children
                .iter()
                .map(|c| (c.spec.name, c.restarts))
                .collect(),
            clean,
        }
    }
}

/// What the status line and the events need of each child.
fn statuses(children: &[Supervised]) -> Vec<ServiceStatus<'_>> {
    children
        .iter()
        .map(|c| ServiceStatus {
            name: c.spec.name,
            state: match c.state {
                State::Starting { .. } => "starting",
                State::Running { .. } => "up",
                State::Backoff { .. } => "restarting",
                State::Stopped => "stopped",
            },
            restarts: c.restarts,
            status: c.status.as_deref(),
        })
        .collect()
}

/// A line of its own: on a terminal it first clears the status line it replaces.
fn say(line: &str) {
    if std::io::stderr().is_terminal() {
        eprintln!("\r\x1b[2K{line}");
    } else {
        eprintln!("{line}");
    }
}

/// The terminal's width in columns (80 when stderr is no terminal or will not say).
fn terminal_width() -> usize {
    // SAFETY: TIOCGWINSZ fills the zeroed winsize we own.
    let mut size: libc::winsize = unsafe { std::mem::zeroed() };
    let ok = unsafe { libc::ioctl(libc::STDERR_FILENO, libc::TIOCGWINSZ, &mut size) } == 0;
    if ok && size.ws_col > 0 {
        usize::from(size.ws_col)
    } else {
        80
    }
}

/// The directory `flowrt` itself lives in (where the service binaries are built next to it).
pub fn own_dir() -> std::io::Result<PathBuf> {
    let exe = std::env::current_exe()?;
    Ok(exe.parent().map(Path::to_path_buf).unwrap_or_default())
}
