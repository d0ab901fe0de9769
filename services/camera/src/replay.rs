//! The replay backend: a recorded episode's frames at their original timing.
//!
//! `[cameras.<name>] device` names either an MCAP episode of flowrt-recorder (a `.mcap` file:
//! the camera's `/frames/<name>` channel of `foxglove.RawImage` rgb8 frames, or JPEG / H.264
//! frames as `[recorder]` may record them, decoded to rgb8; timed by their
//! publish times, which are the capture times; decoded into memory when opened, so meant for
//! episodes of seconds to minutes), or a directory.
//!
//! A directory recording of one camera (`[cameras.<name>] device`) holding `index.tsv` and
//! one file per frame. `index.tsv` has a header line `capture_ns<TAB>file`, then one line per
//! frame in capture order: the capture time in CLOCK_MONOTONIC ns (strictly increasing) and the
//! frame's file name, relative to the directory. Each frame file is raw RGB8, rows top to bottom,
//! exactly `width * height * 3` bytes of the camera's configured size. Empty lines and lines
//! starting with `#` are ignored.
//!
//! Playback maps the first frame to the first tick and each later frame to the tick its original
//! offset falls on; its capture time is restamped by that offset, so intervals are reproduced.
//! A tick that a frame's offset has passed by more than a period skips to the newest due frame
//! (counted as dropped). After the last frame the camera publishes nothing more.

use std::io::Read;
use std::path::{Path, PathBuf};

use super::error::CameraError;
use super::grab::Grab;
use flowrt_episode::decode::FrameDecoder;
use flowrt_episode::{Channel, Recording};

/// The index's file name inside a recording directory.
pub const INDEX_FILE: &str = "index.tsv";
/// The index's first line.
pub const INDEX_HEADER: &str = "capture_ns\tfile";

/// Where a recorded frame's pixels are.
#[derive(Debug)]
enum Pixels {
    /// A raw RGB8 file of a directory recording.
    File(PathBuf),
    /// Decoded from an MCAP episode.
    Memory(Vec<u8>),
}

/// Recorded frames: capture time relative to the first frame, ns, and the pixels.
type Frames = Vec<(u64, Pixels)>;

/// Appends a frame captured at `capture_ns`, or says why the times are wrong.
fn push(
    frames: &mut Frames,
    first_ns: &mut Option<u64>,
    capture_ns: u64,
    pixels: Pixels,
) -> Result<(), &'static str> {
    let first = *first_ns.get_or_insert(capture_ns);
    if frames.last().is_some_and(|(t, _)| first + t >= capture_ns) {
        return Err("capture times must strictly increase");
    }
    frames.push((capture_ns - first, pixels));
    Ok(())
}

/// One camera's recording, being played.
#[derive(Debug)]
pub struct Replay {
    camera: &'static str,
    dir: PathBuf,
    frames: Frames,
    next: usize,
    /// The tick deadline the first frame was played at.
    start_ns: Option<u64>,
}

impl Replay {
    /// Reads and checks the recording at `config.device` against the camera's size.
    pub fn open(camera: &'static str, config: &rt_config::Camera) -> Result<Self, CameraError> {
        let dir = PathBuf::from(&config.device);
        let fail = |path: &Path, reason: String| CameraError::Replay {
            camera,
            path: path.to_owned(),
            reason,
        };
        let frames = if dir.extension().is_some_and(|e| e == "mcap") {
            mcap_frames(camera, &dir, config).map_err(|reason| fail(&dir, reason))?
        } else {
            directory_frames(camera, &dir, config).map_err(|(path, reason)| fail(&path, reason))?
        };
        if frames.is_empty() {
            return Err(fail(&dir, format!("holds no frames of camera {camera}")));
        }
        Ok(Self {
            camera,
            dir,
            frames,
            next: 0,
            start_ns: None,
        })
    }

    /// Reads the newest frame due by `deadline_ns` into `rgb`.
    pub fn grab(&mut self, deadline_ns: u64, rgb: &mut [u8]) -> Result<Grab, CameraError> {
        if self.next >= self.frames.len() {
            return Ok(Grab::Ended);
        }
        let start_ns = *self.start_ns.get_or_insert(deadline_ns);
        let elapsed_ns = deadline_ns.saturating_sub(start_ns);
        let due = self.frames[self.next..].partition_point(|(t, _)| *t <= elapsed_ns);
        if due == 0 {
            return Ok(Grab::Pending);
        }
        let index = self.next + due - 1;
        let (offset_ns, pixels) = &self.frames[index];
        match pixels {
            Pixels::File(path) => std::fs::File::open(path)
                .and_then(|mut f| f.read_exact(rgb))
                .map_err(|e| CameraError::Replay {
                    camera: self.camera,
                    path: path.clone(),
                    reason: format!("cannot read the frame ({e})"),
                })?,
            Pixels::Memory(bytes) => rgb.copy_from_slice(bytes),
        }
        self.next = index + 1;
        if self.next == self.frames.len() {
            tracing::info!(camera = self.camera, recording = %self.dir.display(), "replay finished");
        }
        Ok(Grab::Frame {
            capture_ns: start_ns + offset_ns,
            skipped: (due - 1) as u64,
        })
    }
}

fn frame_bytes(config: &rt_config::Camera) -> u64 {
    u64::from(config.width) * u64::from(config.height) * 3
}

/// The frames of a directory recording; an error names the file at fault.
fn directory_frames(
    camera: &'static str,
    dir: &Path,
    config: &rt_config::Camera,
) -> Result<Frames, (PathBuf, String)> {
    let index = dir.join(INDEX_FILE);
    let text = std::fs::read_to_string(&index).map_err(|e| {
        let reason = format!(
            "cannot read it ({e}); cameras.{camera}.device must be a recording directory holding {INDEX_FILE}, or an .mcap episode"
        );
        (index.clone(), reason)
    })?;
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.starts_with('#'));
    match lines.next() {
        Some((_, header)) if header.trim() == INDEX_HEADER => {}
        _ => return Err((index, format!("the first line must be {INDEX_HEADER:?}"))),
    }
    let expected = frame_bytes(config);
    let (mut frames, mut first_ns) = (Vec::new(), None);
    for (n, line) in lines {
        let bad = |what: &str| (index.clone(), format!("line {}: {what}: {line:?}", n + 1));
        let (time, file) = line
            .split_once('\t')
            .ok_or_else(|| bad("expected capture_ns<TAB>file"))?;
        let capture_ns: u64 = time
            .trim()
            .parse()
            .map_err(|_| bad("capture_ns is not a whole number of nanoseconds"))?;
        let path = dir.join(file.trim());
        let len = std::fs::metadata(&path)
            .map_err(|e| (path.clone(), format!("cannot read the frame file ({e})")))?
            .len();
        if len != expected {
            let reason = format!(
                "holds {len} bytes, but cameras.{camera} is {}x{} RGB8 ({expected} bytes): set its width and height to the recording's",
                config.width, config.height
            );
            return Err((path, reason));
        }
        push(&mut frames, &mut first_ns, capture_ns, Pixels::File(path)).map_err(bad)?;
    }
    Ok(frames)
}

/// The frames of the camera's channel in an MCAP episode of flowrt-recorder.
fn mcap_frames(
    camera: &'static str,
    path: &Path,
    config: &rt_config::Camera,
) -> Result<Frames, String> {
    let topic = match camera {
        "agent" => Channel::FramesAgent.topic(),
        _ => Channel::FramesHand.topic(),
    };
    let recording = Recording::open(path).map_err(|e| e.to_string())?;
    let messages = recording.messages().map_err(|e| e.to_string())?;
    let (mut frames, mut first_ns) = (Vec::new(), None);
    // Raw, JPEG or H.264 (an H.264 frame before the first keyframe is left out).
    let mut decoder = FrameDecoder::new();
    for message in messages.filter(|m| m.channel.topic == topic) {
        let n = frames.len();
        let Some(image) = decoder
            .decode(&message)
            .map_err(|e| format!("{topic} message {n}: {e}"))?
        else {
            continue;
        };
        let size = (
            image.width,
            image.height,
            image.step,
            image.encoding.as_str(),
        );
        if size != (config.width, config.height, config.width * 3, "rgb8")
            || image.data.len() as u64 != frame_bytes(config)
        {
            return Err(format!(
                "{topic} message {n} is a {}x{} {} image (step {}), but cameras.{camera} is {}x{} rgb8: set its width and height to the recording's",
                image.width, image.height, image.encoding, image.step, config.width, config.height
            ));
        }
        let pixels = Pixels::Memory(image.data.to_vec());
        push(&mut frames, &mut first_ns, message.publish_time, pixels)
            .map_err(|e| format!("{topic} message {n}: {e}"))?;
    }
    Ok(frames)
}

#[cfg(test)]
mod tests;
