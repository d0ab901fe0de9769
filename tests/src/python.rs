//! The Python side of the tests: a virtual environment with the `flowrt` package and iceoryx2 from
//! PyPI (made by `python/venv.sh` on first use, as CI does), and commands that run in it.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The workspace root (the tests crate's parent).
pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the tests crate lies in the workspace")
        .to_path_buf()
}

/// `target/py-venv`'s interpreter, creating the venv when it is missing or broken.
///
/// Test processes may start in parallel: an exclusive lock on `target/py-venv.lock` lets one
/// build the venv while the others wait for it.
pub fn python() -> PathBuf {
    let target = workspace().join("target");
    let venv = target.join("py-venv");
    let python = venv.join("bin/python");
    let lock =
        std::fs::File::create(target.join("py-venv.lock")).expect("creating target/py-venv.lock");
    // SAFETY: flock(2) on a file descriptor this function owns; released when `lock` drops.
    let locked = unsafe { libc::flock(std::os::fd::AsRawFd::as_raw_fd(&lock), libc::LOCK_EX) };
    assert_eq!(locked, 0, "locking target/py-venv.lock");
    let ready = Command::new(&python)
        .args(["-c", "import flowrt, iceoryx2, numpy"])
        .status()
        .is_ok_and(|s| s.success());
    if !ready {
        let status = Command::new(workspace().join("python/venv.sh"))
            .arg(&venv)
            .status()
            .expect("running python/venv.sh");
        assert!(
            status.success(),
            "python/venv.sh {} failed: it needs python3 with venv and PyPI (iceoryx2==0.10.0, numpy)",
            venv.display()
        );
    }
    python
}

/// A `Command` running `python/<script>` (a path relative to `python/`) in the venv.
pub fn script(script: &str) -> Command {
    let mut cmd = Command::new(python());
    cmd.arg(workspace().join("python").join(script));
    cmd
}
