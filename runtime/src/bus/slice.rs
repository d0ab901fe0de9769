//! Ports for `[u8]` payloads with a typed header: frames and flow masks, written in place.

use std::cell::{Cell, RefCell};
use std::marker::PhantomData;
use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher as RawPublisher;
use iceoryx2::port::subscriber::Subscriber as RawSubscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::sample_mut::SampleMut;

use super::error::full_name;
use super::port::{listener, notifier, notify};
use super::{Bus, BusError, Header, LossCounter, wait_on};
use crate::msg::Topic;
use crate::time::now_ns;

/// Builder of a [`SlicePublisher`].
pub struct SlicePublisherBuilder<'b, H> {
    bus: &'b Bus,
    topic: Topic,
    max_len: usize,
    _h: PhantomData<H>,
}

impl<'b, H: Header> SlicePublisherBuilder<'b, H> {
    pub(super) fn new(bus: &'b Bus, topic: Topic) -> Self {
        Self {
            bus,
            topic,
            max_len: 0,
            _h: PhantomData,
        }
    }

    /// Largest payload in bytes; shared memory for it is reserved up front, so a loan never
    /// allocates later.
    pub fn max_len(mut self, bytes: usize) -> Self {
        self.max_len = bytes;
        self
    }

    /// Opens the topic (creating it if needed) and attaches a publisher.
    pub fn create(self) -> Result<SlicePublisher<H>, BusError> {
        let (bus, topic) = (self.bus, self.topic);
        let raw = bus
            .pubsub::<[u8], H>(topic)?
            .open_or_create()
            .map_err(|e| BusError::open(bus, topic, e))?
            .publisher_builder()
            .initial_max_slice_len(self.max_len.max(1))
            .allocation_strategy(AllocationStrategy::Static)
            .max_loaned_samples(2)
            .create()
            .map_err(|e| BusError::port(bus, topic, "publisher", e))?;
        Ok(SlicePublisher {
            raw,
            notifier: notifier(bus, topic)?,
            seq: Cell::new(0),
            max_len: self.max_len.max(1),
            name: full_name(bus, topic),
        })
    }
}

/// Publishes `[u8]` payloads that the producer writes straight into shared memory.
pub struct SlicePublisher<H: Header> {
    raw: RawPublisher<ipc::Service, [u8], H>,
    notifier: Option<Notifier<ipc::Service>>,
    seq: Cell<u64>,
    max_len: usize,
    name: String,
}

/// A loaned payload in shared memory: fill [`Loan::payload_mut`] and [`Loan::header_mut`] in
/// place, then [`Loan::send`]. Dropping it without sending returns the memory.
pub struct Loan<'p, H: Header> {
    sample: SampleMut<ipc::Service, [u8], H>,
    publisher: &'p SlicePublisher<H>,
}

impl<H: Header> SlicePublisher<H> {
    /// Loans `len` bytes. Their content is whatever the memory held before (a previous sample):
    /// the producer must write every byte it publishes.
    pub fn loan(&self, len: usize) -> Result<Loan<'_, H>, BusError> {
        if len > self.max_len {
            return Err(BusError::TooLarge {
                topic: self.name.clone(),
                len,
                max: self.max_len,
            });
        }
        let uninit = self
            .raw
            .loan_slice_uninit(len)
            .map_err(|e| BusError::Loan {
                topic: self.name.clone(),
                source: std::sync::Arc::new(e),
            })?;
        // SAFETY: the slice lies in a shared-memory segment mapped from a file: every byte holds
        // a defined value (zeroed by the kernel, or left by an earlier sample), and u8 has no
        // invalid bit patterns. Skipping the memset keeps a 1 MiB frame at zero copies.
        let sample = unsafe { uninit.assume_init() };
        Ok(Loan {
            sample,
            publisher: self,
        })
    }

    /// Largest payload in bytes.
    pub fn max_len(&self) -> usize {
        self.max_len
    }

    /// Samples sent so far.
    pub fn sent(&self) -> u64 {
        self.seq.get()
    }
}

impl<H: Header> Loan<'_, H> {
    /// The payload bytes, in shared memory.
    pub fn payload_mut(&mut self) -> &mut [u8] {
        self.sample.payload_mut()
    }

    /// The header, in shared memory.
    pub fn header_mut(&mut self) -> &mut H {
        self.sample.user_header_mut()
    }

    /// Stamps the header with the next sequence number and sends.
    pub fn send(mut self) -> Result<H, BusError> {
        let p = self.publisher;
        let seq = p.seq.get() + 1;
        p.seq.set(seq);
        self.sample.user_header_mut().stamp(seq, now_ns());
        let header = *self.sample.user_header();
        self.sample.send().map_err(|e| BusError::Send {
            topic: p.name.clone(),
            source: std::sync::Arc::new(e),
        })?;
        notify(&p.notifier);
        Ok(header)
    }
}

/// Builder of a [`SliceSubscriber`].
pub struct SliceSubscriberBuilder<'b, H> {
    bus: &'b Bus,
    topic: Topic,
    buffer: usize,
    _h: PhantomData<H>,
}

impl<'b, H: Header> SliceSubscriberBuilder<'b, H> {
    pub(super) fn new(bus: &'b Bus, topic: Topic) -> Self {
        Self {
            bus,
            topic,
            buffer: topic.buffer,
            _h: PhantomData,
        }
    }

    /// Queue length (at most the topic's `buffer`).
    pub fn buffer(mut self, samples: usize) -> Self {
        self.buffer = samples.clamp(1, self.topic.buffer);
        self
    }

    /// Opens the topic (creating it if needed) and attaches a subscriber.
    pub fn create(self) -> Result<SliceSubscriber<H>, BusError> {
        let (bus, topic) = (self.bus, self.topic);
        let raw = bus
            .pubsub::<[u8], H>(topic)?
            .open_or_create()
            .map_err(|e| BusError::open(bus, topic, e))?
            .subscriber_builder()
            .buffer_size(self.buffer)
            .create()
            .map_err(|e| BusError::port(bus, topic, "subscriber", e))?;
        Ok(SliceSubscriber {
            raw,
            listener: listener(bus, topic)?,
            loss: RefCell::new(LossCounter::default()),
            name: full_name(bus, topic),
        })
    }
}

/// Receives `[u8]` payloads with header `H`, borrowed from shared memory (no copy).
pub struct SliceSubscriber<H: Header> {
    raw: RawSubscriber<ipc::Service, [u8], H>,
    listener: Option<Listener<ipc::Service>>,
    loss: RefCell<LossCounter>,
    name: String,
}

/// A received payload, borrowed from shared memory until dropped.
pub struct ReceivedSlice<H: Header> {
    sample: Sample<ipc::Service, [u8], H>,
}

impl<H: Header> ReceivedSlice<H> {
    /// The header.
    pub fn header(&self) -> &H {
        self.sample.user_header()
    }

    /// The payload bytes, in shared memory.
    pub fn payload(&self) -> &[u8] {
        self.sample.payload()
    }
}

impl<H: Header> SliceSubscriber<H> {
    /// The oldest unread sample, if any.
    pub fn receive(&self) -> Result<Option<ReceivedSlice<H>>, BusError> {
        let sample = self.raw.receive().map_err(|e| BusError::Receive {
            topic: self.name.clone(),
            source: std::sync::Arc::new(e),
        })?;
        Ok(sample.map(|sample| {
            let publisher = sample.header().publisher_id();
            self.loss
                .borrow_mut()
                .observe(publisher, sample.user_header().seq());
            ReceivedSlice { sample }
        }))
    }

    /// Sleeps until a publisher notifies or `timeout` passes; true when notified.
    pub fn wait(&self, timeout: Duration) -> Result<bool, BusError> {
        wait_on(&self.listener, timeout)
    }

    /// Samples lost so far.
    pub fn lost(&self) -> u64 {
        self.loss.borrow().lost()
    }

    /// Samples sent before this subscriber received each publisher's first one (none of them
    /// reached it, not even through the history).
    pub fn missed_before_join(&self) -> u64 {
        self.loss.borrow().missed_before_join()
    }
}
