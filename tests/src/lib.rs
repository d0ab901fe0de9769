//! Helpers for the integration tests that start flowrt's real binaries.

pub mod camera;
pub mod fault;
pub mod foxglove_ws;
pub mod python;
pub mod service;
pub mod servo;
pub mod ursim;

use std::net::TcpListener;
use std::path::PathBuf;
use std::process::Child;

/// A binary of this workspace as `cargo build --release` leaves it: next to the `deps/` folder the
/// test executable runs from (`target/release/NAME`).
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test executable knows its own path");
    let deps = exe
        .parent()
        .expect("the test executable lies in target/<profile>/deps");
    let dir = if deps.ends_with("deps") {
        deps.parent().unwrap_or(deps)
    } else {
        deps
    };
    let path = dir.join(name);
    assert!(
        path.exists(),
        "{} is missing: run `cargo build --release --workspace` first",
        path.display()
    );
    path
}

/// One real-time test at a time in a harness process: a SCHED_FIFO servo with its simulator (or
/// a simulator whose timing a test counts) starves a second one on two cores, a fault nobody
/// injected. Each harness groups the files that used to be test binaries of their own, so their
/// tests share this lock where they used to run apart. [`servo::Rig`] holds it for its life.
pub fn exclusive() -> std::sync::MutexGuard<'static, ()> {
    static ONE: std::sync::Mutex<()> = std::sync::Mutex::new(());
    ONE.lock().unwrap_or_else(|e| e.into_inner())
}

/// A TCP port on 127.0.0.1 that was free a moment ago (the OS hands out a fresh one each time).
pub fn free_port() -> u16 {
    let listener = TcpListener::bind("127.0.0.1:0").expect("binding an ephemeral port on loopback");
    listener
        .local_addr()
        .expect("a bound listener has an address")
        .port()
}

/// A child process that is killed and reaped when dropped, so a failing test leaves nothing behind.
pub struct KillOnDrop(pub Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A `Command` for a workspace binary (see [`bin`]).
pub fn command(name: &str) -> std::process::Command {
    std::process::Command::new(bin(name))
}

/// A bus namespace no other test (or test process) uses.
pub fn unique_namespace(test: &str) -> String {
    use std::sync::atomic::{AtomicU32, Ordering};
    static N: AtomicU32 = AtomicU32::new(0);
    format!(
        "t{}_{}_{test}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}
