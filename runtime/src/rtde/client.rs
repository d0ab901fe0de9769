//! The RTDE client: connect, negotiate v2, set up the servo's recipes, then keep the newest state
//! and send commands without blocking or allocating.
//!
//! ```no_run
//! use flowrt_runtime::rtde::{Client, ClientConfig};
//! use flowrt_runtime::robot_program::{ServoCommand, ServoMode};
//! let mut client = Client::connect(ClientConfig::new("127.0.0.1:30004".parse().unwrap()))?;
//! let mut cmd = ServoCommand::default();
//! loop {
//!     client.poll()?; // drains the socket, keeps the newest package
//!     cmd.seq = cmd.seq.wrapping_add(1);
//!     cmd.mode = ServoMode::ServoJ;
//!     cmd.target = client.sample().actual_q_rad;
//!     client.send(&cmd)?;
//! #   break;
//! }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use super::error::{DecodeCounters, DecodeError, EncodeError};
use super::package::{
    ControllerVersion, MAX_PACKAGE_LEN, Message, PROTOCOL_VERSION, PackageType, Sender, decode,
    encode,
};
use super::recipe::{Recipe, SetupError};
use super::sample::{RobotSample, SAMPLE_FIELDS};
use super::{Framer, input_type, output_type};
use crate::robot_program::{COMMAND_FIELDS, ServoCommand};
use std::io::{self, ErrorKind, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

/// Where and how to connect. Built by the service from `[robot]` config.
#[derive(Clone, Debug, PartialEq)]
pub struct ClientConfig {
    pub addr: SocketAddr,
    pub connect_timeout: Duration,
    /// How long to wait for each setup reply.
    pub reply_timeout: Duration,
    /// Output rate; `None` takes the controller's: 500 Hz on e-Series, 125 Hz on CB3.
    pub frequency_hz: Option<f64>,
    /// The link counts as silent after this many periods without a package.
    pub silent_periods: u32,
    pub backoff_initial: Duration,
    pub backoff_max: Duration,
    pub reconnect_attempts: u32,
}

impl ClientConfig {
    pub fn new(addr: SocketAddr) -> Self {
        ClientConfig {
            addr,
            connect_timeout: Duration::from_secs(2),
            reply_timeout: Duration::from_secs(2),
            frequency_hz: None,
            silent_periods: 10,
            backoff_initial: Duration::from_millis(100),
            backoff_max: Duration::from_secs(2),
            reconnect_attempts: 10,
        }
    }
}

/// Why the link could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum ConnectError {
    #[error(
        "cannot connect to RTDE at {addr} within {timeout:?}: {source}; check robot.host/robot.rtde_port and that the controller is on"
    )]
    Connect {
        addr: SocketAddr,
        timeout: Duration,
        source: io::Error,
    },
    #[error("RTDE at {addr}: i/o error while {during}: {source}")]
    Io {
        addr: SocketAddr,
        during: &'static str,
        source: io::Error,
    },
    #[error("RTDE at {addr} did not answer {waiting_for} within {timeout:?}")]
    Timeout {
        addr: SocketAddr,
        waiting_for: &'static str,
        timeout: Duration,
    },
    #[error("RTDE at {addr} closed the connection while flowrt waited for {waiting_for}")]
    Closed {
        addr: SocketAddr,
        waiting_for: &'static str,
    },
    #[error(
        "RTDE at {addr} sent a malformed package while flowrt waited for {waiting_for}: {source}"
    )]
    Decode {
        addr: SocketAddr,
        waiting_for: &'static str,
        source: DecodeError,
    },
    #[error("RTDE at {addr} answered {waiting_for} with a {got:?} package")]
    Unexpected {
        addr: SocketAddr,
        waiting_for: &'static str,
        got: PackageType,
    },
    #[error(
        "RTDE at {addr} refused protocol version {version}: the controller software is too old (need 3.5+ / 5.x)"
    )]
    ProtocolRejected { addr: SocketAddr, version: u16 },
    #[error("RTDE at {addr}: {source}")]
    Setup {
        addr: SocketAddr,
        source: SetupError,
    },
    #[error("RTDE at {addr} refused to start streaming")]
    StartRejected { addr: SocketAddr },
    #[error("RTDE at {addr}: gave up after {attempts} reconnect attempts; last error: {last}")]
    GaveUp {
        addr: SocketAddr,
        attempts: u32,
        last: Box<ConnectError>,
    },
}

/// Why polling the link failed; the caller should [`Client::reconnect`].
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("the controller closed the RTDE connection")]
    Closed,
    #[error("RTDE socket error: {0}")]
    Io(io::Error),
    #[error("RTDE stream out of sync: {0}")]
    Framing(DecodeError),
}

/// Why a command was not sent.
#[derive(Debug, thiserror::Error)]
pub enum SendError {
    #[error(
        "motion refused: the controller is not ready (robot_mode {robot_mode}, safety_mode {safety_mode}); unlock the protective stop / release the e-stop through the dashboard and restart the program"
    )]
    MotionRefused { robot_mode: i32, safety_mode: i32 },
    #[error("the RTDE socket's send buffer is full; the command was dropped")]
    WouldBlock,
    #[error("encoding the command failed: {0}")]
    Encode(EncodeError),
    #[error("RTDE socket error while sending: {0}")]
    Io(io::Error),
}

/// Socket reads one [`Client::poll`] makes at most (each up to the framer's free space).
const MAX_FILLS_PER_POLL: usize = 8;

/// What the client saw since it was created (kept across reconnects).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ClientCounters {
    pub packages: u64,
    pub data_packages: u64,
    /// Malformed packages, per kind.
    pub decode: DecodeCounters,
    pub text_messages: u64,
    /// Well-formed packages the client had no use for (replies after start, foreign recipes).
    pub unexpected: u64,
    pub commands_sent: u64,
    pub commands_refused: u64,
    pub commands_dropped: u64,
    pub reconnects: u64,
}

/// Exponential backoff between reconnect attempts.
#[derive(Clone, Copy, Debug)]
pub struct Backoff {
    next: Duration,
    max: Duration,
}

impl Backoff {
    pub fn new(initial: Duration, max: Duration) -> Self {
        Backoff { next: initial, max }
    }

    /// The delay before the next attempt; doubles up to the maximum.
    pub fn next_delay(&mut self) -> Duration {
        let d = self.next;
        self.next = (self.next * 2).min(self.max);
        d
    }
}

/// A started RTDE session. Owns the socket and every buffer it needs.
pub struct Client {
    config: ClientConfig,
    stream: TcpStream,
    framer: Framer,
    version: ControllerVersion,
    frequency_hz: f64,
    outputs: Recipe,
    inputs: Recipe,
    sample: RobotSample,
    samples: u64,
    last_package_at: Instant,
    tx: Box<[u8]>,
    tx_pending: std::ops::Range<usize>,
    counters: ClientCounters,
}

impl Client {
    /// Connects, negotiates protocol v2, reads the controller version, sets up the state outputs
    /// and the servo-program inputs, and starts streaming.
    pub fn connect(config: ClientConfig) -> Result<Client, ConnectError> {
        let addr = config.addr;
        let stream =
            TcpStream::connect_timeout(&addr, config.connect_timeout).map_err(|source| {
                ConnectError::Connect {
                    addr,
                    timeout: config.connect_timeout,
                    source,
                }
            })?;
        let io = |during| {
            move |source| ConnectError::Io {
                addr,
                during,
                source,
            }
        };
        stream
            .set_nodelay(true)
            .map_err(io("setting TCP_NODELAY"))?;
        stream
            .set_read_timeout(Some(config.reply_timeout))
            .map_err(io("setting a read timeout"))?;
        stream
            .set_write_timeout(Some(config.reply_timeout))
            .map_err(io("setting a write timeout"))?;
        let mut setup = Setup {
            addr,
            stream,
            framer: Framer::new(),
            buf: [0; MAX_PACKAGE_LEN],
            timeout: config.reply_timeout,
        };

        match setup.request(
            &Message::RequestProtocolVersion {
                version: PROTOCOL_VERSION,
            },
            "the protocol version",
        )? {
            Message::ProtocolVersionReply { accepted: true } => {}
            Message::ProtocolVersionReply { accepted: false } => {
                return Err(ConnectError::ProtocolRejected {
                    addr,
                    version: PROTOCOL_VERSION,
                });
            }
            other => return Err(unexpected(addr, "the protocol version", &other)),
        }
        let version =
            match setup.request(&Message::GetControllerVersion, "the controller version")? {
                Message::ControllerVersion(v) => v,
                other => return Err(unexpected(addr, "the controller version", &other)),
            };
        let frequency_hz = config.frequency_hz.unwrap_or(version.max_frequency_hz());
        let names = SAMPLE_FIELDS.join(",");
        let outputs = match setup.request(
            &Message::SetupOutputs {
                frequency_hz,
                names: &names,
            },
            "the output setup",
        )? {
            Message::SetupOutputsReply { recipe_id, types } => {
                checked_recipe(recipe_id, &SAMPLE_FIELDS, types, output_type)
            }
            other => return Err(unexpected(addr, "the output setup", &other)),
        }
        .map_err(|source| ConnectError::Setup { addr, source })?;
        let names = COMMAND_FIELDS.join(",");
        let inputs =
            match setup.request(&Message::SetupInputs { names: &names }, "the input setup")? {
                Message::SetupInputsReply { recipe_id, types } => {
                    checked_recipe(recipe_id, &COMMAND_FIELDS, types, input_type)
                }
                other => return Err(unexpected(addr, "the input setup", &other)),
            }
            .map_err(|source| ConnectError::Setup { addr, source })?;
        match setup.request(&Message::Start, "start")? {
            Message::StartReply { accepted: true } => {}
            Message::StartReply { accepted: false } => {
                return Err(ConnectError::StartRejected { addr });
            }
            other => return Err(unexpected(addr, "start", &other)),
        }
        setup
            .stream
            .set_nonblocking(true)
            .map_err(io("switching to non-blocking"))?;
        tracing::info!(%addr, ?version, frequency_hz, "RTDE link started");
        Ok(Client {
            config,
            stream: setup.stream,
            framer: setup.framer,
            version,
            frequency_hz,
            outputs,
            inputs,
            sample: RobotSample::default(),
            samples: 0,
            last_package_at: Instant::now(),
            tx: vec![0; MAX_PACKAGE_LEN].into_boxed_slice(),
            tx_pending: 0..0,
            counters: ClientCounters::default(),
        })
    }

    /// Reads everything the socket holds without blocking and keeps the newest state package.
    /// Returns whether a new one arrived. Malformed packages are counted and skipped; a stream
    /// that can no longer be split into packages is an error.
    pub fn poll(&mut self) -> Result<bool, LinkError> {
        self.poll_each(|_| {})
    }

    /// [`Client::poll`], handing every state package read to `on_sample` in arrival order (for a
    /// recorder or a test that must see each one, not only the newest).
    pub fn poll_each(
        &mut self,
        mut on_sample: impl FnMut(&RobotSample),
    ) -> Result<bool, LinkError> {
        let mut fresh = false;
        // Bounded: a peer that sends faster than we read cannot keep the tick in here; what is
        // left waits in the socket for the next poll.
        for _ in 0..MAX_FILLS_PER_POLL {
            match self.framer.fill(&mut self.stream) {
                Ok(0) => return Err(LinkError::Closed),
                Ok(_) => fresh |= self.drain(&mut on_sample)?,
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(LinkError::Io(e)),
            }
        }
        self.flush_pending().map_err(LinkError::Io)?;
        Ok(fresh)
    }

    fn drain(&mut self, on_sample: &mut impl FnMut(&RobotSample)) -> Result<bool, LinkError> {
        let mut fresh = false;
        loop {
            let package = match self.framer.next_package() {
                Ok(Some(p)) => p,
                Ok(None) => return Ok(fresh),
                Err(e) => {
                    self.counters.decode.record(&e);
                    return Err(LinkError::Framing(e));
                }
            };
            self.counters.packages += 1;
            match decode(package, Sender::Controller) {
                Ok(Message::Data { recipe_id, payload }) => {
                    let mut next = self.sample;
                    match self
                        .outputs
                        .decode(recipe_id, payload, |i, v| next.set(i, v))
                    {
                        Ok(()) => {
                            // Only a state package of our recipe shows a live controller: any
                            // framed garbage would keep a dead link "alive".
                            self.last_package_at = Instant::now();
                            self.sample = next;
                            on_sample(&self.sample);
                            self.samples += 1;
                            self.counters.data_packages += 1;
                            fresh = true;
                        }
                        Err(e) => self.counters.decode.record(&e),
                    }
                }
                Ok(Message::Text { .. }) => self.counters.text_messages += 1,
                Ok(_) => self.counters.unexpected += 1,
                Err(e) => self.counters.decode.record(&e),
            }
        }
    }

    /// The newest state package (all zeros before the first one; see [`Client::samples`]).
    pub fn sample(&self) -> &RobotSample {
        &self.sample
    }

    /// How many state packages arrived since connecting.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// Whether no package arrived for `silent_periods` periods: the link is dead even if TCP has
    /// not noticed yet.
    pub fn is_silent(&self, now: Instant) -> bool {
        let period = Duration::from_secs_f64(1.0 / self.frequency_hz);
        now.saturating_duration_since(self.last_package_at) > period * self.config.silent_periods
    }

    /// Writes `cmd` into the input recipe and sends it without blocking. Motion modes are
    /// refused while the newest state says the controller would not move.
    pub fn send(&mut self, cmd: &ServoCommand) -> Result<(), SendError> {
        if cmd.mode.moves() && !self.sample.motion_allowed() {
            self.counters.commands_refused += 1;
            return Err(SendError::MotionRefused {
                robot_mode: self.sample.robot_mode,
                safety_mode: self.sample.safety_mode,
            });
        }
        self.flush_pending().map_err(SendError::Io)?;
        if !self.tx_pending.is_empty() {
            self.counters.commands_dropped += 1;
            return Err(SendError::WouldBlock);
        }
        let values = cmd.values();
        let len = self
            .inputs
            .encode(&mut self.tx, |i, _| values[i])
            .map_err(SendError::Encode)?;
        self.tx_pending = 0..len;
        self.flush_pending().map_err(SendError::Io)?;
        if self.tx_pending.start == 0 && !self.tx_pending.is_empty() {
            // Nothing of it left: drop it whole rather than send a stale command later.
            self.tx_pending = 0..0;
            self.counters.commands_dropped += 1;
            return Err(SendError::WouldBlock);
        }
        self.counters.commands_sent += 1;
        Ok(())
    }

    /// Writes what is left of a partly sent package (a package is never cut in the stream).
    fn flush_pending(&mut self) -> io::Result<()> {
        while !self.tx_pending.is_empty() {
            match self.stream.write(&self.tx[self.tx_pending.clone()]) {
                Ok(0) => return Err(io::Error::from(ErrorKind::WriteZero)),
                Ok(n) => self.tx_pending.start += n,
                Err(e) if e.kind() == ErrorKind::WouldBlock => return Ok(()),
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        self.tx_pending = 0..0;
        Ok(())
    }

    /// Shuts the socket down, so the controller ends this session and frees its inputs before a
    /// [`Client::reconnect`] claims them again (a silent link is still open). Polling fails after.
    pub fn shutdown(&mut self) {
        // An already dead socket has nothing left to shut down.
        let _ = self.stream.shutdown(std::net::Shutdown::Both);
    }

    /// Closes this session and opens a fresh one with exponential backoff, keeping the counters.
    /// Blocks: call it from the link-down path, not from a healthy tick.
    pub fn reconnect(&mut self) -> Result<(), ConnectError> {
        // A silent link may still be open: close it so the controller frees its input registers
        // (an attempt that still meets IN_USE is retried after the backoff).
        self.shutdown();
        let mut backoff = Backoff::new(self.config.backoff_initial, self.config.backoff_max);
        let mut last = None;
        for attempt in 1..=self.config.reconnect_attempts {
            match Client::connect(self.config.clone()) {
                Ok(fresh) => {
                    let mut counters = self.counters;
                    counters.reconnects += 1;
                    *self = fresh;
                    self.counters = counters;
                    return Ok(());
                }
                Err(e) => {
                    tracing::warn!(attempt, error = %e, "RTDE reconnect failed");
                    last = Some(e);
                    std::thread::sleep(backoff.next_delay());
                }
            }
        }
        let addr = self.config.addr;
        let attempts = self.config.reconnect_attempts;
        Err(match last {
            Some(last) => ConnectError::GaveUp {
                addr,
                attempts,
                last: Box::new(last),
            },
            None => ConnectError::Timeout {
                addr,
                waiting_for: "a reconnect (0 attempts configured)",
                timeout: Duration::ZERO,
            },
        })
    }

    pub fn controller_version(&self) -> ControllerVersion {
        self.version
    }

    pub fn frequency_hz(&self) -> f64 {
        self.frequency_hz
    }

    pub fn counters(&self) -> &ClientCounters {
        &self.counters
    }

    pub fn output_recipe_id(&self) -> u8 {
        self.outputs.id()
    }

    pub fn input_recipe_id(&self) -> u8 {
        self.inputs.id()
    }
}

/// Parses a setup reply and checks each type against UR's table.
fn checked_recipe(
    recipe_id: u8,
    names: &[&str],
    types: &str,
    table: fn(&str) -> Option<super::FieldType>,
) -> Result<Recipe, SetupError> {
    let recipe = Recipe::from_reply(recipe_id, names, types)?;
    for (name, &got) in names.iter().zip(recipe.types()) {
        match table(name) {
            Some(expected) if expected != got => {
                return Err(SetupError::WrongType {
                    name: name.to_string(),
                    expected,
                    got,
                });
            }
            _ => {}
        }
    }
    Ok(recipe)
}

fn unexpected(addr: SocketAddr, waiting_for: &'static str, got: &Message<'_>) -> ConnectError {
    ConnectError::Unexpected {
        addr,
        waiting_for,
        got: got.package_type(),
    }
}

/// The blocking request/reply phase before start.
struct Setup {
    addr: SocketAddr,
    stream: TcpStream,
    framer: Framer,
    buf: [u8; MAX_PACKAGE_LEN],
    timeout: Duration,
}

impl Setup {
    /// Sends `msg` and returns the controller's reply, skipping text messages (logged).
    fn request(
        &mut self,
        msg: &Message<'_>,
        waiting_for: &'static str,
    ) -> Result<Message<'_>, ConnectError> {
        let addr = self.addr;
        let n = encode(msg, &mut self.buf).map_err(|e| ConnectError::Io {
            addr,
            during: waiting_for,
            source: io::Error::new(ErrorKind::InvalidInput, e),
        })?;
        self.stream
            .write_all(&self.buf[..n])
            .map_err(|source| ConnectError::Io {
                addr,
                during: waiting_for,
                source,
            })?;
        let deadline = Instant::now() + self.timeout;
        let expected = msg.package_type();
        loop {
            // Find the reply's length first, then copy it out, so the borrow ends before reading.
            let found = match self.framer.next_package() {
                Ok(Some(p)) => {
                    let ty = p.get(2).copied().and_then(PackageType::from_byte);
                    if ty == Some(expected) {
                        let len = p.len();
                        self.buf[..len].copy_from_slice(p);
                        Some(len)
                    } else {
                        if let Ok(Message::Text {
                            message,
                            source,
                            level,
                        }) = decode(p, Sender::Controller)
                        {
                            tracing::info!(%addr, message, source, level, "RTDE text message");
                        }
                        continue;
                    }
                }
                Ok(None) => None,
                Err(source) => {
                    return Err(ConnectError::Decode {
                        addr,
                        waiting_for,
                        source,
                    });
                }
            };
            if let Some(len) = found {
                return decode(&self.buf[..len], Sender::Controller).map_err(|source| {
                    ConnectError::Decode {
                        addr,
                        waiting_for,
                        source,
                    }
                });
            }
            if Instant::now() >= deadline {
                return Err(ConnectError::Timeout {
                    addr,
                    waiting_for,
                    timeout: self.timeout,
                });
            }
            match self.framer.fill(&mut self.stream) {
                Ok(0) => return Err(ConnectError::Closed { addr, waiting_for }),
                Ok(_) => {}
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                    return Err(ConnectError::Timeout {
                        addr,
                        waiting_for,
                        timeout: self.timeout,
                    });
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(source) => {
                    return Err(ConnectError::Io {
                        addr,
                        during: waiting_for,
                        source,
                    });
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_doubles_up_to_the_maximum() {
        let mut b = Backoff::new(Duration::from_millis(100), Duration::from_millis(350));
        let delays: Vec<_> = (0..4).map(|_| b.next_delay().as_millis()).collect();
        assert_eq!(delays, [100, 200, 350, 350]);
    }

    #[test]
    fn reply_type_mismatch_names_the_field() {
        let e = checked_recipe(
            1,
            &["timestamp", "actual_q"],
            "DOUBLE,VECTOR3D",
            output_type,
        )
        .unwrap_err();
        assert_eq!(
            e,
            SetupError::WrongType {
                name: "actual_q".into(),
                expected: super::super::FieldType::Vector6d,
                got: super::super::FieldType::Vector3d
            }
        );
    }
}
