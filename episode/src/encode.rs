//! The messages of a deployment as MCAP (or any foxglove sink) carries them, independent of the
//! sink: [`channels`] declares the topics and schemas, an [`Encoder`] turns each bus sample into
//! zero or more encoded messages. The recorder writes them into episodes ([`EpisodeWriter`]); a
//! live Foxglove WebSocket server logs the same bytes to its channels, so one layout
//! (`docs/foxglove/flowrt.json`) serves both.
//!
//! ```
//! use flowrt_episode::encode::{Encoder, Settings, channels};
//! use flowrt_episode::Channel;
//! use flowrt_runtime::msg::RobotState;
//!
//! let settings = Settings::default();
//! // Declare these on the sink once.
//! let specs = channels(&settings);
//! assert!(specs.iter().any(|(c, s)| *c == Channel::Tf && s.schema_name == "foxglove.FrameTransform"));
//! let mut encoder = Encoder::new(&settings)?;
//! let state = RobotState { host_ns: 1_000_000_000, ..RobotState::default() };
//! // The JSON state, then the measured and commanded TCP transforms (the first /tf is due).
//! let topics: Vec<&str> = encoder
//!     .state(&state, state.host_ns, state.host_ns)
//!     .map(|m| m.channel.topic())
//!     .collect();
//! assert_eq!(topics, ["/robot/state", "/tf", "/tf"]);
//! # Ok::<(), flowrt_episode::encode::EncodeError>(())
//! ```
//!
//! [`EpisodeWriter`]: super::EpisodeWriter

use std::borrow::Cow;
use std::ops::Range;

use flowrt_runtime::msg::{self, FlowEncoding, FlowHeader, FrameHeader};
use rt_config::CameraEncoding;
use serde::Serialize;

use super::write::{Channel, UnixClock};
use super::{annotate, compressed, h264, image, json, transform};

/// One channel as a sink declares it.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelSpec {
    /// The topic, e.g. `/frames/agent`.
    pub topic: &'static str,
    /// The schema name, e.g. `foxglove.RawImage`, `flowrt.RobotState`.
    pub schema_name: String,
    /// `protobuf` (a FileDescriptorSet) or `jsonschema`.
    pub schema_encoding: String,
    /// The schema itself.
    pub schema_data: Cow<'static, [u8]>,
    /// `protobuf` or `json`.
    pub message_encoding: &'static str,
}

/// What decides the channels and their bytes: the `[recorder]` keys and the cameras' rates.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// `/frames/agent`'s encoding.
    pub agent: CameraEncoding,
    /// `/frames/hand`'s encoding.
    pub hand: CameraEncoding,
    /// Encode every Nth frame of each camera and of the world's labels (by the frame's `seq`).
    pub frame_every: u32,
    /// Frames per second the cameras publish (before `frame_every`), for H.264 rate control.
    pub camera_fps: f64,
    /// JPEG quality, 1..=100.
    pub jpeg_quality: u8,
    /// H.264 target bit rate per camera, bit/s.
    pub h264_bitrate_bps: u32,
    /// A keyframe at least this often, s.
    pub h264_keyframe_s: f64,
    /// `/tf` rate, Hz (0: none).
    pub tf_hz: f64,
    /// The agent view's size, px, until a frame says otherwise (scales the flow's outlines).
    pub agent_size: (u32, u32),
}

impl Default for Settings {
    /// Raw cameras, every frame, 30 fps 640x480, `/tf` at 50 Hz: the config's defaults but
    /// `frame_every`.
    fn default() -> Self {
        Self {
            agent: CameraEncoding::Raw,
            hand: CameraEncoding::Raw,
            frame_every: 1,
            camera_fps: 30.0,
            jpeg_quality: 90,
            h264_bitrate_bps: 4_000_000,
            h264_keyframe_s: 1.0,
            tf_hz: 50.0,
            agent_size: (640, 480),
        }
    }
}

impl Settings {
    /// The settings of a deployment: `[recorder]` and `[cameras]`.
    pub fn from_config(cfg: &rt_config::Config) -> Self {
        let r = &cfg.recorder;
        Self {
            agent: r.agent,
            hand: r.hand,
            frame_every: r.frame_every.max(1),
            camera_fps: f64::from(cfg.cameras.agent.fps.max(1)),
            jpeg_quality: r.jpeg_quality,
            h264_bitrate_bps: r.h264_kbps.saturating_mul(1000),
            h264_keyframe_s: r.h264_keyframe_s,
            tf_hz: r.tf_hz,
            agent_size: (cfg.cameras.agent.width, cfg.cameras.agent.height),
        }
    }

    /// The encoding of a camera channel (None for other channels).
    pub fn camera(&self, channel: Channel) -> Option<CameraEncoding> {
        match channel {
            Channel::FramesAgent => Some(self.agent),
            Channel::FramesHand => Some(self.hand),
            _ => None,
        }
    }

    /// The rate of the encoded frames of one camera, Hz.
    pub fn encoded_fps(&self) -> f64 {
        self.camera_fps / f64::from(self.frame_every.max(1))
    }

    /// `/tf` is published only when its rate is above zero.
    fn has_tf(&self) -> bool {
        self.tf_hz > 0.0
    }
}

/// Every channel the settings record, in [`Channel::ALL`] order (no `/tf` when `tf_hz` is 0).
pub fn channels(settings: &Settings) -> Vec<(Channel, ChannelSpec)> {
    let proto = |channel: Channel, (name, encoding, data): (String, String, Cow<'static, [u8]>)| {
        (
            channel,
            ChannelSpec {
                topic: channel.topic(),
                schema_name: name,
                schema_encoding: encoding,
                schema_data: data,
                message_encoding: "protobuf",
            },
        )
    };
    let schemas = json::schemas();
    let json_spec = |channel: Channel| {
        let name = channel.json_schema()?;
        let text = &schemas.iter().find(|(n, _)| *n == name)?.1;
        Some((
            channel,
            ChannelSpec {
                topic: channel.topic(),
                schema_name: name.to_owned(),
                schema_encoding: "jsonschema".to_owned(),
                schema_data: Cow::Owned(text.clone().into_bytes()),
                message_encoding: "json",
            },
        ))
    };
    Channel::ALL
        .into_iter()
        .filter(|c| *c != Channel::Tf || settings.has_tf())
        .map(|channel| match channel {
            Channel::FramesAgent | Channel::FramesHand => {
                let schema = match settings.camera(channel) {
                    Some(CameraEncoding::Jpeg) => compressed::image_schema(),
                    Some(CameraEncoding::H264) => compressed::video_schema(),
                    _ => image::schema(),
                };
                proto(channel, schema)
            }
            Channel::WorldMasks | Channel::Flow => proto(channel, image::schema()),
            Channel::FlowAnnotations => proto(channel, annotate::schema()),
            Channel::Tf => proto(channel, transform::schema()),
            json => json_spec(json).expect("every other channel is a JSON one with a schema"),
        })
        .collect()
}

/// A sample could not be encoded; the sample is dropped, the encoder stays usable.
#[derive(Debug, thiserror::Error)]
pub enum EncodeError {
    /// The frame's header and payload disagree, or the format is not one the channel takes.
    #[error("{topic}: {reason}")]
    Frame {
        /// The channel's topic.
        topic: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// JPEG encoding failed.
    #[error("{topic}: {source}")]
    Jpeg {
        /// The channel's topic.
        topic: &'static str,
        /// The encoder's error.
        source: compressed::JpegError,
    },
    /// H.264 encoding failed (or the encoder could not be created for the frame's size).
    #[error("{topic}: {source}")]
    Video {
        /// The channel's topic.
        topic: &'static str,
        /// The encoder's error.
        source: h264::VideoError,
    },
}

/// One encoded message for the sink.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Message<'a> {
    /// Its channel (declared by [`channels`]).
    pub channel: Channel,
    /// The encoded bytes.
    pub data: &'a [u8],
    /// When the sink received the sample, ns since the Unix epoch (MCAP `log_time`).
    pub log_unix_ns: u64,
    /// When the sample was published, or captured for images, ns since the Unix epoch (MCAP
    /// `publish_time`; the WebSocket's message time).
    pub publish_unix_ns: u64,
}

/// The messages one sample encoded to, borrowed from the [`Encoder`] until its next call.
#[derive(Debug, Clone)]
pub struct Messages<'a> {
    buf: &'a [u8],
    items: std::slice::Iter<'a, Item>,
}

impl<'a> Iterator for Messages<'a> {
    type Item = Message<'a>;

    fn next(&mut self) -> Option<Message<'a>> {
        let item = self.items.next()?;
        Some(Message {
            channel: item.channel,
            data: &self.buf[item.range.clone()],
            log_unix_ns: item.log_unix_ns,
            publish_unix_ns: item.publish_unix_ns,
        })
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        self.items.size_hint()
    }
}

impl ExactSizeIterator for Messages<'_> {}

#[derive(Debug, Clone)]
struct Item {
    channel: Channel,
    range: Range<usize>,
    log_unix_ns: u64,
    publish_unix_ns: u64,
}

/// One camera's H.264 stream.
struct Video {
    encoder: h264::Encoder,
    /// The next frame must be a keyframe (a new episode or a new viewer).
    keyframe_next: bool,
}

/// Turns bus samples into the encoded messages of [`channels`]: holds the per-camera H.264
/// encoders, the reused buffers, the `/tf` decimation and the [`UnixClock`].
///
/// It allocates only to grow its buffers (and once per flow message for the outlines); JPEG and
/// H.264 run on the caller's thread, which must not be a publisher's.
pub struct Encoder {
    settings: Settings,
    clock: UnixClock,
    /// The sample's messages, one after another.
    buf: Vec<u8>,
    items: Vec<Item>,
    /// One message being built.
    scratch: Vec<u8>,
    /// A frame's pixels repacked without row padding, or a JPEG / an access unit.
    pixels: Vec<u8>,
    coded: Vec<u8>,
    video: [Option<Video>; 2],
    /// `host_ns` of the last robot state that produced `/tf`.
    last_tf_ns: Option<u64>,
    agent_size: (u32, u32),
}

impl Encoder {
    /// An encoder for `settings`, its clock sampled now.
    pub fn new(settings: &Settings) -> Result<Self, EncodeError> {
        Ok(Self {
            settings: settings.clone(),
            clock: UnixClock::now(),
            buf: Vec::new(),
            items: Vec::new(),
            scratch: Vec::new(),
            pixels: Vec::new(),
            coded: Vec::new(),
            video: [None, None],
            last_tf_ns: None,
            agent_size: settings.agent_size,
        })
    }

    /// The settings it encodes with.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// The clock that maps the samples' monotonic times to Unix time.
    pub fn clock(&self) -> UnixClock {
        self.clock
    }

    /// Makes the next frame of each H.264 camera a keyframe and the next robot state emit
    /// `/tf`: call it when a new file starts or a new viewer subscribes.
    pub fn restart(&mut self) {
        for v in self.video.iter_mut().flatten() {
            v.keyframe_next = true;
        }
        self.last_tf_ns = None;
    }

    /// Whether a frame with this header is encoded (every `frame_every`th by `seq`); the
    /// others give no message from [`Encoder::frame`].
    pub fn keeps(&self, header: &FrameHeader) -> bool {
        header
            .seq
            .is_multiple_of(u64::from(self.settings.frame_every.max(1)))
    }

    fn begin(&mut self) {
        self.buf.clear();
        self.items.clear();
    }

    /// Appends `scratch` as one message.
    fn push(&mut self, channel: Channel, log_ns: u64, publish_ns: u64) {
        let start = self.buf.len();
        self.buf.extend_from_slice(&self.scratch);
        self.items.push(Item {
            channel,
            range: start..self.buf.len(),
            log_unix_ns: self.clock.unix_ns(log_ns),
            publish_unix_ns: self.clock.unix_ns(publish_ns),
        });
    }

    fn messages(&self) -> Messages<'_> {
        Messages {
            buf: &self.buf,
            items: self.items.iter(),
        }
    }

    /// A frame of `/frames/agent`, `/frames/hand` (rgb8) or `/world/masks` (label8), in the
    /// channel's encoding, stamped with its capture time; `received_ns` is when the sink got it
    /// (all CLOCK_MONOTONIC). Nothing for a frame [`Encoder::keeps`] skips.
    pub fn frame(
        &mut self,
        channel: Channel,
        header: &FrameHeader,
        pixels: &[u8],
        received_ns: u64,
    ) -> Result<Messages<'_>, EncodeError> {
        self.begin();
        if !self.keeps(header) {
            return Ok(self.messages());
        }
        let topic = channel.topic();
        let bad = |reason: String| EncodeError::Frame { topic, reason };
        let (frame_id, encoding, bpp) = match channel {
            Channel::FramesAgent => ("agent", "rgb8", 3),
            Channel::FramesHand => ("hand", "rgb8", 3),
            Channel::WorldMasks => ("agent_labels", "mono8", 1),
            other => return Err(bad(format!("{} carries no camera frames", other.topic()))),
        };
        let (w, h, step) = (header.width, header.height, header.stride_bytes);
        if (step as usize) < w as usize * bpp || pixels.len() < step as usize * h as usize {
            return Err(bad(format!(
                "a {w}x{h} frame with {step} bytes per row does not fit its {} bytes",
                pixels.len()
            )));
        }
        if channel == Channel::FramesAgent {
            self.agent_size = (w, h);
        }
        let stamp = self.clock.unix_ns(header.capture_ns);
        match self.settings.camera(channel).unwrap_or(CameraEncoding::Raw) {
            CameraEncoding::Raw => image::RawImage {
                stamp_unix_ns: stamp,
                frame_id,
                width: w,
                height: h,
                encoding,
                step,
                data: &pixels[..step as usize * h as usize],
            }
            .encode_into(&mut self.scratch),
            CameraEncoding::Jpeg => {
                let rgb = tight(
                    &mut self.pixels,
                    pixels,
                    w as usize * 3,
                    step as usize,
                    h as usize,
                );
                compressed::jpeg_encode(rgb, w, h, self.settings.jpeg_quality, &mut self.coded)
                    .map_err(|source| EncodeError::Jpeg { topic, source })?;
                compressed::encode_image(&mut self.scratch, stamp, frame_id, "jpeg", &self.coded);
            }
            CameraEncoding::H264 => {
                let slot = usize::from(channel == Channel::FramesHand);
                let video_err = |source| EncodeError::Video { topic, source };
                if self.video[slot]
                    .as_ref()
                    .is_none_or(|v| (v.encoder.width(), v.encoder.height()) != (w, h))
                {
                    let fps = self.settings.encoded_fps();
                    let mut encoder = h264::Encoder::new(w, h, fps, self.settings.h264_bitrate_bps)
                        .map_err(video_err)?;
                    let gop = (fps * self.settings.h264_keyframe_s).round().max(1.0) as u32;
                    encoder.set_gop(gop).map_err(video_err)?;
                    self.video[slot] = Some(Video {
                        encoder,
                        keyframe_next: true,
                    });
                }
                let rgb = tight(
                    &mut self.pixels,
                    pixels,
                    w as usize * 3,
                    step as usize,
                    h as usize,
                );
                let video = self.video[slot].as_mut().expect("created above");
                video
                    .encoder
                    .encode(rgb, video.keyframe_next, &mut self.coded)
                    .map_err(video_err)?;
                video.keyframe_next = false;
                compressed::encode_video(&mut self.scratch, stamp, frame_id, "h264", &self.coded);
            }
        }
        self.push(channel, received_ns, header.capture_ns);
        Ok(self.messages())
    }

    /// A predicted flow: `/flow` (the h_f masks stacked vertically, mono8) and
    /// `/flow/annotations` (their outlines over the agent view), stamped with `t_obs`.
    pub fn flow(&mut self, header: &FlowHeader, masks: &[u8], received_ns: u64) -> Messages<'_> {
        self.begin();
        let stamp = self.clock.unix_ns(header.t_obs_ns);
        let len =
            (header.width as usize * header.height as usize * header.h_f as usize).min(masks.len());
        image::RawImage {
            stamp_unix_ns: stamp,
            frame_id: "flow",
            width: header.width,
            height: header.height * header.h_f,
            encoding: "mono8",
            step: header.width,
            data: &masks[..len],
        }
        .encode_into(&mut self.scratch);
        self.push(Channel::Flow, received_ns, header.t_obs_ns);
        let threshold = match FlowEncoding::try_from(header.encoding) {
            Ok(FlowEncoding::Probability8) => 128,
            _ => 1,
        };
        annotate::encode(
            &mut self.scratch,
            &annotate::Flow {
                stamp_unix_ns: stamp,
                h_f: header.h_f,
                width: header.width,
                height: header.height,
                masks: &masks[..len],
                threshold,
                frame: self.agent_size,
            },
        );
        self.push(Channel::FlowAnnotations, received_ns, header.t_obs_ns);
        self.messages()
    }

    fn json<T: Serialize>(
        &mut self,
        channel: Channel,
        value: &T,
        publish_ns: u64,
        received_ns: u64,
    ) {
        self.scratch.clear();
        // Serialising plain structs of numbers into a Vec cannot fail.
        let _ = serde_json::to_writer(&mut self.scratch, value);
        self.push(channel, received_ns, publish_ns);
    }

    /// A robot state: `/robot/state`, then, when `1/tf_hz` has passed since the last (by
    /// `host_ns`), `/tf` of the measured TCP (`tcp`) and the commanded one (`tcp_target`) in
    /// `base`, stamped with `host_ns`.
    pub fn state(
        &mut self,
        s: &msg::RobotState,
        publish_ns: u64,
        received_ns: u64,
    ) -> Messages<'_> {
        self.begin();
        self.json(
            Channel::RobotState,
            &json::RobotState::from(s),
            publish_ns,
            received_ns,
        );
        if self.settings.has_tf() {
            let period_ns = (1e9 / self.settings.tf_hz) as u64;
            // Half a servo tick of slack, so 50 Hz from 500 Hz is every 10th state, not 11th.
            let due = self.last_tf_ns.is_none_or(|last| {
                s.host_ns.saturating_sub(last) + 1_000_000 > period_ns || s.host_ns < last
            });
            if due {
                self.last_tf_ns = Some(s.host_ns);
                let stamp = self.clock.unix_ns(s.host_ns);
                transform::encode(&mut self.scratch, stamp, transform::TCP_FRAME, &s.tcp_pose);
                self.push(Channel::Tf, received_ns, s.host_ns);
                transform::encode(
                    &mut self.scratch,
                    stamp,
                    transform::TCP_TARGET_FRAME,
                    &s.target_pose,
                );
                self.push(Channel::Tf, received_ns, s.host_ns);
            }
        }
        self.messages()
    }

    /// A sample that is one JSON message on `channel`.
    fn single<T: Serialize>(
        &mut self,
        channel: Channel,
        value: &T,
        publish_ns: u64,
        received_ns: u64,
    ) -> Messages<'_> {
        self.begin();
        self.json(channel, value, publish_ns, received_ns);
        self.messages()
    }

    /// An action chunk: `/actions`.
    pub fn chunk(
        &mut self,
        c: &msg::ActionChunk,
        publish_ns: u64,
        received_ns: u64,
    ) -> Messages<'_> {
        self.single(
            Channel::Actions,
            &json::ActionChunk::from(c),
            publish_ns,
            received_ns,
        )
    }

    /// A servo event: `/servo/events`.
    pub fn event(
        &mut self,
        e: &msg::ServoEvent,
        publish_ns: u64,
        received_ns: u64,
    ) -> Messages<'_> {
        self.single(
            Channel::ServoEvents,
            &json::ServoEvent::from(e),
            publish_ns,
            received_ns,
        )
    }

    /// An inference request: `/infer/request`.
    pub fn request(
        &mut self,
        r: &msg::InferRequest,
        publish_ns: u64,
        received_ns: u64,
    ) -> Messages<'_> {
        self.single(
            Channel::InferRequest,
            &json::InferRequest::from(r),
            publish_ns,
            received_ns,
        )
    }
}

/// `pixels` without row padding: itself when tight, else repacked into `buf`.
fn tight<'a>(
    buf: &'a mut Vec<u8>,
    pixels: &'a [u8],
    row: usize,
    step: usize,
    rows: usize,
) -> &'a [u8] {
    if row == step {
        return &pixels[..row * rows];
    }
    buf.clear();
    for r in 0..rows {
        buf.extend_from_slice(&pixels[r * step..r * step + row]);
    }
    buf
}

#[cfg(test)]
mod tests;
