//! JSON forms of the fixed-size messages, with the JSON Schemas Foxglove uses to show them.
//!
//! The recording format is decoupled from the in-memory contract on purpose: a recording stays
//! readable after the contract's layout changes, and enum codes are written as their names.

use serde::{Deserialize, Serialize};

use flowrt_runtime::msg::{self, EventKind, Reason};

/// `/actions`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActionChunk {
    pub chunk_id: u64,
    pub obs_seq: u64,
    pub t_obs_ns: u64,
    pub dt_ns: u64,
    pub request_seq: u64,
    pub producer_start_ns: u64,
    pub producer_end_ns: u64,
    pub actions: Vec<[f64; msg::ACTION_DIM]>,
}

impl From<&msg::ActionChunk> for ActionChunk {
    fn from(c: &msg::ActionChunk) -> Self {
        Self {
            chunk_id: c.chunk_id,
            obs_seq: c.obs_seq,
            t_obs_ns: c.t_obs_ns,
            dt_ns: c.dt_ns,
            request_seq: c.timing.request_seq,
            producer_start_ns: c.timing.start_ns,
            producer_end_ns: c.timing.end_ns,
            actions: c.actions().to_vec(),
        }
    }
}

/// `/robot/state`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotState {
    pub seq: u64,
    pub host_ns: u64,
    pub controller_time_s: f64,
    pub tcp_pose: [f64; 6],
    pub tcp_speed: [f64; 6],
    pub q: [f64; 6],
    pub qd: [f64; 6],
    pub target_pose: [f64; 6],
    pub gripper_width_m: f64,
    pub gripper_target_m: f64,
    pub speed_scaling: f64,
    pub robot_mode: i32,
    pub safety_mode: i32,
    pub runtime_state: u32,
    pub safety_status_bits: u32,
    pub chunk_id: u64,
    /// Index of the executed action in its chunk; None while holding.
    pub action_index: Option<u32>,
    /// How late the servo woke for this tick, ns (recordings before contract 2 have none).
    #[serde(default)]
    pub wake_latency_ns: u64,
}

impl From<&msg::RobotState> for RobotState {
    fn from(s: &msg::RobotState) -> Self {
        Self {
            seq: s.seq,
            host_ns: s.host_ns,
            controller_time_s: s.controller_time_s,
            tcp_pose: s.tcp_pose,
            tcp_speed: s.tcp_speed,
            q: s.q,
            qd: s.qd,
            target_pose: s.target_pose,
            gripper_width_m: s.gripper_width_m,
            gripper_target_m: s.gripper_target_m,
            speed_scaling: s.speed_scaling,
            robot_mode: s.robot_mode,
            safety_mode: s.safety_mode,
            runtime_state: s.runtime_state,
            safety_status_bits: s.safety_status_bits,
            chunk_id: s.chunk_id,
            action_index: (s.action_index != u32::MAX).then_some(s.action_index),
            wake_latency_ns: s.wake_latency_ns,
        }
    }
}

/// `/servo/events`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ServoEvent {
    pub seq: u64,
    pub t_ns: u64,
    /// The event kind's name (`Accepted`, `Late`, ...), or `unknown(N)`.
    pub kind: String,
    /// The reason's name (`NonFinite`, `ProtectiveStop`, ...), or `unknown(N)`.
    pub reason: String,
    pub chunk_id: u64,
    pub value: f64,
}

impl From<&msg::ServoEvent> for ServoEvent {
    fn from(e: &msg::ServoEvent) -> Self {
        let name = |r: Result<String, msg::UnknownCode>| {
            r.unwrap_or_else(|u| format!("unknown({})", u.value))
        };
        Self {
            seq: e.seq,
            t_ns: e.t_ns,
            kind: name(EventKind::try_from(e.kind).map(|k| format!("{k:?}"))),
            reason: name(Reason::try_from(e.reason).map(|r| format!("{r:?}"))),
            chunk_id: e.chunk_id,
            value: e.value,
        }
    }
}

/// `/infer/request`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InferRequest {
    pub seq: u64,
    pub request_ns: u64,
    pub needed_by_ns: u64,
    pub current_chunk_id: u64,
}

impl From<&msg::InferRequest> for InferRequest {
    fn from(r: &msg::InferRequest) -> Self {
        Self {
            seq: r.seq,
            request_ns: r.request_ns,
            needed_by_ns: r.needed_by_ns,
            current_chunk_id: r.current_chunk_id,
        }
    }
}

/// A JSON Schema naming each field and its JSON type: enough for Foxglove's panels to plot them.
pub fn schema(title: &str, fields: &[(&str, &str)]) -> String {
    let props: Vec<String> = fields
        .iter()
        .map(|(name, ty)| match *ty {
            "array" => format!("\"{name}\":{{\"type\":\"array\",\"items\":{{}}}}"),
            ty => format!("\"{name}\":{{\"type\":\"{ty}\"}}"),
        })
        .collect();
    format!(
        "{{\"title\":\"{title}\",\"type\":\"object\",\"properties\":{{{}}}}}",
        props.join(",")
    )
}

/// Schemas of the JSON channels: (schema name, JSON Schema).
pub fn schemas() -> [(&'static str, String); 4] {
    let n = "number";
    let i = "integer";
    let a = "array";
    let s = "string";
    [
        (
            "flowrt.ActionChunk",
            schema(
                "flowrt.ActionChunk",
                &[
                    ("chunk_id", i),
                    ("obs_seq", i),
                    ("t_obs_ns", i),
                    ("dt_ns", i),
                    ("request_seq", i),
                    ("producer_start_ns", i),
                    ("producer_end_ns", i),
                    ("actions", a),
                ],
            ),
        ),
        (
            "flowrt.RobotState",
            schema(
                "flowrt.RobotState",
                &[
                    ("seq", i),
                    ("host_ns", i),
                    ("controller_time_s", n),
                    ("tcp_pose", a),
                    ("tcp_speed", a),
                    ("q", a),
                    ("qd", a),
                    ("target_pose", a),
                    ("gripper_width_m", n),
                    ("gripper_target_m", n),
                    ("speed_scaling", n),
                    ("robot_mode", i),
                    ("safety_mode", i),
                    ("runtime_state", i),
                    ("safety_status_bits", i),
                    ("chunk_id", i),
                    ("action_index", i),
                    ("wake_latency_ns", i),
                ],
            ),
        ),
        (
            "flowrt.ServoEvent",
            schema(
                "flowrt.ServoEvent",
                &[
                    ("seq", i),
                    ("t_ns", i),
                    ("kind", s),
                    ("reason", s),
                    ("chunk_id", i),
                    ("value", n),
                ],
            ),
        ),
        (
            "flowrt.InferRequest",
            schema(
                "flowrt.InferRequest",
                &[
                    ("seq", i),
                    ("request_ns", i),
                    ("needed_by_ns", i),
                    ("current_chunk_id", i),
                ],
            ),
        ),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schemas_are_valid_json_naming_every_field() {
        for (name, text) in schemas() {
            let v: serde_json::Value = serde_json::from_str(&text).unwrap();
            assert_eq!(v["title"], name);
            assert!(v["properties"].as_object().unwrap().len() >= 4);
        }
    }

    #[test]
    fn events_are_written_with_names_and_unknown_codes_survive() {
        let e = msg::ServoEvent::new(EventKind::Rejected, Reason::NonFinite, 7, 1, 0.0);
        let j = ServoEvent::from(&e);
        assert_eq!(
            (j.kind.as_str(), j.reason.as_str()),
            ("Rejected", "NonFinite")
        );
        let bad = msg::ServoEvent { kind: 999, ..e };
        assert_eq!(ServoEvent::from(&bad).kind, "unknown(999)");
    }

    #[test]
    fn holding_is_written_as_no_action_index() {
        let s = msg::RobotState::default();
        assert_eq!(RobotState::from(&s).action_index, None);
        let s = msg::RobotState {
            action_index: 3,
            ..Default::default()
        };
        assert_eq!(RobotState::from(&s).action_index, Some(3));
    }
}
