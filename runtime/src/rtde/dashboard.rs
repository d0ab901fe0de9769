//! Client of the controller's dashboard server (port 29999): one text line per command, one
//! answer line, each checked against the controller's wording and bounded by a timeout.
//!
//! ```no_run
//! use flowrt_runtime::rtde::dashboard::Dashboard;
//! use std::time::Duration;
//! let mut dash = Dashboard::connect("127.0.0.1:29999".parse().unwrap(), Duration::from_secs(2))?;
//! dash.power_on()?;
//! dash.brake_release()?;
//! println!("{:?}", dash.robot_mode()?);
//! # Ok::<(), flowrt_runtime::rtde::dashboard::DashboardError>(())
//! ```

use super::modes::{RobotMode, SafetyMode};
use std::io::{self, BufRead, BufReader, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

/// The greeting every dashboard connection starts with.
pub const GREETING: &str = "Connected: Universal Robots Dashboard Server";

/// The longest answer line taken; the controller's are well under 200 bytes.
pub const MAX_LINE: usize = 1024;

#[derive(Debug, thiserror::Error)]
pub enum DashboardError {
    #[error(
        "cannot connect to the dashboard at {addr} within {timeout:?}: {source}; check robot.host/robot.dashboard_port"
    )]
    Connect {
        addr: SocketAddr,
        timeout: Duration,
        source: io::Error,
    },
    #[error("dashboard at {addr}: '{command}' got no answer within {timeout:?}")]
    Timeout {
        addr: SocketAddr,
        command: String,
        timeout: Duration,
    },
    #[error("dashboard at {addr}: i/o error on '{command}': {source}")]
    Io {
        addr: SocketAddr,
        command: String,
        source: io::Error,
    },
    #[error(
        "dashboard at {addr}: the answer to '{command}' ran past {MAX_LINE} bytes without a line end: is robot.dashboard_port the dashboard server?"
    )]
    TooLong { addr: SocketAddr, command: String },
    #[error("dashboard at {addr} closed the connection on '{command}'")]
    Closed { addr: SocketAddr, command: String },
    #[error("dashboard at {addr}: '{command}' was answered '{answer}', expected '{expected}...'")]
    Refused {
        addr: SocketAddr,
        command: String,
        answer: String,
        expected: &'static str,
    },
    #[error("dashboard at {addr}: '{command}' answered '{answer}', which names no known mode")]
    UnknownMode {
        addr: SocketAddr,
        command: String,
        answer: String,
    },
}

/// One dashboard connection.
pub struct Dashboard {
    addr: SocketAddr,
    timeout: Duration,
    reader: BufReader<TcpStream>,
    writer: TcpStream,
}

impl Dashboard {
    /// Connects and checks the greeting.
    pub fn connect(addr: SocketAddr, timeout: Duration) -> Result<Dashboard, DashboardError> {
        let stream = TcpStream::connect_timeout(&addr, timeout).map_err(|source| {
            DashboardError::Connect {
                addr,
                timeout,
                source,
            }
        })?;
        let io = |source| DashboardError::Io {
            addr,
            command: "connect".into(),
            source,
        };
        stream.set_read_timeout(Some(timeout)).map_err(io)?;
        stream.set_write_timeout(Some(timeout)).map_err(io)?;
        let writer = stream.try_clone().map_err(io)?;
        let mut dash = Dashboard {
            addr,
            timeout,
            reader: BufReader::new(stream),
            writer,
        };
        let greeting = dash.read_line("connect")?;
        dash.check("connect", greeting, GREETING)?;
        Ok(dash)
    }

    /// Sends one command line and returns the answer line.
    pub fn command(&mut self, command: &str) -> Result<String, DashboardError> {
        let io = |source| DashboardError::Io {
            addr: self.addr,
            command: command.into(),
            source,
        };
        // One segment per command: two small writes wait for the server's delayed ACK.
        self.writer
            .write_all(format!("{command}\n").as_bytes())
            .map_err(io)?;
        self.read_line(command)
    }

    /// One answer line, bounded in time (the whole line within the timeout, however slowly it
    /// drips in) and in length ([`MAX_LINE`]).
    fn read_line(&mut self, command: &str) -> Result<String, DashboardError> {
        let deadline = Instant::now() + self.timeout;
        let mut line = Vec::new();
        let (addr, command) = (self.addr, command.to_string());
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let timeout = || DashboardError::Timeout {
                addr,
                command: command.clone(),
                timeout: self.timeout,
            };
            if left.is_zero() {
                return Err(timeout());
            }
            let io = |source| DashboardError::Io {
                addr,
                command: command.clone(),
                source,
            };
            self.reader
                .get_ref()
                .set_read_timeout(Some(left))
                .map_err(io)?;
            let buf = match self.reader.fill_buf() {
                Ok(buf) => buf,
                Err(e)
                    if matches!(
                        e.kind(),
                        io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                    ) =>
                {
                    return Err(timeout());
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(source) => return Err(io(source)),
            };
            if buf.is_empty() {
                return Err(DashboardError::Closed { addr, command });
            }
            let (taken, done) = match buf.iter().position(|&b| b == b'\n') {
                Some(i) => (i + 1, true),
                None => (buf.len(), false),
            };
            line.extend_from_slice(&buf[..taken]);
            self.reader.consume(taken);
            if line.len() > MAX_LINE {
                return Err(DashboardError::TooLong { addr, command });
            }
            if done {
                return Ok(String::from_utf8_lossy(&line).trim_end().to_string());
            }
        }
    }

    fn check(
        &self,
        command: &str,
        answer: String,
        expected: &'static str,
    ) -> Result<String, DashboardError> {
        if answer.starts_with(expected) {
            Ok(answer)
        } else {
            Err(DashboardError::Refused {
                addr: self.addr,
                command: command.into(),
                answer,
                expected,
            })
        }
    }

    fn expect(&mut self, command: &str, expected: &'static str) -> Result<(), DashboardError> {
        let answer = self.command(command)?;
        self.check(command, answer, expected).map(drop)
    }

    pub fn power_on(&mut self) -> Result<(), DashboardError> {
        self.expect("power on", "Powering on")
    }

    pub fn power_off(&mut self) -> Result<(), DashboardError> {
        self.expect("power off", "Powering off")
    }

    pub fn brake_release(&mut self) -> Result<(), DashboardError> {
        self.expect("brake release", "Brake releasing")
    }

    pub fn play(&mut self) -> Result<(), DashboardError> {
        self.expect("play", "Starting program")
    }

    pub fn stop(&mut self) -> Result<(), DashboardError> {
        self.expect("stop", "Stopped")
    }

    pub fn unlock_protective_stop(&mut self) -> Result<(), DashboardError> {
        self.expect("unlock protective stop", "Protective stop releasing")
    }

    pub fn close_safety_popup(&mut self) -> Result<(), DashboardError> {
        self.expect("close safety popup", "closing safety popup")
    }

    pub fn robot_mode(&mut self) -> Result<RobotMode, DashboardError> {
        self.mode("robotmode", "Robotmode: ", RobotMode::from_word)
    }

    pub fn safety_mode(&mut self) -> Result<SafetyMode, DashboardError> {
        self.mode("safetymode", "Safetymode: ", SafetyMode::from_word)
    }

    fn mode<M>(
        &mut self,
        command: &str,
        prefix: &'static str,
        parse: fn(&str) -> Option<M>,
    ) -> Result<M, DashboardError> {
        let answer = self.command(command)?;
        let answer = self.check(command, answer, prefix)?;
        parse(answer[prefix.len()..].trim()).ok_or_else(|| DashboardError::UnknownMode {
            addr: self.addr,
            command: command.into(),
            answer,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::net::TcpListener;

    /// A dashboard that greets, then answers every command with `answer`, `chunk` bytes at a time
    /// every `every`.
    fn server(answer: Vec<u8>, chunk: usize, every: Duration) -> SocketAddr {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap();
        std::thread::spawn(move || {
            let (mut s, _) = listener.accept().unwrap();
            s.write_all(format!("{GREETING}\n").as_bytes()).unwrap();
            let mut buf = [0u8; 64];
            let _ = std::io::Read::read(&mut s, &mut buf);
            for part in answer.chunks(chunk) {
                if s.write_all(part).is_err() {
                    return;
                }
                std::thread::sleep(every);
            }
        });
        addr
    }

    #[test]
    fn an_answer_dripping_in_slower_than_the_timeout_is_a_timeout() {
        // Every byte comes well within the timeout; the line never ends in time.
        let addr = server(vec![b'x'; 200], 1, Duration::from_millis(20));
        let timeout = Duration::from_millis(300);
        let mut dash = Dashboard::connect(addr, timeout).unwrap();
        let start = Instant::now();
        let e = dash.command("robotmode").unwrap_err();
        assert!(matches!(e, DashboardError::Timeout { .. }), "{e}");
        assert!(
            start.elapsed() < Duration::from_secs(2),
            "{:?}",
            start.elapsed()
        );
    }

    #[test]
    fn an_endless_answer_line_is_refused_at_its_bound() {
        let addr = server(vec![b'x'; 64 * 1024], 4096, Duration::ZERO);
        let mut dash = Dashboard::connect(addr, Duration::from_secs(5)).unwrap();
        let e = dash.command("robotmode").unwrap_err();
        assert!(matches!(e, DashboardError::TooLong { .. }), "{e}");
        assert!(
            e.to_string()
                .contains("is robot.dashboard_port the dashboard server"),
            "{e}"
        );
    }
}
