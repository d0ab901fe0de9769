//! What the label page asks for, on plain values: clicks through the segmenter, propagation
//! through the tracker, saving, and the state the page draws. No sockets here; the server maps
//! each [`RequestError`] to its HTTP status.

use std::time::{SystemTime, UNIX_EPOCH};

use super::encode::{overlay_png, png_bytes};
use super::frames::Frames;
use super::queue::{Entry, Queue, QueueError};
use super::save::{LabelRecord, save};
use super::{Click, Mask, Segmenter, Tracker};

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

/// One episode as the page draws it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct EpisodeState {
    pub episode: usize,
    pub name: String,
    pub frames: usize,
    pub width: usize,
    pub height: usize,
    pub seed: usize,
    pub clicks: Vec<super::save::ClickRecord>,
    pub seed_mask: bool,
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
                "no mask for frame {index} of {} yet: click the object on the seed frame, \
                 then propagate",
                entry.name
            ))
        })?;
        overlay_png(mask)
            .map_err(|e| RequestError::Failed(format!("{}: mask {index}: {e}", entry.name)))
    }

    /// Adds a click and segments the seed frame again. A click on another frame than the
    /// seed's makes that frame the seed, starting its clicks over.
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
        let moved = click.frame != work.seed;
        let new = Click {
            x: click.x,
            y: click.y,
            positive: click.positive,
        };
        let (mut clicks, previous) = if moved {
            (Vec::new(), None)
        } else {
            let clicks: Vec<Click> = work.clicks.iter().map(|(c, _)| *c).collect();
            (clicks, work.seed_mask())
        };
        clicks.push(new);
        let mask = self
            .segmenter
            .inner
            .segment(frame, &clicks, previous)
            .map_err(|e| RequestError::Failed(format!("segmenter {}: {e}", self.segmenter.name)))?;
        check_mask(&mask, frames, &self.segmenter.name)?;
        let mut message = String::new();
        if moved {
            if !work.clicks.is_empty() {
                message = format!(
                    "seed moved from frame {} to {}: its clicks were dropped",
                    work.seed, click.frame
                );
            }
            work.clicks.clear();
            work.seed = click.frame;
        }
        work.timer.start();
        work.clicks.push((new, mask));
        work.changed();
        Ok(state_of(episode, entry, message))
    }

    /// Takes the last click back, with the mask it made.
    pub fn undo(&mut self, episode: usize) -> Result<EpisodeState, RequestError> {
        let (entry, _) = self.queue.get(episode)?;
        let message = match entry.work.clicks.pop() {
            Some(_) => {
                entry.work.changed();
                String::new()
            }
            None => "nothing to undo".to_owned(),
        };
        Ok(state_of(episode, entry, message))
    }

    /// Drops every click and mask of the episode (the seed frame stays).
    pub fn clear(&mut self, episode: usize) -> Result<EpisodeState, RequestError> {
        let (entry, _) = self.queue.get(episode)?;
        entry.work.clicks.clear();
        entry.work.changed();
        Ok(state_of(episode, entry, String::new()))
    }

    /// Carries the seed's mask through every frame.
    pub fn propagate(&mut self, episode: usize) -> Result<EpisodeState, RequestError> {
        let (entry, frames) = self.queue.get(episode)?;
        let work = &mut entry.work;
        let seed_mask = work.seed_mask().ok_or_else(|| {
            RequestError::Bad(format!(
                "nothing to propagate in {}: click the object on the seed frame first",
                entry.name
            ))
        })?;
        let tracker = &self.tracker.name;
        let masks = self
            .tracker
            .inner
            .propagate(&frames.all(), work.seed, seed_mask)
            .map_err(|e| RequestError::Failed(format!("tracker {tracker}: {e}")))?;
        if masks.len() != frames.rgb.len() {
            return Err(RequestError::Failed(format!(
                "tracker {tracker} returned {} masks for the {} frames of {}",
                masks.len(),
                frames.rgb.len(),
                entry.name
            )));
        }
        for m in &masks {
            check_mask(m, frames, tracker)?;
        }
        work.changed();
        work.propagated = Some(masks);
        let message = format!(
            "propagated from frame {} over {} frames",
            work.seed,
            frames.rgb.len()
        );
        Ok(state_of(episode, entry, message))
    }

    /// Writes the propagated masks next to the episode, and stops its timer.
    pub fn save(&mut self, episode: usize) -> Result<EpisodeState, RequestError> {
        let (entry, _) = self.queue.get(episode)?;
        let work = &mut entry.work;
        let Some(masks) = &work.propagated else {
            return Err(RequestError::Bad(format!(
                "nothing to save for {}: propagate the seed's mask first",
                entry.name
            )));
        };
        work.timer.pause();
        let record = LabelRecord {
            episode: entry.name.clone(),
            frames: entry.frames,
            width: entry.width,
            height: entry.height,
            seed_frame: work.seed,
            clicks: work.clicks.iter().map(|(c, _)| (*c).into()).collect(),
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
fn frame_of<'f>(
    entry: &Entry,
    frames: &'f Frames,
    index: usize,
) -> Result<super::Rgb<'f>, RequestError> {
    frames.frame(index).ok_or_else(|| {
        RequestError::Bad(format!(
            "frame {index} is out of range: {} has {} frames (0..={})",
            entry.name,
            frames.rgb.len(),
            frames.rgb.len().saturating_sub(1)
        ))
    })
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
        seed: work.seed,
        clicks: work.clicks.iter().map(|(c, _)| (*c).into()).collect(),
        seed_mask: work.seed_mask().is_some(),
        propagated: work.propagated.is_some(),
        revision: work.revision,
        seconds: work.timer.seconds(),
        timing: work.timer.running(),
        done: entry.done,
        message,
    }
}
