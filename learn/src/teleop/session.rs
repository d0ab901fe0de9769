//! `flowrt teleop`: the deployment with a teleoperator in the models' place. The services run
//! as `flowrt up` runs them (flowrt-ursim or the real arm, the servo, the cameras, the recorder
//! taking episodes on command); this process reads the input device, shapes its velocity and
//! answers every one of the servo's requests with a chunk, so the workspace box, the step
//! limits, the watchdogs and every fault rule of a policy run apply to a person's hand too.

use std::io::IsTerminal;
use std::time::{Duration, Instant};

use anyhow::Context;
use flowrt_runtime::bus::{Publisher, Subscriber};
use flowrt_runtime::lifecycle::Stop;
use flowrt_runtime::motion::{TcpPose, TcpTwist};
use flowrt_runtime::msg::{
    ACTION_DIM, ActionChunk, EventKind, InferRequest, ProducerTiming, Reason, RobotState,
    ServoEvent, topic,
};
use flowrt_runtime::time::now_ns;

use super::chunk::ChunkShape;
use super::episodes::{Episodes, Saved};
use super::front::{DemoArgs, Front};
use super::input::{Command, Event, Input};
use super::mapping::Mapping;
use super::shaping::Shaping;
use crate::Embodiment;

/// The control loop's period: input drained, velocity shaped, requests answered.
const TICK: Duration = Duration::from_millis(5);
/// A chunk is sent unasked when no request came for this long (a request sent before this
/// process subscribed would otherwise be missed).
const UNASKED_AFTER: Duration = Duration::from_millis(800);

/// What `flowrt teleop` was asked for.
#[derive(Debug, Clone, clap::Args)]
pub struct TeleopArgs {
    #[command(flatten)]
    pub demo: DemoArgs,
    /// `auto`, `keyboard`, `spacenav`, or an event device (or a pipe of its records); default
    /// `[teleop] device`.
    #[arg(long)]
    pub device: Option<String>,
}

/// How a session ended.
#[derive(Debug, Clone, PartialEq)]
pub struct TeleopReport {
    pub saved: Vec<Saved>,
    /// Why the input device went away, if it did (the arm was stopped).
    pub lost: Option<String>,
    pub chunks: u64,
}

/// Runs a teleoperation session.
pub fn run(args: &TeleopArgs) -> anyhow::Result<TeleopReport> {
    let base = args.demo.base()?;
    let device = args
        .device
        .clone()
        .unwrap_or_else(|| base.teleop.device.clone());
    // The device first: a missing one fails before anything moves.
    let input = super::open_device(&device, &base.teleop)
        .with_context(|| format!("cannot open the teleop device {device:?}"))?;
    let front = Front::start("teleop", &base, &args.demo, Embodiment::Robot, |name| {
        !matches!(name, "predictor" | "policy")
    })?;
    eprintln!("flowrt teleop: {} drives the arm", input.name());
    let mut session = Session::new(front, input)?;
    let outcome = session.drive(args.demo.time_limit());
    let chunks = session.chunks;
    // Whatever ended the loop, the open episode is written and the arm stopped.
    let saved = session.front.finish();
    let lost = outcome?;
    Ok(TeleopReport {
        saved: saved?,
        lost,
        chunks,
    })
}

/// The loop's state.
struct Session {
    front: Front,
    input: Input,
    mapping: Mapping,
    shaping: Shaping,
    shape: ChunkShape,
    state: Subscriber<RobotState>,
    requests: Subscriber<InferRequest>,
    events: Subscriber<ServoEvent>,
    actions: Publisher<ActionChunk>,
    dt_ns: u64,
    axes: [f64; 6],
    gripper_m: Option<f64>,
    gripper_range_m: (f64, f64),
    chunks: u64,
    last_chunk: Option<Instant>,
}

impl Session {
    fn new(front: Front, input: Input) -> anyhow::Result<Self> {
        let (cfg, bus) = (&front.cfg, &front.bus);
        Ok(Self {
            input,
            mapping: Mapping::new(&cfg.teleop),
            shaping: Shaping::new(&cfg.servo),
            shape: ChunkShape::new(cfg),
            state: bus.subscriber(topic::ROBOT_STATE).create()?,
            requests: bus.subscriber(topic::INFER_REQUEST).create()?,
            events: bus.subscriber(topic::SERVO_EVENTS).create()?,
            actions: bus.publisher(topic::ACTIONS).create()?,
            dt_ns: cfg.cadence.action_dt_ns(),
            axes: [0.0; 6],
            gripper_m: None,
            gripper_range_m: (cfg.servo.gripper_min_m, cfg.servo.gripper_max_m),
            chunks: 0,
            last_chunk: None,
            front,
        })
    }

    /// Runs until the time is up, a stop is asked for, or the device is lost (returned).
    fn drive(&mut self, seconds: Option<Duration>) -> anyhow::Result<Option<String>> {
        let stop = Stop::install()?;
        let started = Instant::now();
        let terminal = std::io::stderr().is_terminal();
        let status_every = Duration::from_secs(if terminal { 1 } else { 5 });
        let mut last_status = Instant::now();
        let mut state = None;
        loop {
            if stop.requested() || seconds.is_some_and(|s| started.elapsed() >= s) {
                return Ok(None);
            }
            if self.front.services_ended() {
                anyhow::bail!("the services stopped (a service failed; its log says why)");
            }
            if let Some(s) = self.state.latest()? {
                state = Some(*s);
            }
            match self.take_input()? {
                Flow::Go => {}
                Flow::Quit => return Ok(None),
                Flow::Lost(why) => {
                    if let Some(s) = &state {
                        // Braking at once, rather than after the current chunk's cruise.
                        self.answer(s, 0, ChunkShape::braking)?;
                    }
                    self.shaping.halt();
                    self.front
                        .episodes
                        .fault(&format!("input device lost: {why}"));
                    self.report(started, terminal);
                    eprintln!(
                        "\nflowrt teleop: the input device is gone ({why}); the arm was stopped"
                    );
                    return Ok(Some(why));
                }
            }
            self.servo_events()?;
            print_written("teleop", &mut self.front.episodes);
            if let Some(s) = state {
                let tool = TcpPose::from_ur(s.tcp_pose);
                let wanted = self.mapping.twist(&self.axes, &tool);
                self.shaping.step(&wanted, TICK.as_secs_f64());
                let mut request = None;
                while let Some(r) = self.requests.receive()? {
                    request = Some(r.seq);
                }
                let unasked = self.last_chunk.is_none_or(|t| t.elapsed() >= UNASKED_AFTER);
                if request.is_some() || unasked {
                    self.answer(&s, request.unwrap_or(0), ChunkShape::actions)?;
                }
            }
            if last_status.elapsed() >= status_every {
                last_status = Instant::now();
                self.report(started, terminal);
            }
            std::thread::sleep(TICK);
        }
    }

    /// Takes every waiting input event.
    fn take_input(&mut self) -> anyhow::Result<Flow> {
        loop {
            let event = match self.input.try_recv() {
                Ok(Some(e)) => e,
                Ok(None) => return Ok(Flow::Go),
                Err(e) => return Ok(Flow::Lost(e.to_string())),
            };
            match event {
                Event::Axes(a) => self.axes = a,
                Event::Button {
                    index: 0,
                    pressed: true,
                } => {
                    let (closed, open) = self.gripper_range_m;
                    let now = self.gripper_m.unwrap_or(open);
                    self.gripper_m = Some(if now > 0.5 * (closed + open) {
                        closed
                    } else {
                        open
                    });
                }
                Event::Button {
                    index: 1,
                    pressed: true,
                } => {
                    self.front.episodes.toggle()?;
                }
                Event::Button { .. } => {}
                Event::Command(Command::Discard) => match self.front.episodes.discard_last()? {
                    Some(to) => eprintln!("\nflowrt teleop: discarded, moved to {}", to.display()),
                    None => eprintln!("\nflowrt teleop: no saved episode to discard"),
                },
                Event::Command(Command::Quit) => return Ok(Flow::Quit),
                Event::Lost(why) => return Ok(Flow::Lost(why)),
            }
        }
    }

    /// Publishes the chunk `shape` makes of the shaped velocity observed at `state`, answering
    /// `request_seq`.
    fn answer(
        &mut self,
        state: &RobotState,
        request_seq: u64,
        shape: fn(&ChunkShape, &RobotState, &TcpTwist, f64) -> Vec<[f64; ACTION_DIM]>,
    ) -> anyhow::Result<()> {
        let start_ns = now_ns();
        let gripper_m = *self
            .gripper_m
            .get_or_insert(state.gripper_target_m.max(0.0));
        let mut chunk = ActionChunk {
            chunk_id: self.chunks + 1,
            t_obs_ns: state.host_ns,
            dt_ns: self.dt_ns,
            ..ActionChunk::default()
        };
        for a in shape(&self.shape, state, &self.shaping.twist(), gripper_m) {
            chunk.push(a)?;
        }
        chunk.timing = ProducerTiming {
            request_seq,
            start_ns,
            end_ns: now_ns(),
        };
        self.actions.send(chunk)?;
        self.chunks += 1;
        self.last_chunk = Some(Instant::now());
        Ok(())
    }

    /// A servo fault marks the open episode: training skips it unless asked.
    fn servo_events(&mut self) -> anyhow::Result<()> {
        while let Some(e) = self.events.receive()? {
            if EventKind::try_from(e.kind) == Ok(EventKind::Fault) {
                let reason =
                    Reason::try_from(e.reason).map_or_else(|u| u.to_string(), |r| format!("{r:?}"));
                self.front.episodes.fault(&format!("servo fault {reason}"));
                eprintln!("\nflowrt teleop: servo fault: {reason}");
            }
        }
        Ok(())
    }

    fn report(&self, started: Instant, in_place: bool) {
        let twist = self.shaping.twist();
        let line = status_line(
            started.elapsed().as_secs_f64(),
            &self.front.episodes.status(),
            self.input.name(),
            self.input.rate_hz(),
            self.chunks,
            &twist,
            self.gripper_m,
        );
        if in_place {
            eprint!("\r\x1b[2K{line}");
        } else {
            eprintln!("{line}");
        }
    }
}

/// Says which demos were written since the last look, or why one was not.
pub(crate) fn print_written(command: &str, episodes: &mut Episodes) {
    for written in episodes.written() {
        match written {
            Ok(s) => eprintln!(
                "\nflowrt {command}: episode {} saved: {} ({:.1} s kept of {:.1} s{})",
                s.number,
                s.path.display(),
                s.kept_s,
                s.recorded_s,
                s.fault
                    .as_ref()
                    .map_or(String::new(), |f| format!("; fault: {f}"))
            ),
            Err(e) => eprintln!("\nflowrt {command}: {e:#}"),
        }
    }
}

/// What the input asks of the loop.
enum Flow {
    Go,
    Quit,
    Lost(String),
}

/// The one-line status: time, the episode, the input's rate, the chunks, the tool's speed.
fn status_line(
    elapsed_s: f64,
    episode: &str,
    device: &str,
    input_hz: f64,
    chunks: u64,
    twist: &TcpTwist,
    gripper_m: Option<f64>,
) -> String {
    format!(
        "[{elapsed_s:6.1} s] {episode} | {device} {input_hz:.0} ev/s | chunks {chunks} | tool {:.3} m/s {:.2} rad/s | gripper {}",
        twist.linear_m_s.length(),
        twist.angular_rad_s.length(),
        gripper_m.map_or("-".to_owned(), |g| format!("{:.0} mm", g * 1e3))
    )
}
