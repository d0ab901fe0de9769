//! Reading image channels back whatever their encoding: `foxglove.RawImage` as it is,
//! `foxglove.CompressedImage` (JPEG) and `foxglove.CompressedVideo` (H.264) decoded to rgb8, so
//! the dataset loader, the camera's replay and the tools see the same frames from a raw or a
//! compressed recording.
//!
//! ```
//! use flowrt_episode::decode::FrameDecoder;
//! let decoder = FrameDecoder::new();
//! assert!(FrameDecoder::is_image_schema("foxglove.CompressedVideo"));
//! # drop(decoder);
//! ```

use std::borrow::Cow;
use std::collections::BTreeMap;

use foxglove::Decode;
use foxglove::messages::{CompressedImage, CompressedVideo, RawImage};

use super::{compressed, h264};

/// An image message could not be decoded.
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    /// The channel's schema is not an image one.
    #[error(
        "{topic} holds {schema} messages, not images (foxglove.RawImage, CompressedImage or CompressedVideo)"
    )]
    NotAnImage {
        /// The topic.
        topic: String,
        /// Its schema name.
        schema: String,
    },
    /// The bytes are not the schema's protobuf.
    #[error("{topic}: a message is not a {schema}: {reason}")]
    Protobuf {
        /// The topic.
        topic: String,
        /// Its schema name.
        schema: &'static str,
        /// prost's error.
        reason: String,
    },
    /// A compressed format flowrt does not decode.
    #[error("{topic}: format {format:?} is not decoded (flowrt reads jpeg images and h264 video)")]
    Format {
        /// The topic.
        topic: String,
        /// The message's format.
        format: String,
    },
    /// The JPEG is damaged.
    #[error("{topic}: {source}")]
    Jpeg {
        /// The topic.
        topic: String,
        /// The decoder's error.
        source: compressed::JpegError,
    },
    /// The H.264 stream is damaged.
    #[error("{topic}: {source}")]
    Video {
        /// The topic.
        topic: String,
        /// The decoder's error.
        source: h264::VideoError,
    },
}

/// One topic's H.264 stream being decoded.
struct Stream {
    decoder: h264::Decoder,
    /// A keyframe has been seen: delta frames before it cannot be decoded.
    started: bool,
}

/// Decodes the image messages of a recording, keeping one H.264 decoder per video topic, so
/// messages must come in file order per topic.
#[derive(Default)]
pub struct FrameDecoder {
    video: BTreeMap<String, Stream>,
}

fn rgb8(
    timestamp: Option<foxglove::messages::Timestamp>,
    frame_id: String,
    (width, height, data): (u32, u32, Vec<u8>),
) -> RawImage {
    RawImage {
        timestamp,
        frame_id,
        width,
        height,
        encoding: "rgb8".to_owned(),
        step: width * 3,
        data: data.into(),
    }
}

impl FrameDecoder {
    /// A decoder with no stream started.
    pub fn new() -> Self {
        Self::default()
    }

    /// Whether messages of `schema` are images this decoder reads.
    pub fn is_image_schema(schema: &str) -> bool {
        matches!(
            schema,
            "foxglove.RawImage" | "foxglove.CompressedImage" | "foxglove.CompressedVideo"
        )
    }

    /// The image of `message`, as recorded (RawImage) or decoded to rgb8; `None` for an H.264
    /// frame that cannot be shown yet (a delta frame before its topic's first keyframe, as at
    /// the start of a trimmed recording).
    pub fn decode(&mut self, message: &mcap::Message<'_>) -> Result<Option<RawImage>, DecodeError> {
        let topic = &message.channel.topic;
        let schema = message
            .channel
            .schema
            .as_ref()
            .map_or("", |s| s.name.as_str());
        let proto = |schema: &'static str| {
            move |e: prost_error::Error| DecodeError::Protobuf {
                topic: topic.clone(),
                schema,
                reason: e.to_string(),
            }
        };
        match schema {
            "foxglove.RawImage" => RawImage::decode(&message.data[..])
                .map(Some)
                .map_err(proto("foxglove.RawImage")),
            "foxglove.CompressedImage" => {
                let m = CompressedImage::decode(&message.data[..])
                    .map_err(proto("foxglove.CompressedImage"))?;
                if m.format != "jpeg" {
                    return Err(DecodeError::Format {
                        topic: topic.clone(),
                        format: m.format,
                    });
                }
                let pixels =
                    compressed::jpeg_decode(&m.data).map_err(|source| DecodeError::Jpeg {
                        topic: topic.clone(),
                        source,
                    })?;
                Ok(Some(rgb8(m.timestamp, m.frame_id, pixels)))
            }
            "foxglove.CompressedVideo" => {
                let m = CompressedVideo::decode(&message.data[..])
                    .map_err(proto("foxglove.CompressedVideo"))?;
                if m.format != "h264" {
                    return Err(DecodeError::Format {
                        topic: topic.clone(),
                        format: m.format,
                    });
                }
                let video = |source| DecodeError::Video {
                    topic: topic.clone(),
                    source,
                };
                let stream = match self.video.get_mut(topic) {
                    Some(s) => s,
                    None => {
                        let decoder = h264::Decoder::new().map_err(video)?;
                        self.video.entry(topic.clone()).or_insert(Stream {
                            decoder,
                            started: false,
                        })
                    }
                };
                if !stream.started {
                    // 5: an IDR slice; decoding starts at one (it carries SPS/PPS before it).
                    if !h264::nal_units(&m.data).any(|n| h264::nal_type(n) == 5) {
                        return Ok(None);
                    }
                    stream.started = true;
                }
                Ok(stream
                    .decoder
                    .decode(&m.data)
                    .map_err(video)?
                    .map(|f| rgb8(m.timestamp, m.frame_id, (f.width, f.height, f.data))))
            }
            other => Err(DecodeError::NotAnImage {
                topic: topic.clone(),
                schema: other.to_owned(),
            }),
        }
    }

    /// [`FrameDecoder::decode`] as `foxglove.RawImage` protobuf bytes: the message's own when it
    /// is one (no copy), re-encoded when it was compressed.
    pub fn raw_bytes<'m>(
        &mut self,
        message: &'m mcap::Message<'_>,
    ) -> Result<Option<Cow<'m, [u8]>>, DecodeError> {
        let schema = message.channel.schema.as_ref().map(|s| s.name.as_str());
        if schema == Some("foxglove.RawImage") {
            return Ok(Some(Cow::Borrowed(&message.data[..])));
        }
        Ok(self.decode(message)?.map(|image| {
            let stamp = image.timestamp.map_or(0, |t| {
                u64::from(t.sec()) * 1_000_000_000 + u64::from(t.nsec())
            });
            let mut out = Vec::new();
            super::RawImage {
                stamp_unix_ns: stamp,
                frame_id: &image.frame_id,
                width: image.width,
                height: image.height,
                encoding: &image.encoding,
                step: image.step,
                data: &image.data,
            }
            .encode_into(&mut out);
            Cow::Owned(out)
        }))
    }
}

/// prost's decode error, as foxglove's `Decode` returns it.
mod prost_error {
    pub type Error = <foxglove::messages::RawImage as foxglove::Decode>::Error;
}
