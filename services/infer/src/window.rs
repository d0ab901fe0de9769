//! The last frames of one camera, held borrowed from shared memory (never copied), and the h_o of
//! them an observation uses: frames one `action_dt` apart by capture time, ending at a chosen one.
//!
//! A camera runs faster than the action period (30 Hz against 100 ms), so consecutive frames are
//! not the observation steps the models were trained on; each step takes the held frame whose
//! capture time is nearest to `t_end - k * spacing`. At start-up, with too little history, the
//! oldest frame repeats, as Diffusion Policy pads an episode's first observation.
//!
//! ```
//! use flowrt_infer::window::{Captured, FrameWindow};
//! #[derive(Debug)]
//! struct F(u64, u64);
//! impl Captured for F {
//!     fn seq(&self) -> u64 { self.0 }
//!     fn capture_ns(&self) -> u64 { self.1 }
//! }
//! let mut w = FrameWindow::new(8);
//! for seq in 1..=8u64 {
//!     w.push(F(seq, seq * 33_000_000)); // 30 Hz
//! }
//! let steps = w.select(8, 3, 100_000_000).unwrap(); // h_o = 3, 100 ms apart
//! let seqs: Vec<u64> = steps.iter().map(|&i| w.get(i).0).collect();
//! assert_eq!(seqs, [2, 5, 8]);
//! ```

use std::collections::VecDeque;

use flowrt_runtime::bus::ReceivedSlice;
use flowrt_runtime::msg::FrameHeader;

/// A frame's identity and capture time.
pub trait Captured {
    /// The camera's frame counter.
    fn seq(&self) -> u64;
    /// Capture time, CLOCK_MONOTONIC ns.
    fn capture_ns(&self) -> u64;
}

impl Captured for ReceivedSlice<FrameHeader> {
    fn seq(&self) -> u64 {
        self.header().seq
    }
    fn capture_ns(&self) -> u64 {
        self.header().capture_ns
    }
}

/// Up to `capacity` frames in arrival order; the oldest goes (back to shared memory) first.
#[derive(Debug)]
pub struct FrameWindow<F> {
    frames: VecDeque<F>,
    capacity: usize,
}

impl<F: Captured> FrameWindow<F> {
    /// Holds at most `capacity` frames (at least 1); keep it below the topic's `max_borrowed`.
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(1);
        Self {
            frames: VecDeque::with_capacity(capacity),
            capacity,
        }
    }

    /// Adds the newest frame, releasing the oldest when full. A frame whose seq does not follow
    /// the newest held one (a camera that restarted) starts the window afresh.
    pub fn push(&mut self, frame: F) {
        if self.frames.back().is_some_and(|b| frame.seq() <= b.seq()) {
            self.frames.clear();
        }
        if self.frames.len() == self.capacity {
            self.frames.pop_front();
        }
        self.frames.push_back(frame);
    }

    /// The newest frame.
    pub fn newest(&self) -> Option<&F> {
        self.frames.back()
    }

    /// The frame at index `i` of a [`FrameWindow::select`] result.
    pub fn get(&self, i: usize) -> &F {
        &self.frames[i]
    }

    /// Whether the frame with `seq` is held.
    pub fn holds(&self, seq: u64) -> bool {
        self.frames.iter().any(|f| f.seq() == seq)
    }

    /// Indices, oldest first, of the `steps` frames ending at the frame `end_seq`, `spacing_ns`
    /// apart by capture time; None when that frame is not held.
    pub fn select(&self, end_seq: u64, steps: usize, spacing_ns: u64) -> Option<Vec<usize>> {
        let end = self.frames.iter().position(|f| f.seq() == end_seq)?;
        let t_end = self.frames[end].capture_ns();
        let targets = (0..steps)
            .rev()
            .map(|k| t_end.saturating_sub(k as u64 * spacing_ns));
        Some(targets.map(|t| self.nearest(t, end)).collect())
    }

    /// Indices, one per target time, of the frames nearest to each (for the second camera,
    /// matched to the first camera's capture times).
    pub fn nearest_to(&self, times_ns: &[u64]) -> Option<Vec<usize>> {
        if self.frames.is_empty() {
            return None;
        }
        Some(
            times_ns
                .iter()
                .map(|&t| self.nearest(t, self.frames.len() - 1))
                .collect(),
        )
    }

    /// Index of the frame at or before index `last` whose capture time is nearest to `t_ns`.
    fn nearest(&self, t_ns: u64, last: usize) -> usize {
        (0..=last)
            .min_by_key(|&i| self.frames[i].capture_ns().abs_diff(t_ns))
            .unwrap_or(last)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug)]
    struct F(u64, u64);
    impl Captured for F {
        fn seq(&self) -> u64 {
            self.0
        }
        fn capture_ns(&self) -> u64 {
            self.1
        }
    }

    #[test]
    fn early_observations_repeat_the_oldest_frame() {
        let mut w = FrameWindow::new(4);
        w.push(F(1, 1_000));
        w.push(F(2, 2_000));
        assert_eq!(w.select(2, 3, 10_000), Some(vec![0, 0, 1]));
        assert_eq!(w.select(9, 3, 10_000), None);
    }

    #[test]
    fn the_window_keeps_capacity_frames_and_restarts_on_a_seq_reset() {
        let mut w = FrameWindow::new(2);
        for seq in 1..=5 {
            w.push(F(seq, seq * 10));
        }
        assert!(!w.holds(3) && w.holds(4) && w.holds(5));
        w.push(F(1, 60));
        assert!(!w.holds(5) && w.holds(1));
        assert_eq!(w.newest().map(|f| f.0), Some(1));
    }

    #[test]
    fn the_second_camera_follows_the_first_cameras_capture_times() {
        let mut w = FrameWindow::new(8);
        for seq in 1..=6 {
            w.push(F(seq, seq * 100 + 7));
        }
        let picked = w.nearest_to(&[200, 400, 610]).unwrap();
        let seqs: Vec<u64> = picked.iter().map(|&i| w.get(i).0).collect();
        assert_eq!(seqs, [2, 4, 6]);
    }
}
