//! Every topic's name and service settings, in one place.
//!
//! A topic is one iceoryx2 publish-subscribe service plus, where subscribers sleep on it, an event
//! service of the same name that wakes them. Names are relative: the bus prefixes them with the
//! deployment's namespace (`bus.namespace`), so that two deployments, or two tests, on one host
//! never see each other. Every process opens a topic with the same settings (they come from this
//! table), so opening never fails on mismatched quality of service.

/// Name and service settings of one topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Topic {
    /// Relative name, e.g. `frames/agent`.
    pub name: &'static str,
    /// Publishers at most (the real one, plus test producers or a Python node).
    pub max_publishers: usize,
    /// Subscribers at most.
    pub max_subscribers: usize,
    /// Samples a subscriber's queue holds before the oldest are overwritten (and counted lost).
    pub buffer: usize,
    /// Newest samples a late-joining subscriber receives on connection.
    pub history: usize,
    /// Samples a subscriber may hold at once (the predictor keeps its h_o frames borrowed).
    pub max_borrowed: usize,
    /// Whether publishing wakes subscribers through the topic's event (false for 500 Hz state,
    /// which readers poll: a syscall per servo tick buys nothing).
    pub notify: bool,
}

const fn topic(
    name: &'static str,
    publishers: usize,
    buffer: usize,
    history: usize,
    borrowed: usize,
    notify: bool,
) -> Topic {
    Topic {
        name,
        max_publishers: publishers,
        max_subscribers: 8,
        buffer,
        history,
        max_borrowed: borrowed,
        notify,
    }
}

/// Agent-view frames (`[u8]` + [`super::FrameHeader`]).
pub const FRAMES_AGENT: Topic = topic("frames/agent", 2, 4, 1, 8, true);
/// Hand-view frames (`[u8]` + [`super::FrameHeader`]).
pub const FRAMES_HAND: Topic = topic("frames/hand", 2, 4, 1, 8, true);
/// Ground-truth object labels of the synthetic world (`[u8]` + [`super::FrameHeader`], `Label8`).
pub const WORLD_MASKS: Topic = topic("world/masks", 2, 4, 1, 4, true);
/// Predicted object flow (`[u8]` + [`super::FlowHeader`]).
pub const FLOW: Topic = topic("flow", 2, 4, 1, 4, true);
/// Action chunks ([`super::ActionChunk`]).
pub const ACTIONS: Topic = topic("actions", 4, 64, 0, 2, true);
/// Robot state every servo tick ([`super::RobotState`]).
pub const ROBOT_STATE: Topic = topic("robot/state", 2, 64, 1, 2, false);
/// The servo's requests for the next chunk ([`super::InferRequest`]).
pub const INFER_REQUEST: Topic = topic("infer/request", 2, 4, 1, 2, true);
/// Servo events ([`super::ServoEvent`]).
pub const SERVO_EVENTS: Topic = topic("servo/events", 2, 256, 0, 2, true);
/// Ground truth of the synthetic world, once per camera tick ([`super::WorldState`]).
pub const SIM_WORLD: Topic = topic("sim/world", 2, 16, 1, 2, true);

/// Where episodes start and end when a person decides ([`super::RecorderCommand`]).
pub const RECORDER_CONTROL: Topic = topic("recorder/control", 2, 16, 0, 2, true);

/// All topics, for tools that subscribe to everything (the recorder).
pub const ALL: &[Topic] = &[
    FRAMES_AGENT,
    FRAMES_HAND,
    WORLD_MASKS,
    FLOW,
    ACTIONS,
    ROBOT_STATE,
    INFER_REQUEST,
    SERVO_EVENTS,
    SIM_WORLD,
    RECORDER_CONTROL,
];
