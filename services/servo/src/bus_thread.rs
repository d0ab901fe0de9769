//! The servo's bus thread, a normal thread between the servo thread and iceoryx2. Both
//! directions allocate in iceoryx2 0.10 (runtime/tests/bus_alloc.rs): publishing allocates once per
//! sent sample, and receiving allocates (37 times) the first time a publisher that came after the
//! subscriber is seen, which is every policy start and restart. So the servo thread only touches
//! `rtrb` rings: it pushes `Copy` messages into the [`Outbox`] and pops chunks from the [`Inbox`];
//! this thread publishes the one and receives into the other. Either way a message waits at most
//! one drain period (0.5 ms) here; robot/state's `host_ns` still says when the controller's
//! package came.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::Duration;

use flowrt_runtime::bus::{Bus, BusError, Publisher, Subscriber};
use flowrt_runtime::msg::{ActionChunk, InferRequest, RobotState, ServoEvent, topic};
use rtrb::{Consumer, Producer, RingBuffer};

use super::ServoError;

/// Messages in flight to the bus: 2 s of ticks at 500 Hz.
const CAPACITY: usize = 1024;
/// Chunks in flight to the servo thread, which takes every queued one each tick (2 ms); a policy
/// sends one per h_e actions.
const INBOX_CAPACITY: usize = 64;
/// How long the thread sleeps between rounds: the longest a chunk waits for the servo thread's
/// ring, on top of the servo's period.
pub const DRAIN_EVERY: Duration = Duration::from_micros(500);

/// One message for the bus.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Outbound {
    /// `robot/state`.
    State(RobotState),
    /// `servo/events`.
    Event(ServoEvent),
    /// `infer/request`.
    Request(InferRequest),
}

/// The servo thread's sending end: pushing never allocates or blocks; a full ring drops the message.
pub struct Outbox {
    producer: Producer<Outbound>,
}

impl Outbox {
    /// Queues `message` for the bus (dropped if the bus thread fell 2 s behind).
    pub fn push(&mut self, message: Outbound) {
        let _ = self.producer.push(message);
    }
}

/// The servo thread's receiving end: the `actions` chunks in arrival order.
pub struct Inbox {
    consumer: Consumer<ActionChunk>,
}

impl Inbox {
    /// The oldest chunk not yet taken; never allocates or blocks.
    pub fn pop(&mut self) -> Option<ActionChunk> {
        self.consumer.pop().ok()
    }
}

/// Starts the bus thread on `namespace` and returns once its ports are open, so a chunk sent after
/// this reaches the servo. It runs until `done` is set and the outbox is empty.
pub fn start(
    namespace: String,
    done: Arc<AtomicBool>,
) -> Result<(Outbox, Inbox, std::thread::JoinHandle<()>), ServoError> {
    let (out_producer, out_consumer) = RingBuffer::<Outbound>::new(CAPACITY);
    let (in_producer, in_consumer) = RingBuffer::<ActionChunk>::new(INBOX_CAPACITY);
    let (opened_tx, opened_rx) = mpsc::sync_channel(1);
    let handle = std::thread::Builder::new()
        .name("flowrt-servo-bus".into())
        .spawn(move || {
            // Topics are not Send: they are opened here, on the thread that uses them.
            let ports = match Topics::open(&namespace) {
                Ok(ports) => {
                    let _ = opened_tx.send(Ok(()));
                    ports
                }
                Err(e) => {
                    let _ = opened_tx.send(Err(e));
                    return;
                }
            };
            ports.run(out_consumer, in_producer, &done);
        })
        .map_err(|source| ServoError::Spawn {
            what: "bus",
            source,
        })?;
    match opened_rx.recv() {
        Ok(Ok(())) => Ok((
            Outbox {
                producer: out_producer,
            },
            Inbox {
                consumer: in_consumer,
            },
            handle,
        )),
        Ok(Err(e)) => Err(e.into()),
        // The thread died before it answered: join reports the panic.
        Err(_) => Err(ServoError::Panicked),
    }
}

struct Topics {
    state: Publisher<RobotState>,
    events: Publisher<ServoEvent>,
    requests: Publisher<InferRequest>,
    actions: Subscriber<ActionChunk>,
    // The node, dropped after its ports.
    _bus: Bus,
}

impl Topics {
    fn open(namespace: &str) -> Result<Self, BusError> {
        let bus = Bus::builder()
            .namespace(namespace)
            .name("flowrt-servo-bus")
            .create()?;
        Ok(Self {
            state: bus.publisher(topic::ROBOT_STATE).create()?,
            events: bus.publisher(topic::SERVO_EVENTS).create()?,
            requests: bus.publisher(topic::INFER_REQUEST).create()?,
            actions: bus.subscriber(topic::ACTIONS).create()?,
            _bus: bus,
        })
    }

    fn run(
        &self,
        mut outbox: Consumer<Outbound>,
        mut inbox: Producer<ActionChunk>,
        done: &AtomicBool,
    ) {
        loop {
            let finished = done.load(Ordering::Acquire);
            while let Ok(message) = outbox.pop() {
                // A failed publish loses one sample; subscribers see the gap in the stamps.
                let _ = match message {
                    Outbound::State(s) => self.state.send(s).map(drop),
                    Outbound::Event(e) => self.events.send(e).map(drop),
                    Outbound::Request(r) => self.requests.send(r).map(drop),
                };
            }
            if finished {
                return;
            }
            // A chunk the bus could not hand over is lost as one the policy never sent: the
            // servo's scheduler treats the gap as it treats a slow policy.
            while let Ok(Some(chunk)) = self.actions.receive() {
                let _ = inbox.push(*chunk);
            }
            std::thread::sleep(DRAIN_EVERY);
        }
    }
}
