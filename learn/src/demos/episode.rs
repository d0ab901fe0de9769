//! One robot demo: the real services of a deployment without the models (flowrt-ursim, the servo,
//! the synthetic camera, the recorder) under `flowrt up`'s supervisor, and the scripted expert in
//! this process in the policy's place: it answers the servo's requests for chunks from the
//! newest robot state and `sim/world`, until the box is at its goal or the time limit passes.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use flowrt_runtime::bus::{Bus, Publisher, Subscriber};
use flowrt_runtime::msg::{
    ActionChunk, InferRequest, ProducerTiming, RobotState, WorldState, topic,
};
use flowrt_runtime::time::now_ns;
use flowrt_world::Task;
use rt_config::Config;

use super::RobotBehavior;
use super::expert::{Expert, Phase};
use crate::{Embodiment, EpisodeMeta, instruction};
use flowrt_up::{Background, Plan, SupervisorOptions, own_dir};

/// How long the services may take to come up on a loaded 2-core machine.
const START_TIMEOUT: Duration = Duration::from_secs(240);
/// After success the arm backs off for this long, so the episode ends at rest.
const SETTLE: Duration = Duration::from_millis(600);
/// A chunk is sent unasked when no request came for this long (the servo asks before it starts;
/// a request sent before this process subscribed would otherwise be missed).
const UNASKED_AFTER: Duration = Duration::from_millis(800);

/// One episode to record.
#[derive(Debug, Clone)]
pub struct EpisodeSpec {
    pub task: Task,
    pub scenario: rt_config::Scenario,
    pub seed: u64,
    /// `push`, or `recover`: the expert gives up once short of the goal and pushes again
    /// ([`Expert::recovering`]).
    pub behavior: RobotBehavior,
    /// Give up after this long of expert control.
    pub time_limit: Duration,
    /// The finished recording.
    pub out: PathBuf,
}

/// What one episode did.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeResult {
    pub path: PathBuf,
    pub success: bool,
    /// From the first chunk to success (or the time limit), s.
    pub demo_s: f64,
    pub chunks: u64,
}

fn free_port() -> anyhow::Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

/// The servo's link watchdog for demos: a loaded machine (demos are generated next to training
/// runs) stalls the simulator for tens of ms, and each lost link stops the arm mid-push.
const DEMO_WATCHDOG_MS: f64 = 200.0;

/// `base` for this episode: its world, a private bus namespace and free simulator ports (other
/// deployments may run on this host), recording into `rec_dir`.
fn episode_config(base: &Config, spec: &EpisodeSpec, rec_dir: &Path) -> anyhow::Result<Config> {
    let mut cfg = base.clone();
    cfg.world.task = u32::from(spec.task.number());
    cfg.world.scenario = spec.scenario;
    cfg.world.seed = spec.seed;
    cfg.bus.namespace = format!("demos_{}_{}", std::process::id(), spec.seed);
    cfg.robot.rtde_port = free_port()?;
    cfg.robot.dashboard_port = free_port()?;
    cfg.robot.script_port = free_port()?;
    cfg.ursim.primary_port = 0;
    cfg.ursim.realtime_port = 0;
    cfg.servo.watchdog_ms = cfg.servo.watchdog_ms.max(DEMO_WATCHDOG_MS);
    cfg.recorder.enabled = true;
    cfg.recorder.episode_s = 0.0;
    cfg.recorder.directory = rec_dir.display().to_string();
    cfg.predictor.instruction = instruction(spec.task).to_owned();
    Ok(cfg)
}

/// The bus ports of the expert.
struct ExpertTopics {
    state: Subscriber<RobotState>,
    world: Subscriber<WorldState>,
    requests: Subscriber<InferRequest>,
    actions: Publisher<ActionChunk>,
}

/// The services of one episode: the deployment without the models, which the expert replaces.
fn start_services(cfg: &Config, run_dir: &Path) -> anyhow::Result<Background> {
    let mut plan = Plan::for_config(cfg);
    plan.services
        .retain(|s| !matches!(s.name, "predictor" | "policy"));
    let config = run_dir.join("flowrt.toml");
    std::fs::write(&config, cfg.to_toml())?;
    let options = SupervisorOptions {
        config,
        bin_dir: own_dir()?,
        run_dir: run_dir.to_owned(),
        duration: None,
        logs: None,
        status_line: true,
    };
    Background::start(&plan, options)
}

/// Waits until the servo publishes states, the camera world states, and the recorder has opened
/// its episode file; None when the supervisor ended first (a service failed to start).
fn wait_ready(
    ports: &ExpertTopics,
    services: &Background,
    rec_dir: &Path,
) -> anyhow::Result<Option<(RobotState, WorldState)>> {
    let since = Instant::now();
    let (mut state, mut world) = (None, None);
    loop {
        if let Some(s) = ports.state.latest()? {
            state = Some(*s);
        }
        if let Some(w) = ports.world.latest()? {
            world = Some(*w);
        }
        let recording = std::fs::read_dir(rec_dir)
            .map(|mut d| d.next().is_some())
            .unwrap_or(false);
        if let (Some(s), Some(w), true) = (state, world, recording) {
            return Ok(Some((s, w)));
        }
        if services.ended() {
            return Ok(None);
        }
        if since.elapsed() > START_TIMEOUT {
            anyhow::bail!(
                "no robot state, world state or recording within {} s (state {}, world {}, recording {recording})",
                START_TIMEOUT.as_secs(),
                state.is_some(),
                world.is_some()
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Records one episode into `spec.out`.
pub fn record(base: &Config, spec: &EpisodeSpec) -> anyhow::Result<EpisodeResult> {
    let run_dir = tempfile::Builder::new().prefix("flowrt-demos-").tempdir()?;
    let rec_dir = run_dir.path().join("rec");
    let cfg = episode_config(base, spec, &rec_dir)?;
    let bus = Bus::builder()
        .namespace(&cfg.bus.namespace)
        .name("flowrt-demos")
        .create()?;
    let ports = ExpertTopics {
        state: bus.subscriber(topic::ROBOT_STATE).create()?,
        world: bus.subscriber(topic::SIM_WORLD).create()?,
        requests: bus.subscriber(topic::INFER_REQUEST).create()?,
        actions: bus.publisher(topic::ACTIONS).create()?,
    };
    let services = start_services(&cfg, run_dir.path())?;
    let Some((mut state, mut world)) = wait_ready(&ports, &services, &rec_dir)? else {
        return Err(services.failure("during start-up"));
    };

    let cadence = &cfg.cadence;
    let dt_ns = cadence.action_dt_ns();
    let goal_is_left = spec
        .task
        .goal_is_left()
        .context("the robot expert pushes a box: tasks 1 to 4")?;
    let mut expert = Expert::new(
        goal_is_left,
        spec.seed,
        dt_ns as f64 * 1e-9,
        cadence.h_e as usize,
    );
    if spec.behavior == RobotBehavior::Recover {
        expert = expert.recovering();
    }
    let started = Instant::now();
    let mut last_chunk: Option<Instant> = None;
    let (mut chunks, mut success_at) = (0u64, None::<Instant>);
    while started.elapsed() < spec.time_limit {
        if services.ended() {
            return Err(services.failure("mid-episode"));
        }
        ports.requests.wait(Duration::from_millis(5))?;
        let mut request = None;
        while let Some(r) = ports.requests.receive()? {
            request = Some(*r);
        }
        if let Some(s) = ports.state.latest()? {
            state = *s;
        }
        if let Some(w) = ports.world.latest()? {
            world = *w;
        }
        if world.succeeded() && expert.phase() == Phase::Done {
            let at = *success_at.get_or_insert_with(Instant::now);
            if at.elapsed() >= SETTLE {
                break;
            }
        }
        let unasked = last_chunk.is_none_or(|t| t.elapsed() >= UNASKED_AFTER);
        if request.is_none() && !unasked {
            continue;
        }
        let start_ns = now_ns();
        let tcp = [state.tcp_pose[0], state.tcp_pose[1], state.tcp_pose[2]];
        tracing::debug!(
            t_s = started.elapsed().as_secs_f64(),
            phase = ?expert.phase(),
            ?tcp,
            target = ?&state.target_pose[..3],
            black_box = ?world.objects().first().map(|o| (o.x_m, o.y_m)),
            distance_m = world.distance_to_goal_m,
            "chunk"
        );
        let mut chunk = ActionChunk {
            chunk_id: chunks + 1,
            t_obs_ns: state.host_ns,
            dt_ns,
            ..ActionChunk::default()
        };
        for a in expert.plan(tcp, &world, cadence.h_a as usize) {
            chunk.push(a)?;
        }
        chunk.timing = ProducerTiming {
            request_seq: request.map_or(0, |r| r.seq),
            start_ns,
            end_ns: now_ns(),
        };
        ports.actions.send(chunk)?;
        chunks += 1;
        last_chunk = Some(Instant::now());
    }
    let demo_s = success_at
        .map_or(started.elapsed(), |t| t - started)
        .as_secs_f64();
    let success = world.succeeded();
    let outcome = services.stop()?;
    if !outcome.clean {
        tracing::warn!("a service did not stop cleanly ({:?})", outcome.restarts);
    }

    let recording = std::fs::read_dir(&rec_dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .context("the recorder left no episode file")?;
    let meta = EpisodeMeta {
        path: spec.out.clone(),
        task: u32::from(spec.task.number()),
        scenario: format!("{:?}", spec.scenario).to_lowercase(),
        seed: spec.seed,
        embodiment: Embodiment::Robot,
        behavior: spec.behavior.as_str().to_owned(),
        instruction: instruction(spec.task).to_owned(),
        success,
        action_dt_ms: cadence.action_dt_ms,
        h_e: cadence.h_e,
        labels: crate::meta::Labels::Planned,
        convention: super::expert::CONVENTION,
        fault: None,
    };
    let mut extra: BTreeMap<String, String> = meta.to_summary();
    extra.insert("demo_s".to_owned(), format!("{demo_s:.3}"));
    extra.insert("chunks".to_owned(), chunks.to_string());
    flowrt_episode::Recording::open(&recording)?.with_summary(&spec.out, &extra)?;
    Ok(EpisodeResult {
        path: spec.out.clone(),
        success,
        demo_s,
        chunks,
    })
}
