//! What the label page asks for, on plain values: clicks through the segmenter, propagation
//! through the tracker, saving, and the state the page draws. No sockets here; the server maps
//! each [`RequestError`] to its HTTP status.
//!
//! Every frame the user clicks on is a keyframe with its own clicks and mask, so a mask can be
//! corrected where the object was occluded, changed or appeared late. Propagation carries each
//! keyframe's mask forwards to the next (the first one's also back to frame 0:
//! [`keyframes::regions`]), one tracker call per keyframe over its own frames.

use std::time::{SystemTime, UNIX_EPOCH};

use super::encode::{overlay_png, png_bytes};
use super::frames::Frames;
use super::keyframes;
use super::queue::{Entry, Queue, QueueError, Work};
use super::save::{KeyframeRecord, LabelRecord, save};
use super::{Click, Mask, Rgb, Segmenter, Tracker};

/// A request could not be done; the message says why and what to do.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RequestError {
    /// The request itself is wrong (HTTP 400).
    #[error("{0}")]
    Bad(String),
    /// What it asks for does not exist (yet) (HTTP 404).
    #[error("{0}")]
    NotFound(String),
    /// Reading the episode, the segmenter, the tracker or saving failed (HTTP 500).
    #[error("{0}")]
    Failed(String),
}

impl From<QueueError> for RequestError {
    fn from(e: QueueError) -> Self {
        match e {
            QueueError::OutOfRange { .. } => Self::Bad(e.to_string()),
            _ => Self::Failed(e.to_string()),
        }
    }
}

/// A click as the page sends it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
pub struct ClickRequest {
    pub frame: usize,
    pub x: f64,
    pub y: f64,
    pub positive: bool,
}

/// Undo or clear as the page sends it: the frame whose keyframe it acts on.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
pub struct FrameRequest {
    pub frame: usize,
}

/// One episode as the page draws it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct EpisodeState {
    pub episode: usize,
    pub name: String,
    pub frames: usize,
    pub width: usize,
    pub height: usize,
    /// The keyframes in frame order, each with its clicks.
    pub keyframes: Vec<KeyframeRecord>,
    pub propagated: bool,
    pub revision: u64,
    pub seconds: f64,
    pub timing: bool,
    pub done: bool,
    /// What the last request did, for the page's status line.
    pub message: String,
}

/// The queue as the page lists it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct QueueState {
    pub episodes: Vec<QueueItem>,
    pub segmenter: String,
    pub tracker: String,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct QueueItem {
    pub name: String,
    pub frames: usize,
    pub done: bool,
    pub seconds: f64,
}

/// A segmenter or tracker with the name `label.json` records for it.
pub struct Named<T: ?Sized> {
    pub name: String,
    pub inner: Box<T>,
}

/// The labelling of a queue of episodes.
pub struct Labelling {
    queue: Queue,
    segmenter: Named<dyn Segmenter + Send>,
    tracker: Named<dyn Tracker + Send>,
}

impl Labelling {
    pub fn new(
        queue: Queue,
        segmenter: Named<dyn Segmenter + Send>,
        tracker: Named<dyn Tracker + Send>,
    ) -> Self {
        Self {
            queue,
            segmenter,
            tracker,
        }
    }

    pub fn queue(&self) -> QueueState {
        QueueState {
            episodes: (self.queue.entries().iter())
                .map(|e| QueueItem {
                    name: e.name.clone(),
                    frames: e.frames,
                    done: e.done,
                    seconds: e.work.timer.seconds(),
                })
                .collect(),
            segmenter: self.segmenter.name.clone(),
            tracker: self.tracker.name.clone(),
        }
    }

    pub fn state(&mut self, episode: usize) -> Result<EpisodeState, RequestError> {
        let (entry, _) = self.queue.get(episode)?;
        Ok(state_of(episode, entry, String::new()))
    }

    /// Frame `index` of `episode` as a PNG.
    pub fn frame_png(&mut self, episode: usize, index: usize) -> Result<Vec<u8>, RequestError> {
        let (entry, frames) = self.queue.get(episode)?;
        let frame = frame_of(entry, frames, index)?;
        png_bytes(frame.width, frame.height, png::ColorType::Rgb, frame.data)
            .map_err(|e| RequestError::Failed(format!("{}: frame {index}: {e}", entry.name)))
    }

    /// The overlay of frame `index`'s mask, as a PNG.
    pub fn mask_png(&mut self, episode: usize, index: usize) -> Result<Vec<u8>, RequestError> {
        let (entry, frames) = self.queue.get(episode)?;
        frame_of(entry, frames, index)?;
        let mask = entry.work.mask(index).ok_or_else(|| {
            RequestError::NotFound(format!(
                "no mask for frame {index} of {} yet: click the object on a frame, then \
                 propagate",
                entry.name
            ))
        })?;
        overlay_png(mask)
            .map_err(|e| RequestError::Failed(format!("{}: mask {index}: {e}", entry.name)))
    }

    /// Adds a click on `click.frame` and segments that frame again from its clicks: a frame
    /// clicked for the first time becomes a keyframe, and the other keyframes stay as they are.
    pub fn click(
        &mut self,
        episode: usize,
        click: ClickRequest,
    ) -> Result<EpisodeState, RequestError> {
        let (entry, frames) = self.queue.get(episode)?;
        let frame = frame_of(entry, frames, click.frame)?;
        let (w, h) = (frame.width as f64, frame.height as f64);
        if !(click.x >= 0.0 && click.x < w && click.y >= 0.0 && click.y < h) {
            return Err(RequestError::Bad(format!(
                "click at ({}, {}) is outside the {w}x{h} frame",
                click.x, click.y
            )));
        }
        let work = &mut entry.work;
        // Nothing changes until the segmenter has answered: a failed click leaves all as it was.
        let new = Click {
            x: click.x,
            y: click.y,
            positive: click.positive,
        };
        let mut clicks: Vec<Click> = work.clicks(click.frame).collect();
        let added = clicks.is_empty();
        clicks.push(new);
        let previous = work.keyframe_mask(click.frame);
        let mask = self
            .segmenter
            .inner
            .segment(frame, &clicks, previous)
            .map_err(|e| RequestError::Failed(format!("segmenter {}: {e}", self.segmenter.name)))?;
        check_mask(&mask, frames, &self.segmenter.name)?;
        work.timer.start();
        work.add_click(click.frame, new, mask);
        let message = if added {
            let keyframes = work.keyframes().len();
            let at = page_frame(click.frame, entry.frames);
            format!("{at} is a keyframe ({keyframes} in all)")
        } else {
            String::new()
        };
        Ok(state_of(episode, entry, message))
    }

    /// Takes the last click on `at.frame` back, with the mask it made; with its last click the
    /// frame stops being a keyframe.
    pub fn undo(&mut self, episode: usize, at: FrameRequest) -> Result<EpisodeState, RequestError> {
        let (entry, frames) = self.queue.get(episode)?;
        frame_of(entry, frames, at.frame)?;
        let work = &mut entry.work;
        let shown = page_frame(at.frame, entry.frames);
        let message = if !work.undo(at.frame) {
            format!("nothing to undo on {shown}")
        } else if work.keyframes().contains_key(&at.frame) {
            String::new()
        } else {
            format!("{shown} is no longer a keyframe")
        };
        Ok(state_of(episode, entry, message))
    }

    /// Drops every click on `at.frame`, which stops being a keyframe; the others stay.
    pub fn clear(
        &mut self,
        episode: usize,
        at: FrameRequest,
    ) -> Result<EpisodeState, RequestError> {
        let (entry, frames) = self.queue.get(episode)?;
        frame_of(entry, frames, at.frame)?;
        let shown = page_frame(at.frame, entry.frames);
        let message = match entry.work.clear(at.frame) {
            0 => format!("{shown} has no clicks to clear"),
            n => format!("dropped the {n} clicks of {shown}: it is no longer a keyframe"),
        };
        Ok(state_of(episode, entry, message))
    }

    /// Carries each keyframe's mask over the frames nearer to it than to any other keyframe:
    /// backwards to frame 0 from the first, forwards to the end from the last.
    pub fn propagate(&mut self, episode: usize) -> Result<EpisodeState, RequestError> {
        let (entry, frames) = self.queue.get(episode)?;
        let work = &mut entry.work;
        // Every keyframe has a click, so a mask of its own.
        let seeds: Vec<(usize, &Mask)> = (work.keyframes().iter())
            .filter_map(|(&frame, clicks)| clicks.last().map(|(_, mask)| (frame, mask)))
            .collect();
        if seeds.is_empty() {
            return Err(RequestError::Bad(format!(
                "nothing to propagate in {}: click the object on a frame first",
                entry.name
            )));
        }
        let all = frames.all();
        let name = &self.tracker.name;
        let masks = keyframes::propagate(&mut *self.tracker.inner, &all, &seeds)
            .map_err(|e| RequestError::Failed(format!("tracker {name}, {e}")))?;
        for m in &masks {
            check_mask(m, frames, &self.tracker.name)?;
        }
        let message = format!(
            "propagated from {} keyframes over {} frames",
            seeds.len(),
            all.len()
        );
        work.changed();
        work.propagated = Some(masks);
        Ok(state_of(episode, entry, message))
    }

    /// Writes the propagated masks next to the episode, and stops its timer.
    pub fn save(&mut self, episode: usize) -> Result<EpisodeState, RequestError> {
        let (entry, _) = self.queue.get(episode)?;
        let work = &mut entry.work;
        let Some(masks) = &work.propagated else {
            return Err(RequestError::Bad(format!(
                "nothing to save for {}: propagate the keyframes' masks first",
                entry.name
            )));
        };
        work.timer.pause();
        let record = LabelRecord {
            episode: entry.name.clone(),
            frames: entry.frames,
            width: entry.width,
            height: entry.height,
            keyframes: keyframe_records(work),
            seconds: work.timer.seconds(),
            segmenter: self.segmenter.name.clone(),
            tracker: self.tracker.name.clone(),
            saved_unix_s: SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map_or(0, |d| d.as_secs()),
        };
        let saved =
            save(&entry.path, masks, &record).map_err(|e| RequestError::Failed(e.to_string()))?;
        entry.done = true;
        let mut message = format!(
            "saved {} masks to {} in {:.1} s",
            masks.len(),
            saved.dir.display(),
            record.seconds
        );
        if let Some(b) = &saved.backup {
            message += &format!(" (the previous masks are now {})", b.display());
        }
        Ok(state_of(episode, entry, message))
    }
}

/// Frame `index` of the open episode, or a 400 naming the range.
fn frame_of<'f>(entry: &Entry, frames: &'f Frames, index: usize) -> Result<Rgb<'f>, RequestError> {
    frames.frame(index).ok_or_else(|| {
        RequestError::Bad(format!(
            "frame {index} is out of range: {} has {} frames (0..={})",
            entry.name,
            frames.rgb.len(),
            frames.rgb.len().saturating_sub(1)
        ))
    })
}

/// Frame `index` as the page numbers it for the user ("frame 1/N" is index 0), for the
/// messages it shows; the API and `label.json` count from 0.
fn page_frame(index: usize, frames: usize) -> String {
    format!("frame {}/{frames}", index + 1)
}

/// Every keyframe's clicks, as `label.json` and the page list them.
fn keyframe_records(work: &Work) -> Vec<KeyframeRecord> {
    (work.keyframes().iter())
        .map(|(&frame, clicks)| KeyframeRecord {
            frame,
            clicks: clicks.iter().map(|(c, _)| (*c).into()).collect(),
        })
        .collect()
}

/// A mask from a plugin is checked before anything draws or saves it.
fn check_mask(mask: &Mask, frames: &Frames, who: &str) -> Result<(), RequestError> {
    let (w, h) = (frames.width, frames.height);
    if (mask.width, mask.height) != (w, h) || mask.data.len() != w * h {
        return Err(RequestError::Failed(format!(
            "{who} returned a {}x{} mask of {} bytes for {w}x{h} frames",
            mask.width,
            mask.height,
            mask.data.len()
        )));
    }
    Ok(())
}

fn state_of(episode: usize, entry: &Entry, message: String) -> EpisodeState {
    let work = &entry.work;
    EpisodeState {
        episode,
        name: entry.name.clone(),
        frames: entry.frames,
        width: entry.width,
        height: entry.height,
        keyframes: keyframe_records(work),
        propagated: work.propagated.is_some(),
        revision: work.revision,
        seconds: work.timer.seconds(),
        timing: work.timer.running(),
        done: entry.done,
        message,
    }
}
