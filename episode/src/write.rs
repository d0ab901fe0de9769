//! One episode as one MCAP file: schemas and channels up front, messages in compressed chunks,
//! the episode summary as a metadata record at the end.
//!
//! Chunks are written as they fill, so a recorder that dies mid-episode leaves a file readable up
//! to its last complete chunk (`flowrt episode recover` rewrites such a file with an index).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::records::MessageHeader;
use serde::Serialize;

use super::encode::{ChannelSpec, Message, Settings, channels};
use super::image::RawImage;

/// The metadata record holding the episode summary.
pub const SUMMARY_METADATA: &str = "flowrt.episode";

/// Recording failed; the recorder reports it and keeps draining its subscriptions.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The file could not be created.
    #[error("cannot create {path}: {source}; check that recorder.directory exists and is writable")]
    Create {
        /// The episode file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// Writing failed (a full disk, typically).
    #[error(
        "cannot write {path}: {}; is the disk full? free space in {dir} (df -h {dir}) or point recorder.directory at a larger disk (and restart flowrt-recorder); meanwhile it tries a new file with backoff",
        os_error(.source)
    )]
    Write {
        /// The episode file.
        path: PathBuf,
        /// The directory, for the hint.
        dir: String,
        /// mcap's error.
        source: mcap::McapError,
    },
    /// A message for a channel the file was not created with (a bug in the caller).
    #[error("cannot write {topic} into {path}: the file was created without that channel")]
    Undeclared {
        /// The episode file.
        path: PathBuf,
        /// The channel's topic.
        topic: &'static str,
    },
}

/// The channels of an episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Channel {
    /// `/frames/agent` (foxglove.RawImage rgb8, or foxglove.CompressedImage / CompressedVideo
    /// by `recorder.agent`).
    FramesAgent,
    /// `/frames/hand` (as `/frames/agent`, by `recorder.hand`).
    FramesHand,
    /// `/world/masks` (foxglove.RawImage, mono8 labels).
    WorldMasks,
    /// `/flow` (foxglove.RawImage, mono8, the h_f masks stacked vertically).
    Flow,
    /// `/flow/annotations` (foxglove.ImageAnnotations: the masks' outlines over the agent view).
    FlowAnnotations,
    /// `/actions` (JSON flowrt.ActionChunk).
    Actions,
    /// `/robot/state` (JSON flowrt.RobotState).
    RobotState,
    /// `/tf` (foxglove.FrameTransform: `base` to `tcp` and to `tcp_target`, at `recorder.tf_hz`).
    Tf,
    /// `/servo/events` (JSON flowrt.ServoEvent).
    ServoEvents,
    /// `/infer/request` (JSON flowrt.InferRequest).
    InferRequest,
}

impl Channel {
    /// Every channel.
    pub const ALL: [Channel; 10] = [
        Channel::FramesAgent,
        Channel::FramesHand,
        Channel::WorldMasks,
        Channel::Flow,
        Channel::FlowAnnotations,
        Channel::Actions,
        Channel::RobotState,
        Channel::Tf,
        Channel::ServoEvents,
        Channel::InferRequest,
    ];

    /// The MCAP topic.
    pub const fn topic(self) -> &'static str {
        match self {
            Channel::FramesAgent => "/frames/agent",
            Channel::FramesHand => "/frames/hand",
            Channel::WorldMasks => "/world/masks",
            Channel::Flow => "/flow",
            Channel::FlowAnnotations => "/flow/annotations",
            Channel::Actions => "/actions",
            Channel::RobotState => "/robot/state",
            Channel::Tf => "/tf",
            Channel::ServoEvents => "/servo/events",
            Channel::InferRequest => "/infer/request",
        }
    }

    /// The channel of `topic`.
    pub fn of_topic(topic: &str) -> Option<Channel> {
        Channel::ALL.into_iter().find(|c| c.topic() == topic)
    }

    /// The JSON schema name, for JSON channels.
    pub(crate) const fn json_schema(self) -> Option<&'static str> {
        match self {
            Channel::Actions => Some("flowrt.ActionChunk"),
            Channel::RobotState => Some("flowrt.RobotState"),
            Channel::ServoEvents => Some("flowrt.ServoEvent"),
            Channel::InferRequest => Some("flowrt.InferRequest"),
            _ => None,
        }
    }
}

/// Maps CLOCK_MONOTONIC to Unix time, so MCAP timestamps read as wall-clock time in Foxglove
/// while every message keeps its monotonic fields.
#[derive(Debug, Clone, Copy)]
pub struct UnixClock {
    offset_ns: i128,
}

impl UnixClock {
    /// Samples both clocks now.
    pub fn now() -> Self {
        let unix = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as i128);
        Self {
            offset_ns: unix - i128::from(flowrt_runtime::time::now_ns()),
        }
    }

    /// A monotonic time as Unix ns.
    pub fn unix_ns(&self, monotonic_ns: u64) -> u64 {
        (i128::from(monotonic_ns) + self.offset_ns).max(0) as u64
    }
}

/// An episode being written.
pub struct EpisodeWriter {
    writer: mcap::Writer<BufWriter<File>>,
    path: PathBuf,
    ids: BTreeMap<Channel, u16>,
    sequence: u32,
    counts: BTreeMap<Channel, u64>,
    clock: UnixClock,
    buf: Vec<u8>,
}

impl EpisodeWriter {
    /// Creates `path` with every channel declared as [`Settings::default`] records them (raw
    /// cameras): what tools that write frames themselves use.
    pub fn create(
        path: &Path,
        compression: rt_config::Compression,
        chunk_kib: u32,
    ) -> Result<Self, RecordError> {
        Self::create_with(
            path,
            compression,
            chunk_kib,
            &channels(&Settings::default()),
        )
    }

    /// Creates `path` with `channels` declared (from [`channels`]).
    pub fn create_with(
        path: &Path,
        compression: rt_config::Compression,
        chunk_kib: u32,
        channels: &[(Channel, ChannelSpec)],
    ) -> Result<Self, RecordError> {
        let create = |source| RecordError::Create {
            path: path.to_owned(),
            source,
        };
        let file = File::create(path).map_err(create)?;
        let compression = match compression {
            rt_config::Compression::Lz4 => Some(mcap::Compression::Lz4),
            rt_config::Compression::Zstd => Some(mcap::Compression::Zstd),
            rt_config::Compression::None => None,
        };
        let write_err = |source| RecordError::Write {
            path: path.to_owned(),
            dir: dir_of(path),
            source,
        };
        let mut writer = mcap::WriteOptions::new()
            .compression(compression)
            .chunk_size(Some(u64::from(chunk_kib) * 1024))
            .profile("")
            .library(concat!("flowrt ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(write_err)?;
        let mut schema_ids: BTreeMap<&str, u16> = BTreeMap::new();
        let mut ids = BTreeMap::new();
        for (channel, spec) in channels {
            let schema = match schema_ids.get(spec.schema_name.as_str()) {
                Some(id) => *id,
                None => {
                    let id = writer
                        .add_schema(&spec.schema_name, &spec.schema_encoding, &spec.schema_data)
                        .map_err(write_err)?;
                    schema_ids.insert(&spec.schema_name, id);
                    id
                }
            };
            let id = writer
                .add_channel(schema, spec.topic, spec.message_encoding, &BTreeMap::new())
                .map_err(write_err)?;
            ids.insert(*channel, id);
        }
        Ok(Self {
            writer,
            path: path.to_owned(),
            ids,
            sequence: 0,
            counts: BTreeMap::new(),
            clock: UnixClock::now(),
            buf: Vec::new(),
        })
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Messages written per channel.
    pub fn counts(&self) -> &BTreeMap<Channel, u64> {
        &self.counts
    }

    fn write_buf(
        &mut self,
        channel: Channel,
        log_ns: u64,
        publish_ns: u64,
    ) -> Result<(), RecordError> {
        let (log, publish) = (self.clock.unix_ns(log_ns), self.clock.unix_ns(publish_ns));
        let buf = std::mem::take(&mut self.buf);
        let written = self.write_bytes(channel, &buf, log, publish);
        self.buf = buf;
        written
    }

    fn write_bytes(
        &mut self,
        channel: Channel,
        data: &[u8],
        log_unix_ns: u64,
        publish_unix_ns: u64,
    ) -> Result<(), RecordError> {
        let write_err = |source| RecordError::Write {
            path: self.path.clone(),
            dir: dir_of(&self.path),
            source,
        };
        let Some(&channel_id) = self.ids.get(&channel) else {
            return Err(RecordError::Undeclared {
                path: self.path.clone(),
                topic: channel.topic(),
            });
        };
        self.sequence = self.sequence.wrapping_add(1);
        let header = MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time: log_unix_ns,
            publish_time: publish_unix_ns,
        };
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(write_err)?;
        *self.counts.entry(channel).or_default() += 1;
        Ok(())
    }

    /// Writes one message of an [`Encoder`](super::encode::Encoder) (its times already Unix ns).
    pub fn write_message(&mut self, message: &Message<'_>) -> Result<(), RecordError> {
        self.write_bytes(
            message.channel,
            message.data,
            message.log_unix_ns,
            message.publish_unix_ns,
        )
    }

    /// Closes the open chunk and writes everything out to the OS, so that a process killed after
    /// this loses nothing written before it.
    pub fn flush(&mut self) -> Result<(), RecordError> {
        self.writer.flush().map_err(|source| RecordError::Write {
            path: self.path.clone(),
            dir: dir_of(&self.path),
            source,
        })
    }

    /// Writes an image channel; `stamp_ns` is its capture (or observation) time.
    pub fn write_image(
        &mut self,
        channel: Channel,
        image: RawImage<'_>,
        log_ns: u64,
        stamp_ns: u64,
    ) -> Result<(), RecordError> {
        RawImage {
            stamp_unix_ns: self.clock.unix_ns(stamp_ns),
            ..image
        }
        .encode_into(&mut self.buf);
        self.write_buf(channel, log_ns, stamp_ns)
    }

    /// Writes a JSON channel.
    pub fn write_json<T: Serialize>(
        &mut self,
        channel: Channel,
        value: &T,
        log_ns: u64,
        publish_ns: u64,
    ) -> Result<(), RecordError> {
        self.buf.clear();
        // Serialising plain structs of numbers into a Vec cannot fail.
        let _ = serde_json::to_writer(&mut self.buf, value);
        self.write_buf(channel, log_ns, publish_ns)
    }

    /// Writes the summary and the index, and closes the file.
    pub fn finish(mut self, summary: &BTreeMap<String, String>) -> Result<PathBuf, RecordError> {
        let write_err = |path: &Path, source| RecordError::Write {
            path: path.to_owned(),
            dir: dir_of(path),
            source,
        };
        let metadata = mcap::records::Metadata {
            name: SUMMARY_METADATA.to_owned(),
            metadata: summary.clone(),
        };
        self.writer
            .write_metadata(&metadata)
            .map_err(|e| write_err(&self.path, e))?;
        self.writer.finish().map_err(|e| write_err(&self.path, e))?;
        Ok(self.path)
    }
}

/// The OS error behind an mcap error (mcap's own text for I/O is "I/O error from writing, or
/// reading a compression stream", which hides ENOSPC), or mcap's text where there is none.
fn os_error(e: &mcap::McapError) -> String {
    let mut cause: Option<&(dyn std::error::Error + 'static)> = Some(e);
    while let Some(c) = cause {
        if let Some(io) = c.downcast_ref::<std::io::Error>() {
            return io.to_string();
        }
        cause = c.source();
    }
    e.to_string()
}

fn dir_of(path: &Path) -> String {
    path.parent()
        .map_or_else(|| ".".to_owned(), |p| p.display().to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_write_error_names_the_file_the_os_error_and_the_fix() {
        let e = RecordError::Write {
            path: PathBuf::from("/rec/episode-1.mcap"),
            dir: "/rec".to_owned(),
            source: mcap::McapError::Io(std::io::Error::from_raw_os_error(libc::ENOSPC)),
        };
        let text = e.to_string();
        assert!(
            text.starts_with("cannot write /rec/episode-1.mcap: No space left on device")
                && text.contains("df -h /rec")
                && text.contains("recorder.directory"),
            "{text}"
        );
    }
}
