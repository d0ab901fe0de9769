//! How good the labeller is where the truth is known: on synthetic-world episodes, simulated
//! clicks on frame 0's task objects, the seed mask's IoU against the recorded label image, and
//! the IoU of every propagated mask (forwards from frame 0, backwards from a middle seed).
//!
//! ```no_run
//! use flowrt_learn::label::{measure::measure, segment::ClickSegmenter, track::FlowTracker};
//! let paths = [std::path::PathBuf::from("/tmp/demos/h")];
//! let report = measure(&paths, &mut ClickSegmenter::default(), &mut FlowTracker::default())?;
//! println!("{}", serde_json::to_string_pretty(&report)?);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! A third pass stands in for the user who watches the propagated overlay and clicks again where
//! it went wrong: each frame whose mask falls below [`REDO_IOU`] gets a keyframe (up to
//! [`MAX_KEYFRAMES`]), and the masks are propagated again from every keyframe
//! ([`super::keyframes`]).
//!
//! The clicks are what a careful user does: the deepest point of each task object's visible
//! region and a few more well inside it, and two negative clicks on the background a short way
//! off its boundary, where a segmenter leaks.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use super::frames::{Frames, FramesError};
use super::raster::{distance_inside, regions};
use super::{Click, LabelError, Mask, Segmenter, Tracker, iou, keyframes};
use crate::dataset::{DatasetError, episode_paths, frame_labels, read_meta};
use crate::meta::task_labels;

/// Positive clicks per task object (the deepest point first).
const POSITIVE_CLICKS: usize = 4;
/// Objects smaller than this many pixels get no clicks (a sliver at the image's edge).
const MIN_OBJECT_PX: usize = 30;
/// How far outside the object the negative clicks go, pixels.
const NEGATIVE_OFFSET_PX: u32 = 12;
/// A propagated mask this far off the truth is what a user sees going wrong and re-clicks.
pub const REDO_IOU: f64 = 0.8;
/// Keyframes the simulated user sets at most, frame 0 included.
pub const MAX_KEYFRAMES: usize = 5;

/// Measuring failed.
#[derive(Debug, thiserror::Error)]
pub enum MeasureError {
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error(transparent)]
    Frames(#[from] FramesError),
    #[error("{path}: {source}")]
    Label { path: PathBuf, source: LabelError },
    #[error(
        "{path}: frame {index} has no recorded label image; measuring needs synthetic episodes \
         (`flowrt demos`), whose recordings hold /world/masks"
    )]
    NoTruth { path: PathBuf, index: usize },
    #[error("{path}: no task object is visible in frame 0, so there is nothing to click")]
    NothingToClick { path: PathBuf },
}

/// One episode's scores.
#[derive(Debug, Clone, Serialize)]
pub struct EpisodeScore {
    pub path: PathBuf,
    pub frames: usize,
    pub clicks: usize,
    /// IoU of the segmenter's mask on frame 0 against the truth.
    pub seed_iou: f64,
    /// IoU per frame of the masks propagated forwards from frame 0's clicked mask.
    pub forward_iou: Vec<f64>,
    pub forward_mean_iou: f64,
    pub forward_min_iou: f64,
    /// The middle frame, seeded with its clicked mask and propagated to both ends.
    pub backward_seed: usize,
    pub backward_seed_iou: f64,
    /// IoU per frame from the middle seed (frames before it propagated backwards).
    pub backward_iou: Vec<f64>,
    /// Mean over the frames before the middle seed.
    pub backward_mean_iou: f64,
    /// The keyframes the simulated user set (frame 0, then where the mask went wrong).
    pub keyframes: Vec<usize>,
    /// IoU per frame propagated from those keyframes.
    pub keyframed_iou: Vec<f64>,
    pub keyframed_mean_iou: f64,
    pub keyframed_min_iou: f64,
    /// Wall time of one segment call, ms.
    pub segment_ms: f64,
    /// Wall time of the forward propagation per frame, ms.
    pub propagate_ms_per_frame: f64,
}

/// Scores of every episode and their means.
#[derive(Debug, Clone, Serialize)]
pub struct MeasureReport {
    pub episodes: Vec<EpisodeScore>,
    pub mean_seed_iou: f64,
    /// Mean over episodes of each episode's mean forward IoU.
    pub mean_forward_iou: f64,
    pub min_forward_iou: f64,
    pub mean_backward_iou: f64,
    pub mean_keyframed_iou: f64,
    pub mean_keyframes: f64,
    pub mean_segment_ms: f64,
    pub mean_propagate_ms_per_frame: f64,
}

fn mean(v: impl IntoIterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for x in v {
        s += x;
        n += 1;
    }
    if n == 0 { 0.0 } else { s / n as f64 }
}

/// The clicks a user would make on `truth` (see the module doc).
pub fn simulated_clicks(truth: &Mask) -> Vec<Click> {
    let (w, h) = (truth.width, truth.height);
    let inside: Vec<bool> = truth.data.iter().map(|&v| v != 0).collect();
    let depth = distance_inside(&inside, w, h);
    let outside: Vec<bool> = inside.iter().map(|&v| !v).collect();
    let away = distance_inside(&outside, w, h);
    let (id, count) = regions(&truth.data, w, h);
    let at = |i: usize, positive| Click {
        x: (i % w) as f64 + 0.5,
        y: (i / w) as f64 + 0.5,
        positive,
    };
    let mut clicks = Vec::new();
    for r in 1..=count {
        let cells: Vec<usize> = (0..w * h).filter(|&i| id[i] == r).collect();
        if cells.len() < MIN_OBJECT_PX {
            continue;
        }
        // Farthest-point sampling among the cells at least half as deep as the deepest.
        let deepest = cells
            .iter()
            .copied()
            .max_by_key(|&i| depth[i])
            .unwrap_or(cells[0]);
        let deep: Vec<usize> = cells
            .iter()
            .copied()
            .filter(|&i| 2 * depth[i] >= depth[deepest])
            .collect();
        let dist2 = |a: usize, b: usize| {
            let (dx, dy) = (
                (a % w) as i64 - (b % w) as i64,
                (a / w) as i64 - (b / w) as i64,
            );
            dx * dx + dy * dy
        };
        let mut picked = vec![deepest];
        while picked.len() < POSITIVE_CLICKS {
            let next = deep
                .iter()
                .copied()
                .max_by_key(|&i| picked.iter().map(|&p| dist2(i, p)).min().unwrap_or(0));
            match next {
                Some(i) if !picked.contains(&i) => picked.push(i),
                _ => break,
            }
        }
        clicks.extend(picked.into_iter().map(|i| at(i, true)));
        // Negative: the background cells at the offset, nearest left and right of the centre.
        let ring: Vec<usize> = (0..w * h)
            .filter(|&i| away[i] == NEGATIVE_OFFSET_PX)
            .filter(|&i| {
                cells
                    .iter()
                    .any(|&c| dist2(i, c) <= i64::from(NEGATIVE_OFFSET_PX.pow(2) + 2))
            })
            .collect();
        let (cx, cy) = (deepest % w, deepest / w);
        for side in [-1i64, 1] {
            let best = ring
                .iter()
                .copied()
                .filter(|&i| ((i % w) as i64 - cx as i64) * side > 0)
                .min_by_key(|&i| ((i / w) as i64 - cy as i64).abs());
            clicks.extend(best.map(|i| at(i, false)));
        }
    }
    clicks
}

/// The truth of every frame: the union of the task's labels in each recorded label image.
fn truths(path: &Path, frames: &Frames) -> Result<Vec<Mask>, MeasureError> {
    let labels = task_labels(read_meta(path)?.world_task()?);
    let images = frame_labels(path)?;
    let mut out = Vec::with_capacity(images.len());
    for (index, image) in images.into_iter().enumerate() {
        let no_truth = || MeasureError::NoTruth {
            path: path.to_owned(),
            index,
        };
        let image = image.ok_or_else(no_truth)?;
        let (w, h) = (image.width as usize, image.height as usize);
        let step = (image.step as usize).max(w);
        if (w, h) != (frames.width, frames.height) || image.data.len() < step * (h - 1) + w {
            return Err(no_truth());
        }
        let data = (0..w * h)
            .map(|i| u8::from(labels.contains(&image.data[(i / w) * step + i % w])))
            .collect();
        out.push(Mask {
            width: w,
            height: h,
            data,
        });
    }
    Ok(out)
}

/// Scores `segmenter` and `tracker` on the episodes in `paths` (files or directories of them).
pub fn measure(
    paths: &[PathBuf],
    segmenter: &mut dyn Segmenter,
    tracker: &mut dyn Tracker,
) -> Result<MeasureReport, MeasureError> {
    let mut episodes = Vec::new();
    for path in episode_paths(paths)? {
        episodes.push(measure_episode(&path, segmenter, tracker)?);
    }
    let of = |f: fn(&EpisodeScore) -> f64| mean(episodes.iter().map(f));
    Ok(MeasureReport {
        mean_seed_iou: of(|e| e.seed_iou),
        mean_forward_iou: of(|e| e.forward_mean_iou),
        min_forward_iou: episodes
            .iter()
            .map(|e| e.forward_min_iou)
            .fold(1.0, f64::min),
        mean_backward_iou: of(|e| e.backward_mean_iou),
        mean_keyframed_iou: of(|e| e.keyframed_mean_iou),
        mean_keyframes: of(|e| e.keyframes.len() as f64),
        mean_segment_ms: of(|e| e.segment_ms),
        mean_propagate_ms_per_frame: of(|e| e.propagate_ms_per_frame),
        episodes,
    })
}

fn measure_episode(
    path: &Path,
    segmenter: &mut dyn Segmenter,
    tracker: &mut dyn Tracker,
) -> Result<EpisodeScore, MeasureError> {
    let frames = Frames::read(path)?;
    let truth = truths(path, &frames)?;
    let rgb = frames.all();
    let label = |source| MeasureError::Label {
        path: path.to_owned(),
        source,
    };
    let clicked = |segmenter: &mut dyn Segmenter, index: usize| {
        let clicks = simulated_clicks(&truth[index]);
        if !clicks.iter().any(|c| c.positive) {
            return Err(MeasureError::NothingToClick {
                path: path.to_owned(),
            });
        }
        let t = Instant::now();
        let mask = segmenter
            .segment(rgb[index], &clicks, None)
            .map_err(label)?;
        Ok((mask, clicks.len(), t.elapsed().as_secs_f64() * 1e3))
    };
    let score = |masks: &[Mask]| -> Vec<f64> {
        masks
            .iter()
            .zip(&truth)
            .map(|(m, t)| iou(m, t).unwrap_or(0.0))
            .collect()
    };

    let (seed, clicks, segment_ms) = clicked(segmenter, 0)?;
    let t = Instant::now();
    let forward = tracker.propagate(&rgb, 0, &seed).map_err(label)?;
    let propagate_ms_per_frame = t.elapsed().as_secs_f64() * 1e3 / rgb.len().max(1) as f64;
    let forward_iou = score(&forward);

    // The middle seed; a frame where the object is hidden falls back to the nearest visible one.
    let middle = (0..rgb.len())
        .map(|k| rgb.len() / 2 + k)
        .find(|&k| {
            k < rgb.len() && truth[k].data.iter().filter(|&&v| v != 0).count() >= MIN_OBJECT_PX
        })
        .unwrap_or(0);
    let (mid_mask, _, _) = clicked(segmenter, middle)?;
    let backward = tracker.propagate(&rgb, middle, &mid_mask).map_err(label)?;
    let backward_iou = score(&backward);

    let visible = |k: usize| truth[k].data.iter().filter(|&&v| v != 0).count() >= MIN_OBJECT_PX;
    let mut seeds = vec![(0, seed.clone())];
    let mut keyframed_iou = forward_iou.clone();
    while seeds.len() < MAX_KEYFRAMES {
        // The first frame gone wrong that is not a keyframe already (a segmenter may fail on
        // a frame too: it is not clicked twice).
        let seeded = |k: usize| seeds.iter().any(|(s, _)| *s == k);
        let Some(wrong) =
            (0..rgb.len()).find(|&k| keyframed_iou[k] < REDO_IOU && visible(k) && !seeded(k))
        else {
            break;
        };
        let (mask, _, _) = clicked(segmenter, wrong)?;
        seeds.push((wrong, mask));
        seeds.sort_by_key(|(k, _)| *k);
        let refs: Vec<(usize, &Mask)> = seeds.iter().map(|(k, m)| (*k, m)).collect();
        keyframed_iou = score(&keyframes::propagate(tracker, &rgb, &refs).map_err(label)?);
    }
    Ok(EpisodeScore {
        keyframes: seeds.iter().map(|(k, _)| *k).collect(),
        keyframed_mean_iou: mean(keyframed_iou.iter().copied()),
        keyframed_min_iou: keyframed_iou.iter().copied().fold(1.0, f64::min),
        keyframed_iou,
        path: path.to_owned(),
        frames: rgb.len(),
        clicks,
        seed_iou: forward_iou[0],
        forward_mean_iou: mean(forward_iou.iter().copied()),
        forward_min_iou: forward_iou.iter().copied().fold(1.0, f64::min),
        forward_iou,
        backward_seed: middle,
        backward_seed_iou: backward_iou[middle],
        backward_mean_iou: mean(backward_iou[..middle].iter().copied()),
        backward_iou,
        segment_ms,
        propagate_ms_per_frame,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clicks_fall_inside_each_object_and_negatives_outside_it() {
        let (w, h) = (80, 60);
        let mut data = vec![0u8; w * h];
        for (x0, y0) in [(10, 10), (50, 30)] {
            for y in y0..y0 + 16 {
                for x in x0..x0 + 20 {
                    data[y * w + x] = 1;
                }
            }
        }
        data[59 * w + 79] = 1; // A one-pixel sliver gets no clicks.
        let truth = Mask {
            width: w,
            height: h,
            data,
        };
        let clicks = simulated_clicks(&truth);
        let on = |c: &Click| truth.data[c.y as usize * w + c.x as usize] == 1;
        let positive: Vec<&Click> = clicks.iter().filter(|c| c.positive).collect();
        assert_eq!(positive.len(), 2 * POSITIVE_CLICKS, "{clicks:?}");
        assert!(positive.iter().all(|c| on(c)));
        assert!(positive.iter().any(|c| c.x < 40.0) && positive.iter().any(|c| c.x > 40.0));
        let negative: Vec<&Click> = clicks.iter().filter(|c| !c.positive).collect();
        assert!(
            negative.len() >= 3 && negative.iter().all(|c| !on(c)),
            "{negative:?}"
        );
    }
}
