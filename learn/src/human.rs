//! `flowrt demos --embodiment human`: demonstrations by a hand or litter picker drawn into the
//! world, moving the box by grasping and carrying, flicking, sliding or fast pushing
//! ([`flowrt_world::human`]). No robot, servo or bus: the world runs in this process at the
//! camera rate, and each frame's agent view and label image go into an episode in the
//! recorder's format (through its own writer), with the demo metadata in the summary. There are
//! no actions, proprioception or hand view, so these episodes train the predictor only.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use flowrt_world::human::HumanDemo;
use flowrt_world::{Behavior, Scenario, Task, ToolKind, ViewSize, WorldConfig, WorldError};
use rt_config::Config;

use super::meta::{Embodiment, EpisodeMeta, instruction};
use flowrt_episode::{Channel, EpisodeWriter, RawImage, RecordError};

/// A human demo episode could not be made.
#[derive(Debug, thiserror::Error)]
pub enum HumanDemoError {
    #[error(transparent)]
    World(#[from] WorldError),
    #[error(transparent)]
    Record(#[from] RecordError),
    #[error(
        "--behavior {value:?} is not a human behaviour: use grasp-carry, flick, slide, fast-push, or mixed to cycle through them"
    )]
    Behavior { value: String },
    #[error("cannot create the demo directory {dir}: {source}")]
    OutDir {
        dir: PathBuf,
        source: std::io::Error,
    },
}

/// The episodes to make: `count` of `task`, seeds from `seed` on.
#[derive(Debug, Clone, PartialEq)]
pub struct HumanDemos {
    pub task: Task,
    pub scenario: rt_config::Scenario,
    pub count: u32,
    /// One behaviour for all, or None to cycle through every behaviour.
    pub behavior: Option<Behavior>,
    /// The first episode's world seed; episode i has `seed + i`.
    pub seed: u64,
    /// The directory the episodes go into.
    pub out: PathBuf,
}

/// One episode made.
#[derive(Debug, Clone, PartialEq)]
pub struct HumanEpisode {
    pub path: PathBuf,
    pub behavior: Behavior,
    pub tool: ToolKind,
    pub success: bool,
    /// How long the demonstration took, s.
    pub demo_s: f64,
    pub frames: u64,
}

impl HumanDemos {
    /// The demos of `flowrt demos --embodiment human`: `behavior` is one of the human behaviours,
    /// or `mixed` to cycle through them all.
    pub fn parse_behavior(behavior: &str) -> Result<Option<Behavior>, HumanDemoError> {
        match behavior {
            "mixed" => Ok(None),
            b => b.parse().map(Some).map_err(|_| HumanDemoError::Behavior {
                value: b.to_owned(),
            }),
        }
    }
}

/// `flowrt demos --embodiment human`: makes the episodes, one printed line each and a total.
pub fn run(cfg: &Config, demos: &HumanDemos) -> Result<Vec<HumanEpisode>, HumanDemoError> {
    let episodes = generate(cfg, demos, |e| {
        println!(
            "{} success={} demo_s={:.2} frames={} behavior={} manipulator={}",
            e.path.display(),
            e.success,
            e.demo_s,
            e.frames,
            e.behavior,
            e.tool.name()
        );
    })?;
    let n = episodes.len().max(1) as f64;
    println!(
        "{}/{} human episodes succeeded, {:.2} s on average",
        episodes.iter().filter(|e| e.success).count(),
        episodes.len(),
        episodes.iter().map(|e| e.demo_s).sum::<f64>() / n
    );
    Ok(episodes)
}

/// Makes every episode of `demos`, at the camera size, rate and recorder settings of `cfg`,
/// calling `done` after each.
pub fn generate(
    cfg: &Config,
    demos: &HumanDemos,
    mut done: impl FnMut(&HumanEpisode),
) -> Result<Vec<HumanEpisode>, HumanDemoError> {
    std::fs::create_dir_all(&demos.out).map_err(|source| HumanDemoError::OutDir {
        dir: demos.out.clone(),
        source,
    })?;
    (0..demos.count)
        .map(|i| {
            let i = i as usize;
            let behavior = demos
                .behavior
                .unwrap_or(Behavior::ALL[i % Behavior::ALL.len()]);
            // Alternate the manipulators that can do it, over the episodes of this behaviour.
            let tools = behavior.tools();
            let nth_of_behavior = if demos.behavior.is_some() {
                i
            } else {
                i / Behavior::ALL.len()
            };
            let tool = tools[nth_of_behavior % tools.len()];
            let seed = demos.seed + i as u64;
            let out = demos
                .out
                .join(format!("human-{}-{seed:05}.mcap", behavior.name()));
            let episode = record(cfg, demos, behavior, tool, seed, &out)?;
            done(&episode);
            Ok(episode)
        })
        .collect()
}

/// Demonstrates one episode and writes it to `out`.
fn record(
    cfg: &Config,
    demos: &HumanDemos,
    behavior: Behavior,
    tool: ToolKind,
    seed: u64,
    out: &Path,
) -> Result<HumanEpisode, HumanDemoError> {
    let camera = &cfg.cameras.agent;
    let agent = ViewSize {
        width_px: camera.width,
        height_px: camera.height,
    };
    let scenario = match demos.scenario {
        rt_config::Scenario::Seen => Scenario::Seen,
        rt_config::Scenario::Unseen => Scenario::Unseen,
    };
    let world = WorldConfig {
        task: u32::from(demos.task.number()),
        scenario,
        seed,
        agent,
        // Human demos have no wrist camera; the smallest view keeps its renderer small.
        hand: ViewSize {
            width_px: 16,
            height_px: 16,
        },
    };
    let mut demo = HumanDemo::new(&world, behavior, tool)?;
    let mut writer = EpisodeWriter::create(out, cfg.recorder.compression, cfg.recorder.chunk_kib)?;
    let dt_s = 1.0 / f64::from(camera.fps);
    let dt_ns = (dt_s * 1e9).round() as u64;
    let start_ns = flowrt_runtime::time::now_ns();
    let mut rgb = vec![0u8; demo.world().agent_rgb_len()];
    let mut labels = vec![0u8; demo.world().labels_len()];
    let mut frames = 0u64;
    while demo.step(dt_s)? {
        let world = demo.world_mut();
        world.render_agent_view(&mut rgb)?;
        world.render_agent_labels(&mut labels)?;
        // Frames carry the demonstration's own clock: it runs faster than real time.
        let stamp_ns = start_ns + frames * dt_ns;
        let image = |frame_id, encoding, channels: u32, data| RawImage {
            stamp_unix_ns: 0,
            frame_id,
            width: agent.width_px,
            height: agent.height_px,
            encoding,
            step: agent.width_px * channels,
            data,
        };
        writer.write_image(
            Channel::FramesAgent,
            image("agent", "rgb8", 3, &rgb),
            stamp_ns,
            stamp_ns,
        )?;
        writer.write_image(
            Channel::WorldMasks,
            image("agent_labels", "mono8", 1, &labels),
            stamp_ns,
            stamp_ns,
        )?;
        frames += 1;
    }
    let success = demo.world().success();
    let meta = EpisodeMeta {
        path: out.to_owned(),
        task: u32::from(demos.task.number()),
        scenario: format!("{:?}", demos.scenario).to_lowercase(),
        seed,
        embodiment: Embodiment::Human,
        behavior: behavior.name().to_owned(),
        instruction: instruction(demos.task).to_owned(),
        success,
        action_dt_ms: cfg.cadence.action_dt_ms,
        h_e: cfg.cadence.h_e,
        labels: crate::meta::Labels::Planned,
        convention: crate::demos::expert::CONVENTION,
        fault: None,
    };
    let mut summary: BTreeMap<String, String> = meta.to_summary();
    let demo_s = demo.elapsed_s();
    for (key, value) in [
        ("manipulator", tool.name().to_owned()),
        ("demo_s", format!("{demo_s:.3}")),
        ("frames", frames.to_string()),
        ("frame_every", "1".to_owned()),
    ] {
        summary.insert(key.to_owned(), value);
    }
    let path = writer.finish(&summary)?;
    Ok(HumanEpisode {
        path,
        behavior,
        tool,
        success,
        demo_s,
        frames,
    })
}
