//! Demo episodes into training samples: one [`Step`] per action period, with the frames already
//! resized and normalised exactly as deployment's preprocessing does them, the task objects' mask,
//! the proprioception at the frame's capture time and, at the steps the expert planned from, the
//! chunk it planned.
//!
//! The labels are the expert's chunks, not the measured motion: the servo anchors every chunk at
//! the pose measured at its `t_obs` and the arm trails its command (flowrt-ursim by about 0.2 s),
//! so the arm covers only part of each commanded step, and the expert, re-planning from where the
//! arm is, commands the catching up again in every chunk. Neither the measured deltas nor the
//! executed actions strung together are a chunk anyone planned; the expert's chunk with the
//! observation of its `t_obs` is what the policy has to reproduce. Chunks are recorded in the
//! expert's convention ([`crate::demos::expert::CONVENTION`]) and re-expressed in the one asked
//! for.
//!
//! Frames and masks are resized while an episode is read, so only the small tensors stay in
//! memory (the tiny presets: ~110 KB per view and step).
//!
//! Times: a recording stamps images with their capture time and robot states with their publish
//! time, both as Unix ns; a state's own `host_ns` is monotonic. The smallest difference between a
//! state's publish time and its `host_ns` is the recorder's clock offset (to within the publish
//! delay, microseconds), which puts the states on the frames' time axis.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use flowrt_runtime::msg::{self, ACTION_DIM, FrameHeader, PixelFormat};
use foxglove::Decode;
use rt_config::{ActionFrame, Rotation};

pub use super::error::DatasetError;
use super::executed::{RecordedChunk, executed, label};
use super::human_masks::ExternalMasks;
pub use super::mask::task_mask;
use super::meta::{Embodiment, EpisodeMeta, Labels, task_labels};
use flowrt_episode::decode::FrameDecoder;
use flowrt_episode::{Channel, ReadError, Recording, json};
use flowrt_infer::preprocess::Preprocessor;
use flowrt_infer::proprio::{PROPRIO_DIM, ProprioHistory, tcp_pose};
use flowrt_runtime::schedule::action::convert_chunk;

/// What to load and at which sizes.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadOptions {
    /// Agent-view model input, (height, width).
    pub agent_hw: (usize, usize),
    /// Hand-view model input, (height, width); None leaves the hand view out.
    pub hand_hw: Option<(usize, usize)>,
    /// Sizes of the task-object mask, (height, width), one mask per size and step.
    pub mask_hw: Vec<(usize, usize)>,
    /// Step period, ms; None takes each episode's `action_dt_ms`.
    pub step_dt_ms: Option<f64>,
    /// Only episodes whose summary says they succeeded.
    pub successful_only: bool,
    /// Only episodes of this embodiment (None: both).
    pub embodiment: Option<Embodiment>,
    /// Also episodes that ended in a fault (their summary has `fault`).
    pub include_faulted: bool,
    /// The convention actions are expressed in (`robot.action_frame`, `robot.rotation`).
    pub action_frame: ActionFrame,
    pub rotation: Rotation,
}

impl LoadOptions {
    /// Agent view for the tiny predictor (96x96, 48x48 masks), hand view as the tiny policy's
    /// encoder (56x56), in the embedded default's action convention.
    pub fn tiny() -> Self {
        Self {
            agent_hw: (96, 96),
            hand_hw: Some((56, 56)),
            mask_hw: vec![(48, 48)],
            step_dt_ms: None,
            successful_only: false,
            embodiment: None,
            include_faulted: false,
            action_frame: ActionFrame::Base,
            rotation: Rotation::EulerXyz,
        }
    }
}

/// One action period of an episode.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// Capture time of the agent frame, Unix ns.
    pub t_unix_ns: u64,
    /// Agent view, (3, H, W) planar, ImageNet-normalised.
    pub agent: Vec<f32>,
    /// Hand view, same layout (None: not asked for, or a human demo).
    pub hand: Option<Vec<f32>>,
    /// The task objects' mask at each of [`LoadOptions::mask_hw`], (H, W), 0 or 1.
    pub masks: Vec<Vec<f32>>,
    /// `[x, y, z, euler xyz, gripper]` at the frame's capture time (robot demos).
    pub proprio: Option<[f32; PROPRIO_DIM]>,
    /// The chunk the expert planned from this step's observation (robot demos, about every h_e
    /// steps), `[dx, dy, dz, r1, r2, r3, gripper]` per action in the deployment's convention.
    pub chunk: Option<Vec<[f32; ACTION_DIM]>>,
}

/// One demo episode.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    pub meta: EpisodeMeta,
    pub steps: Vec<Step>,
}

/// Every episode in `dirs` (each a directory of `*.mcap` or one file), in path order.
pub fn load(dirs: &[PathBuf], options: &LoadOptions) -> Result<Vec<Episode>, DatasetError> {
    let mut episodes = Vec::new();
    for path in episode_paths(dirs)? {
        let meta = read_meta(&path)?;
        if (options.successful_only && !meta.success)
            || options.embodiment.is_some_and(|e| e != meta.embodiment)
            || (meta.fault.is_some() && !options.include_faulted)
        {
            if let Some(fault) = &meta.fault {
                tracing::info!("skipping {} (ended in a fault: {fault})", path.display());
            }
            continue;
        }
        episodes.push(load_episode(meta, options)?);
    }
    Ok(episodes)
}

/// The episode files of `dirs`, sorted; an error when there are none.
pub fn episode_paths(dirs: &[PathBuf]) -> Result<Vec<PathBuf>, DatasetError> {
    let mut paths = Vec::new();
    for dir in dirs {
        if dir.is_file() {
            paths.push(dir.clone());
            continue;
        }
        let entries = std::fs::read_dir(dir).map_err(|source| DatasetError::Dir {
            dir: dir.clone(),
            source,
        })?;
        let mut found: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
            .collect();
        found.sort();
        paths.extend(found);
    }
    if paths.is_empty() {
        let names: Vec<String> = dirs.iter().map(|d| d.display().to_string()).collect();
        return Err(DatasetError::NoEpisodes {
            dirs: names.join(", "),
        });
    }
    Ok(paths)
}

/// The description in `path`'s summary.
pub fn read_meta(path: &Path) -> Result<EpisodeMeta, DatasetError> {
    let info = Recording::open(path)?.info()?;
    if !info.complete {
        return Err(DatasetError::Incomplete {
            path: path.to_owned(),
        });
    }
    EpisodeMeta::from_summary(path, &info.summary)
}

/// RTDE `robot_mode` of a running arm.
const ROBOT_MODE_RUNNING: i32 = 7;

/// An image message: its capture time (Unix ns) and the undecoded protobuf.
pub(crate) type Image = (u64, Vec<u8>);

/// The messages of one episode that the steps are built from.
#[derive(Default)]
pub(crate) struct Raw {
    /// Agent frames as RawImage bytes, in capture order, with their capture time (Unix ns).
    pub(crate) agent: Vec<Image>,
    pub(crate) hand: Vec<Image>,
    pub(crate) labels: BTreeMap<u64, Vec<u8>>,
    /// Robot states of a running arm with their publish time, Unix ns.
    pub(crate) states: Vec<(u64, json::RobotState)>,
    /// The chunks as recorded (`t_obs` monotonic).
    pub(crate) chunks: Vec<json::ActionChunk>,
}

pub(crate) fn read_raw(rec: &Recording) -> Result<Raw, ReadError> {
    let mut raw = Raw::default();
    // Compressed cameras (JPEG, H.264) are decoded here into RawImage bytes, as a raw recording
    // holds them; an H.264 frame before the first keyframe is left out.
    let mut frames = FrameDecoder::new();
    for m in rec.messages()? {
        let t = m.publish_time;
        match m.channel.topic.as_str() {
            topic
                if topic == Channel::FramesAgent.topic()
                    || topic == Channel::FramesHand.topic() =>
            {
                let Some(image) = frames.raw_bytes(&m).map_err(|e| rec.frame_err(e))? else {
                    continue;
                };
                let views = if topic == Channel::FramesAgent.topic() {
                    &mut raw.agent
                } else {
                    &mut raw.hand
                };
                views.push((t, image.into_owned()));
            }
            topic if topic == Channel::WorldMasks.topic() => {
                raw.labels.insert(t, m.data.into());
            }
            topic if topic == Channel::Actions.topic() => {
                if let Ok(c) = serde_json::from_slice::<json::ActionChunk>(&m.data) {
                    raw.chunks.push(c);
                }
            }
            topic if topic == Channel::RobotState.topic() => {
                // A state of a controller that is not running (a lost link, start-up) holds no
                // pose the arm had.
                if let Ok(s) = serde_json::from_slice::<json::RobotState>(&m.data)
                    && s.robot_mode == ROBOT_MODE_RUNNING
                    && s.tcp_pose.iter().any(|v| *v != 0.0)
                {
                    raw.states.push((t, s));
                }
            }
            _ => {}
        }
    }
    raw.agent.sort_by_key(|f| f.0);
    raw.hand.sort_by_key(|f| f.0);
    raw.states.sort_by_key(|s| s.1.host_ns);
    Ok(raw)
}

/// The label image recorded with each agent frame, in the frames' capture order (None where
/// the recorder lost it): the ground truth `flowrt label measure` scores masks against.
pub(crate) fn frame_labels(
    path: &Path,
) -> Result<Vec<Option<foxglove::messages::RawImage>>, DatasetError> {
    let raw = read_raw(&Recording::open(path)?)?;
    raw.agent
        .iter()
        .map(|(t, _)| {
            raw.labels
                .get(t)
                .map(|d| decode(path, "labels", d))
                .transpose()
        })
        .collect()
}

/// Unix minus monotonic time of the recording, from its robot states (see the module doc).
pub(crate) fn clock_offset(states: &[(u64, json::RobotState)]) -> Option<i128> {
    states
        .iter()
        .map(|(publish, s)| *publish as i128 - i128::from(s.host_ns))
        .min()
}

/// Monotonic `t_ns` on the Unix axis of the recording's clock `offset`.
pub(crate) fn unix_ns(t_ns: u64, offset: i128) -> u64 {
    (i128::from(t_ns) + offset).max(0) as u64
}

/// The robot states as the servo published them, `host_ns` moved onto the Unix axis.
pub(crate) fn history(states: &[(u64, json::RobotState)], offset: i128) -> ProprioHistory {
    let mut h = ProprioHistory::new(states.len());
    for (_, s) in states {
        h.push(&msg::RobotState {
            host_ns: unix_ns(s.host_ns, offset),
            tcp_pose: s.tcp_pose,
            gripper_width_m: s.gripper_width_m,
            ..msg::RobotState::default()
        });
    }
    h
}

/// The span of the robot's motion: from the first to the last state executing an action.
fn motion_span(states: &[(u64, json::RobotState)], h_offset: i128) -> Option<(u64, u64)> {
    let moving = states.iter().filter(|(_, s)| s.action_index.is_some());
    let t = |s: &json::RobotState| unix_ns(s.host_ns, h_offset);
    let first = moving.clone().next().map(|(_, s)| t(s))?;
    let last = moving.last().map(|(_, s)| t(s))?;
    Some((first, last))
}

/// Indices of the agent frames one action period apart, within `span` (plus a frame either side).
fn step_frames(agent: &[Image], dt_ns: u64, span: Option<(u64, u64)>) -> Vec<usize> {
    let start = span.map_or(0, |(first, _)| {
        agent.partition_point(|f| f.0 <= first).saturating_sub(1)
    });
    let end = span.map_or(agent.len(), |(_, last)| {
        (agent.partition_point(|f| f.0 < last) + 1).min(agent.len())
    });
    // Half a camera period of slack: frames arrive on the camera's grid, not the action's, so
    // the frame nearest each action time is taken (half an action period would take a 30 Hz
    // frame 67 ms after the last for 100 ms actions).
    let slack_ns = frame_period_ns(agent) / 2;
    let mut picked = Vec::new();
    let mut next_t = 0u64;
    for (i, (t, _)) in agent.iter().enumerate().take(end).skip(start) {
        if picked.is_empty() || *t + slack_ns >= next_t {
            picked.push(i);
            next_t = t + dt_ns;
        }
    }
    picked
}

/// The median interval between consecutive frames (0 with fewer than two).
fn frame_period_ns(agent: &[Image]) -> u64 {
    let mut gaps: Vec<u64> = agent.windows(2).map(|w| w[1].0 - w[0].0).collect();
    gaps.sort_unstable();
    gaps.get(gaps.len() / 2).copied().unwrap_or(0)
}

fn decode(
    path: &Path,
    what: &str,
    data: &[u8],
) -> Result<foxglove::messages::RawImage, DatasetError> {
    foxglove::messages::RawImage::decode(data).map_err(|e| DatasetError::Image {
        path: path.to_owned(),
        detail: format!("{what} is not a foxglove.RawImage: {e}"),
    })
}

/// Normalises one recorded RGB frame into a new vector through `pre` (built on first use, for
/// the recording's frame size).
fn normalise(
    path: &Path,
    camera: &'static str,
    data: &[u8],
    out_hw: (usize, usize),
    pre: &mut Option<Preprocessor>,
) -> Result<Vec<f32>, DatasetError> {
    let image = decode(path, camera, data)?;
    let header = FrameHeader {
        format: PixelFormat::Rgb8.code(),
        width: image.width,
        height: image.height,
        stride_bytes: image.step,
        ..FrameHeader::default()
    };
    let pre =
        pre.get_or_insert_with(|| Preprocessor::new(camera, (image.width, image.height), out_hw));
    let mut out = Vec::with_capacity(pre.frame_len());
    pre.push_normalised(&header, &image.data, &mut out)
        .map_err(|source| DatasetError::Frame {
            path: path.to_owned(),
            source,
        })?;
    Ok(out)
}

/// Reads one episode into steps.
pub fn load_episode(meta: EpisodeMeta, options: &LoadOptions) -> Result<Episode, DatasetError> {
    let path = meta.path.clone();
    let labels_of_task = task_labels(meta.world_task()?);
    let rec = Recording::open(&path)?;
    let mut raw = read_raw(&rec)?;
    let external = ExternalMasks::find(&path);
    if external.is_none() {
        // A label image the recorder lost (its queue overran) takes its agent frame out.
        let labels = &raw.labels;
        raw.agent.retain(|f| labels.contains_key(&f.0));
    }
    if raw.agent.is_empty() {
        return Err(DatasetError::NoFrames { path });
    }
    let dt_ms = options.step_dt_ms.unwrap_or(meta.action_dt_ms);
    let dt_ns = (dt_ms * 1e6).round().max(1.0) as u64;
    let offset = clock_offset(&raw.states);
    let states = offset.map(|o| history(&raw.states, o));
    let span = offset.and_then(|o| motion_span(&raw.states, o));
    let picked = step_frames(&raw.agent, dt_ns, span);

    let (mut agent_pre, mut hand_pre) = (None, None);
    let mut steps: Vec<Step> = Vec::with_capacity(picked.len());
    for &i in &picked {
        let (t, data) = &raw.agent[i];
        let agent = normalise(&path, "agent", data, options.agent_hw, &mut agent_pre)?;
        let hand = match (options.hand_hw, raw.hand.is_empty()) {
            (Some(hw), false) => {
                // The hand frame of the same camera tick: the nearest capture time.
                let j = raw
                    .hand
                    .partition_point(|f| f.0 < *t)
                    .min(raw.hand.len() - 1);
                let j = if j > 0 && t.abs_diff(raw.hand[j - 1].0) < t.abs_diff(raw.hand[j].0) {
                    j - 1
                } else {
                    j
                };
                Some(normalise(&path, "hand", &raw.hand[j].1, hw, &mut hand_pre)?)
            }
            _ => None,
        };
        let masks = match (&external, raw.labels.get(t)) {
            // An external tracker's masks (real demos) replace the recorded labels.
            (Some(masks), _) => {
                let frame = decode(&path, "agent", data)?;
                let frame_wh = (frame.width as usize, frame.height as usize);
                masks.masks(i, frame_wh, &options.mask_hw)?
            }
            (None, Some(data)) => {
                let img = decode(&path, "labels", data)?;
                let (w, h) = (img.width as usize, img.height as usize);
                if img.data.len() < w * h {
                    return Err(DatasetError::Image {
                        path,
                        detail: format!(
                            "a {w}x{h} label image holds only {} bytes",
                            img.data.len()
                        ),
                    });
                }
                options
                    .mask_hw
                    .iter()
                    .map(|&hw| task_mask(&img.data, w, h, labels_of_task, hw))
                    .collect()
            }
            (None, None) => {
                return Err(DatasetError::Image {
                    path,
                    detail: format!(
                        "no label image captured with the agent frame at {t} ns; for demos without ground truth put a tracker's masks next to the episode (docs/demos.md)"
                    ),
                });
            }
        };
        let proprio = states.as_ref().and_then(|h| h.at(*t));
        steps.push(Step {
            t_unix_ns: *t,
            agent,
            hand,
            masks,
            proprio: proprio.map(|p| p.map(|v| v as f32)),
            chunk: None,
        });
    }
    if let (Some(offset), Some(h)) = (offset, &states) {
        let to = (options.action_frame, options.rotation);
        label_steps(&meta, &raw, offset, h, dt_ns, to, &mut steps);
    }
    Ok(Episode { meta, steps })
}

/// Robot demos: each chunk's label at the step nearest its `t_obs` (a later chunk of the same
/// step replaces an earlier one), in convention `to`, anchored at the pose of that time.
fn label_steps(
    meta: &EpisodeMeta,
    raw: &Raw,
    offset: i128,
    h: &ProprioHistory,
    dt_ns: u64,
    to: (ActionFrame, Rotation),
    steps: &mut [Step],
) {
    if steps.is_empty() {
        return;
    }
    let pose_at = |t: u64| h.at(t).map(|p| tcp_pose(&p));
    let recorded: Vec<RecordedChunk<'_>> = raw
        .chunks
        .iter()
        .map(|c| RecordedChunk::of(c, offset))
        .collect();
    let done = match meta.labels {
        Labels::Planned => Vec::new(),
        Labels::Executed => {
            let ticks = raw
                .states
                .iter()
                .filter_map(|(_, s)| Some((s.chunk_id, s.action_index?)));
            executed(&recorded, ticks, pose_at, meta.convention)
        }
    };
    let slack_ns = dt_ns / 2;
    for c in &recorded {
        let t = c.t_obs_unix_ns;
        let k = steps.partition_point(|s| s.t_unix_ns < t);
        let nearest = [k.saturating_sub(1), k.min(steps.len() - 1)]
            .into_iter()
            .min_by_key(|&i| steps[i].t_unix_ns.abs_diff(t));
        let (Some(k), Some(pose)) = (nearest, pose_at(t)) else {
            continue;
        };
        if steps[k].t_unix_ns.abs_diff(t) > slack_ns {
            continue;
        }
        let chunk = match meta.labels {
            Labels::Planned => Some(convert_chunk(c.actions, &pose, meta.convention, to)),
            Labels::Executed => label(&done, t, &pose, c.actions.len(), to),
        };
        if let Some(chunk) = chunk {
            steps[k].chunk = Some(chunk.iter().map(|a| a.map(|v| v as f32)).collect());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_are_one_action_period_apart_on_the_camera_grid() {
        // 30 Hz frames with a little jitter, 100 ms actions: every third frame.
        let agent: Vec<Image> = (0..31u64)
            .map(|k| (k * 33_333_333 + (k % 2) * 1_000_000, Vec::new()))
            .collect();
        let picked = step_frames(&agent, 100_000_000, None);
        assert_eq!(picked, (0..31).step_by(3).collect::<Vec<_>>());
    }
}
