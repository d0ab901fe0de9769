"""Every topic's name and service settings, mirrored from `runtime/src/msg/topic.rs`.

iceoryx2 refuses to open a service with settings that differ from the creator's, so a Python
node must open each topic with exactly these (`flowrt.layout` checks them against Rust).
"""

from dataclasses import dataclass


@dataclass(frozen=True)
class Topic:
    """Name (relative to the namespace) and service settings of one topic."""

    name: str
    max_publishers: int
    buffer: int
    history: int
    max_borrowed: int
    notify: bool
    max_subscribers: int = 8


FRAMES_AGENT = Topic("frames/agent", 2, 4, 1, 8, True)
FRAMES_HAND = Topic("frames/hand", 2, 4, 1, 8, True)
WORLD_MASKS = Topic("world/masks", 2, 4, 1, 4, True)
FLOW = Topic("flow", 2, 4, 1, 4, True)
ACTIONS = Topic("actions", 4, 64, 0, 2, True)
ROBOT_STATE = Topic("robot/state", 2, 64, 1, 2, False)
INFER_REQUEST = Topic("infer/request", 2, 4, 1, 2, True)
SERVO_EVENTS = Topic("servo/events", 2, 256, 0, 2, True)
SIM_WORLD = Topic("sim/world", 2, 16, 1, 2, True)
RECORDER_CONTROL = Topic("recorder/control", 2, 16, 0, 2, True)

#: All topics.
ALL = [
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
]
