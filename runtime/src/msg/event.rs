//! What the servo tells everyone else: accepted and rejected chunks, cadence and faults.

use iceoryx2::prelude::ZeroCopySend;

use super::{CONTRACT_VERSION, wire_enum};

/// What happened.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum EventKind {
    /// The servo is connected, holds the pose and takes chunks.
    Ready = 0,
    /// A chunk passed validation and will be executed.
    Accepted = 1,
    /// A chunk was rejected whole; `reason` says why. Motion continues on the previous chunk.
    Rejected = 2,
    /// An inference request was sent.
    Requested = 3,
    /// The current chunk's h_e actions ran out before a successor arrived; executing its remaining ones.
    Late = 4,
    /// No action left: decelerating to a stop.
    Starved = 5,
    /// Motion resumed on a fresh chunk after `Starved` or a fault.
    Resumed = 6,
    /// The servo stopped commanding motion; `reason` says why.
    Fault = 7,
    /// The fault is gone; motion resumes only with a fresh chunk.
    FaultCleared = 8,
    /// The servo thread missed one or more periods (`value` = how many).
    Overrun = 9,
    /// The servo is shutting down (the arm was stopped first).
    Stopped = 10,
}
wire_enum!(
    EventKind,
    "ServoEvent.kind",
    [
        Ready,
        Accepted,
        Rejected,
        Requested,
        Late,
        Starved,
        Resumed,
        Fault,
        FaultCleared,
        Overrun,
        Stopped
    ]
);

/// Why a chunk was rejected or a fault raised.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Reason {
    /// Nothing to explain.
    None = 0,
    /// A value is NaN or infinite.
    NonFinite = 1,
    /// One step's translation or rotation is beyond the configured limit.
    StepTooLarge = 2,
    /// A waypoint lies outside the workspace box.
    OutsideWorkspace = 3,
    /// A gripper target is outside the gripper's range.
    GripperOutOfRange = 4,
    /// `t_obs` is older than `cadence.max_obs_age`.
    TooOld = 5,
    /// Not newer than the accepted chunks: it answers an older request or one this servo never
    /// made, or was observed earlier (`schedule::ChunkOrder`).
    OutOfOrder = 6,
    /// `len` is 0, above `cadence.h_a` (or the contract maximum) or below h_e.
    BadLength = 7,
    /// The sender speaks another contract version.
    ContractMismatch = 8,
    /// `t_obs` lies in the future, or no robot state covers it.
    NoStateAtObs = 9,
    /// `dt` differs from `cadence.action_dt`.
    WrongPeriod = 10,
    /// The controller reports a protective stop.
    ProtectiveStop = 11,
    /// The controller reports an emergency stop.
    EmergencyStop = 12,
    /// The RTDE link is silent or closed.
    LinkLost = 13,
    /// The arm is farther from the commanded pose than the following-error limit.
    FollowingError = 14,
    /// The robot is not in RUNNING mode or its program is not playing.
    RobotNotRunning = 15,
    /// SIGTERM or SIGINT.
    Shutdown = 16,
    /// A waypoint tilts the tool's z axis farther from `servo.tool_axis` than `servo.max_tilt_rad`.
    OutsideOrientation = 17,
    /// A waypoint's inverse kinematics leaves `servo.joint_min_rad..=joint_max_rad`.
    OutsideJointLimits = 18,
    /// A waypoint puts the elbow or the wrist within `servo.singularity_margin_rad` of singular.
    NearSingularity = 19,
    /// The arm cannot reach a waypoint.
    Unreachable = 20,
}
wire_enum!(
    Reason,
    "ServoEvent.reason",
    [
        None,
        NonFinite,
        StepTooLarge,
        OutsideWorkspace,
        GripperOutOfRange,
        TooOld,
        OutOfOrder,
        BadLength,
        ContractMismatch,
        NoStateAtObs,
        WrongPeriod,
        ProtectiveStop,
        EmergencyStop,
        LinkLost,
        FollowingError,
        RobotNotRunning,
        Shutdown,
        OutsideOrientation,
        OutsideJointLimits,
        NearSingularity,
        Unreachable,
    ]
);

/// One servo event, published on `servo/events` as it happens.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("flowrt::ServoEvent")]
#[repr(C)]
pub struct ServoEvent {
    /// [`CONTRACT_VERSION`] of the writer.
    pub contract: u32,
    /// [`EventKind`] code.
    pub kind: u32,
    /// [`Reason`] code.
    pub reason: u32,
    #[doc(hidden)]
    pub _pad: u32,
    /// Event counter, +1 per event.
    pub seq: u64,
    /// When it happened, CLOCK_MONOTONIC ns.
    pub t_ns: u64,
    /// The chunk it concerns (0 when none).
    pub chunk_id: u64,
    /// A number that goes with the event: the offending value of a rejection, the lag in seconds
    /// of a late waypoint, the number of missed periods of an overrun.
    pub value: f64,
}
const _: () = assert!(size_of::<ServoEvent>() == 48 && align_of::<ServoEvent>() == 8);

impl ServoEvent {
    /// An event of `kind` for `reason`.
    pub fn new(kind: EventKind, reason: Reason, chunk_id: u64, t_ns: u64, value: f64) -> Self {
        Self {
            contract: CONTRACT_VERSION,
            kind: kind.code(),
            reason: reason.code(),
            _pad: 0,
            seq: 0,
            t_ns,
            chunk_id,
            value,
        }
    }
}
