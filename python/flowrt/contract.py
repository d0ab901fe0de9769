"""The message contract in ctypes: twins of `runtime/src/msg`, checked against it by `flowrt.layout`.

Each type has the Rust type's `type_name` (iceoryx2 matches services by it, and by size and
alignment), the same fields in the same order, and explicit `_pad` fields where Rust has them, so
ctypes adds no padding of its own. Enums travel as `u32` codes, as in Rust.
"""

import ctypes
import enum

#: Version of the contract these types speak; every message carries it.
CONTRACT_VERSION = 2

#: Largest chunk the contract carries.
MAX_ACTIONS = 32
#: Values per action: dx, dy, dz (m), three rotation deltas (rad), gripper width (m).
ACTION_DIM = 7

u32, i32, u64, f64 = ctypes.c_uint32, ctypes.c_int32, ctypes.c_uint64, ctypes.c_double
Vec6 = f64 * 6


class _Message(ctypes.Structure):
    """Base of the contract's types: `type_name()` is what iceoryx2 registers the service with."""

    _type_name = ""

    @classmethod
    def type_name(cls) -> str:
        return cls._type_name


class Stamp(_Message):
    """User header of every fixed-size message: publisher sequence (from 1) and publish time."""

    _type_name = "flowrt::Stamp"
    _fields_ = [("seq", u64), ("publish_ns", u64)]


class FrameHeader(_Message):
    """User header of a frame; the payload is `stride_bytes * height` bytes."""

    _type_name = "flowrt::FrameHeader"
    _fields_ = [
        ("contract", u32),
        ("camera", u32),
        ("format", u32),
        ("width", u32),
        ("height", u32),
        ("stride_bytes", u32),
        ("seq", u64),
        ("capture_ns", u64),
        ("publish_ns", u64),
    ]


class FlowHeader(_Message):
    """User header of predicted flow; the payload is `h_f * height * width` bytes."""

    _type_name = "flowrt::FlowHeader"
    _fields_ = [
        ("contract", u32),
        ("encoding", u32),
        ("h_f", u32),
        ("height", u32),
        ("width", u32),
        ("_pad", u32),
        ("seq", u64),
        ("obs_seq", u64),
        ("t_obs_ns", u64),
        ("request_seq", u64),
        ("infer_start_ns", u64),
        ("infer_end_ns", u64),
    ]


class ProducerTiming(_Message):
    """What the producer of a chunk or flow reports about itself (CLOCK_MONOTONIC ns)."""

    _type_name = "flowrt::ProducerTiming"
    _fields_ = [("request_seq", u64), ("start_ns", u64), ("end_ns", u64)]


class ActionChunk(_Message):
    """`len` relative TCP actions; action k is due at `t_obs_ns + (k + 1) * dt_ns`."""

    _type_name = "flowrt::ActionChunk"
    _fields_ = [
        ("contract", u32),
        ("len", u32),
        ("chunk_id", u64),
        ("obs_seq", u64),
        ("t_obs_ns", u64),
        ("dt_ns", u64),
        ("timing", ProducerTiming),
        ("actions", (f64 * ACTION_DIM) * MAX_ACTIONS),
    ]


class InferRequest(_Message):
    """The servo's request for the next chunk."""

    _type_name = "flowrt::InferRequest"
    _fields_ = [
        ("contract", u32),
        ("_pad", u32),
        ("seq", u64),
        ("request_ns", u64),
        ("needed_by_ns", u64),
        ("current_chunk_id", u64),
    ]


class RobotState(_Message):
    """The servo's view of the robot, every tick (poses: x, y, z in m, rotation vector in rad)."""

    _type_name = "flowrt::RobotState"
    _fields_ = [
        ("contract", u32),
        ("robot_mode", i32),
        ("safety_mode", i32),
        ("runtime_state", u32),
        ("safety_status_bits", u32),
        ("action_index", u32),
        ("seq", u64),
        ("host_ns", u64),
        ("controller_time_s", f64),
        ("tcp_pose", Vec6),
        ("tcp_speed", Vec6),
        ("q", Vec6),
        ("qd", Vec6),
        ("target_pose", Vec6),
        ("gripper_width_m", f64),
        ("gripper_target_m", f64),
        ("speed_scaling", f64),
        ("chunk_id", u64),
        ("wake_latency_ns", u64),
    ]


class ServoEvent(_Message):
    """One servo event: `kind` and `reason` are `EventKind` and `Reason` codes."""

    _type_name = "flowrt::ServoEvent"
    _fields_ = [
        ("contract", u32),
        ("kind", u32),
        ("reason", u32),
        ("_pad", u32),
        ("seq", u64),
        ("t_ns", u64),
        ("chunk_id", u64),
        ("value", f64),
    ]


#: Most objects one task of the synthetic world has.
MAX_WORLD_OBJECTS = 4


class WorldObject(_Message):
    """One object of the synthetic world: label-image value, on-table flag, base-frame pose."""

    _type_name = "flowrt::WorldObject"
    _fields_ = [
        ("label", u32),
        ("on_table", u32),
        ("x_m", f64),
        ("y_m", f64),
        ("yaw_rad", f64),
        ("base_z_m", f64),
    ]


class WorldState(_Message):
    """Ground truth of the synthetic world on `sim/world`, once per camera tick."""

    _type_name = "flowrt::WorldState"
    _fields_ = [
        ("contract", u32),
        ("task", u32),
        ("len", u32),
        ("success", u32),
        ("distance_to_goal_m", f64),
        ("capture_ns", u64),
        ("robot_seq", u64),
        ("robot_host_ns", u64),
        ("objects", WorldObject * MAX_WORLD_OBJECTS),
    ]


class RecorderCommand(_Message):
    """Where an episode starts or ends, on `recorder/control`: `action` is a `RecorderAction`."""

    _type_name = "flowrt::RecorderCommand"
    _fields_ = [
        ("contract", u32),
        ("action", u32),
        ("seq", u64),
        ("episode", u64),
        ("sent_ns", u64),
    ]


#: Every type of the contract, for the layout check.
TYPES = [
    Stamp,
    FrameHeader,
    FlowHeader,
    ProducerTiming,
    ActionChunk,
    InferRequest,
    RobotState,
    ServoEvent,
    RecorderCommand,
    WorldObject,
    WorldState,
]

#: `action_index` of a servo that holds the pose.
HOLDING = 0xFFFF_FFFF


class CameraId(enum.IntEnum):
    Agent = 0
    Hand = 1


class PixelFormat(enum.IntEnum):
    Rgb8 = 0
    Label8 = 1


class FlowEncoding(enum.IntEnum):
    Binary = 0
    Probability8 = 1


class EventKind(enum.IntEnum):
    Ready = 0
    Accepted = 1
    Rejected = 2
    Requested = 3
    Late = 4
    Starved = 5
    Resumed = 6
    Fault = 7
    FaultCleared = 8
    Overrun = 9
    Stopped = 10


class Reason(enum.IntEnum):
    None_ = 0
    NonFinite = 1
    StepTooLarge = 2
    OutsideWorkspace = 3
    GripperOutOfRange = 4
    TooOld = 5
    OutOfOrder = 6
    BadLength = 7
    ContractMismatch = 8
    NoStateAtObs = 9
    WrongPeriod = 10
    ProtectiveStop = 11
    EmergencyStop = 12
    LinkLost = 13
    FollowingError = 14
    RobotNotRunning = 15
    Shutdown = 16
    OutsideOrientation = 17
    OutsideJointLimits = 18
    NearSingularity = 19
    Unreachable = 20


class RecorderAction(enum.IntEnum):
    Start = 1
    Stop = 2


#: Every wire enum, by its Rust name.
ENUMS = {
    e.__name__: e
    for e in [CameraId, PixelFormat, FlowEncoding, EventKind, Reason, RecorderAction]
}
