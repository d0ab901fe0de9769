//! The secondary client interface's stream (port 30002; 30001 and 30003 alike here): on connect
//! the controller sends its version message, then a robot state package 10 times a second until
//! the client goes, and reports a refused program as a text message. Packages are framed as UR's
//! primary/secondary protocol frames them: a big-endian `u32` length (header included) and a
//! type byte.

use super::controller::Snapshot;
use flowrt_runtime::rtde::ControllerVersion;
use flowrt_runtime::rtde::modes::{
    ROBOT_BIT_POWER_ON, ROBOT_BIT_PROGRAM_RUNNING, SAFETY_BIT_EMERGENCY_STOPPED,
    SAFETY_BIT_PROTECTIVE_STOPPED,
};

/// Package types.
const ROBOT_STATE: u8 = 16;
const ROBOT_MESSAGE: u8 = 20;
/// Robot message types.
const MESSAGE_TEXT: u8 = 0;
const MESSAGE_VERSION: u8 = 3;
/// Sub-package of a robot state package.
const ROBOT_MODE_DATA: u8 = 0;
/// `source` of a robot message: the controller.
const SOURCE_CONTROLLER: i8 = -1;

fn package(kind: u8, body: &[u8]) -> Vec<u8> {
    let mut p = Vec::with_capacity(5 + body.len());
    p.extend_from_slice(&(5 + body.len() as u32).to_be_bytes());
    p.push(kind);
    p.extend_from_slice(body);
    p
}

fn message_head(timestamp_us: u64, kind: u8) -> Vec<u8> {
    let mut b = timestamp_us.to_be_bytes().to_vec();
    b.push(SOURCE_CONTROLLER as u8);
    b.push(kind);
    b
}

/// The version message a connection starts with.
pub fn version_message(version: ControllerVersion, timestamp_us: u64) -> Vec<u8> {
    let mut b = message_head(timestamp_us, MESSAGE_VERSION);
    let project = b"URControl";
    b.push(project.len() as u8);
    b.extend_from_slice(project);
    b.push(version.major as u8);
    b.push(version.minor as u8);
    b.extend_from_slice(&(version.bugfix as i32).to_be_bytes());
    b.extend_from_slice(&(version.build as i32).to_be_bytes());
    b.extend_from_slice(b"flowrt-ursim");
    package(ROBOT_MESSAGE, &b)
}

/// A text message (what the controller says about a refused program).
pub fn text_message(text: &str, timestamp_us: u64) -> Vec<u8> {
    let mut b = message_head(timestamp_us, MESSAGE_TEXT);
    b.extend_from_slice(text.as_bytes());
    package(ROBOT_MESSAGE, &b)
}

/// A robot state package holding the robot mode data of `s`.
pub fn robot_state(s: &Snapshot) -> Vec<u8> {
    let mut d = Vec::with_capacity(48);
    d.extend_from_slice(&((s.time_s * 1e6) as u64).to_be_bytes());
    let program = s.robot_status_bits & ROBOT_BIT_PROGRAM_RUNNING != 0;
    for flag in [
        true,                                          // real robot connected
        true,                                          // real robot enabled
        s.robot_status_bits & ROBOT_BIT_POWER_ON != 0, // power on
        s.safety_status_bits & SAFETY_BIT_EMERGENCY_STOPPED != 0,
        s.safety_status_bits & SAFETY_BIT_PROTECTIVE_STOPPED != 0,
        program, // program running
        false,   // program paused
    ] {
        d.push(u8::from(flag));
    }
    d.push(s.robot_mode.code() as u8);
    d.push(0); // control mode: position
    for v in [1.0f64, 1.0, 1.0] {
        // target speed fraction, speed scaling, target speed fraction limit
        d.extend_from_slice(&v.to_be_bytes());
    }
    d.push(0); // reserved
    let mut body = (5 + d.len() as u32).to_be_bytes().to_vec();
    body.push(ROBOT_MODE_DATA);
    body.extend_from_slice(&d);
    package(ROBOT_STATE, &body)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Splits a byte stream into (type, body) packages by their length fields.
    fn split(mut bytes: &[u8]) -> Vec<(u8, Vec<u8>)> {
        let mut out = Vec::new();
        while bytes.len() >= 5 {
            let len = u32::from_be_bytes(bytes[..4].try_into().unwrap()) as usize;
            out.push((bytes[4], bytes[5..len].to_vec()));
            bytes = &bytes[len..];
        }
        assert!(bytes.is_empty(), "a package cut short");
        out
    }

    #[test]
    fn packages_frame_with_their_own_length() {
        let v = ControllerVersion {
            major: 5,
            minor: 11,
            bugfix: 2,
            build: 7,
        };
        let mut stream = version_message(v, 1);
        stream.extend(text_message("program rejected", 2));
        let got = split(&stream);
        assert_eq!(got.len(), 2);
        assert_eq!((got[0].0, got[0].1[9]), (ROBOT_MESSAGE, MESSAGE_VERSION));
        assert_eq!(&got[0].1[11..20], b"URControl");
        assert_eq!((got[0].1[20], got[0].1[21]), (5, 11));
        assert_eq!((got[1].0, got[1].1[9]), (ROBOT_MESSAGE, MESSAGE_TEXT));
        assert_eq!(&got[1].1[10..], b"program rejected");
    }
}
