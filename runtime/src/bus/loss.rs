//! Counting samples a subscriber lost, from gaps in each publisher's sequence numbers.
//!
//! A gap before the first sample received from a publisher is counted apart
//! ([`LossCounter::missed_before_join`]): samples sent before the subscriber connected (and out
//! of the topic's history) are not lost by it, but a restarted recorder must still say that its
//! predecessor's gap is missing from the recording.

use iceoryx2::identifiers::UniquePublisherId;

/// Publishers tracked at once; a topic has at most a handful (see `msg::topic`).
const TRACKED: usize = 8;

/// Last sequence number seen per publisher, in a fixed array (no allocation on receive).
#[derive(Debug, Default)]
pub struct LossCounter {
    last: [Option<(UniquePublisherId, u64)>; TRACKED],
    lost: u64,
    before_join: u64,
    next_slot: usize,
}

impl LossCounter {
    /// Books a sample `seq` from `publisher`; returns how many of its samples were skipped.
    pub fn observe(&mut self, publisher: UniquePublisherId, seq: u64) -> u64 {
        let slot = self
            .last
            .iter()
            .position(|e| matches!(e, Some((p, _)) if *p == publisher));
        let gap = match slot {
            Some(i) => {
                let prev = self.last[i].map_or(0, |(_, s)| s);
                self.last[i] = Some((publisher, seq));
                seq.saturating_sub(prev + 1)
            }
            None => {
                // A publisher seen for the first time: what it sent before we joined (its
                // sequence numbers start at 1) is not lost by us, only missed.
                self.before_join += seq.saturating_sub(1);
                self.last[self.next_slot] = Some((publisher, seq));
                self.next_slot = (self.next_slot + 1) % TRACKED;
                0
            }
        };
        self.lost += gap;
        gap
    }

    /// Samples lost so far.
    pub fn lost(&self) -> u64 {
        self.lost
    }

    /// Samples the publishers had sent before this subscriber received their first one.
    pub fn missed_before_join(&self) -> u64 {
        self.before_join
    }
}
