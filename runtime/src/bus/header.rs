//! The user headers the bus stamps: [`Stamp`] on fixed-size messages, the frame and flow headers
//! on slices.

use std::fmt::Debug;

use iceoryx2::prelude::ZeroCopySend;

use crate::msg::{FlowHeader, FrameHeader, Stamp};

/// A user header carrying the publisher's sequence number, which the bus sets on send.
pub trait Header: Debug + Default + Copy + ZeroCopySend + 'static {
    /// The publisher's sequence number of this sample.
    fn seq(&self) -> u64;
    /// Sets the sequence number and, where the header has one, the publish time.
    fn stamp(&mut self, seq: u64, publish_ns: u64);
}

impl Header for Stamp {
    fn seq(&self) -> u64 {
        self.seq
    }
    fn stamp(&mut self, seq: u64, publish_ns: u64) {
        self.seq = seq;
        self.publish_ns = publish_ns;
    }
}

impl Header for FrameHeader {
    fn seq(&self) -> u64 {
        self.seq
    }
    fn stamp(&mut self, seq: u64, publish_ns: u64) {
        self.seq = seq;
        self.publish_ns = publish_ns;
    }
}

impl Header for FlowHeader {
    fn seq(&self) -> u64 {
        self.seq
    }
    fn stamp(&mut self, seq: u64, _publish_ns: u64) {
        self.seq = seq;
    }
}
