//! flowrt's recording format: one MCAP file per episode, in formats Foxglove and the mcap CLI
//! open (foxglove.RawImage for frames, masks and flow; JSON with JSON Schemas for chunks, robot
//! state, servo events and requests), with the readers the tools share: `flowrt episode
//! info/metrics/recover`, the camera's replay source, the dataset loader and evaluation.
//!
//! A writer flushes every chunk as it fills, so a recording whose writer died is readable up to
//! its last chunk and [`Recording::recover`] rewrites it with an index.

mod image;
pub mod json;
mod metrics;
mod read;
mod recover;
mod write;

pub use image::RawImage;
pub use metrics::{EpisodeMetrics, jerkiness, metrics};
pub use read::{EpisodeInfo, ReadError, Recording};
pub use recover::RecoveryStats;
pub use write::{Channel, EpisodeWriter, RecordError, SUMMARY_METADATA, UnixClock};
