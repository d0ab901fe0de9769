//! The robot-side URScript servo program and its register map: the one place both the RTDE client
//! and flowrt-ursim learn which register means what.
//!
//! Registers are in UR's upper range (24..=47), which UR leaves to external RTDE clients; the lower
//! range belongs to fieldbus/PLC interfaces.
//!
//! | direction | register | meaning |
//! |---|---|---|
//! | in  | `input_int_register_24` | command sequence number; the program's watchdog counts how long it stays unchanged |
//! | in  | `input_int_register_25` | [`ServoMode`]: 0 idle, 1 servoJ, 2 servoL, 3 stop |
//! | in  | `input_double_register_24..=29` | target: TCP pose `x, y, z, rx, ry, rz` (m, rotation vector rad) for servoL, joints (rad) for servoJ |
//! | in  | `input_double_register_30` | gripper target width, m |
//! | in  | `input_double_register_31` | servo lookahead_time, s (UR: 0.03..=0.2) |
//! | in  | `input_double_register_32` | servo gain (UR: 100..=2000) |
//! | in  | `input_double_register_33` | watchdog period, s |
//! | in  | `input_double_register_34` | stop deceleration for `stopj`, rad/s² |
//! | out | `output_int_register_24` | [`ProgramState`] |
//! | out | `output_int_register_25` | last sequence number the program saw |
//! | out | `output_double_register_24` | gripper width, m |
//!
//! ```
//! use flowrt_runtime::robot_program::{COMMAND_FIELDS, ServoCommand, ServoMode};
//! let cmd = ServoCommand { seq: 1, mode: ServoMode::ServoJ, ..ServoCommand::default() };
//! assert_eq!(cmd.values().len(), COMMAND_FIELDS.len());
//! ```

use crate::rtde::Value;
use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

/// The program text flowrt uploads; flowrt-ursim recognises exactly this text.
pub const SCRIPT: &str = include_str!("flowrt_servo.script");

/// Integer input register holding the command sequence number.
pub const REG_IN_SEQ: u32 = 24;
/// Integer input register holding the [`ServoMode`].
pub const REG_IN_MODE: u32 = 25;
/// First of the six double input registers holding the target.
pub const REG_IN_TARGET: u32 = 24;
pub const REG_IN_GRIPPER_M: u32 = 30;
pub const REG_IN_LOOKAHEAD_S: u32 = 31;
pub const REG_IN_GAIN: u32 = 32;
pub const REG_IN_WATCHDOG_S: u32 = 33;
pub const REG_IN_STOP_DECEL_RAD_S2: u32 = 34;
/// Integer output register holding the [`ProgramState`].
pub const REG_OUT_STATE: u32 = 24;
/// Integer output register holding the last sequence number seen.
pub const REG_OUT_SEQ: u32 = 25;
/// Double output register holding the gripper width.
pub const REG_OUT_GRIPPER_M: u32 = 24;

/// RTDE input names of a [`ServoCommand`], in the order of [`ServoCommand::values`].
pub const COMMAND_FIELDS: [&str; 13] = [
    "input_int_register_24",
    "input_int_register_25",
    "input_double_register_24",
    "input_double_register_25",
    "input_double_register_26",
    "input_double_register_27",
    "input_double_register_28",
    "input_double_register_29",
    "input_double_register_30",
    "input_double_register_31",
    "input_double_register_32",
    "input_double_register_33",
    "input_double_register_34",
];

/// RTDE output names the program reports, in the order of [`ProgramFeedback`]'s fields.
pub const FEEDBACK_FIELDS: [&str; 3] = [
    "output_int_register_24",
    "output_int_register_25",
    "output_double_register_24",
];

/// What the program does with the target.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ServoMode {
    /// Hold, without servoing.
    #[default]
    Idle = 0,
    /// Track joint targets.
    ServoJ = 1,
    /// Track TCP pose targets (through the controller's inverse kinematics).
    ServoL = 2,
    /// Decelerate to a stop and hold.
    Stop = 3,
}

impl ServoMode {
    pub fn from_code(code: i32) -> Option<ServoMode> {
        Some(match code {
            0 => ServoMode::Idle,
            1 => ServoMode::ServoJ,
            2 => ServoMode::ServoL,
            3 => ServoMode::Stop,
            _ => return None,
        })
    }

    /// Whether this mode moves the arm.
    pub const fn moves(self) -> bool {
        matches!(self, ServoMode::ServoJ | ServoMode::ServoL)
    }
}

/// What the program reports in `output_int_register_24`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ProgramState {
    /// The register's reset value: the program has not run.
    NotRunning = 0,
    Idle = 1,
    Servoing = 2,
    /// The sequence number stood still for the watchdog period; the arm was stopped.
    WatchdogStopped = 3,
    /// Stopped on command ([`ServoMode::Stop`]).
    Stopped = 4,
}

impl ProgramState {
    pub fn from_code(code: i32) -> Option<ProgramState> {
        Some(match code {
            0 => ProgramState::NotRunning,
            1 => ProgramState::Idle,
            2 => ProgramState::Servoing,
            3 => ProgramState::WatchdogStopped,
            4 => ProgramState::Stopped,
            _ => return None,
        })
    }
}

/// One command to the program, written every servo tick. `Copy` and fixed-size: no allocation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ServoCommand {
    /// Must change every tick, or the program's watchdog stops the arm.
    pub seq: i32,
    pub mode: ServoMode,
    /// TCP pose `[x, y, z, rx, ry, rz]` (m, rad) for servoL; joints (rad) for servoJ.
    pub target: [f64; 6],
    pub gripper_target_m: f64,
    pub lookahead_time_s: f64,
    pub gain: f64,
    pub watchdog_s: f64,
    pub stop_decel_rad_s2: f64,
}

impl Default for ServoCommand {
    /// UR's common servo values (REFERENCE.md): lookahead 0.1 s, gain 300.
    fn default() -> Self {
        ServoCommand {
            seq: 0,
            mode: ServoMode::Idle,
            target: [0.0; 6],
            gripper_target_m: 0.0,
            lookahead_time_s: 0.1,
            gain: 300.0,
            watchdog_s: 0.05,
            stop_decel_rad_s2: 4.0,
        }
    }
}

impl ServoCommand {
    /// The register values in the order of [`COMMAND_FIELDS`].
    pub fn values(&self) -> [Value; 13] {
        let t = self.target;
        [
            Value::Int32(self.seq),
            Value::Int32(self.mode as i32),
            Value::Double(t[0]),
            Value::Double(t[1]),
            Value::Double(t[2]),
            Value::Double(t[3]),
            Value::Double(t[4]),
            Value::Double(t[5]),
            Value::Double(self.gripper_target_m),
            Value::Double(self.lookahead_time_s),
            Value::Double(self.gain),
            Value::Double(self.watchdog_s),
            Value::Double(self.stop_decel_rad_s2),
        ]
    }
}

/// What the program reports back.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ProgramFeedback {
    /// `None` when the register holds a code the program never writes.
    pub state: Option<ProgramState>,
    pub last_seq: i32,
    pub gripper_width_m: f64,
}

/// Why the program could not be uploaded.
#[derive(Debug, thiserror::Error)]
pub enum UploadError {
    #[error(
        "cannot connect to the robot's script port {addr} within {timeout:?}: {source}; check robot.host and that the controller is in remote control"
    )]
    Connect {
        addr: SocketAddr,
        timeout: Duration,
        source: io::Error,
    },
    #[error("sending the servo program to {addr} failed: {source}")]
    Send { addr: SocketAddr, source: io::Error },
}

/// Sends [`SCRIPT`] to the secondary (30002) or real-time (30003) interface, which runs it at once.
pub fn upload(addr: SocketAddr, timeout: Duration) -> Result<(), UploadError> {
    let mut stream =
        TcpStream::connect_timeout(&addr, timeout).map_err(|source| UploadError::Connect {
            addr,
            timeout,
            source,
        })?;
    let send = |source| UploadError::Send { addr, source };
    stream.set_write_timeout(Some(timeout)).map_err(send)?;
    stream.write_all(SCRIPT.as_bytes()).map_err(send)?;
    stream.flush().map_err(send)?;
    // Half-close, so the controller sees the whole program, and drain what it streams for a
    // moment: closing with unread bytes resets the connection, maybe before the controller took
    // the program. The secondary interface streams state (10 Hz) and never closes by itself, so
    // the drain is bounded in time, not by EOF.
    stream.shutdown(std::net::Shutdown::Write).map_err(send)?;
    stream
        .set_read_timeout(Some(Duration::from_millis(20)))
        .map_err(send)?;
    let until = Instant::now() + UPLOAD_DRAIN.min(timeout);
    let mut sink = [0u8; 4096];
    while Instant::now() < until {
        match stream.read(&mut sink) {
            Ok(0) => break,
            Ok(_) => {}
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                ) => {}
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(_) => break,
        }
    }
    Ok(())
}

/// How long [`upload`] keeps reading the script port after sending the program.
const UPLOAD_DRAIN: Duration = Duration::from_millis(200);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rtde::{input_type, output_type};

    #[test]
    fn field_names_follow_the_register_constants() {
        assert_eq!(
            COMMAND_FIELDS[0],
            format!("input_int_register_{REG_IN_SEQ}")
        );
        assert_eq!(
            COMMAND_FIELDS[1],
            format!("input_int_register_{REG_IN_MODE}")
        );
        for i in 0..6 {
            assert_eq!(
                COMMAND_FIELDS[2 + i],
                format!("input_double_register_{}", REG_IN_TARGET + i as u32)
            );
        }
        let doubles = [
            REG_IN_GRIPPER_M,
            REG_IN_LOOKAHEAD_S,
            REG_IN_GAIN,
            REG_IN_WATCHDOG_S,
            REG_IN_STOP_DECEL_RAD_S2,
        ];
        for (i, r) in doubles.into_iter().enumerate() {
            assert_eq!(COMMAND_FIELDS[8 + i], format!("input_double_register_{r}"));
        }
        assert_eq!(
            FEEDBACK_FIELDS[0],
            format!("output_int_register_{REG_OUT_STATE}")
        );
        assert_eq!(
            FEEDBACK_FIELDS[1],
            format!("output_int_register_{REG_OUT_SEQ}")
        );
        assert_eq!(
            FEEDBACK_FIELDS[2],
            format!("output_double_register_{REG_OUT_GRIPPER_M}")
        );
    }

    #[test]
    fn values_have_the_types_of_the_rtde_table() {
        let values = ServoCommand::default().values();
        for (name, v) in COMMAND_FIELDS.iter().zip(values) {
            assert_eq!(input_type(name), Some(v.field_type()), "{name}");
        }
        for name in FEEDBACK_FIELDS {
            assert!(output_type(name).is_some(), "{name}");
        }
    }

    #[test]
    fn the_script_uses_the_documented_registers() {
        for needle in [
            "read_input_integer_register(24)",
            "read_input_integer_register(25)",
            "read_input_float_register(29)",
            "read_input_float_register(30)",
            "read_input_float_register(31), read_input_float_register(32)",
            "read_input_float_register(33)",
            "stopj(read_input_float_register(34))",
            "write_output_integer_register(24",
            "write_output_integer_register(25",
            "write_output_float_register(24",
        ] {
            assert!(SCRIPT.contains(needle), "servo program lacks {needle}");
        }
    }
}
