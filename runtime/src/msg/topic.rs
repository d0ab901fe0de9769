//! Every topic's name, in one place.
//!
//! A topic is one iceoryx2 publish-subscribe service plus an event service of the same name that
//! wakes subscribers. Names are relative: the bus prefixes them with the deployment's namespace
//! (`bus.namespace`), so that two deployments, or two tests, on one host never see each other.

/// Agent-view frames (`[u8]` + [`super::FrameHeader`]).
pub const FRAMES_AGENT: &str = "frames/agent";
/// Hand-view frames (`[u8]` + [`super::FrameHeader`]).
pub const FRAMES_HAND: &str = "frames/hand";
/// Ground-truth object labels of the synthetic world (`[u8]` + [`super::FrameHeader`], `Label8`).
pub const WORLD_MASKS: &str = "world/masks";
/// Predicted object flow (`[u8]` + [`super::FlowHeader`]).
pub const FLOW: &str = "flow";
/// Action chunks ([`super::ActionChunk`]).
pub const ACTIONS: &str = "actions";
/// Robot state every servo tick ([`super::RobotState`]).
pub const ROBOT_STATE: &str = "robot/state";
/// The servo's requests for the next chunk ([`super::InferRequest`]).
pub const INFER_REQUEST: &str = "infer/request";
/// Servo events ([`super::ServoEvent`]).
pub const SERVO_EVENTS: &str = "servo/events";

/// All topics, for tools that subscribe to everything (the recorder).
pub const ALL: &[&str] = &[
    FRAMES_AGENT,
    FRAMES_HAND,
    WORLD_MASKS,
    FLOW,
    ACTIONS,
    ROBOT_STATE,
    INFER_REQUEST,
    SERVO_EVENTS,
];
