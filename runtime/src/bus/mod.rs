//! Typed, zero-copy topics over iceoryx2 shared memory.
//!
//! A [`Bus`] is one iceoryx2 node per process. It opens the topics of [`crate::msg::topic`] with
//! their fixed settings and hands out typed ports:
//!
//! - [`Publisher`] / [`Subscriber`] for fixed-size messages, each sample stamped with a
//!   [`Stamp`](crate::msg::Stamp) user header;
//! - [`SlicePublisher`] / [`SliceSubscriber`] for `[u8]` payloads (frames, flow) with a typed
//!   header: the publisher loans the slice in shared memory and the producer writes into it in
//!   place, so the bytes are never copied between processes.
//!
//! A slow subscriber loses its oldest samples, never blocks a publisher, and counts what it lost.
//! A subscriber can sleep until its topic publishes or a timeout passes ([`Subscriber::wait`]).
//! Creating a bus reclaims the shared memory of processes that died without cleaning up.
//!
//! ```
//! use flowrt_runtime::bus::Bus;
//! use flowrt_runtime::msg::{InferRequest, topic};
//!
//! let bus = Bus::builder().namespace("doctest_bus").name("example").create()?;
//! let publisher = bus.publisher::<InferRequest>(topic::INFER_REQUEST).create()?;
//! let subscriber = bus.subscriber::<InferRequest>(topic::INFER_REQUEST).create()?;
//! publisher.send(InferRequest { seq: 7, ..Default::default() })?;
//! let sample = subscriber.receive()?.expect("one sample");
//! assert_eq!(sample.seq, 7);
//! assert_eq!(sample.stamp().seq, 1);
//! # Ok::<(), flowrt_runtime::bus::BusError>(())
//! ```
//!
//! iceoryx2 ports are not `Send`: create them on the thread that uses them.
//!
//! Real-time use: receiving allocates nothing, but every send does (iceoryx2 0.10 allocates a
//! small shared state per loaned sample; `runtime/tests/bus_alloc.rs` pins both). A real-time
//! thread hands what it publishes to a normal thread through an `rtrb` ring.

mod error;
mod header;
mod loss;
mod port;
mod slice;

use std::sync::Arc;

use std::time::Duration;

use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe;
use iceoryx2::service::port_factory::event;

pub use error::BusError;
pub use header::Header;
pub use loss::LossCounter;
pub use port::{Publisher, PublisherBuilder, Received, Subscriber, SubscriberBuilder};
pub use slice::{
    Loan, ReceivedSlice, SlicePublisher, SlicePublisherBuilder, SliceSubscriber,
    SliceSubscriberBuilder,
};

use crate::msg::Topic;

/// Builder of a [`Bus`].
#[derive(Debug, Clone)]
pub struct BusBuilder {
    namespace: String,
    name: String,
}

impl BusBuilder {
    /// Topic prefix of the deployment (`bus.namespace`); default `flowrt`.
    pub fn namespace(mut self, namespace: &str) -> Self {
        namespace.clone_into(&mut self.namespace);
        self
    }

    /// Node name, shown by iceoryx2's tools; use the service's name.
    pub fn name(mut self, name: &str) -> Self {
        name.clone_into(&mut self.name);
        self
    }

    /// Creates the node and reclaims what dead nodes left behind.
    pub fn create(self) -> Result<Bus, BusError> {
        // iceoryx2 warns on stderr that it runs on its built-in defaults, which is what flowrt
        // wants; keep its own logger to errors unless IOX2_LOG_LEVEL asks for more.
        set_log_level_from_env_or(LogLevel::Error);
        let node_name = NodeName::new(&self.name).map_err(|e| BusError::Node {
            name: self.name.clone(),
            source: Arc::new(e),
        })?;
        // flowrt's services handle SIGINT/SIGTERM themselves (the arm stops first).
        let dead_before = count_dead_nodes();
        // Node creation reclaims dead nodes (iceoryx2's default); count them around it.
        let node = NodeBuilder::new()
            .name(&node_name)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| BusError::Node {
                name: self.name.clone(),
                source: Arc::new(e),
            })?;
        node.try_cleanup_dead_nodes();
        let reclaimed_dead_nodes = dead_before.saturating_sub(count_dead_nodes());
        Ok(Bus {
            node,
            namespace: self.namespace,
            reclaimed_dead_nodes,
        })
    }
}

/// Nodes on this host whose process died without removing them.
fn count_dead_nodes() -> u64 {
    let mut dead = 0;
    // A listing failure only makes the count an underestimate.
    let _ = Node::<ipc::Service>::list(Config::global_config(), |state| {
        if matches!(state, NodeState::Dead(_)) {
            dead += 1;
        }
        CallbackProgression::Continue
    });
    dead
}

/// One process's connection to the bus: an iceoryx2 node.
pub struct Bus {
    node: Node<ipc::Service>,
    namespace: String,
    reclaimed_dead_nodes: u64,
}

impl std::fmt::Debug for Bus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bus")
            .field("namespace", &self.namespace)
            .finish_non_exhaustive()
    }
}

impl Bus {
    /// A builder with the default namespace `flowrt`.
    pub fn builder() -> BusBuilder {
        BusBuilder {
            namespace: "flowrt".to_owned(),
            name: "flowrt".to_owned(),
        }
    }

    /// The namespace every topic of this bus lives in.
    pub fn namespace(&self) -> &str {
        &self.namespace
    }

    /// Dead nodes whose resources were reclaimed when this bus was created.
    pub fn reclaimed_dead_nodes(&self) -> u64 {
        self.reclaimed_dead_nodes
    }

    /// A publisher of fixed-size `T` on `topic`.
    pub fn publisher<T: Message>(&self, topic: Topic) -> PublisherBuilder<'_, T> {
        PublisherBuilder::new(self, topic)
    }

    /// A subscriber of fixed-size `T` on `topic`.
    pub fn subscriber<T: Message>(&self, topic: Topic) -> SubscriberBuilder<'_, T> {
        SubscriberBuilder::new(self, topic)
    }

    /// A publisher of `[u8]` slices with header `H` on `topic`.
    pub fn slice_publisher<H: Header>(&self, topic: Topic) -> SlicePublisherBuilder<'_, H> {
        SlicePublisherBuilder::new(self, topic)
    }

    /// A subscriber of `[u8]` slices with header `H` on `topic`.
    pub fn slice_subscriber<H: Header>(&self, topic: Topic) -> SliceSubscriberBuilder<'_, H> {
        SliceSubscriberBuilder::new(self, topic)
    }

    fn service_name(&self, topic: Topic) -> Result<ServiceName, BusError> {
        let full = format!("{}/{}", self.namespace, topic.name);
        ServiceName::new(&full).map_err(|e| BusError::Open {
            topic: full,
            source: Arc::new(e),
        })
    }

    /// The topic's publish-subscribe service builder with its fixed settings; the caller opens it
    /// (iceoryx2 has separate `open_or_create`s for sized and slice payloads).
    fn pubsub<P: Debug + ?Sized + IceoryxSend, H: Header>(
        &self,
        topic: Topic,
    ) -> Result<publish_subscribe::Builder<P, H, ipc::Service>, BusError> {
        let name = self.service_name(topic)?;
        Ok(self
            .node
            .service_builder(&name)
            .publish_subscribe::<P>()
            .user_header::<H>()
            .enable_safe_overflow(true)
            .max_publishers(topic.max_publishers)
            .max_subscribers(topic.max_subscribers)
            .subscriber_max_buffer_size(topic.buffer)
            .history_size(topic.history)
            .subscriber_max_borrowed_samples(topic.max_borrowed))
    }

    fn event(&self, topic: Topic) -> Result<event::PortFactory<ipc::Service>, BusError> {
        let name = self.service_name(topic)?;
        self.node
            .service_builder(&name)
            .event()
            .open_or_create()
            .map_err(|e| BusError::open(self, topic, e))
    }
}

/// A fixed-size message type of the contract.
pub trait Message: Debug + Copy + ZeroCopySend + 'static {}
impl<T: Debug + Copy + ZeroCopySend + 'static> Message for T {}

use std::fmt::Debug;

/// Sleeps on a topic's event until a publisher notifies or `timeout` passes; true when notified.
fn wait_on(
    listener: &Option<iceoryx2::port::listener::Listener<ipc::Service>>,
    timeout: Duration,
) -> Result<bool, BusError> {
    let Some(listener) = listener else {
        // A topic without wake-ups (see `msg::topic`): sleep the whole timeout.
        std::thread::sleep(timeout);
        return Ok(false);
    };
    listener
        .timed_wait(|_| {}, timeout)
        .map(|n| n > 0)
        .map_err(|e| BusError::Wait(Arc::new(e)))
}

#[cfg(test)]
mod tests;
