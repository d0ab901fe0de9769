//! The servo's bus publications, made on a normal thread: iceoryx2 0.10 allocates once per sent
//! sample (runtime/tests/bus_alloc.rs), so the servo thread pushes `Copy` messages into an `rtrb`
//! ring and this thread publishes them. robot/state reaches subscribers at most one drain period
//! later; its `host_ns` still says when the controller's package came.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use flowrt_runtime::bus::{Bus, BusError, Publisher};
use flowrt_runtime::msg::{InferRequest, RobotState, ServoEvent, topic};
use rtrb::{Consumer, Producer, RingBuffer};

/// Messages in flight: 2 s of ticks at 500 Hz.
const CAPACITY: usize = 1024;
/// How long the publisher thread sleeps when the ring is empty.
const DRAIN_EVERY: Duration = Duration::from_micros(500);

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

/// The servo thread's end: pushing never allocates or blocks; a full ring drops the message.
pub struct Outbox {
    producer: Producer<Outbound>,
}

impl Outbox {
    /// Queues `message` for the bus (dropped if the publisher thread fell 2 s behind).
    pub fn push(&mut self, message: Outbound) {
        let _ = self.producer.push(message);
    }
}

/// Starts the publisher thread on `namespace`; it runs until `done` is set and the ring is empty.
pub fn start(
    namespace: String,
    done: Arc<AtomicBool>,
) -> Result<(Outbox, std::thread::JoinHandle<Result<(), BusError>>), std::io::Error> {
    let (producer, consumer) = RingBuffer::<Outbound>::new(CAPACITY);
    let handle = std::thread::Builder::new()
        .name("flowrt-servo-bus".into())
        .spawn(move || publish(&namespace, consumer, &done))?;
    Ok((Outbox { producer }, handle))
}

fn publish(
    namespace: &str,
    mut ring: Consumer<Outbound>,
    done: &AtomicBool,
) -> Result<(), BusError> {
    // Ports are not Send: they are opened here, on the thread that uses them.
    let bus = Bus::builder()
        .namespace(namespace)
        .name("flowrt-servo-bus")
        .create()?;
    let state: Publisher<RobotState> = bus.publisher(topic::ROBOT_STATE).create()?;
    let events: Publisher<ServoEvent> = bus.publisher(topic::SERVO_EVENTS).create()?;
    let requests: Publisher<InferRequest> = bus.publisher(topic::INFER_REQUEST).create()?;
    loop {
        let finished = done.load(Ordering::Acquire);
        while let Ok(message) = ring.pop() {
            // A failed publish loses one sample; subscribers see the gap in the stamps.
            let _ = match message {
                Outbound::State(s) => state.send(s).map(drop),
                Outbound::Event(e) => events.send(e).map(drop),
                Outbound::Request(r) => requests.send(r).map(drop),
            };
        }
        if finished {
            return Ok(());
        }
        std::thread::sleep(DRAIN_EVERY);
    }
}
