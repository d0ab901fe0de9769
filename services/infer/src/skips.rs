//! Bad input is counted and skipped, never fatal; the log names it on its 1st, 10th, 100th, ...
//! occurrence, so a camera streaming the wrong size does not flood the journal.

use std::fmt::Display;

/// Skipped inputs of one kind.
#[derive(Debug)]
pub struct Skips {
    what: &'static str,
    count: u64,
}

impl Skips {
    /// Counts skipped `what` (e.g. "agent frame").
    pub fn new(what: &'static str) -> Self {
        Self { what, count: 0 }
    }

    /// Counts one skip because of `why`.
    pub fn skip(&mut self, why: &dyn Display) {
        self.count += 1;
        if is_power_of_ten(self.count) {
            tracing::warn!(skipped = self.count, "skipping {}: {why}", self.what);
        }
    }

    /// Skips so far.
    pub fn count(&self) -> u64 {
        self.count
    }
}

fn is_power_of_ten(mut n: u64) -> bool {
    while n >= 10 && n.is_multiple_of(10) {
        n /= 10;
    }
    n == 1
}
