//! flowrt's recording format: one MCAP file per episode, in formats Foxglove and the mcap CLI
//! open (foxglove.RawImage for masks and flow, and for frames unless `[recorder]` makes a camera
//! foxglove.CompressedImage JPEG or foxglove.CompressedVideo H.264; foxglove.ImageAnnotations for
//! the flow's outlines; foxglove.FrameTransform for the TCP on `/tf`; JSON with JSON Schemas for
//! chunks, robot state, servo events and requests), with the readers the tools share: `flowrt
//! episode info/metrics/recover`, the camera's replay source, the dataset loader and evaluation.
//!
//! [`encode`] turns bus samples into those messages for any sink (the recorder's
//! [`EpisodeWriter`], a live Foxglove server); [`decode`] reads any image channel back as rgb8.
//! `docs/recording.md` lists the channels; `docs/foxglove/flowrt.json` is the layout.
//!
//! A writer flushes every chunk as it fills, so a recording whose writer died is readable up to
//! its last chunk and [`Recording::recover`] rewrites it with an index.

mod annotate;
mod compressed;
pub mod decode;
pub mod encode;
pub mod h264;
mod image;
pub mod json;
mod metrics;
mod proto;
mod read;
mod recover;
mod transform;
mod write;

pub use image::RawImage;
pub use metrics::{EpisodeMetrics, jerkiness, metrics};
pub use read::{DecodedFrame, EpisodeInfo, ReadError, Recording};
pub use recover::RecoveryStats;
pub use transform::{BASE_FRAME, TCP_FRAME, TCP_TARGET_FRAME};
pub use write::{Channel, EpisodeWriter, RecordError, SUMMARY_METADATA, UnixClock};
