//! flowrt-recorder: every topic into MCAP, one file per episode, in formats Foxglove and the
//! mcap CLI open (foxglove.RawImage for frames, masks and flow; JSON with JSON Schemas for
//! chunks, robot state, servo events and requests).
//!
//! The recorder never holds a publisher up: it drains bounded subscriber queues, and what it
//! cannot keep up with the bus drops and counts (reported in the episode summary). A write error
//! (a full disk) stops recording, is reported, and leaves the rest of flowrt running.

mod episode;
mod image;
pub mod json;
mod read;
mod run;

pub use episode::{Channel, EpisodeWriter, RecordError, SUMMARY_METADATA, UnixClock};
pub use image::RawImage;
pub use read::{EpisodeInfo, EpisodeMetrics, ReadError, Recording, metrics};
pub use run::{Report, StartError, run};
