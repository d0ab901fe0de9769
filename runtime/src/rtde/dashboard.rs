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
use std::time::Duration;

/// The greeting every dashboard connection starts with.
pub const GREETING: &str = "Connected: Universal Robots Dashboard Server";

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

    fn read_line(&mut self, command: &str) -> Result<String, DashboardError> {
        let mut line = String::new();
        match self.reader.read_line(&mut line) {
            Ok(0) => Err(DashboardError::Closed {
                addr: self.addr,
                command: command.into(),
            }),
            Ok(_) => Ok(line.trim_end().to_string()),
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                ) =>
            {
                Err(DashboardError::Timeout {
                    addr: self.addr,
                    command: command.into(),
                    timeout: self.timeout,
                })
            }
            Err(source) => Err(DashboardError::Io {
                addr: self.addr,
                command: command.into(),
                source,
            }),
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
