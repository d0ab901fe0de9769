//! The episodes of one `flowrt label` run: each one's labelling so far, which are done, and the
//! one whose frames are in memory.
//!
//! Only the open episode's frames are decoded (a 30 s episode at 640x480 is ~800 MB of RGB);
//! every episode is read once at start so that a bad file is reported before anything is served.
//! Switching episodes drops the propagated masks of the one left (the tracker makes them again
//! from its keyframes in seconds) and pauses its timer.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use super::frames::{Frames, FramesError};
use super::save::masks_dir;
use super::{Click, Mask};

/// One episode of the queue.
#[derive(Debug)]
pub struct Entry {
    pub path: PathBuf,
    /// The file name, as the page shows it.
    pub name: String,
    pub frames: usize,
    pub width: usize,
    pub height: usize,
    /// Its masks directory exists (saved in this run or before it).
    pub done: bool,
    pub work: Work,
}

/// The labelling of one episode.
#[derive(Debug, Default)]
pub struct Work {
    /// The keyframes: each frame clicked on, with its clicks in order and the mask the
    /// segmenter made after each (so undo is exact). Private so that no list is ever empty: a
    /// frame whose clicks are all taken back stops being a keyframe.
    keyframes: BTreeMap<usize, Vec<(Click, Mask)>>,
    /// One mask per frame, once propagated from the keyframes' masks.
    pub propagated: Option<Vec<Mask>>,
    pub timer: Timer,
    /// Bumped on every change of the masks, so the page can tell a new overlay from a cached one.
    pub revision: u64,
}

impl Work {
    /// The keyframes by frame index, in frame order, each with its clicks (never none).
    pub fn keyframes(&self) -> &BTreeMap<usize, Vec<(Click, Mask)>> {
        &self.keyframes
    }

    /// The clicks on `frame` so far (none where it is not a keyframe).
    pub fn clicks(&self, frame: usize) -> impl Iterator<Item = Click> + '_ {
        (self.keyframes.get(&frame).into_iter().flatten()).map(|(c, _)| *c)
    }

    /// Keyframe `frame`'s own mask: the one after its last click.
    pub fn keyframe_mask(&self, frame: usize) -> Option<&Mask> {
        self.keyframes.get(&frame)?.last().map(|(_, m)| m)
    }

    /// The mask of `frame`: propagated, or a keyframe's own before propagation.
    pub fn mask(&self, frame: usize) -> Option<&Mask> {
        match &self.propagated {
            Some(masks) => masks.get(frame),
            None => self.keyframe_mask(frame),
        }
    }

    /// Adds a click on `frame` with the mask it made, making the frame a keyframe if it was not.
    pub fn add_click(&mut self, frame: usize, click: Click, mask: Mask) {
        self.keyframes.entry(frame).or_default().push((click, mask));
        self.changed();
    }

    /// Takes the last click on `frame` back; the frame stops being a keyframe with its last
    /// click. False where it has no clicks.
    pub fn undo(&mut self, frame: usize) -> bool {
        let Some(clicks) = self.keyframes.get_mut(&frame) else {
            return false;
        };
        clicks.pop();
        if clicks.is_empty() {
            self.keyframes.remove(&frame);
        }
        self.changed();
        true
    }

    /// Drops every click on `frame`, which stops being a keyframe; how many there were.
    pub fn clear(&mut self, frame: usize) -> usize {
        let dropped = self.keyframes.remove(&frame).map_or(0, |c| c.len());
        if dropped > 0 {
            self.changed();
        }
        dropped
    }

    /// Marks the masks changed: propagated ones no longer follow from the clicks.
    pub fn changed(&mut self) {
        self.propagated = None;
        self.revision += 1;
    }
}

/// Time spent on one episode while it is open, from its first click.
#[derive(Debug, Default)]
pub struct Timer {
    spent: Duration,
    since: Option<Instant>,
}

impl Timer {
    /// Starts counting (no-op while counting).
    pub fn start(&mut self) {
        self.since.get_or_insert_with(Instant::now);
    }

    /// Stops counting, keeping the time so far.
    pub fn pause(&mut self) {
        if let Some(t) = self.since.take() {
            self.spent += t.elapsed();
        }
    }

    pub fn running(&self) -> bool {
        self.since.is_some()
    }

    /// Seconds counted so far.
    pub fn seconds(&self) -> f64 {
        (self.spent + self.since.map_or(Duration::ZERO, |t| t.elapsed())).as_secs_f64()
    }
}

/// The queue, with the open episode's frames.
#[derive(Debug)]
pub struct Queue {
    entries: Vec<Entry>,
    open: usize,
    frames: Frames,
}

/// An episode could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum QueueError {
    #[error("no episodes to label: give one or more .mcap files")]
    Empty,
    #[error("episode {index} is out of range: the queue has {count} (0..={})", count - 1)]
    OutOfRange { index: usize, count: usize },
    #[error(transparent)]
    Frames(#[from] FramesError),
}

impl Queue {
    /// Reads every episode of `paths` (in the order given), keeping the first one open.
    pub fn open(paths: &[PathBuf]) -> Result<Self, QueueError> {
        let mut entries = Vec::with_capacity(paths.len());
        let mut first = None;
        for path in paths {
            let frames = Frames::read(path)?;
            entries.push(Entry {
                path: path.clone(),
                name: display_name(path),
                frames: frames.rgb.len(),
                width: frames.width,
                height: frames.height,
                done: masks_dir(path).is_dir(),
                work: Work::default(),
            });
            first.get_or_insert(frames);
        }
        let frames = first.ok_or(QueueError::Empty)?;
        Ok(Self {
            entries,
            open: 0,
            frames,
        })
    }

    pub fn entries(&self) -> &[Entry] {
        &self.entries
    }

    /// Episode `index` and its frames, opening it (and setting the open one aside) if need be.
    pub fn get(&mut self, index: usize) -> Result<(&mut Entry, &Frames), QueueError> {
        let count = self.entries.len();
        if index >= count {
            return Err(QueueError::OutOfRange { index, count });
        }
        if index != self.open {
            let frames = Frames::read(&self.entries[index].path)?;
            let entry = &self.entries[index];
            if (frames.rgb.len(), frames.width, frames.height)
                != (entry.frames, entry.width, entry.height)
            {
                return Err(QueueError::Frames(FramesError::Frame {
                    path: entry.path.clone(),
                    index: 0,
                    detail: "the file changed while it was being labelled; restart flowrt label"
                        .to_owned(),
                }));
            }
            let left = &mut self.entries[self.open].work;
            left.timer.pause();
            if left.propagated.is_some() {
                left.changed();
            }
            (self.open, self.frames) = (index, frames);
        }
        Ok((&mut self.entries[index], &self.frames))
    }
}

fn display_name(path: &Path) -> String {
    path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::label::frames::tests::write_episode;

    fn episode(dir: &Path, name: &str, frames: usize) -> PathBuf {
        let path = dir.join(name);
        let frame = (2, 2, 6, vec![7; 12]);
        let stamps: Vec<u64> = (0..frames as u64).collect();
        write_episode(&path, &vec![frame; frames], &stamps, &BTreeMap::new());
        path
    }

    #[test]
    fn a_bad_episode_anywhere_in_the_queue_fails_the_start_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let good = episode(dir.path(), "good.mcap", 2);
        let empty = episode(dir.path(), "empty.mcap", 0);
        let err = Queue::open(&[good.clone(), empty]).unwrap_err().to_string();
        assert!(err.contains("empty.mcap"), "{err}");
        let missing = dir.path().join("missing.mcap");
        let err = Queue::open(&[good, missing]).unwrap_err().to_string();
        assert!(err.contains("missing.mcap"), "{err}");
    }

    #[test]
    fn switching_episodes_pauses_the_timer_and_drops_propagated_masks() {
        let dir = tempfile::tempdir().unwrap();
        let a = episode(dir.path(), "a.mcap", 2);
        let b = episode(dir.path(), "b.mcap", 3);
        std::fs::create_dir(masks_dir(&b)).unwrap();
        let mut queue = Queue::open(&[a, b]).unwrap();
        assert_eq!(
            queue.entries().iter().map(|e| e.done).collect::<Vec<_>>(),
            [false, true]
        );
        let (entry, _) = queue.get(0).unwrap();
        entry.work.timer.start();
        entry.work.propagated = Some(Vec::new());
        let (entry, frames) = queue.get(1).unwrap();
        assert_eq!((entry.name.as_str(), frames.rgb.len()), ("b.mcap", 3));
        let a = &queue.entries()[0].work;
        assert!(!a.timer.running() && a.propagated.is_none() && a.revision == 1);
        let err = queue.get(2).unwrap_err().to_string();
        assert!(err.contains("out of range"), "{err}");
    }
}
