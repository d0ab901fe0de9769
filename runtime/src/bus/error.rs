//! What can go wrong on the bus, each variant naming the topic and what to check, with
//! iceoryx2's own per-operation error as its source.

use std::sync::Arc;

use super::Bus;
use crate::msg::Topic;

/// iceoryx2's error behind a [`BusError`].
pub type Cause = Arc<dyn std::error::Error + Send + Sync>;

/// A bus operation failed.
#[derive(Debug, Clone, thiserror::Error)]
pub enum BusError {
    /// The iceoryx2 node could not be created.
    #[error(
        "cannot create the bus node {name:?}; check that /dev/shm and /tmp/iceoryx2 are writable by this user"
    )]
    Node {
        /// The node's name.
        name: String,
        /// iceoryx2's error.
        #[source]
        source: Cause,
    },
    /// A topic's service could not be opened or created.
    #[error(
        "cannot open topic {topic}; a process of another flowrt version may hold it, or /dev/shm is full (df -h /dev/shm)"
    )]
    Open {
        /// The full topic name.
        topic: String,
        /// iceoryx2's error.
        #[source]
        source: Cause,
    },
    /// A port could not be created.
    #[error("cannot create a {port} on topic {topic}; too many processes may be attached to it")]
    Port {
        /// "publisher", "subscriber", "notifier" or "listener".
        port: &'static str,
        /// The full topic name.
        topic: String,
        /// iceoryx2's error.
        #[source]
        source: Cause,
    },
    /// No sample could be loaned (all in flight): a subscriber holds too many.
    #[error("cannot loan a sample on topic {topic}")]
    Loan {
        /// The full topic name.
        topic: String,
        /// iceoryx2's error.
        #[source]
        source: Cause,
    },
    /// A slice larger than the publisher was created for.
    #[error(
        "topic {topic}: a payload of {len} bytes exceeds the publisher's {max} bytes; create it with a larger max_len"
    )]
    TooLarge {
        /// The full topic name.
        topic: String,
        /// Requested bytes.
        len: usize,
        /// The maximum.
        max: usize,
    },
    /// Sending failed.
    #[error("cannot send on topic {topic}")]
    Send {
        /// The full topic name.
        topic: String,
        /// iceoryx2's error.
        #[source]
        source: Cause,
    },
    /// Receiving failed.
    #[error("cannot receive on topic {topic}")]
    Receive {
        /// The full topic name.
        topic: String,
        /// iceoryx2's error.
        #[source]
        source: Cause,
    },
    /// Waiting on a topic's event failed.
    #[error("cannot wait for a notification")]
    Wait(#[source] Cause),
}

impl BusError {
    pub(super) fn open(
        bus: &Bus,
        topic: Topic,
        e: impl std::error::Error + Send + Sync + 'static,
    ) -> Self {
        BusError::Open {
            topic: full_name(bus, topic),
            source: Arc::new(e),
        }
    }

    pub(super) fn port(
        bus: &Bus,
        topic: Topic,
        port: &'static str,
        e: impl std::error::Error + Send + Sync + 'static,
    ) -> Self {
        BusError::Port {
            port,
            topic: full_name(bus, topic),
            source: Arc::new(e),
        }
    }
}

pub(super) fn full_name(bus: &Bus, topic: Topic) -> String {
    format!("{}/{}", bus.namespace(), topic.name)
}
