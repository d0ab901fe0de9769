//! Inference requests that pile up while an inference runs collapse into one pending request, the
//! newest: the servo wants a chunk for the latest observation, not one per request it sent.
//!
//! ```
//! use flowrt_infer::coalesce::Coalescer;
//! let mut c = Coalescer::default();
//! for seq in 1..=100u64 {
//!     c.offer(seq);
//! }
//! assert_eq!(c.take(), Some(100));
//! assert_eq!((c.received(), c.coalesced()), (100, 99));
//! assert_eq!(c.take(), None);
//! ```

/// At most one pending request; a newer one replaces it.
#[derive(Debug)]
pub struct Coalescer<T> {
    pending: Option<T>,
    received: u64,
    coalesced: u64,
}

impl<T> Default for Coalescer<T> {
    fn default() -> Self {
        Self {
            pending: None,
            received: 0,
            coalesced: 0,
        }
    }
}

impl<T> Coalescer<T> {
    /// A request arrived; it replaces the pending one, if any.
    pub fn offer(&mut self, request: T) {
        self.received += 1;
        if self.pending.replace(request).is_some() {
            self.coalesced += 1;
        }
    }

    /// The pending request, to run now.
    pub fn take(&mut self) -> Option<T> {
        self.pending.take()
    }

    /// Whether a request waits.
    pub fn is_pending(&self) -> bool {
        self.pending.is_some()
    }

    /// Requests offered so far.
    pub fn received(&self) -> u64 {
        self.received
    }

    /// Requests replaced by a newer one before they ran.
    pub fn coalesced(&self) -> u64 {
        self.coalesced
    }
}
