//! Several seeds in one episode: each keyframe's mask is carried forwards to the next keyframe
//! (the first one's also backwards to frame 0), so a mask that drifts is corrected by clicking
//! again where it went wrong, and the frames before that keep what they had.
//!
//! Not the nearest keyframe: splitting at the midpoint handed the good frames before a
//! correction to a backward track from it, which drifted in turn; a simulated user re-clicking
//! wherever the IoU fell below 0.8 (`flowrt label measure`) chased that error over five
//! keyframes and ended worse than one seed (robot demo seed 1000: mean IoU 0.935 to 0.923).

use std::ops::Range;

use super::{LabelError, Mask, Rgb, Tracker};

/// Splits frames `0..frames` among `keyframes` (ascending, each below `frames`): each frame
/// goes to the last keyframe at or before it, and the frames before the first keyframe to the
/// first. One range per keyframe, in order.
pub fn regions(keyframes: &[usize], frames: usize) -> Vec<Range<usize>> {
    (keyframes.iter().enumerate())
        .map(|(i, &k)| {
            let start = if i == 0 { 0 } else { k };
            start..keyframes.get(i + 1).copied().unwrap_or(frames)
        })
        .collect()
}

/// One mask per frame of `frames`, each from its keyframe of `seeds` (frame, mask; ascending)
/// as [`regions`] assigns them: one tracker call per keyframe over its own region, so every
/// frame is tracked once. An error names the keyframe and its frames.
pub fn propagate(
    tracker: &mut (impl Tracker + ?Sized),
    frames: &[Rgb<'_>],
    seeds: &[(usize, &Mask)],
) -> Result<Vec<Mask>, LabelError> {
    let keyframes: Vec<usize> = seeds.iter().map(|(frame, _)| *frame).collect();
    let mut masks = Vec::with_capacity(frames.len());
    for ((keyframe, mask), region) in seeds.iter().zip(regions(&keyframes, frames.len())) {
        let (first, last) = (region.start, region.end.saturating_sub(1));
        let part = &frames[region];
        let within = |e| {
            LabelError::Invalid(format!(
                "from keyframe {keyframe} over frames {first}..={last}: {e}"
            ))
        };
        let got = tracker
            .propagate(part, keyframe - first, mask)
            .map_err(within)?;
        if got.len() != part.len() {
            return Err(LabelError::Invalid(format!(
                "returned {} masks for the {} frames {first}..={last} of keyframe {keyframe}",
                got.len(),
                part.len()
            )));
        }
        masks.extend(got);
    }
    Ok(masks)
}

#[cfg(test)]
mod tests {
    use super::regions;

    #[test]
    fn each_frame_goes_to_the_last_keyframe_before_it_and_the_head_to_the_first() {
        let bounds = |keyframes: &[usize], frames| -> Vec<(usize, usize)> {
            (regions(keyframes, frames).iter())
                .map(|r| (r.start, r.end))
                .collect()
        };
        assert_eq!(bounds(&[0], 3), [(0, 3)]);
        assert_eq!(bounds(&[2], 5), [(0, 5)]);
        assert_eq!(bounds(&[2, 5], 8), [(0, 5), (5, 8)]);
        assert_eq!(bounds(&[3, 4, 7], 8), [(0, 4), (4, 7), (7, 8)]);
    }
}
