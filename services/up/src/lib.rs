//! `flowrt up`: starts a deployment's services as supervised child processes.
//!
//! Before anything starts, the models are built once from the deployment's weights, so a bad
//! weights file fails the whole start instead of half of it. Services start in dependency order
//! (the simulator, then the servo, the cameras, the models, the recorder), each one only after
//! the previous reported ready. Readiness, status lines and watchdog pings use systemd's notify
//! protocol: the launcher binds one datagram socket per child and passes it as `$NOTIFY_SOCKET`,
//! so a service behaves the same under `flowrt up` and under systemd. A child that dies is
//! restarted with exponential backoff and the restart is reported. SIGINT/SIGTERM (or
//! `--seconds`) stop everything in reverse order, the servo first, so the arm stops before
//! anything it depends on goes away.
//!
//! Children run in their own process group (a terminal's Ctrl-C reaches only the launcher, which
//! then stops them in order) and get SIGTERM if the launcher itself dies.

mod background;
mod binaries;
mod child;
mod events;
mod notify;
mod plan;
mod preflight;
mod run;
mod status;
mod supervisor;

pub use background::Background;
pub use binaries::service_binaries;
pub use child::SUMMARY_DIR_ENV;
pub use plan::{Plan, ServiceSpec};
pub use preflight::check_models;
pub use run::{UpOptions, default_log_dir, up, utc_stamp};
pub use supervisor::{Outcome, Supervisor, SupervisorOptions, own_dir};
