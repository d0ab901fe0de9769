"""flowrt from Python: the message contract in ctypes and zero-copy helpers on iceoryx2.

`flowrt.contract` holds the types, `flowrt.topic` the topics, `flowrt.bus` the ports,
`flowrt.views` numpy views of frames and flow, `flowrt.node` what a policy node needs.
"""

from .bus import Bus, now_ns
from .contract import CONTRACT_VERSION, ActionChunk, EventKind, InferRequest, Reason, RobotState, ServoEvent
from .node import FlowPublisher, Observation, PolicyNode

__all__ = [
    "Bus",
    "now_ns",
    "CONTRACT_VERSION",
    "ActionChunk",
    "EventKind",
    "InferRequest",
    "Reason",
    "RobotState",
    "ServoEvent",
    "FlowPublisher",
    "Observation",
    "PolicyNode",
]
