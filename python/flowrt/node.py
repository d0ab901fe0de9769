"""What a Python policy needs from the bus: requests, the observation window, chunks and flow.

    node = PolicyNode(namespace="flowrt", h_o=3)
    while True:
        request = node.wait_request(timeout_s=1.0)
        if request is None:
            continue
        obs = node.observe()          # newest h_o agent frames, newest hand frame, robot state
        node.publish_chunk(actions, obs, request)

The servo owns timing and safety: it validates every chunk (a NaN, a too-large step, a stale
`t_obs`, ...) and rejects it whole with a reason on `servo/events`; a chunk that comes late is
handled as late (the arm finishes the current chunk, then stops smoothly).
"""

import collections
from dataclasses import dataclass
from typing import List, Optional

import numpy as np

from . import topic
from .bus import Bus, Received, now_ns
from .contract import ACTION_DIM, CONTRACT_VERSION, MAX_ACTIONS, ActionChunk, FlowHeader, FrameHeader
from .contract import InferRequest, RobotState, ServoEvent
from .views import frame_array


@dataclass
class Observation:
    """The newest inputs; the frames view shared memory until the node's next `wait_request` or
    `observe` (copy what must live longer)."""

    agent: List[np.ndarray]
    hand: Optional[np.ndarray]
    state: Optional[RobotState]
    obs_seq: int
    t_obs_ns: int
    start_ns: int


class PolicyNode:
    """Subscribes to frames, robot state and requests; publishes chunks (and optionally flow).

    `dt_ns` must equal the servo's `cadence.action_dt` (it rejects other periods as WrongPeriod).
    """

    def __init__(self, namespace: str = "flowrt", name: str = "python_policy", h_o: int = 3, dt_ns: int = 100_000_000):
        self.bus = Bus(namespace, name)
        self.h_o = h_o
        self.dt_ns = dt_ns
        self._agent = self.bus.slice_subscriber(topic.FRAMES_AGENT, FrameHeader)
        self._hand = self.bus.slice_subscriber(topic.FRAMES_HAND, FrameHeader)
        self._state = self.bus.subscriber(topic.ROBOT_STATE, RobotState)
        self._requests = self.bus.subscriber(topic.INFER_REQUEST, InferRequest)
        self._events = self.bus.subscriber(topic.SERVO_EVENTS, ServoEvent)
        self._actions = self.bus.publisher(topic.ACTIONS, ActionChunk)
        self._window = collections.deque()
        self._hand_frame: Optional[Received] = None
        self.state: Optional[RobotState] = None
        self.chunk_id = 0

    def _pump(self):
        while (f := self._agent.receive()) is not None:
            self._window.append(f)
            while len(self._window) > self.h_o + 1:
                self._window.popleft().release()
        newest = self._hand.latest()
        if newest is not None:
            if self._hand_frame is not None:
                self._hand_frame.release()
            self._hand_frame = newest
        s = self._state.latest()
        if s is not None:
            self.state = RobotState.from_buffer_copy(s.payload)
            s.release()

    def wait_request(self, timeout_s: float) -> Optional[InferRequest]:
        """The newest request (a copy), waiting up to `timeout_s`; frames and state keep up meanwhile."""
        self._pump()
        r = self._requests.latest()
        if r is None and self._requests.wait(timeout_s):
            r = self._requests.latest()
        self._pump()
        if r is None:
            return None
        request = InferRequest.from_buffer_copy(r.payload)
        r.release()
        return request

    def observe(self) -> Observation:
        """The newest h_o agent frames (oldest first), the newest hand frame and robot state.

        Only frames captured at or before the newest robot state count: the servo anchors a chunk
        at the state it recorded at `t_obs`, and rejects one observed after its newest state
        (NoStateAtObs), which a fast node would otherwise hit.
        """
        self._pump()
        covered = [f for f in self._window if self.state is None or f.header.capture_ns <= self.state.host_ns]
        frames = covered[-self.h_o :]
        agent = [frame_array(f.header, f.payload) for f in frames]
        hand = frame_array(self._hand_frame.header, self._hand_frame.payload) if self._hand_frame else None
        newest = frames[-1].header if frames else None
        # Without a camera the chunk is anchored at the newest robot state instead.
        t_obs = newest.capture_ns if newest else (self.state.host_ns if self.state else 0)
        return Observation(agent, hand, self.state, newest.seq if newest else 0, t_obs, now_ns())

    def publish_chunk(self, actions, obs: Observation, request: Optional[InferRequest]) -> ActionChunk:
        """Publishes `actions` (`len x 7`: dx, dy, dz m, 3 rotation deltas rad, gripper m) for `obs`."""
        a = np.asarray(actions, dtype=np.float64)
        if a.ndim != 2 or a.shape[1] != ACTION_DIM or not 0 < a.shape[0] <= MAX_ACTIONS:
            raise ValueError(f"actions of shape {a.shape}; expected (1..={MAX_ACTIONS}, {ACTION_DIM})")
        self.chunk_id += 1
        c = ActionChunk()
        c.contract, c.len, c.chunk_id = CONTRACT_VERSION, a.shape[0], self.chunk_id
        c.obs_seq, c.t_obs_ns, c.dt_ns = obs.obs_seq, obs.t_obs_ns, self.dt_ns
        c.timing.request_seq = request.seq if request else 0
        c.timing.start_ns = obs.start_ns
        rows = np.ctypeslib.as_array(c.actions)
        rows[: a.shape[0]] = a
        c.timing.end_ns = now_ns()
        self._actions.send(c)
        return c

    def events(self) -> List[ServoEvent]:
        """Servo events since the last call (copies)."""
        out = []
        while (e := self._events.receive()) is not None:
            out.append(ServoEvent.from_buffer_copy(e.payload))
            e.release()
        return out


class FlowPublisher:
    """Publishes predicted object flow: `h_f` masks of `height` x `width`, written into shared memory."""

    def __init__(self, bus: Bus, h_f: int, height: int, width: int):
        self.shape = (h_f, height, width)
        self._pub = bus.slice_publisher(topic.FLOW, FlowHeader, h_f * height * width)

    def publish(self, masks, obs: Observation, request_seq: int = 0, encoding: int = 0) -> FlowHeader:
        """Copies `masks` (`h_f x height x width` uint8) into a loan and sends it."""
        loan = self._pub.loan(self._pub.max_len)
        loan.bytes.reshape(self.shape)[:] = masks
        h = loan.header
        h.contract, h.encoding = CONTRACT_VERSION, encoding
        h.h_f, h.height, h.width = self.shape
        h.obs_seq, h.t_obs_ns, h.request_seq = obs.obs_seq, obs.t_obs_ns, request_seq
        h.infer_start_ns, h.infer_end_ns = obs.start_ns, now_ns()
        return loan.send()
