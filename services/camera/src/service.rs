//! The camera loop: open both sources and the topics, then every period of the absolute timer
//! step the synthetic world with the newest robot state, grab each view into its loan and send.

use std::cell::RefCell;
use std::rc::Rc;

use flowrt_runtime::bus::{Bus, Publisher, SlicePublisher, Subscriber};
use flowrt_runtime::lifecycle::Process;
use flowrt_runtime::msg::{
    CameraId, FrameHeader, PixelFormat, RobotState, Topic, WorldState, topic,
};
use flowrt_runtime::time::{NS_PER_S, PeriodicTimer, now_ns};
use rt_config::Backend;

use super::error::CameraError;
use super::grab::Grab;
use super::replay::Replay;
use super::source::Source;
use super::stall::{StallState, StallWatch};
use super::stats::{Stats, ViewStats};
use super::synthetic::SyntheticWorld;
use super::v4l2::V4l2Camera;

/// Deadlines a late wake-up still serves, oldest first, as a driver's buffer ring would hold
/// them; a wake-up later than that drops the older ones.
const MAX_LATE_TICKS: u64 = 3;

/// One camera: its source, its topic and its counters.
struct View {
    id: CameraId,
    name: &'static str,
    source: Source,
    publisher: SlicePublisher<FrameHeader>,
    width: u32,
    height: u32,
    stall: StallWatch,
    stats: ViewStats,
}

/// A frame header of `format` for a `width` x `height` image (seq and publish time are the bus's).
pub fn header(
    camera: CameraId,
    format: PixelFormat,
    width: u32,
    height: u32,
    capture_ns: u64,
) -> FrameHeader {
    FrameHeader {
        camera: camera.code(),
        format: format.code(),
        width,
        height,
        stride_bytes: width * format.bytes_per_pixel(),
        capture_ns,
        ..FrameHeader::default()
    }
}

fn rgb_len(config: &rt_config::Camera) -> usize {
    config.width as usize * config.height as usize * 3
}

impl View {
    /// Opens `id`'s source; a synthetic one shares `world`, built by the first that needs it.
    fn open(
        bus: &Bus,
        cfg: &rt_config::Config,
        id: CameraId,
        world: &mut Option<Rc<RefCell<SyntheticWorld>>>,
        topic: Topic,
    ) -> Result<Self, CameraError> {
        let (name, config) = match id {
            CameraId::Agent => ("agent", &cfg.cameras.agent),
            CameraId::Hand => ("hand", &cfg.cameras.hand),
        };
        let source = match config.backend {
            Backend::Synthetic => Source::Synthetic(match world {
                Some(world) => Rc::clone(world),
                None => Rc::clone(world.insert(Rc::new(RefCell::new(SyntheticWorld::new(cfg)?)))),
            }),
            Backend::V4l2 => Source::V4l2(V4l2Camera::open(name, config)?),
            Backend::Replay => Source::Replay(Replay::open(name, config)?),
        };
        let publisher = bus
            .slice_publisher::<FrameHeader>(topic)
            .max_len(rgb_len(config))
            .create()?;
        tracing::info!(camera = name, backend = ?config.backend, device = %config.device, width = config.width, height = config.height, "camera open");
        Ok(Self {
            id,
            name,
            source,
            publisher,
            width: config.width,
            height: config.height,
            stall: StallWatch::new(config.stall_ms, now_ns()),
            stats: ViewStats::default(),
        })
    }

    /// Grabs into a loan and sends it; returns the capture time of a published frame.
    fn publish(&mut self, deadline_ns: u64) -> Result<Option<u64>, CameraError> {
        let len = self.width as usize * self.height as usize * 3;
        let mut loan = self.publisher.loan(len)?;
        let grab = self.source.grab(self.id, deadline_ns, loan.payload_mut())?;
        let now = now_ns();
        match grab {
            Grab::Frame {
                capture_ns,
                skipped,
            } => {
                *loan.header_mut() = header(
                    self.id,
                    PixelFormat::Rgb8,
                    self.width,
                    self.height,
                    capture_ns,
                );
                loan.send()?;
                self.stats.frames += 1;
                self.stats.dropped += skipped;
                if self.stall.frame(now) == StallState::Recovered {
                    tracing::info!(camera = self.name, "frames again after a stall");
                }
                Ok(Some(capture_ns))
            }
            Grab::Corrupt => {
                self.stats.dropped += 1;
                self.stall.frame(now);
                Ok(None)
            }
            Grab::Pending => {
                self.stats.empty += 1;
                if self.source.is_device() && self.stall.idle(now) == StallState::Stalled {
                    self.stats.stalls += 1;
                    tracing::warn!(
                        camera = self.name,
                        stalls = self.stats.stalls,
                        "camera stalled: no frame for stall_ms; reopening it"
                    );
                    if let Err(e) = self.source.reopen() {
                        tracing::warn!("reopening failed, trying again after stall_ms: {e}");
                    }
                }
                Ok(None)
            }
            Grab::Ended => Ok(None),
        }
    }
}

/// The agent view's object labels, rendered by the world that rendered the frame.
struct Masks {
    world: Rc<RefCell<SyntheticWorld>>,
    publisher: SlicePublisher<FrameHeader>,
    width: u32,
    height: u32,
}

impl Masks {
    fn publish(&self, capture_ns: u64) -> Result<(), CameraError> {
        let (w, h) = (self.width, self.height);
        let mut loan = self.publisher.loan(w as usize * h as usize)?;
        self.world.borrow_mut().render_labels(loan.payload_mut())?;
        *loan.header_mut() = header(CameraId::Agent, PixelFormat::Label8, w, h, capture_ns);
        loan.send()?;
        Ok(())
    }
}

fn status(stats: &Stats, views: &[View; 2], world: Option<&WorldState>) -> String {
    let stalled: Vec<&str> = views
        .iter()
        .filter(|v| v.stall.is_stalled())
        .map(|v| v.name)
        .collect();
    let mut line = if stalled.is_empty() {
        format!("ok {stats}")
    } else {
        format!("STALLED {} {stats}", stalled.join(","))
    };
    // How far the task is from done, for `flowrt up`'s status line.
    if let Some(w) = world {
        line += &format!(
            " goal_m={:.3} success={}",
            w.distance_to_goal_m,
            u8::from(w.succeeded())
        );
    }
    line
}

/// Runs until SIGTERM or SIGINT; returns the counters.
pub fn run(process: &mut Process) -> Result<Stats, CameraError> {
    let cfg = &process.config().clone();
    let cams = &cfg.cameras;
    let bus = Bus::builder()
        .namespace(&cfg.bus.namespace)
        .name("flowrt-camera")
        .create()?;
    let mut world = None;
    let mut views = [
        View::open(&bus, cfg, CameraId::Agent, &mut world, topic::FRAMES_AGENT)?,
        View::open(&bus, cfg, CameraId::Hand, &mut world, topic::FRAMES_HAND)?,
    ];
    let robot: Option<Subscriber<RobotState>> = match &world {
        Some(_) => Some(bus.subscriber::<RobotState>(topic::ROBOT_STATE).create()?),
        None => None,
    };
    // Ground truth for a scripted expert or an evaluation, whenever a world is stepped.
    let truth: Option<Publisher<WorldState>> = match &world {
        Some(_) => Some(bus.publisher::<WorldState>(topic::SIM_WORLD).create()?),
        None => None,
    };
    // The labels belong to the agent view: published only when the world renders it.
    let masks = match (&world, cams.agent.backend == Backend::Synthetic) {
        (Some(world), true) => Some(Masks {
            world: Rc::clone(world),
            publisher: bus
                .slice_publisher::<FrameHeader>(topic::WORLD_MASKS)
                .max_len(cams.agent.width as usize * cams.agent.height as usize)
                .create()?,
            width: cams.agent.width,
            height: cams.agent.height,
        }),
        _ => None,
    };
    let mut stats = Stats::default();
    process.ready("");
    let fps = u64::from(cams.agent.fps);
    let period_ns = NS_PER_S / fps;
    let mut timer = PeriodicTimer::new(period_ns);
    let mut ticks: u64 = 0;
    while !process.stop_requested() {
        let tick = timer.wait();
        ticks += 1;
        let late = tick.missed.min(MAX_LATE_TICKS);
        stats.late_ticks += late;
        stats.dropped_ticks += tick.missed - late;
        if tick.missed > 0 {
            tracing::debug!(missed = tick.missed, "the camera loop woke late");
        }
        if let (Some(world), Some(robot)) = (&world, &robot) {
            let newest = robot.latest()?;
            let mut world = world.borrow_mut();
            world.follow(newest.as_deref());
            stats.refused_states = world.refused_states;
        }
        // Oldest deadline first; a device serves only the newest (it keeps its own queue).
        let mut agent_capture_ns = None;
        for behind in (0..=late).rev() {
            let deadline_ns = tick.deadline_ns - behind * period_ns;
            for view in views.iter_mut() {
                if behind > 0 && view.source.is_device() {
                    continue;
                }
                let captured = view.publish(deadline_ns)?;
                if view.id == CameraId::Agent {
                    agent_capture_ns = captured;
                }
            }
            if let (Some(masks), Some(capture_ns)) = (&masks, agent_capture_ns) {
                masks.publish(capture_ns)?;
                stats.masks += 1;
            }
        }
        let state = world
            .as_ref()
            .map(|w| w.borrow().state(agent_capture_ns.unwrap_or(0)));
        if let (Some(state), Some(truth)) = (state, &truth) {
            truth.send(state)?;
        }
        [stats.agent, stats.hand] = [views[0].stats, views[1].stats];
        process.health().watchdog();
        if ticks.is_multiple_of(fps) {
            process
                .health()
                .status(&status(&stats, &views, state.as_ref()));
        }
    }
    Ok(stats)
}
