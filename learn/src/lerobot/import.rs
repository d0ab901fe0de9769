//! `flowrt import lerobot`: a LeRobotDataset v3.0 into flowrt demo episodes.
//!
//! Each dataset episode becomes one MCAP file in the recorder's format, on a clock of one frame
//! period per dataset frame: per frame a robot state (the state vector as the TCP pose and
//! gripper, `robot_mode` running, executing action 0 of that frame's chunk), a one-action chunk
//! observed at the frame (the frame's action, as a delta in the map's convention; absolute
//! actions become the delta from the frame's pose to their target, base frame, `euler_xyz`),
//! the frames of the mapped views and a label image (the mask video where the map names one,
//! else empty). The summary says `labels = executed`: the trainer strings the executed actions
//! into chunks ([`crate::Labels::Executed`]), whose first action is the dataset's.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use flowrt_episode::{Channel, EpisodeWriter, RawImage, json};
use flowrt_runtime::msg::ACTION_DIM;
use flowrt_runtime::schedule::action::delta_action;
use rt_config::{ActionFrame, Rotation};
use serde::Serialize;

use super::LeRobotError;
use super::info::{self, FlowrtEpisode, Info};
use super::map::{ActionKind, FeatureMap, describe};
use super::parquet::Table;
use crate::meta::{Embodiment, EpisodeMeta, Labels, task_labels};
use crate::video::{Mp4Reader, RgbFrame};

/// `flowrt import lerobot`.
#[derive(Debug, Clone, clap::Args)]
pub struct ImportArgs {
    /// The dataset's root (the directory with meta/info.json).
    #[arg(value_name = "DIR")]
    pub dataset: PathBuf,
    /// Where the demo episodes go (created; existing episode files are not overwritten).
    #[arg(long, value_name = "DEMOS")]
    pub out: PathBuf,
    /// Which features are the views, state and action, and how actions are expressed (TOML;
    /// docs/lerobot.md). Default: info.json's flowrt block, else flowrt's own keys.
    #[arg(long, value_name = "MAP.toml")]
    pub map: Option<PathBuf>,
    /// Only these episode indices (comma-separated).
    #[arg(long, value_delimiter = ',')]
    pub episodes: Option<Vec<u64>>,
}

/// What an import wrote.
#[derive(Debug, Clone, Serialize)]
pub struct ImportReport {
    pub dataset: PathBuf,
    pub out: PathBuf,
    pub fps: u32,
    pub episodes: Vec<ImportedEpisode>,
    /// Things the user should know (assumed conventions, empty masks).
    pub notes: Vec<String>,
    pub seconds: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct ImportedEpisode {
    pub episode_index: u64,
    pub path: PathBuf,
    pub frames: u64,
    /// Frames per view that the videos held for the episode.
    pub video_frames: BTreeMap<String, u64>,
}

/// One row of `meta/episodes`.
#[derive(Debug, Clone)]
struct EpisodeEntry {
    index: u64,
    tasks: Vec<String>,
    /// Per video key: (chunk, file, from_s, to_s).
    videos: BTreeMap<String, (u64, u64, f64, f64)>,
}

fn read_episodes(root: &Path, video_keys: &[String]) -> Result<Vec<EpisodeEntry>, LeRobotError> {
    let files = parquet_files(&root.join("meta/episodes"))?;
    let mut out = Vec::new();
    for path in files {
        let t = Table::read(&path)?;
        let index = t.ints("episode_index")?;
        let tasks = if t.has("tasks") {
            t.string_lists("tasks")?
        } else {
            vec![Vec::new(); index.len()]
        };
        let mut videos: Vec<BTreeMap<String, (u64, u64, f64, f64)>> =
            vec![BTreeMap::new(); index.len()];
        for key in video_keys {
            let c = t.ints(&format!("videos/{key}/chunk_index"))?;
            let f = t.ints(&format!("videos/{key}/file_index"))?;
            let from = t.floats(&format!("videos/{key}/from_timestamp"))?;
            let to = t.floats(&format!("videos/{key}/to_timestamp"))?;
            for (i, v) in videos.iter_mut().enumerate() {
                v.insert(key.clone(), (c[i] as u64, f[i] as u64, from[i], to[i]));
            }
        }
        for ((i, tasks), videos) in index.into_iter().zip(tasks).zip(videos) {
            out.push(EpisodeEntry {
                index: i as u64,
                tasks,
                videos,
            });
        }
    }
    out.sort_by_key(|e| e.index);
    Ok(out)
}

/// `DIR/chunk-*/file-*.parquet`, sorted; an error when there are none.
fn parquet_files(dir: &Path) -> Result<Vec<PathBuf>, LeRobotError> {
    let mut files = Vec::new();
    let chunks = std::fs::read_dir(dir).map_err(LeRobotError::io(dir))?;
    for chunk in chunks.filter_map(Result::ok) {
        if let Ok(entries) = std::fs::read_dir(chunk.path()) {
            files.extend(
                entries
                    .filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| p.extension().is_some_and(|x| x == "parquet")),
            );
        }
    }
    files.sort();
    if files.is_empty() {
        return Err(LeRobotError::Parquet {
            path: dir.to_owned(),
            detail: "holds no chunk-XXX/file-XXX.parquet".into(),
        });
    }
    Ok(files)
}

/// The task strings by index (`meta/tasks.parquet`: pandas' index column, or `task`).
fn read_tasks(root: &Path) -> Result<BTreeMap<i64, String>, LeRobotError> {
    let path = root.join(info::TASKS_PATH);
    if !path.exists() {
        return Ok(BTreeMap::new());
    }
    let t = Table::read(&path)?;
    let column = ["__index_level_0__", "task"]
        .into_iter()
        .find(|c| t.has(c))
        .ok_or_else(|| LeRobotError::Parquet {
            path: path.clone(),
            detail: "has neither the pandas index column nor `task`".into(),
        })?;
    Ok(t.ints("task_index")?
        .into_iter()
        .zip(t.strings(column)?)
        .collect())
}

/// The frames of one episode: (frame index, state, action, task index), by frame index.
type Rows = Vec<(i64, Vec<f64>, Vec<f64>, i64)>;

fn read_data(root: &Path, map: &FeatureMap) -> Result<BTreeMap<i64, Rows>, LeRobotError> {
    let mut by_episode: BTreeMap<i64, Rows> = BTreeMap::new();
    for path in parquet_files(&root.join("data"))? {
        let t = Table::read(&path)?;
        let episode = t.ints("episode_index")?;
        let frame = t.ints("frame_index")?;
        let task = if t.has("task_index") {
            t.ints("task_index")?
        } else {
            vec![0; episode.len()]
        };
        let state = t.vectors(&map.state)?;
        let action = t.vectors(&map.action)?;
        for (i, ((s, a), e)) in state.into_iter().zip(action).zip(&episode).enumerate() {
            by_episode
                .entry(*e)
                .or_default()
                .push((frame[i], s, a, task[i]));
        }
    }
    for rows in by_episode.values_mut() {
        rows.sort_by_key(|r| r.0);
    }
    Ok(by_episode)
}

/// A view's video, read forwards across the episodes it holds.
struct ViewReader {
    key: String,
    /// The open file: (chunk, file index) and its path.
    file: Option<(u64, u64, PathBuf)>,
    reader: Option<Mp4Reader>,
    /// A frame read past the last episode's end.
    pending: Option<(f64, RgbFrame)>,
    /// The last timestamp handed out, s.
    at_s: f64,
}

impl ViewReader {
    fn new(key: &str) -> Self {
        Self {
            key: key.to_owned(),
            file: None,
            reader: None,
            pending: None,
            at_s: f64::NEG_INFINITY,
        }
    }

    /// The frames of `span` = (chunk, file, from, to), each with its index from `from` at `fps`.
    fn frames(
        &mut self,
        root: &Path,
        template: &str,
        span: (u64, u64, f64, f64),
        fps: u32,
        mut each: impl FnMut(u64, RgbFrame) -> Result<(), LeRobotError>,
    ) -> Result<u64, LeRobotError> {
        let (chunk, file, from, to) = span;
        let half = 0.5 / f64::from(fps);
        let open = self.file.as_ref().map(|f| (f.0, f.1));
        if open != Some((chunk, file)) || from + half < self.at_s {
            let rel = info::fill_template(
                template,
                &[
                    ("video_key", &self.key, 0),
                    ("chunk_index", "", chunk),
                    ("file_index", "", file),
                ],
            );
            let path = root.join(rel);
            self.reader = Some(Mp4Reader::open(&path).map_err(|e| LeRobotError::Video {
                path: path.clone(),
                detail: e.to_string(),
            })?);
            self.file = Some((chunk, file, path));
            self.pending = None;
            self.at_s = f64::NEG_INFINITY;
        }
        let mut n = 0;
        loop {
            let next = match self.pending.take() {
                Some(f) => Some(f),
                None => {
                    let (Some(r), Some(f)) = (self.reader.as_mut(), self.file.as_ref()) else {
                        break;
                    };
                    r.next_frame().map_err(|e| LeRobotError::Video {
                        path: f.2.clone(),
                        detail: e.to_string(),
                    })?
                }
            };
            let Some((t, frame)) = next else { break };
            if t >= to - half {
                self.pending = Some((t, frame));
                break;
            }
            self.at_s = t;
            if t < from - half {
                continue;
            }
            let k = ((t - from) * f64::from(fps)).round().max(0.0) as u64;
            each(k, frame)?;
            n += 1;
        }
        Ok(n)
    }
}

/// Imports `args.dataset` into `args.out`.
pub fn run(args: &ImportArgs) -> Result<ImportReport, LeRobotError> {
    let started = Instant::now();
    let root = &args.dataset;
    let info = Info::read(root)?;
    let info_path = root.join(info::INFO_PATH);
    let mut notes = Vec::new();
    let base = FeatureMap::from_info(&info, &info_path)?;
    let map = match &args.map {
        Some(p) => FeatureMap::read(p, base)?,
        None => {
            if info.flowrt.is_none() {
                notes.push(format!(
                    "{} has no flowrt block and no --map was given: read with flowrt's keys and conventions (delta actions, base frame, euler_xyz; state [x, y, z, euler_xyz_intrinsic, gripper]); write a map if yours differ",
                    info_path.display()
                ));
            }
            base
        }
    };
    let map = map.check(root, &info.features, args.map.is_some())?;
    tracing::info!(
        "importing {} with {}",
        root.display(),
        describe(args.map.as_ref())
    );
    let views: Vec<(&'static str, Channel, String)> = [
        Some(("agent", Channel::FramesAgent, map.agent.clone())),
        map.hand.clone().map(|k| ("hand", Channel::FramesHand, k)),
        map.mask.clone().map(|k| ("mask", Channel::WorldMasks, k)),
    ]
    .into_iter()
    .flatten()
    .collect();
    if map.mask.is_none() {
        notes.push("the dataset has no mask video (map key `mask`): the label images are empty, so train the policy with --flow predicted (a predictor trained elsewhere) or --flow none, or label the objects with `flowrt label` first".into());
    }
    let video_keys: Vec<String> = views.iter().map(|v| v.2.clone()).collect();
    let template = info
        .video_path
        .clone()
        .unwrap_or_else(|| info::VIDEO_PATH.to_owned());
    let episodes = read_episodes(root, &video_keys)?;
    let tasks = read_tasks(root)?;
    let data = read_data(root, &map)?;
    std::fs::create_dir_all(&args.out).map_err(LeRobotError::io(&args.out))?;

    let fps = info.fps;
    let period_ns = (1e9 / f64::from(fps)).round() as u64;
    let flowrt_of = |i: u64| -> Option<&FlowrtEpisode> {
        info.flowrt
            .as_ref()?
            .episodes
            .iter()
            .find(|e| e.episode_index == i)
    };
    let convention = match map.kind {
        ActionKind::Delta => map.convention,
        ActionKind::Absolute => (ActionFrame::Base, Rotation::EulerXyz),
    };
    let mut readers: Vec<ViewReader> = video_keys.iter().map(|k| ViewReader::new(k)).collect();
    let mut imported = Vec::new();
    for entry in &episodes {
        if args
            .episodes
            .as_ref()
            .is_some_and(|only| !only.contains(&entry.index))
        {
            continue;
        }
        let Some(rows) = data.get(&(entry.index as i64)) else {
            notes.push(format!(
                "episode {} has no rows in data/; skipped",
                entry.index
            ));
            continue;
        };
        let path = args.out.join(format!("lerobot-{:06}.mcap", entry.index));
        if path.exists() {
            return Err(LeRobotError::Episode {
                path,
                detail:
                    "exists; import into an empty directory (episode files are not overwritten)"
                        .into(),
            });
        }
        let fl = flowrt_of(entry.index);
        let instruction = rows
            .first()
            .and_then(|r| tasks.get(&r.3).cloned())
            .or_else(|| entry.tasks.first().cloned())
            .unwrap_or_default();
        let task = map.task.or(fl.map(|f| f.task)).unwrap_or(1);
        let meta = EpisodeMeta {
            path: path.clone(),
            task,
            scenario: fl.map_or_else(|| "seen".to_owned(), |f| f.scenario.clone()),
            seed: fl.map_or(entry.index, |f| f.seed),
            embodiment: Embodiment::Robot,
            behavior: fl.map_or_else(|| "lerobot".to_owned(), |f| f.behavior.clone()),
            instruction,
            success: fl.is_none_or(|f| f.success),
            action_dt_ms: 1000.0 / f64::from(fps),
            h_e: map.h_e.unwrap_or(4),
            labels: Labels::Executed,
            convention,
            fault: None,
        };
        let labels_value = task_labels(meta.world_task()?)[0];
        let mut w = EpisodeWriter::create(&path, rt_config::Compression::Lz4, 4096)?;
        let t0 = flowrt_runtime::time::now_ns();
        let t_of = |k: u64| t0 + k * period_ns;
        for (n, (frame, state, action, _)) in rows.iter().enumerate() {
            let k = (*frame).max(0) as u64;
            let t = t_of(k);
            let (pose, gripper) = map.state_pose(state);
            let a = match map.kind {
                ActionKind::Delta => map.action_values(action),
                ActionKind::Absolute => {
                    let (target, g) = map.action_pose(action);
                    delta_action(&pose, &target, g, ActionFrame::Base, Rotation::EulerXyz)
                }
            };
            if a.iter().any(|v| !v.is_finite()) || !pose.position_m.is_finite() {
                return Err(LeRobotError::Episode {
                    path: root.join(info::data_file(0, 0)),
                    detail: format!(
                        "episode {} frame {frame} has a non-finite state or action",
                        entry.index
                    ),
                });
            }
            let id = n as u64 + 1;
            let chunk = json::ActionChunk {
                chunk_id: id,
                obs_seq: n as u64,
                t_obs_ns: t,
                dt_ns: period_ns,
                request_seq: 0,
                producer_start_ns: t,
                producer_end_ns: t,
                actions: vec![a; 1],
            };
            w.write_json(Channel::Actions, &chunk, t, t)?;
            // Through the bus message, so fields the recording adds keep their defaults.
            let s = json::RobotState::from(&flowrt_runtime::msg::RobotState {
                seq: n as u64,
                host_ns: t,
                controller_time_s: (t - t0) as f64 * 1e-9,
                tcp_pose: pose.to_ur(),
                target_pose: pose.to_ur(),
                gripper_width_m: gripper,
                gripper_target_m: a[ACTION_DIM - 1],
                speed_scaling: 1.0,
                robot_mode: 7,
                safety_mode: 1,
                runtime_state: 2,
                chunk_id: id,
                action_index: 0,
                ..Default::default()
            });
            w.write_json(Channel::RobotState, &s, t, t)?;
        }
        let mut video_frames = BTreeMap::new();
        for ((name, channel, key), reader) in views.iter().zip(readers.iter_mut()) {
            let Some(span) = entry.videos.get(key).copied() else {
                continue;
            };
            let mut write = |k: u64, f: RgbFrame| -> Result<(), LeRobotError> {
                let t = t_of(k);
                if *channel == Channel::WorldMasks {
                    let mono: Vec<u8> = f
                        .data
                        .chunks_exact(3)
                        .map(|p| if p[0] > 127 { labels_value } else { 0 })
                        .collect();
                    let img = RawImage::mono8("labels", f.width, f.height, &mono);
                    w.write_image(Channel::WorldMasks, img, t, t)?;
                } else {
                    let img = RawImage::rgb8(name, f.width, f.height, &f.data);
                    w.write_image(*channel, img, t, t)?;
                    if *channel == Channel::FramesAgent && map.mask.is_none() {
                        let empty = vec![0u8; (f.width * f.height) as usize];
                        let img = RawImage::mono8("labels", f.width, f.height, &empty);
                        w.write_image(Channel::WorldMasks, img, t, t)?;
                    }
                }
                Ok(())
            };
            let n = reader.frames(root, &template, span, fps, &mut write)?;
            video_frames.insert(key.clone(), n);
        }
        let mut summary = meta.to_summary();
        summary.insert("source".into(), "lerobot".into());
        summary.insert("lerobot_dataset".into(), root.display().to_string());
        summary.insert("lerobot_episode".into(), entry.index.to_string());
        summary.insert("frames".into(), rows.len().to_string());
        if let Some(f) = fl {
            summary.insert("lerobot_source".into(), f.source.clone());
        }
        w.finish(&summary)?;
        imported.push(ImportedEpisode {
            episode_index: entry.index,
            path,
            frames: rows.len() as u64,
            video_frames,
        });
    }
    if imported.is_empty() {
        return Err(LeRobotError::Episode {
            path: root.clone(),
            detail: "no episode was imported (check --episodes)".into(),
        });
    }
    Ok(ImportReport {
        dataset: root.clone(),
        out: args.out.clone(),
        fps,
        episodes: imported,
        notes,
        seconds: started.elapsed().as_secs_f64(),
    })
}
