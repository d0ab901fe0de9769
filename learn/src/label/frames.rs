//! An episode's agent-view frames as tight RGB8 images, in the order `flowrt train predictor`
//! numbers its external masks: `/frames/agent` messages sorted by capture time, ties in file
//! order (the loader's stable sort, [`crate::dataset`]).

use std::path::{Path, PathBuf};

use flowrt_episode::{Channel, ReadError, Recording};

use super::Rgb;

/// An episode's frames could not be read.
#[derive(Debug, thiserror::Error)]
pub enum FramesError {
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error(
        "{path} has no {topic} images: only episodes with an agent-view camera can be labelled \
         (`flowrt episode info {path}` lists its topics)"
    )]
    NoFrames { path: PathBuf, topic: &'static str },
    #[error("{path}: agent frame {index}: {detail}")]
    Frame {
        path: PathBuf,
        index: usize,
        detail: String,
    },
}

/// Every agent frame of one episode, all of one size.
#[derive(Debug, Clone, PartialEq)]
pub struct Frames {
    pub width: usize,
    pub height: usize,
    /// One `width * height * 3` RGB8 buffer per frame, in capture order.
    pub rgb: Vec<Vec<u8>>,
}

impl Frames {
    /// Reads and decodes the agent frames of `path`.
    pub fn read(path: &Path) -> Result<Self, FramesError> {
        let topic = Channel::FramesAgent.topic();
        let rec = Recording::open(path)?;
        // Decoded in recorded order (an H.264 stream must be), then put in capture order.
        let mut messages = Vec::new();
        for (index, frame) in rec.frames(topic)?.enumerate() {
            let frame = frame.map_err(|e| FramesError::Frame {
                path: path.to_owned(),
                index,
                detail: e.to_string(),
            })?;
            messages.push((frame.message.publish_time, frame.image));
        }
        messages.sort_by_key(|m| m.0);
        if messages.is_empty() {
            return Err(FramesError::NoFrames {
                path: path.to_owned(),
                topic,
            });
        }
        let mut frames = Frames {
            width: 0,
            height: 0,
            rgb: Vec::with_capacity(messages.len()),
        };
        for (index, (_, image)) in messages.iter().enumerate() {
            let bad = |detail: String| FramesError::Frame {
                path: path.to_owned(),
                index,
                detail,
            };
            let (width, height) = (image.width as usize, image.height as usize);
            if index == 0 {
                (frames.width, frames.height) = (width, height);
            } else if (width, height) != (frames.width, frames.height) {
                return Err(bad(format!(
                    "{width}x{height}, but frame 0 is {}x{}; masks need one size per episode",
                    frames.width, frames.height
                )));
            }
            frames.rgb.push(tight_rgb(image).map_err(bad)?);
        }
        Ok(frames)
    }

    /// Frame `index` as the segmenter and tracker take it.
    pub fn frame(&self, index: usize) -> Option<Rgb<'_>> {
        self.rgb.get(index).map(|data| Rgb {
            width: self.width,
            height: self.height,
            data,
        })
    }

    /// Every frame, as the tracker takes them.
    pub fn all(&self) -> Vec<Rgb<'_>> {
        (0..self.rgb.len()).filter_map(|i| self.frame(i)).collect()
    }
}

/// The pixels of an `rgb8` image without row padding.
fn tight_rgb(image: &foxglove::messages::RawImage) -> Result<Vec<u8>, String> {
    if image.encoding != "rgb8" {
        return Err(format!(
            "encoding {:?}; labelling reads rgb8 frames, as flowrt's cameras record them",
            image.encoding
        ));
    }
    let (width, height) = (image.width as usize, image.height as usize);
    let row = width * 3;
    let step = (image.step as usize).max(row);
    if width == 0 || height == 0 || image.data.len() < step * (height - 1) + row {
        return Err(format!(
            "a {width}x{height} image with step {step} holds only {} bytes",
            image.data.len()
        ));
    }
    Ok(image
        .data
        .chunks(step)
        .take(height)
        .flat_map(|r| &r[..row])
        .copied()
        .collect())
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use flowrt_episode::{EpisodeWriter, RawImage};
    use std::collections::BTreeMap;

    /// Writes an episode of `frames` (w, h, rgb, step) stamped in the order given by `stamps`,
    /// plus a summary with `summary`.
    pub(crate) fn write_episode(
        path: &Path,
        frames: &[(u32, u32, u32, Vec<u8>)],
        stamps: &[u64],
        summary: &BTreeMap<String, String>,
    ) {
        let mut writer =
            EpisodeWriter::create(path, rt_config::Compression::None, 1024).expect("writer");
        for ((w, h, step, data), &t) in frames.iter().zip(stamps) {
            let image = RawImage {
                stamp_unix_ns: t,
                frame_id: "agent",
                width: *w,
                height: *h,
                encoding: "rgb8",
                step: *step,
                data,
            };
            writer
                .write_image(Channel::FramesAgent, image, t, t)
                .expect("frame");
        }
        writer.finish(summary).expect("finish");
    }

    #[test]
    fn frames_come_in_capture_order_without_row_padding() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("e.mcap");
        // 2x1 frames with one padding byte per row; the second written was captured first.
        let frame = |v: u8| (2, 1, 7, vec![v, v, v, v, v, v, 99]);
        write_episode(
            &path,
            &[frame(1), frame(2)],
            &[2_000, 1_000],
            &BTreeMap::new(),
        );
        let frames = Frames::read(&path).unwrap();
        assert_eq!((frames.width, frames.height), (2, 1));
        assert_eq!(frames.rgb, vec![vec![2; 6], vec![1; 6]]);
    }

    #[test]
    fn an_episode_without_agent_frames_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("empty.mcap");
        write_episode(&path, &[], &[], &BTreeMap::new());
        let err = Frames::read(&path).unwrap_err().to_string();
        assert!(
            err.contains("empty.mcap") && err.contains("/frames/agent"),
            "{err}"
        );
    }

    #[test]
    fn frames_of_two_sizes_are_an_error_naming_the_frame() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("e.mcap");
        let a = (1, 1, 3, vec![0; 3]);
        let b = (2, 1, 6, vec![0; 6]);
        write_episode(&path, &[a, b], &[1, 2], &BTreeMap::new());
        let err = Frames::read(&path).unwrap_err().to_string();
        assert!(
            err.contains("agent frame 1") && err.contains("2x1"),
            "{err}"
        );
    }
}
