//! The replay backend: a recorded episode's frames at their original timing.
//!
//! A recording of one camera is a directory (`[cameras.<name>] device`) holding `index.tsv` and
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
use super::source::Grab;

/// The index's file name inside a recording directory.
pub const INDEX_FILE: &str = "index.tsv";
/// The index's first line.
pub const INDEX_HEADER: &str = "capture_ns\tfile";

/// One camera's recording, being played.
#[derive(Debug)]
pub struct Replay {
    camera: &'static str,
    dir: PathBuf,
    /// Capture time relative to the first frame, ns, and the frame's file.
    frames: Vec<(u64, PathBuf)>,
    next: usize,
    /// The tick deadline the first frame was played at.
    start_ns: Option<u64>,
}

impl Replay {
    /// Reads and checks the index of the recording at `config.device` against the camera's size.
    pub fn open(camera: &'static str, config: &rt_config::Camera) -> Result<Self, CameraError> {
        let dir = PathBuf::from(&config.device);
        let fail = |path: &Path, reason: String| CameraError::Replay {
            camera,
            path: path.to_owned(),
            reason,
        };
        let index = dir.join(INDEX_FILE);
        let text = std::fs::read_to_string(&index).map_err(|e| {
            fail(
                &index,
                format!("cannot read it ({e}); cameras.{camera}.device must be a recording directory holding {INDEX_FILE}"),
            )
        })?;
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty() && !l.starts_with('#'));
        match lines.next() {
            Some((_, header)) if header.trim() == INDEX_HEADER => {}
            _ => {
                return Err(fail(
                    &index,
                    format!("the first line must be {INDEX_HEADER:?}"),
                ));
            }
        }
        let frame_bytes = u64::from(config.width) * u64::from(config.height) * 3;
        let mut frames: Vec<(u64, PathBuf)> = Vec::new();
        let mut first_ns = None;
        for (n, line) in lines {
            let bad = |what: &str| fail(&index, format!("line {}: {what}: {line:?}", n + 1));
            let (time, file) = line
                .split_once('\t')
                .ok_or_else(|| bad("expected capture_ns<TAB>file"))?;
            let capture_ns: u64 = time
                .trim()
                .parse()
                .map_err(|_| bad("capture_ns is not a whole number of nanoseconds"))?;
            let first = *first_ns.get_or_insert(capture_ns);
            if frames.last().is_some_and(|(t, _)| first + t >= capture_ns) {
                return Err(bad("capture times must strictly increase"));
            }
            let path = dir.join(file.trim());
            let len = std::fs::metadata(&path)
                .map_err(|e| fail(&path, format!("cannot read the frame file ({e})")))?
                .len();
            if len != frame_bytes {
                return Err(fail(
                    &path,
                    format!(
                        "holds {len} bytes, but cameras.{camera} is {}x{} RGB8 ({frame_bytes} bytes): set its width and height to the recording's",
                        config.width, config.height
                    ),
                ));
            }
            frames.push((capture_ns - first, path));
        }
        if frames.is_empty() {
            return Err(fail(&index, "lists no frames".to_owned()));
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
        let (offset_ns, path) = &self.frames[index];
        std::fs::File::open(path)
            .and_then(|mut f| f.read_exact(rgb))
            .map_err(|e| CameraError::Replay {
                camera: self.camera,
                path: path.clone(),
                reason: format!("cannot read the frame ({e})"),
            })?;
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

#[cfg(test)]
mod tests;
