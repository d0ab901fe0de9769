//! `flowrt export lerobot`: robot demo episodes into a LeRobotDataset v3.0.
//!
//! Each episode is resampled onto a grid at the dataset's fps (default: one frame per action
//! period, `1000 / action_dt_ms`), from the recorded agent frame before the arm's first executed
//! action to the one after its last (the span `flowrt_learn::dataset` trains on). Per grid time:
//! the agent and hand frames captured nearest it, full size; the proprioception interpolated to
//! it; and the action: the servo's executed waypoints (rebuilt from the recorded chunks and the
//! states' chunk and action indices, as [`crate::Labels::Executed`] does) read one frame period
//! later, as a delta from the measured pose, in the episodes' recorded convention. All episodes
//! share the first one's convention (actions are recomputed from poses, so any convention is
//! exact). Human demos have no state or action and are skipped with a message.

use std::path::{Path, PathBuf};
use std::time::Instant;

use arrow_array::ArrayRef;
use flowrt_episode::Recording;
use flowrt_infer::proprio::{PROPRIO_DIM, tcp_pose};
use flowrt_runtime::msg;
use foxglove::Decode;
use rt_config::{ActionFrame, Choice, Rotation};
use serde::Serialize;

use super::LeRobotError;
use super::info::{
    self, ActionConvention, Feature, Features, FlowrtBlock, FlowrtEpisode, Info, VideoStream,
};
use super::parquet as pq;
use super::resample::{CommandPath, frame_action, grid_ns, nearest};
use super::stats::{self, Kind, Stats};
use crate::dataset::{Raw, clock_offset, episode_paths, history, read_meta, read_raw, unix_ns};
use crate::executed::{RecordedChunk, executed};
use crate::meta::{Embodiment, EpisodeMeta, task_labels};
use crate::video::Mp4Writer;

/// The agent view's feature key.
pub const AGENT: &str = "observation.images.agent";
/// The hand view's feature key.
pub const HAND: &str = "observation.images.hand";
/// The task objects' mask (`--with-flow`): white where the objects the task moves are.
pub const MASK: &str = "observation.images.object_mask";
pub const STATE: &str = "observation.state";
pub const ACTION: &str = "action";
/// `observation.state`'s names: flowrt's proprioception.
pub const STATE_NAMES: [&str; PROPRIO_DIM] = ["x", "y", "z", "rx", "ry", "rz", "gripper"];
/// `action`'s names.
pub const ACTION_NAMES: [&str; msg::ACTION_DIM] = ["dx", "dy", "dz", "r1", "r2", "r3", "gripper"];
/// Pixels sampled for a camera's statistics: every this many in each direction.
const STATS_STRIDE: usize = 8;

/// `flowrt export lerobot`.
#[derive(Debug, Clone, clap::Args)]
pub struct ExportArgs {
    /// Demo episodes: `*.mcap` files or directories of them.
    #[arg(required = true, value_name = "EPISODES")]
    pub episodes: Vec<PathBuf>,
    /// The dataset's root (created; must not hold a dataset unless --force).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// The dataset's name on the Hub, `user/name` (kept in info.json's flowrt block; loading
    /// from a local root takes any).
    #[arg(long, default_value = "flowrt/demos")]
    pub repo_id: String,
    /// Frames per second (default: one frame per action period, 1000 / action_dt_ms).
    #[arg(long)]
    pub fps: Option<u32>,
    /// Also export the task objects' masks as a video feature (`observation.images.object_mask`).
    #[arg(long)]
    pub with_flow: bool,
    /// `robot_type` in info.json.
    #[arg(long, default_value = "ur5e")]
    pub robot_type: String,
    /// Replace a dataset already at --out.
    #[arg(long)]
    pub force: bool,
}

/// What an export wrote.
#[derive(Debug, Clone, Serialize)]
pub struct ExportReport {
    pub out: PathBuf,
    pub repo_id: String,
    pub fps: u32,
    pub episodes: u64,
    pub frames: u64,
    /// Episodes left out and why.
    pub skipped: Vec<String>,
    /// Per video feature: file, codec, frames, bytes.
    pub videos: Vec<VideoReport>,
    pub bytes: u64,
    pub seconds: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct VideoReport {
    pub key: String,
    pub path: PathBuf,
    pub codec: String,
    pub frames: u64,
    pub bytes: u64,
}

/// One robot demo: what it is and the messages its frames are made of (read as the dataset
/// loader reads them, compressed cameras decoded).
struct Recorded {
    meta: EpisodeMeta,
    raw: Raw,
}

impl Recorded {
    fn read(meta: EpisodeMeta) -> Result<Self, LeRobotError> {
        let raw = read_raw(&Recording::open(&meta.path)?)?;
        Ok(Self { meta, raw })
    }
}

/// An episode on the dataset's grid.
struct Sampled {
    /// The grid's first time, Unix ns on the recording's clock.
    t0: u64,
    /// Per frame: the agent and hand frame indices.
    agent: Vec<usize>,
    hand: Vec<Option<usize>>,
    state: Vec<Vec<f32>>,
    action: Vec<Vec<f32>>,
}

fn sample(r: &Recorded, fps: u32, conv: (ActionFrame, Rotation)) -> Result<Sampled, LeRobotError> {
    let path = &r.meta.path;
    let fail = |detail: &str| LeRobotError::Episode {
        path: path.clone(),
        detail: detail.to_owned(),
    };
    let offset = clock_offset(&r.raw.states)
        .ok_or_else(|| fail("has no robot state of a running arm; only robot demos export"))?;
    let history = history(&r.raw.states, offset);
    let agent_t: Vec<u64> = r.raw.agent.iter().map(|f| f.0).collect();
    if agent_t.is_empty() {
        return Err(fail("has no agent-view frames"));
    }
    // The motion's span, widened to the frame either side of it.
    let moving: Vec<u64> = r
        .raw
        .states
        .iter()
        .filter(|(_, s)| s.action_index.is_some())
        .map(|(_, s)| unix_ns(s.host_ns, offset))
        .collect();
    let (t0, t1) = match (moving.first(), moving.last()) {
        (Some(&first), Some(&last)) => {
            let i0 = agent_t.partition_point(|t| *t <= first).saturating_sub(1);
            let i1 = (agent_t.partition_point(|t| *t < last)).min(agent_t.len() - 1);
            (agent_t[i0], agent_t[i1])
        }
        _ => (agent_t[0], agent_t[agent_t.len() - 1]),
    };
    // The commanded path: each executed waypoint, and the first chunk's anchor before them.
    let pose_at = |t: u64| history.at(t).map(|p| tcp_pose(&p));
    let recorded: Vec<RecordedChunk<'_>> = r
        .raw
        .chunks
        .iter()
        .map(|c| RecordedChunk::of(c, offset))
        .collect();
    let ticks = r
        .raw
        .states
        .iter()
        .filter_map(|(_, s)| Some((s.chunk_id, s.action_index?)));
    let done = executed(&recorded, ticks, pose_at, r.meta.convention);
    let mut points: Vec<_> = done
        .iter()
        .map(|e| (e.due_unix_ns, e.pose, e.gripper_m))
        .collect();
    if let Some(first) = recorded.iter().min_by_key(|c| c.t_obs_unix_ns)
        && let Some(p) = history.at(first.t_obs_unix_ns)
        && points.iter().all(|q| q.0 > first.t_obs_unix_ns)
    {
        points.push((first.t_obs_unix_ns, tcp_pose(&p), p[6]));
    }
    let command = CommandPath::new(points);
    let period_ns = (1e9 / f64::from(fps)).round() as u64;
    let hand_t: Vec<u64> = r.raw.hand.iter().map(|f| f.0).collect();
    let mut s = Sampled {
        t0,
        agent: Vec::new(),
        hand: Vec::new(),
        state: Vec::new(),
        action: Vec::new(),
    };
    for t in grid_ns(t0, t1, fps) {
        let Some(p) = history.at(t) else {
            return Err(fail("has no robot state to interpolate"));
        };
        let pose = tcp_pose(&p);
        // Nothing executed (the arm never moved): the action is to stay.
        let mut stay = [0.0; msg::ACTION_DIM];
        stay[msg::ACTION_DIM - 1] = p[6];
        let action = frame_action(&command, t, period_ns, &pose, conv).unwrap_or(stay);
        s.agent.push(nearest(&agent_t, t).unwrap_or(0));
        s.hand.push(nearest(&hand_t, t));
        s.state.push(p.iter().map(|v| *v as f32).collect());
        s.action.push(action.iter().map(|v| *v as f32).collect());
    }
    Ok(s)
}

/// A recorded image as packed RGB8 (mono8 label images: their task mask, white on the objects).
fn decode_rgb(
    path: &Path,
    what: &str,
    data: &[u8],
    labels: Option<&[u8]>,
) -> Result<(u32, u32, Vec<u8>), LeRobotError> {
    let img = foxglove::messages::RawImage::decode(data).map_err(|e| LeRobotError::Episode {
        path: path.to_owned(),
        detail: format!("{what} is not a foxglove.RawImage: {e}"),
    })?;
    let (w, h, step) = (img.width as usize, img.height as usize, img.step as usize);
    let bpp = match img.encoding.as_str() {
        "rgb8" => 3,
        "mono8" => 1,
        e => {
            return Err(LeRobotError::Episode {
                path: path.to_owned(),
                detail: format!("{what} has encoding {e:?}; rgb8 and mono8 are exported"),
            });
        }
    };
    if step < w * bpp || img.data.len() < step * h.saturating_sub(1) + w * bpp {
        return Err(LeRobotError::Episode {
            path: path.to_owned(),
            detail: format!("a {w}x{h} {what} image holds only {} bytes", img.data.len()),
        });
    }
    let mut out = Vec::with_capacity(w * h * 3);
    for y in 0..h {
        let row = &img.data[y * step..y * step + w * bpp];
        match (bpp, labels) {
            (3, _) => out.extend_from_slice(row),
            (_, Some(task)) => {
                for v in row {
                    let on = if task.contains(v) { 255 } else { 0 };
                    out.extend_from_slice(&[on, on, on]);
                }
            }
            _ => {
                for v in row {
                    out.extend_from_slice(&[*v, *v, *v]);
                }
            }
        }
    }
    Ok((img.width, img.height, out))
}

/// One video feature being written: the writer (opened on its first frame) and the episode's
/// frames so far.
struct Video {
    key: &'static str,
    path: PathBuf,
    writer: Option<Mp4Writer>,
    size: Option<(u32, u32)>,
    frames: u64,
    /// Per episode: (from, to) timestamps in the file, s.
    spans: Vec<(f64, f64)>,
    stats: Vec<Stats>,
}

impl Video {
    fn new(root: &Path, key: &'static str) -> Self {
        Self {
            key,
            path: root.join(info::video_file(key, 0, 0)),
            writer: None,
            size: None,
            frames: 0,
            spans: Vec::new(),
            stats: Vec::new(),
        }
    }

    fn push(
        &mut self,
        fps: u32,
        w: u32,
        h: u32,
        rgb: &[u8],
        episode: &Path,
    ) -> Result<(), LeRobotError> {
        let verr = |path: &Path, e: crate::video::VideoFileError| LeRobotError::Video {
            path: path.to_owned(),
            detail: e.to_string(),
        };
        match self.size {
            None => {
                if let Some(dir) = self.path.parent() {
                    std::fs::create_dir_all(dir).map_err(LeRobotError::io(dir))?;
                }
                self.writer = Some(
                    Mp4Writer::create(&self.path, w, h, fps).map_err(|e| verr(&self.path, e))?,
                );
                self.size = Some((w, h));
            }
            Some(size) if size != (w, h) => {
                return Err(LeRobotError::Episode {
                    path: episode.to_owned(),
                    detail: format!(
                        "{} frames are {w}x{h}, the episodes before had {}x{}: one dataset holds one size per camera; export them separately",
                        self.key, size.0, size.1
                    ),
                });
            }
            Some(_) => {}
        }
        if let Some(wr) = self.writer.as_mut() {
            wr.push(rgb).map_err(|e| verr(&self.path, e))?;
        }
        self.frames += 1;
        Ok(())
    }
}

/// Exports `args.episodes` into `args.out`.
pub fn run(args: &ExportArgs) -> Result<ExportReport, LeRobotError> {
    let started = Instant::now();
    let root = &args.out;
    prepare_root(root, args.force)?;
    let paths = episode_paths(&args.episodes)?;
    let mut skipped = Vec::new();
    let mut metas = Vec::new();
    for p in &paths {
        let m = read_meta(p)?;
        if m.embodiment == Embodiment::Human {
            let why = format!("{}: a human demo (no state or action)", p.display());
            eprintln!("skipping {why}");
            skipped.push(why);
            continue;
        }
        metas.push(m);
    }
    let Some(first) = metas.first() else {
        return Err(LeRobotError::NoRobotEpisodes { count: paths.len() });
    };
    let fps = match args.fps {
        Some(f) if f > 0 => f,
        Some(_) => return Err(LeRobotError::Usage("--fps must be positive".into())),
        None => (1000.0 / first.action_dt_ms).round().max(1.0) as u32,
    };
    let conv = first.convention;
    let h_e = first.h_e;

    let mut tasks: Vec<String> = Vec::new();
    let mut videos = vec![Video::new(root, AGENT), Video::new(root, HAND)];
    if args.with_flow {
        videos.push(Video::new(root, MASK));
    }
    let mut data: Data = Data::default();
    let mut episodes: Vec<EpisodeRow> = Vec::new();
    let mut flowrt_episodes = Vec::new();
    for meta in metas {
        let index = episodes.len() as u64;
        let r = Recorded::read(meta)?;
        let s = sample(&r, fps, conv)?;
        let path = r.meta.path.clone();
        let task = r.meta.instruction.clone();
        let task_index = match tasks.iter().position(|t| *t == task) {
            Some(i) => i,
            None => {
                tasks.push(task.clone());
                tasks.len() - 1
            }
        } as i64;
        let labels = task_labels(r.meta.world_task()?);
        // Frames, through the encoders.
        for v in videos.iter_mut() {
            let from = v.frames;
            let mut cols = vec![Vec::new(), Vec::new(), Vec::new()];
            for k in 0..s.agent.len() {
                let (w, h, rgb) = match v.key {
                    AGENT => decode_rgb(&path, "agent", &r.raw.agent[s.agent[k]].1, None)?,
                    HAND => {
                        let Some(j) = s.hand[k] else {
                            return Err(LeRobotError::Episode {
                                path: path.clone(),
                                detail: "has no hand-view frames; robot demos record both views"
                                    .into(),
                            });
                        };
                        decode_rgb(&path, "hand", &r.raw.hand[j].1, None)?
                    }
                    _ => {
                        let t = r.raw.agent[s.agent[k]].0;
                        let label = r
                            .raw
                            .labels
                            .get(&t)
                            .or_else(|| r.raw.labels.range(t..).next().map(|(_, d)| d))
                            .ok_or_else(|| LeRobotError::Episode {
                                path: path.clone(),
                                detail: "has no label images (/world/masks) for --with-flow".into(),
                            })?;
                        decode_rgb(&path, "labels", label, Some(labels))?
                    }
                };
                let (c, _) =
                    stats::image_columns([(&rgb[..], w as usize, h as usize)], STATS_STRIDE);
                for (all, mut one) in cols.iter_mut().zip(c) {
                    all.append(&mut one);
                }
                v.push(fps, w, h, &rgb, &path)?;
            }
            let n = v.frames - from;
            v.stats.push(Stats::of_columns(Kind::Image, cols, n));
            v.spans.push((
                from as f64 / f64::from(fps),
                v.frames as f64 / f64::from(fps),
            ));
        }
        let row = data.push(index, task_index, fps, &s);
        episodes.push(EpisodeRow {
            index,
            task: task.clone(),
            from: row.0,
            to: row.1,
            stats: row.2,
        });
        flowrt_episodes.push(FlowrtEpisode {
            episode_index: index,
            source: path
                .file_name()
                .map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
            task: r.meta.task,
            scenario: r.meta.scenario.clone(),
            seed: r.meta.seed,
            behavior: r.meta.behavior.clone(),
            success: r.meta.success,
            action_dt_ms: r.meta.action_dt_ms,
            start_unix_ns: s.t0,
        });
    }

    // The videos, closed; their streams describe the features.
    let mut features = Features::default();
    features.insert(STATE, Feature::vector(&STATE_NAMES));
    features.insert(ACTION, Feature::vector(&ACTION_NAMES));
    let mut video_reports = Vec::new();
    for v in videos.iter_mut() {
        let Some(w) = v.writer.take() else { continue };
        let vi = w.finish().map_err(|e| LeRobotError::Video {
            path: v.path.clone(),
            detail: e.to_string(),
        })?;
        let stream = VideoStream {
            height: vi.height,
            width: vi.width,
            codec: vi.codec.clone(),
            pix_fmt: vi.pix_fmt.clone(),
            fps,
        };
        features.insert(v.key, Feature::video(vi.height, vi.width, &stream));
        video_reports.push(VideoReport {
            key: v.key.to_owned(),
            path: v.path.clone(),
            codec: vi.codec,
            frames: vi.frames,
            bytes: std::fs::metadata(&v.path).map_or(0, |m| m.len()),
        });
    }
    let mut info = Info::new(fps, features, Some(args.robot_type.clone()));
    info.total_episodes = episodes.len() as u64;
    info.total_frames = data.index.len() as u64;
    info.total_tasks = tasks.len() as u64;
    info.splits
        .insert("train".into(), format!("0:{}", episodes.len()));
    info.flowrt = Some(FlowrtBlock {
        version: env!("CARGO_PKG_VERSION").to_owned(),
        action_convention: ActionConvention {
            kind: "delta".into(),
            frame: conv.0.name().into(),
            rotation: conv.1.name().into(),
        },
        action: "the servo's executed waypoint one frame period after the frame, as a delta from the tool pose measured at the frame; gripper: its absolute width, m".into(),
        state_rotation: "euler_xyz_intrinsic".into(),
        agent: AGENT.into(),
        hand: Some(HAND.into()),
        mask: args.with_flow.then(|| MASK.to_owned()),
        h_e,
        episodes: flowrt_episodes,
    });

    data.write(root, &info.features)?;
    pq::write_tasks(&root.join(info::TASKS_PATH), &tasks)?;
    write_episodes(root, &info, &episodes, &videos)?;
    write_stats(root, &info, &episodes, &videos)?;
    info.write(root)?;
    if !args.repo_id.is_empty() {
        // The name lerobot would push it under, for the record (a local root loads with any).
        let card = format!(
            "---\nlicense: apache-2.0\ntags: [LeRobot, flowrt]\nconfigs:\n- config_name: default\n  data_files: data/*/*.parquet\n---\n\n# {}\n\nRobot demos exported by `flowrt export lerobot` (flowrt {}): {} episodes, {} frames at {fps} fps.\n",
            args.repo_id,
            env!("CARGO_PKG_VERSION"),
            info.total_episodes,
            info.total_frames
        );
        std::fs::write(root.join("README.md"), card)
            .map_err(LeRobotError::io(root.join("README.md")))?;
    }
    Ok(ExportReport {
        out: root.clone(),
        repo_id: args.repo_id.clone(),
        fps,
        episodes: info.total_episodes,
        frames: info.total_frames,
        skipped,
        videos: video_reports,
        bytes: dir_bytes(root),
        seconds: started.elapsed().as_secs_f64(),
    })
}

/// Creates `root`; one that already holds a dataset (or anything) is refused unless `force`,
/// which clears it.
fn prepare_root(root: &Path, force: bool) -> Result<(), LeRobotError> {
    let occupied = std::fs::read_dir(root).is_ok_and(|mut d| d.next().is_some());
    if occupied {
        if !force {
            return Err(LeRobotError::Episode {
                path: root.to_owned(),
                detail: "is not empty; give another --out or --force to replace it".into(),
            });
        }
        if !root.join(info::INFO_PATH).exists() {
            return Err(LeRobotError::Episode {
                path: root.to_owned(),
                detail: "is not empty and holds no dataset (meta/info.json); --force only replaces a dataset".into(),
            });
        }
        std::fs::remove_dir_all(root).map_err(LeRobotError::io(root))?;
    }
    std::fs::create_dir_all(root).map_err(LeRobotError::io(root))
}

/// Bytes of every file under `dir`.
pub fn dir_bytes(dir: &Path) -> u64 {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    entries
        .filter_map(Result::ok)
        .map(|e| {
            let p = e.path();
            if p.is_dir() {
                dir_bytes(&p)
            } else {
                e.metadata().map_or(0, |m| m.len())
            }
        })
        .sum()
}

/// The rows of `data/chunk-000/file-000.parquet`.
#[derive(Default)]
struct Data {
    state: Vec<Vec<f32>>,
    action: Vec<Vec<f32>>,
    timestamp: Vec<f32>,
    frame_index: Vec<i64>,
    episode_index: Vec<i64>,
    index: Vec<i64>,
    task_index: Vec<i64>,
}

/// One episode's row of `meta/episodes`.
struct EpisodeRow {
    index: u64,
    task: String,
    from: u64,
    to: u64,
    /// Per non-video feature, in the features' order.
    stats: Vec<(&'static str, Stats)>,
}

impl Data {
    /// Appends an episode's frames; returns its global index range and its stats.
    fn push(
        &mut self,
        episode: u64,
        task: i64,
        fps: u32,
        s: &Sampled,
    ) -> (u64, u64, Vec<(&'static str, Stats)>) {
        let from = self.index.len() as u64;
        let n = s.state.len();
        let ts: Vec<f32> = (0..n).map(|k| (k as f64 / f64::from(fps)) as f32).collect();
        self.state.extend(s.state.iter().cloned());
        self.action.extend(s.action.iter().cloned());
        self.timestamp.extend(&ts);
        self.frame_index.extend(0..n as i64);
        self.episode_index
            .extend(std::iter::repeat_n(episode as i64, n));
        self.index.extend(from as i64..(from + n as u64) as i64);
        self.task_index.extend(std::iter::repeat_n(task, n));
        let to = self.index.len() as u64;
        let f64s = |rows: &[Vec<f32>]| -> Vec<Vec<f64>> {
            rows.iter()
                .map(|r| r.iter().map(|v| f64::from(*v)).collect())
                .collect()
        };
        let ints = |v: &[i64]| -> Vec<Vec<f64>> { v.iter().map(|x| vec![*x as f64]).collect() };
        let r = from as usize..to as usize;
        let stats = vec![
            (STATE, Stats::of_rows(Kind::Float, &f64s(&s.state))),
            (ACTION, Stats::of_rows(Kind::Float, &f64s(&s.action))),
            (
                "timestamp",
                Stats::of_rows(
                    Kind::Float,
                    &ts.iter().map(|t| vec![f64::from(*t)]).collect::<Vec<_>>(),
                ),
            ),
            (
                "frame_index",
                Stats::of_rows(Kind::Int, &ints(&self.frame_index[r.clone()])),
            ),
            (
                "episode_index",
                Stats::of_rows(Kind::Int, &ints(&self.episode_index[r.clone()])),
            ),
            (
                "index",
                Stats::of_rows(Kind::Int, &ints(&self.index[r.clone()])),
            ),
            (
                "task_index",
                Stats::of_rows(Kind::Int, &ints(&self.task_index[r])),
            ),
        ];
        (from, to, stats)
    }

    fn write(&self, root: &Path, features: &Features) -> Result<(), LeRobotError> {
        let columns: Vec<(String, ArrayRef)> = vec![
            (STATE.into(), pq::f32_vectors(&self.state, PROPRIO_DIM)),
            (
                ACTION.into(),
                pq::f32_vectors(&self.action, msg::ACTION_DIM),
            ),
            ("timestamp".into(), pq::f32s(self.timestamp.iter().copied())),
            (
                "frame_index".into(),
                pq::i64s(self.frame_index.iter().copied()),
            ),
            (
                "episode_index".into(),
                pq::i64s(self.episode_index.iter().copied()),
            ),
            ("index".into(), pq::i64s(self.index.iter().copied())),
            (
                "task_index".into(),
                pq::i64s(self.task_index.iter().copied()),
            ),
        ];
        pq::write(
            &root.join(info::data_file(0, 0)),
            columns,
            vec![pq::hf_metadata(features)],
        )
    }
}

/// The stats columns of `name` over `rows` (one [`Stats`] per episode).
fn stats_columns(name: &str, rows: &[&Stats]) -> Vec<(String, ArrayRef)> {
    let Some(first) = rows.first() else {
        return Vec::new();
    };
    first
        .entries()
        .iter()
        .enumerate()
        .map(|(i, (stat, _))| {
            let values: Vec<Vec<f64>> = rows.iter().map(|s| s.entries()[i].1.clone()).collect();
            let column = if first.kind == Kind::Image && *stat != "count" {
                pq::channel_lists(&values)
            } else {
                pq::number_lists(&values, first.is_int(stat))
            };
            (format!("stats/{name}/{stat}"), column)
        })
        .collect()
}

fn write_episodes(
    root: &Path,
    info: &Info,
    episodes: &[EpisodeRow],
    videos: &[Video],
) -> Result<(), LeRobotError> {
    let n = episodes.len();
    let zeros = || pq::i64s(std::iter::repeat_n(0, n));
    let mut columns: Vec<(String, ArrayRef)> = vec![
        (
            "episode_index".into(),
            pq::i64s(episodes.iter().map(|e| e.index as i64)),
        ),
        (
            "tasks".into(),
            pq::string_lists(
                &episodes
                    .iter()
                    .map(|e| vec![e.task.clone()])
                    .collect::<Vec<_>>(),
            ),
        ),
        (
            "length".into(),
            pq::i64s(episodes.iter().map(|e| (e.to - e.from) as i64)),
        ),
        ("data/chunk_index".into(), zeros()),
        ("data/file_index".into(), zeros()),
        (
            "dataset_from_index".into(),
            pq::i64s(episodes.iter().map(|e| e.from as i64)),
        ),
        (
            "dataset_to_index".into(),
            pq::i64s(episodes.iter().map(|e| e.to as i64)),
        ),
    ];
    let written: Vec<&Video> = videos
        .iter()
        .filter(|v| info.features.get(v.key).is_some())
        .collect();
    for v in &written {
        let k = v.key;
        columns.push((format!("videos/{k}/chunk_index"), zeros()));
        columns.push((format!("videos/{k}/file_index"), zeros()));
        columns.push((
            format!("videos/{k}/from_timestamp"),
            pq::f64s(v.spans.iter().map(|s| s.0)),
        ));
        columns.push((
            format!("videos/{k}/to_timestamp"),
            pq::f64s(v.spans.iter().map(|s| s.1)),
        ));
    }
    // Stats in the features' order.
    for (key, _) in &info.features.0 {
        let rows: Vec<&Stats> = match written.iter().find(|v| v.key == key) {
            Some(v) => v.stats.iter().collect(),
            None => episodes
                .iter()
                .filter_map(|e| e.stats.iter().find(|(k, _)| k == key).map(|(_, s)| s))
                .collect(),
        };
        if rows.len() == n {
            columns.extend(stats_columns(key, &rows));
        }
    }
    columns.push(("meta/episodes/chunk_index".into(), zeros()));
    columns.push(("meta/episodes/file_index".into(), zeros()));
    pq::write(&root.join(info::episodes_file(0, 0)), columns, Vec::new())
}

fn write_stats(
    root: &Path,
    info: &Info,
    episodes: &[EpisodeRow],
    videos: &[Video],
) -> Result<(), LeRobotError> {
    let mut all = serde_json::Map::new();
    for (key, _) in &info.features.0 {
        let per: Vec<&Stats> = match videos.iter().find(|v| v.key == key) {
            Some(v) => v.stats.iter().collect(),
            None => episodes
                .iter()
                .filter_map(|e| e.stats.iter().find(|(k, _)| k == key).map(|(_, s)| s))
                .collect(),
        };
        if let Some(s) = stats::aggregate(&per) {
            all.insert(key.clone(), s.to_json());
        }
    }
    info::write_json(
        &root.join(info::STATS_PATH),
        &serde_json::Value::Object(all),
    )
}
