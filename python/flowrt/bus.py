"""flowrt's bus from Python: the same iceoryx2 services, settings and stamps as `runtime::bus`.

A `Bus` is one iceoryx2 node. Topics are `<namespace>/<topic name>`, opened with the settings of
`flowrt.topic`; fixed-size messages carry a `Stamp` user header (seq from 1, publish time), slices
carry a `FrameHeader` or `FlowHeader`; publishing notifies the topic's event service of the same
name when the topic says so, which is what `wait` sleeps on.

    bus = Bus("flowrt", "my_policy")
    requests = bus.subscriber(topic.INFER_REQUEST, InferRequest)
    if requests.wait(1.0):
        request = requests.latest()
"""

import ctypes
import time
from typing import get_origin

import iceoryx2 as iox2

from .contract import Stamp
from .topic import Topic


def now_ns() -> int:
    """CLOCK_MONOTONIC ns, the clock of every flowrt timestamp."""
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


class Bus:
    """One process's connection to the bus: an iceoryx2 node in `namespace`."""

    def __init__(self, namespace: str = "flowrt", name: str = "python"):
        iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
        self.namespace = namespace
        self.node = (
            iox2.NodeBuilder.new()
            .name(iox2.NodeName.new(name))
            .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
            .create(iox2.ServiceType.Ipc)
        )

    def _name(self, t: Topic):
        return iox2.ServiceName.new(f"{self.namespace}/{t.name}")

    def _service(self, t: Topic, payload, header):
        """Opens (or creates) `t` with exactly the settings Rust uses."""
        try:
            return (
                self.node.service_builder(self._name(t))
                .publish_subscribe(payload)
                .user_header(header)
                .enable_safe_overflow(True)
                .max_publishers(t.max_publishers)
                .max_subscribers(t.max_subscribers)
                .subscriber_max_buffer_size(t.buffer)
                .history_size(t.history)
                .subscriber_max_borrowed_samples(t.max_borrowed)
                .open_or_create()
            )
        except Exception as e:
            raise RuntimeError(
                f"opening topic {self.namespace}/{t.name}: {e!r}; are python/flowrt and the Rust "
                "services built from the same contract (python -m flowrt.layout)?"
            ) from e

    def _event(self, t: Topic):
        if not t.notify:
            return None
        return self.node.service_builder(self._name(t)).event().open_or_create()

    def publisher(self, t: Topic, payload):
        """A publisher of the fixed-size ctypes message `payload` on `t`."""
        return Publisher(self, t, payload)

    def subscriber(self, t: Topic, payload, buffer: int = 0):
        """A subscriber of the fixed-size ctypes message `payload` on `t`."""
        return Subscriber(self, t, payload, Stamp, buffer)

    def slice_publisher(self, t: Topic, header, max_len: int):
        """A publisher of `[u8]` payloads of at most `max_len` bytes with `header` on `t`."""
        return SlicePublisher(self, t, header, max_len)

    def slice_subscriber(self, t: Topic, header, buffer: int = 0):
        """A subscriber of `[u8]` payloads with `header` on `t`."""
        return Subscriber(self, t, iox2.Slice[ctypes.c_uint8], header, buffer)


class _Notifying:
    """Wakes the topic's sleeping subscribers after each send, as Rust's publishers do."""

    def __init__(self, bus: Bus, t: Topic):
        event = bus._event(t)
        self._notifier = event.notifier_builder().create() if event else None
        self.sent = 0

    def _next_seq(self) -> int:
        self.sent += 1
        return self.sent

    def _notify(self):
        if self._notifier is not None:
            self._notifier.notify()


class Publisher(_Notifying):
    """Publishes a fixed-size message with a `Stamp`; never blocks (safe overflow)."""

    def __init__(self, bus: Bus, t: Topic, payload):
        super().__init__(bus, t)
        self._raw = bus._service(t, payload, Stamp).publisher_builder().max_loaned_samples(2).create()

    def send(self, value) -> Stamp:
        """Sends `value` (an instance of the payload type); returns its stamp."""
        sample = self._raw.loan_uninit()
        stamp = Stamp(self._next_seq(), now_ns())
        sample.user_header().contents.seq = stamp.seq
        sample.user_header().contents.publish_ns = stamp.publish_ns
        sample.write_payload(value).send()
        self._notify()
        return stamp


class SlicePublisher(_Notifying):
    """Publishes `[u8]` payloads written in place into shared memory (see `loan`)."""

    def __init__(self, bus: Bus, t: Topic, header, max_len: int):
        super().__init__(bus, t)
        self.max_len = max(1, max_len)
        self._raw = (
            bus._service(t, iox2.Slice[ctypes.c_uint8], header)
            .publisher_builder()
            .initial_max_slice_len(self.max_len)
            .allocation_strategy(iox2.AllocationStrategy.Static)
            .max_loaned_samples(2)
            .create()
        )

    def loan(self, length: int) -> "Loan":
        """Loans `length` bytes of shared memory; write them and the header, then `send`."""
        if length > self.max_len:
            raise ValueError(f"{length} bytes exceed this publisher's max_len of {self.max_len}; create it larger")
        return Loan(self, self._raw.loan_slice_uninit(length).assume_init())


class Loan:
    """A loaned slice in shared memory: `bytes` is a writable numpy view, `header` the header."""

    def __init__(self, publisher: SlicePublisher, sample):
        import numpy as np

        self._publisher = publisher
        self._sample = sample
        self.header = sample.user_header().contents
        self.bytes = np.frombuffer(sample.payload().as_memory_view(), dtype=np.uint8)

    def send(self):
        """Stamps the header's `seq` (+1 per sample) and sends; returns the header's values."""
        self.header.seq = self._publisher._next_seq()
        if hasattr(self.header, "publish_ns"):
            self.header.publish_ns = now_ns()
        sent = type(self.header).from_buffer_copy(self.header)
        self.bytes = None
        self._sample.send()
        self._publisher._notify()
        return sent


class Received:
    """A sample still in shared memory: `header` (Stamp or slice header) and `payload`.

    For fixed-size messages `payload` is the ctypes structure in place; for slices it is a
    read-only numpy `uint8` view (no copy). Both are valid until `release()`: keep at most the
    topic's `max_borrowed` at once, and copy what must outlive the sample.
    """

    def __init__(self, sample, is_slice: bool):
        self._sample = sample
        self.header = sample.user_header().contents
        if is_slice:
            import numpy as np

            view = np.frombuffer(sample.payload().as_memory_view(), dtype=np.uint8)
            view.flags.writeable = False
            self.payload = view
        else:
            self.payload = sample.payload().contents

    def release(self):
        """Returns the sample to its publisher; its views must not be used afterwards."""
        if self._sample is not None:
            self.header = self.payload = None
            self._sample.delete()
            self._sample = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()


class Subscriber:
    """Receives samples of one topic; `wait` sleeps until its publisher notifies."""

    def __init__(self, bus: Bus, t: Topic, payload, header, buffer: int):
        self.topic = t
        self._is_slice = get_origin(payload) is iox2.Slice
        builder = bus._service(t, payload, header).subscriber_builder()
        self._raw = builder.buffer_size(min(buffer, t.buffer) if buffer > 0 else t.buffer).create()
        event = bus._event(t)
        self._listener = event.listener_builder().create() if event else None

    def receive(self):
        """The oldest unread sample as `Received`, or None."""
        sample = self._raw.receive()
        return None if sample is None else Received(sample, self._is_slice)

    def latest(self):
        """Drains the queue and returns the newest sample (older ones are released), or None."""
        newest = None
        while (s := self.receive()) is not None:
            if newest is not None:
                newest.release()
            newest = s
        return newest

    def wait(self, timeout_s: float) -> bool:
        """Sleeps until a publisher notifies or `timeout_s` passes; true when notified.

        Topics that do not notify (robot/state) sleep the whole timeout: poll those instead.
        """
        if self._listener is None:
            time.sleep(timeout_s)
            return False
        return len(self._listener.timed_wait(iox2.Duration.from_secs_f64(timeout_s))) > 0
