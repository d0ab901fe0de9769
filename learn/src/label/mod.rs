//! `flowrt label`: seed masks of the task-relevant objects from a few clicks, propagated through
//! each episode, saved where `flowrt train predictor` reads external masks
//! ([`crate::human_masks`], docs/demos.md).
//!
//! Segmenter and tracker are pluggable ([`Segmenter`], [`Tracker`]): the defaults run on this
//! machine with no model download; a plugin process runs RITM, SAM 2 or Cutie where a user has
//! them.

mod colour;
mod cut;
mod flow;
pub mod keyframes;
mod maxflow;
pub mod measure;
pub mod plugin;
mod raster;
pub mod segment;
pub mod track;
// The web UI: `flowrt label EPISODES...`.
pub mod cli;
mod encode;
pub mod frames;
mod http;
pub mod queue;
pub mod save;
pub mod server;
pub mod session;

/// One RGB8 frame, row-major, `width * height * 3` bytes.
#[derive(Debug, Clone, Copy)]
pub struct Rgb<'a> {
    pub width: usize,
    pub height: usize,
    pub data: &'a [u8],
}

/// A binary mask, one byte per pixel (0 or 1), row-major.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Mask {
    pub width: usize,
    pub height: usize,
    pub data: Vec<u8>,
}

/// A click on a frame, in pixel coordinates (x right, y down); positive on an object, negative
/// on the background.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Click {
    pub x: f64,
    pub y: f64,
    pub positive: bool,
}

/// Turns clicks on one frame into a mask.
pub trait Segmenter {
    /// The mask the clicks ask for; `previous` is the mask being corrected, if any.
    fn segment(
        &mut self,
        frame: Rgb<'_>,
        clicks: &[Click],
        previous: Option<&Mask>,
    ) -> Result<Mask, LabelError>;
}

/// Carries a seed mask through an episode's frames.
pub trait Tracker {
    /// One mask per frame of `frames`: `seed` is the seed frame's index and `mask` its mask;
    /// frames after it are propagated forwards, frames before it backwards.
    fn propagate(
        &mut self,
        frames: &[Rgb<'_>],
        seed: usize,
        mask: &Mask,
    ) -> Result<Vec<Mask>, LabelError>;
}

/// The size of the frames a [`Tracker`] is asked to propagate `mask` over from frame `seed`:
/// every frame well-formed and of one size, the seed among them, the mask of their size.
pub fn check_propagate(
    frames: &[Rgb<'_>],
    seed: usize,
    mask: &Mask,
) -> Result<(usize, usize), LabelError> {
    let Some(first) = frames.get(seed) else {
        return Err(LabelError::Invalid(format!(
            "seed frame {seed} is not among the {} frames",
            frames.len()
        )));
    };
    let (w, h) = (first.width, first.height);
    for (i, f) in frames.iter().enumerate() {
        check_frame(*f, &format!("frame {i}"))?;
        if (f.width, f.height) != (w, h) {
            return Err(LabelError::Invalid(format!(
                "frame {i} is {}x{} but the seed frame is {w}x{h}: an episode's frames share one size",
                f.width, f.height
            )));
        }
    }
    if (mask.width, mask.height, mask.data.len()) != (w, h, w * h) {
        return Err(LabelError::Invalid(format!(
            "the seed mask is {}x{} ({} bytes) but the frames are {w}x{h}",
            mask.width,
            mask.height,
            mask.data.len()
        )));
    }
    Ok((w, h))
}

/// Labelling failed.
#[derive(Debug, thiserror::Error)]
pub enum LabelError {
    #[error("{0}")]
    Invalid(String),
    /// The plugin answered the request with an error of its own.
    #[error("label plugin {plugin}: {message}")]
    Plugin { plugin: String, message: String },
    /// The plugin did not start, died, wrote something other than the protocol, or did not
    /// answer in time ([`plugin`]).
    #[error("label plugin {plugin} failed: {detail}")]
    PluginFailed { plugin: String, detail: String },
}

/// Checks that `frame`'s bytes match its size; `what` names the frame in the error.
pub fn check_frame(frame: Rgb<'_>, what: &str) -> Result<(), LabelError> {
    if frame.width == 0 || frame.height == 0 || frame.data.len() != frame.width * frame.height * 3 {
        return Err(LabelError::Invalid(format!(
            "{what} is {}x{} but holds {} bytes (RGB8 needs width * height * 3 = {})",
            frame.width,
            frame.height,
            frame.data.len(),
            frame.width * frame.height * 3
        )));
    }
    Ok(())
}

/// Intersection over union of two masks' object pixels (1 when both are empty); None when their
/// sizes differ.
pub fn iou(a: &Mask, b: &Mask) -> Option<f64> {
    if (a.width, a.height, a.data.len()) != (b.width, b.height, b.data.len()) {
        return None;
    }
    let (mut inter, mut union) = (0usize, 0usize);
    for (&x, &y) in a.data.iter().zip(&b.data) {
        inter += usize::from(x != 0 && y != 0);
        union += usize::from(x != 0 || y != 0);
    }
    Some(if union == 0 {
        1.0
    } else {
        inter as f64 / union as f64
    })
}
