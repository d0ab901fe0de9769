//! Ports for fixed-size messages.

use std::cell::{Cell, RefCell};
use std::marker::PhantomData;
use std::ops::Deref;
use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher as RawPublisher;
use iceoryx2::port::subscriber::Subscriber as RawSubscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;

use super::error::full_name;
use super::{Bus, BusError, Header, LossCounter, Message, wait_on};
use crate::msg::{Stamp, Topic};
use crate::time::now_ns;

/// Builder of a [`Publisher`].
pub struct PublisherBuilder<'b, T> {
    bus: &'b Bus,
    topic: Topic,
    _t: PhantomData<T>,
}

impl<'b, T: Message> PublisherBuilder<'b, T> {
    pub(super) fn new(bus: &'b Bus, topic: Topic) -> Self {
        Self {
            bus,
            topic,
            _t: PhantomData,
        }
    }

    /// Opens the topic (creating it if needed) and attaches a publisher.
    pub fn create(self) -> Result<Publisher<T>, BusError> {
        let (bus, topic) = (self.bus, self.topic);
        let raw = bus
            .pubsub::<T, Stamp>(topic)?
            .open_or_create()
            .map_err(|e| BusError::open(bus, topic, e))?
            .publisher_builder()
            .max_loaned_samples(2)
            .create()
            .map_err(|e| BusError::port(bus, topic, "publisher", e))?;
        let notifier = notifier(bus, topic)?;
        Ok(Publisher {
            raw,
            notifier,
            seq: Cell::new(0),
            name: full_name(bus, topic),
        })
    }
}

pub(super) fn notifier(
    bus: &Bus,
    topic: Topic,
) -> Result<Option<Notifier<ipc::Service>>, BusError> {
    if !topic.notify {
        return Ok(None);
    }
    let n = bus
        .event(topic)?
        .notifier_builder()
        .create()
        .map_err(|e| BusError::port(bus, topic, "notifier", e))?;
    Ok(Some(n))
}

pub(super) fn listener(
    bus: &Bus,
    topic: Topic,
) -> Result<Option<Listener<ipc::Service>>, BusError> {
    if !topic.notify {
        return Ok(None);
    }
    let l = bus
        .event(topic)?
        .listener_builder()
        .create()
        .map_err(|e| BusError::port(bus, topic, "listener", e))?;
    Ok(Some(l))
}

/// Publishes fixed-size `T`; never blocks (a full subscriber queue drops its oldest sample).
///
/// `send` loans a sample in shared memory, writes the value and the [`Stamp`] into it, and
/// notifies sleeping subscribers; it does not allocate.
pub struct Publisher<T: Message> {
    raw: RawPublisher<ipc::Service, T, Stamp>,
    notifier: Option<Notifier<ipc::Service>>,
    seq: Cell<u64>,
    name: String,
}

impl<T: Message> Publisher<T> {
    /// Sends `value`; returns the stamp it went out with.
    pub fn send(&self, value: T) -> Result<Stamp, BusError> {
        let mut sample = self.raw.loan_uninit().map_err(|e| BusError::Loan {
            topic: self.name.clone(),
            source: std::sync::Arc::new(e),
        })?;
        let seq = self.seq.get() + 1;
        self.seq.set(seq);
        let mut stamp = Stamp::default();
        stamp.stamp(seq, now_ns());
        *sample.user_header_mut() = stamp;
        sample
            .write_payload(value)
            .send()
            .map_err(|e| BusError::Send {
                topic: self.name.clone(),
                source: std::sync::Arc::new(e),
            })?;
        notify(&self.notifier);
        Ok(stamp)
    }

    /// Samples sent so far.
    pub fn sent(&self) -> u64 {
        self.seq.get()
    }

    /// Connects subscribers that joined since the last send and delivers the topic's history to
    /// them; sending does this too, so only a publisher that idles needs to call it.
    pub fn update_connections(&self) -> Result<(), BusError> {
        self.raw.update_connections().map_err(|e| BusError::Send {
            topic: self.name.clone(),
            source: std::sync::Arc::new(e),
        })
    }
}

pub(super) fn notify(notifier: &Option<Notifier<ipc::Service>>) {
    // A failed wake-up only delays a sleeping subscriber until its timeout; the sample is out.
    if let Some(n) = notifier {
        let _ = n.notify();
    }
}

/// Builder of a [`Subscriber`].
pub struct SubscriberBuilder<'b, T> {
    bus: &'b Bus,
    topic: Topic,
    buffer: usize,
    _t: PhantomData<T>,
}

impl<'b, T: Message> SubscriberBuilder<'b, T> {
    pub(super) fn new(bus: &'b Bus, topic: Topic) -> Self {
        Self {
            bus,
            topic,
            buffer: topic.buffer,
            _t: PhantomData,
        }
    }

    /// Queue length (at most the topic's `buffer`): how many samples this subscriber keeps
    /// before the oldest are overwritten.
    pub fn buffer(mut self, samples: usize) -> Self {
        self.buffer = samples.clamp(1, self.topic.buffer);
        self
    }

    /// Opens the topic (creating it if needed) and attaches a subscriber.
    pub fn create(self) -> Result<Subscriber<T>, BusError> {
        let (bus, topic) = (self.bus, self.topic);
        let raw = bus
            .pubsub::<T, Stamp>(topic)?
            .open_or_create()
            .map_err(|e| BusError::open(bus, topic, e))?
            .subscriber_builder()
            .buffer_size(self.buffer)
            .create()
            .map_err(|e| BusError::port(bus, topic, "subscriber", e))?;
        Ok(Subscriber {
            raw,
            listener: listener(bus, topic)?,
            loss: RefCell::new(LossCounter::default()),
            name: full_name(bus, topic),
        })
    }
}

/// Receives fixed-size `T`, counting samples lost to a full queue.
pub struct Subscriber<T: Message> {
    raw: RawSubscriber<ipc::Service, T, Stamp>,
    listener: Option<Listener<ipc::Service>>,
    loss: RefCell<LossCounter>,
    name: String,
}

/// A received sample, still in shared memory; it derefs to the message.
pub struct Received<T: Message> {
    sample: Sample<ipc::Service, T, Stamp>,
}

impl<T: Message> Received<T> {
    /// The stamp the publisher sent it with.
    pub fn stamp(&self) -> Stamp {
        *self.sample.user_header()
    }
}

impl<T: Message> Deref for Received<T> {
    type Target = T;
    fn deref(&self) -> &T {
        self.sample.payload()
    }
}

impl<T: Message> Subscriber<T> {
    /// The oldest unread sample, if any.
    pub fn receive(&self) -> Result<Option<Received<T>>, BusError> {
        let sample = self.raw.receive().map_err(|e| BusError::Receive {
            topic: self.name.clone(),
            source: std::sync::Arc::new(e),
        })?;
        Ok(sample.map(|sample| {
            let publisher = sample.header().publisher_id();
            self.loss
                .borrow_mut()
                .observe(publisher, sample.user_header().seq);
            Received { sample }
        }))
    }

    /// Drains the queue and returns the newest sample (the others are read and dropped, not lost).
    pub fn latest(&self) -> Result<Option<Received<T>>, BusError> {
        let mut newest = None;
        while let Some(s) = self.receive()? {
            newest = Some(s);
        }
        Ok(newest)
    }

    /// Sleeps until a publisher notifies or `timeout` passes; true when notified. Topics that
    /// do not notify (see `msg::topic`) sleep the whole timeout: poll those instead.
    pub fn wait(&self, timeout: Duration) -> Result<bool, BusError> {
        wait_on(&self.listener, timeout)
    }

    /// Samples lost so far (overwritten in the queue before they were read).
    pub fn lost(&self) -> u64 {
        self.loss.borrow().lost()
    }

    /// Samples sent before this subscriber received each publisher's first one (none of them
    /// reached it, not even through the history).
    pub fn missed_before_join(&self) -> u64 {
        self.loss.borrow().missed_before_join()
    }
}
