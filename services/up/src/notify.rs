//! The launcher's end of the notify protocol: one datagram socket per child.

use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};

/// What a child said since the last poll.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct Notes {
    /// `READY=1` arrived.
    pub ready: bool,
    /// `STOPPING=1` arrived.
    pub stopping: bool,
    /// Watchdog pings received.
    pub watchdog_pings: u32,
    /// The newest `STATUS=` line.
    pub status: Option<String>,
}

/// A bound notify socket.
#[derive(Debug)]
pub struct NotifySocket {
    socket: UnixDatagram,
    path: PathBuf,
}

impl NotifySocket {
    /// Binds a socket at `path` (replacing a stale one).
    pub fn bind(path: &Path) -> std::io::Result<Self> {
        let _ = std::fs::remove_file(path);
        let socket = UnixDatagram::bind(path)?;
        socket.set_nonblocking(true)?;
        Ok(Self {
            socket,
            path: path.to_owned(),
        })
    }

    /// The path to pass as `$NOTIFY_SOCKET`.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Reads every pending datagram.
    pub fn poll(&self) -> Notes {
        let mut notes = Notes::default();
        let mut buf = [0u8; 4096];
        while let Ok(n) = self.socket.recv(&mut buf) {
            for line in String::from_utf8_lossy(&buf[..n]).lines() {
                match line.split_once('=') {
                    Some(("READY", "1")) => notes.ready = true,
                    Some(("STOPPING", "1")) => notes.stopping = true,
                    Some(("WATCHDOG", "1")) => notes.watchdog_pings += 1,
                    Some(("STATUS", s)) => notes.status = Some(s.to_owned()),
                    _ => {}
                }
            }
        }
        notes
    }
}

impl Drop for NotifySocket {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_ready_status_and_watchdog() {
        let dir = tempfile::tempdir().unwrap();
        let sock = NotifySocket::bind(&dir.path().join("s.sock")).unwrap();
        let client = UnixDatagram::unbound().unwrap();
        client
            .send_to(b"READY=1\nSTATUS=warming up\n", sock.path())
            .unwrap();
        client.send_to(b"WATCHDOG=1\n", sock.path()).unwrap();
        client.send_to(b"STATUS=chunks=3\n", sock.path()).unwrap();
        let notes = sock.poll();
        assert!(notes.ready && !notes.stopping);
        assert_eq!(notes.watchdog_pings, 1);
        assert_eq!(notes.status.as_deref(), Some("chunks=3"));
        assert_eq!(sock.poll(), Notes::default());
    }
}
