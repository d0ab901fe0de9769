//! A demo's static head and tail: the time before the operator first moved anything and after
//! they last did, cut as the paper does ("static frames at the start and end removed"); pauses
//! in between stay, they are part of how a person demonstrates.

use flowrt_episode::{Channel, ReadError, Recording, json};
use flowrt_runtime::motion::TcpPose;
use rt_config::Teleop;

/// A pixel changed when it moved by more than this of full scale (sensor noise stays below).
const PIXEL_CHANGED: u8 = 26;

/// The log-time span (Unix ns) of `rec` to keep: from a margin before the first motion to a
/// margin after the last. None when nothing moved (the whole episode is static).
pub fn window(rec: &Recording, cfg: &Teleop, robot: bool) -> Result<Option<(u64, u64)>, ReadError> {
    let margin_ns = (cfg.trim_margin_s * 1e9) as u64;
    let motion = if robot {
        robot_motion(&robot_samples(rec)?, cfg.trim_m, cfg.trim_rad)
    } else {
        frame_motion(rec, cfg.trim_pixels)?
    };
    Ok(motion.map(|(first, last)| {
        (
            first.saturating_sub(margin_ns),
            last.saturating_add(margin_ns),
        )
    }))
}

/// One robot state: its log time, TCP pose and gripper width.
pub type Sample = (u64, [f64; 6], f64);

fn robot_samples(rec: &Recording) -> Result<Vec<Sample>, ReadError> {
    Ok(rec
        .messages()?
        .filter(|m| m.channel.topic == Channel::RobotState.topic())
        .filter_map(|m| {
            let s: json::RobotState = serde_json::from_slice(&m.data).ok()?;
            // A controller that is not running reports no pose the arm had.
            (s.tcp_pose.iter().any(|v| *v != 0.0)).then_some((
                m.log_time,
                s.tcp_pose,
                s.gripper_width_m,
            ))
        })
        .collect())
}

/// The times of the last sample still at the first one's pose before the motion and of the
/// first sample at the last one's pose after it: moved means more than `trim_m`, `trim_rad` or
/// a millimetre of gripper away.
pub fn robot_motion(samples: &[Sample], trim_m: f64, trim_rad: f64) -> Option<(u64, u64)> {
    let moved = |a: &Sample, b: &Sample| {
        let (d_m, d_rad) = TcpPose::from_ur(a.1).distance(&TcpPose::from_ur(b.1));
        d_m > trim_m || d_rad > trim_rad || (a.2 - b.2).abs() > 1e-3
    };
    let (start, end) = motion_span(samples, moved)?;
    Some((samples[start].0, samples[end].0))
}

/// Indices of the last item still like the first before anything moved, and of the first item
/// like the last after: the motion lies between them.
fn motion_span<T>(items: &[T], moved: impl Fn(&T, &T) -> bool) -> Option<(usize, usize)> {
    let (first, last) = (items.first()?, items.last()?);
    span(items, |s| moved(s, first), |s| moved(s, last))
}

/// [`motion_span`] given, per item, whether it differs from the first and from the last.
fn span<T>(
    items: &[T],
    from_first: impl Fn(&T) -> bool,
    from_last: impl Fn(&T) -> bool,
) -> Option<(usize, usize)> {
    let start = items.iter().position(from_first)?;
    let end = items.iter().rposition(from_last)?;
    Some((start.saturating_sub(1), (end + 1).min(items.len() - 1)))
}

/// Two passes over the agent frames, so a long episode is never held in memory whole: the
/// first finds its first and last frame, the second compares every frame with them.
fn frame_motion(rec: &Recording, trim_pixels: f64) -> Result<Option<(u64, u64)>, ReadError> {
    let agent = || -> Result<_, ReadError> {
        Ok(rec
            .frames(Channel::FramesAgent.topic())?
            .filter_map(|f| f.ok())
            .map(|f| (f.message.log_time, f.image.data)))
    };
    let mut frames = agent()?;
    let Some(first) = frames.next() else {
        return Ok(None);
    };
    let last = frames.last().unwrap_or_else(|| first.clone());
    Ok(pixel_motion(agent()?, &first.1, &last.1, trim_pixels))
}

/// [`robot_motion`] for `frames`, whose first and last are `first` and `last`: moved means more
/// than `trim_pixels` of the pixels differ.
pub fn pixel_motion<D: AsRef<[u8]>>(
    frames: impl IntoIterator<Item = (u64, D)>,
    first: &[u8],
    last: &[u8],
    trim_pixels: f64,
) -> Option<(u64, u64)> {
    let changed = |a: &[u8], b: &[u8]| {
        if a.len() != b.len() || a.is_empty() {
            return true;
        }
        let n = a
            .iter()
            .zip(b)
            .filter(|(x, y)| x.abs_diff(**y) > PIXEL_CHANGED)
            .count();
        n as f64 / a.len() as f64 > trim_pixels
    };
    let moved: Vec<(u64, bool, bool)> = (frames.into_iter())
        .map(|(t, d)| (t, changed(d.as_ref(), first), changed(d.as_ref(), last)))
        .collect();
    let (start, end) = span(&moved, |m| m.1, |m| m.2)?;
    Some((moved[start].0, moved[end].0))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(t: u64, x: f64) -> Sample {
        (t, [x, -0.5, 0.2, std::f64::consts::PI, 0.0, 0.0], 0.02)
    }

    #[test]
    fn the_static_head_and_tail_go_and_a_pause_in_between_stays() {
        let mut s: Vec<Sample> = (0..10).map(|t| at(t, 0.0)).collect();
        // Moves 1 cm per step from t = 10 to 14, pauses until 30, moves again to 34, rests.
        s.extend((10..15).map(|t| at(t, 0.01 * (t - 9) as f64)));
        s.extend((15..30).map(|t| at(t, 0.05)));
        s.extend((30..35).map(|t| at(t, 0.05 + 0.01 * (t - 29) as f64)));
        s.extend((35..60).map(|t| at(t, 0.10)));
        assert_eq!(robot_motion(&s, 0.002, 0.01), Some((9, 34)));
    }

    #[test]
    fn noise_below_the_threshold_is_not_motion() {
        let s: Vec<Sample> = (0..50)
            .map(|t| at(t, 0.001 * ((t % 3) as f64 - 1.0)))
            .collect();
        assert_eq!(robot_motion(&s, 0.002, 0.01), None);
    }

    #[test]
    fn a_gripper_that_closes_is_motion() {
        let mut s: Vec<Sample> = (0..20).map(|t| at(t, 0.0)).collect();
        s[12].2 = 0.0;
        for x in &mut s[12..] {
            x.2 = 0.0;
        }
        assert_eq!(robot_motion(&s, 0.002, 0.01), Some((11, 12)));
    }

    #[test]
    fn frames_move_where_enough_pixels_change() {
        let still = vec![100u8; 1000];
        let mut moved = still.clone();
        moved[..50].fill(200);
        let mut frames: Vec<(u64, Vec<u8>)> = (0..5).map(|t| (t, still.clone())).collect();
        frames.extend((5..8).map(|t| (t, moved.clone())));
        // A flicker of 0.1 % of the pixels is noise at the 0.2 % threshold.
        let mut flicker = moved.clone();
        flicker[999] = 0;
        frames.push((8, flicker));
        let (first, last) = (frames[0].1.clone(), frames[frames.len() - 1].1.clone());
        assert_eq!(pixel_motion(frames, &first, &last, 0.002), Some((4, 5)));
    }
}
