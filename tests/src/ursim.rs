//! Starts the real `flowrt-ursim` on loopback on ports the OS picks and waits until it is ready.

use crate::{KillOnDrop, command};
use std::io::{BufRead, BufReader, Write};
use std::net::{SocketAddr, TcpStream};
use std::process::Stdio;
use std::sync::mpsc;
use std::time::Duration;

/// A running simulator; killed on drop.
pub struct Ursim {
    _child: KillOnDrop,
    pub rtde: SocketAddr,
    pub dashboard: SocketAddr,
    /// The secondary interface, where the servo program goes.
    pub script: SocketAddr,
    pub control: SocketAddr,
}

impl Ursim {
    /// Starts `flowrt-ursim` on fresh ports plus `extra` arguments.
    pub fn start(extra: &[&str]) -> Ursim {
        // Port 0 everywhere: the simulator binds what the OS hands it and reports the addresses on
        // its ready line. Picking "free" ports here and passing them on raced with the other tests'
        // connections, which take ephemeral ports too (a bind failure read as an early exit).
        let mut child = command("flowrt-ursim")
            .args([
                "--host",
                "127.0.0.1",
                "--rtde-port",
                "0",
                "--dashboard-port",
                "0",
            ])
            .args(["--script-port", "0", "--control-port", "0"])
            .args(["--primary-port", "0", "--realtime-port", "0"])
            .args(extra)
            .stdout(Stdio::piped())
            // The simulator logs to stderr; quiet unless the test run asks for more.
            .env(
                "RUST_LOG",
                std::env::var("RUST_LOG").unwrap_or_else(|_| "error".into()),
            )
            .stderr(Stdio::inherit())
            .spawn()
            .expect("flowrt-ursim starts");
        let stdout = child.stdout.take().expect("stdout is piped");
        let child = KillOnDrop(child);
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if line.starts_with("flowrt-ursim ready") {
                    let _ = tx.send(line);
                }
            }
        });
        let ready = rx
            .recv_timeout(Duration::from_secs(20))
            .expect("flowrt-ursim reports ready within 20 s");
        let addr = |key: &str| -> SocketAddr {
            ready
                .split_whitespace()
                .find_map(|w| w.strip_prefix(key))
                .and_then(|v| v.split(',').next())
                .and_then(|v| v.parse().ok())
                .unwrap_or_else(|| panic!("no {key} in '{ready}'"))
        };
        Ursim {
            rtde: addr("rtde="),
            dashboard: addr("dashboard="),
            script: addr("script="),
            control: addr("control="),
            _child: child,
        }
    }

    /// The simulator's process id.
    pub fn pid(&self) -> u32 {
        self._child.0.id()
    }

    /// Sends one fault-injection command and returns the answer line.
    pub fn control(&self, command: &str) -> String {
        let mut stream = TcpStream::connect(self.control).expect("the control channel accepts");
        stream
            .set_read_timeout(Some(Duration::from_secs(5)))
            .expect("setting a timeout");
        stream
            .write_all(format!("{command}\n").as_bytes())
            .expect("sending a control command");
        let mut answer = String::new();
        BufReader::new(stream)
            .read_line(&mut answer)
            .expect("the control channel answers");
        answer.trim_end().to_string()
    }

    /// A counter from the control channel's `counters` answer.
    pub fn counter(&self, name: &str) -> u64 {
        let answer = self.control("counters");
        answer
            .split_whitespace()
            .find_map(|w| w.strip_prefix(name)?.strip_prefix('='))
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("no counter {name} in '{answer}'"))
    }
}
