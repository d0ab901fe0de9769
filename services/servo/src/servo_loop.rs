//! The servo thread: real-time setup, start-up, then the 500 Hz loop of DESIGN.md, each tick
//! `wait -> read -> update -> write -> record`, and the clean stop. After start-up nothing here
//! allocates, locks, logs or blocks, except on the link-down path (reconnecting with backoff,
//! while nothing can be commanded anyway) and after the loop. Each tick counts its own heap
//! allocations ([`TickTiming::allocations`]), so the claim is checked on the running binary.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use flowrt_runtime::alloc::thread_allocations;
use flowrt_runtime::motion::TcpPose;
use flowrt_runtime::msg::{EventKind, Reason, RobotState, ServoEvent};
use flowrt_runtime::robot_program::ServoMode;
use flowrt_runtime::rtde::dashboard::Dashboard;
use flowrt_runtime::rtde::{Backoff, Client};
use flowrt_runtime::time::{PeriodicTimer, Tick, now_ns, sleep_until_ns};
use rt_config::{Clock, Config};
use rtrb::Producer;

use super::ServoError;
use super::bus_thread::{Inbox, Outbound, Outbox};
use super::record::{Record, TickTiming};
use super::startup::{self, Endpoints, IO_TIMEOUT};
use super::tick::{ServoTick, TickInput};

/// Ticks of `Stop` sent after the arm came to rest on shutdown, so the program runs its `stopj`.
const STOP_TICKS: u32 = 25;
/// Longest the shutdown deceleration may take before the program is stopped anyway `[ticks]`.
const MAX_SHUTDOWN_TICKS: u64 = 2_500;
/// Robot clock: how often the socket is polled while waiting for the next package `[ns]`.
const ROBOT_POLL_NS: u64 = 100_000;
/// Reconnect backoff: first and longest delay.
const BACKOFF_INITIAL: Duration = Duration::from_millis(100);
const BACKOFF_MAX: Duration = Duration::from_secs(2);
/// The reconnect backoff sleeps in slices this long, moving the heartbeat between them.
const BACKOFF_SLICE: Duration = Duration::from_millis(100);

/// The servo thread's ends of the bus thread's rings: only `rtrb`, which never allocates.
struct Rings {
    inbox: Inbox,
    outbox: Outbox,
}

/// The `read` side of the RTDE link: newest sample, when it came, whether the link lives.
struct Link {
    samples: u64,
    sample_host_ns: u64,
    /// Closed, broken or silent: reconnect.
    dead: bool,
}

impl Link {
    fn new(client: &Client) -> Self {
        Self {
            samples: client.samples(),
            sample_host_ns: now_ns(),
            dead: false,
        }
    }

    /// Drains the socket without blocking; returns whether a new sample arrived.
    fn read(&mut self, client: &mut Client, now_ns: u64) -> bool {
        if client.poll().is_err() {
            self.dead = true;
            return false;
        }
        let fresh = client.samples() != self.samples;
        if fresh {
            self.samples = client.samples();
            self.sample_host_ns = now_ns;
        }
        self.dead = client.is_silent(Instant::now());
        fresh
    }

    /// Alive, with a state package of this session to act on.
    fn up(&self) -> bool {
        !self.dead && self.samples > 0
    }
}

/// What paces the loop: the host's timer, or the robot's packages (checked against the timer's
/// grid for the latency and missed-period bookkeeping).
struct Pacer {
    clock: Clock,
    timer: PeriodicTimer,
}

impl Pacer {
    fn new(clock: Clock, period_ns: u64) -> Self {
        Self {
            clock,
            timer: PeriodicTimer::new(period_ns),
        }
    }

    /// Waits for the next tick and reads the link.
    fn wait(&mut self, client: &mut Client, link: &mut Link) -> Tick {
        match self.clock {
            Clock::Local => {
                let tick = self.timer.wait();
                link.read(client, tick.woke_ns);
                tick
            }
            Clock::Robot => {
                // A package, or a period past the deadline (so a silent link is still noticed).
                let give_up_ns = self.timer.next_deadline_ns() + self.timer.period_ns();
                loop {
                    let now = now_ns();
                    if link.read(client, now) || link.dead || now > give_up_ns {
                        return self.timer.advance(now);
                    }
                    sleep_until_ns(now + ROBOT_POLL_NS);
                }
            }
        }
    }
}

/// Hands a record to the logging thread; a full ring drops it and counts the drop.
struct Recorder {
    ring: Producer<Record>,
    dropped: Arc<AtomicU64>,
}

impl Recorder {
    fn push(&mut self, record: Record) {
        if self.ring.push(record).is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// What the servo thread shares with the monitor: its stop flag, the record ring's drop count
/// and its heartbeat (+1 per tick and per reconnect step; the monitor pings the service watchdog
/// only while it moves).
pub(super) struct Shared {
    pub stop: &'static AtomicBool,
    pub dropped: Arc<AtomicU64>,
    pub heartbeat: Arc<AtomicU64>,
}

/// Runs the servo thread to its end; returns the SCHED_FIFO priority it ran at (0: none).
pub(super) fn run(
    cfg: &Config,
    ep: Endpoints,
    shared: Shared,
    ring: Producer<Record>,
    inbox: Inbox,
    outbox: Outbox,
) -> Result<u32, ServoError> {
    let Shared {
        stop,
        dropped,
        heartbeat,
    } = shared;
    let report = flowrt_runtime::lifecycle::apply_rt("servo", &cfg.rt.servo)?;
    let mut recorder = Recorder { ring, dropped };
    let mut client = startup::connect(&ep, &cfg.servo)?;
    let mut ports = Rings { inbox, outbox };
    let sample = *client.sample();
    let pose = TcpPose::from_ur(sample.actual_tcp_pose);
    let mut tick = ServoTick::new(cfg, pose, sample.program.gripper_width_m)?;
    let ready = ServoEvent::new(EventKind::Ready, Reason::None, 0, now_ns(), 0.0);
    publish_event(&mut ports, &mut recorder, ready);
    recorder.push(Record::Ready {
        pose: sample.actual_tcp_pose,
        fifo_priority: report.fifo_priority,
        allocations: thread_allocations(),
    });

    let period_ns = cfg.servo.period_ns();
    let mut pacer = Pacer::new(cfg.servo.clock, period_ns);
    let mut link = Link::new(&client);
    let (mut stop_ticks, mut stopping_since) = (0u32, None);
    while stop_ticks < STOP_TICKS {
        let allocations_before = thread_allocations();
        let t = pacer.wait(&mut client, &mut link);
        heartbeat.fetch_add(1, Ordering::Relaxed);
        if t.missed > 0 {
            let overrun = ServoEvent::new(
                EventKind::Overrun,
                Reason::None,
                0,
                t.woke_ns,
                t.missed as f64,
            );
            publish_event(&mut ports, &mut recorder, overrun);
        }
        if stop.load(Ordering::Relaxed) && stopping_since.is_none() {
            tick.begin_stop();
            stopping_since = Some(tick.ticks());
        }
        // Every queued chunk gets a verdict, the newest through the tick: in a flood, taking one
        // per tick would let the queue overwrite valid chunks.
        let mut chunk = ports.inbox.pop();
        while let Some(next) = ports.inbox.pop() {
            if let Some(older) = chunk.replace(next) {
                tick.offer(&older, t.woke_ns);
            }
        }
        let out = tick.update(&TickInput {
            now_ns: t.woke_ns,
            sample: client.sample(),
            sample_host_ns: link.sample_host_ns,
            link_up: link.up(),
            chunk: chunk.as_ref(),
        });
        // write: a refused or dropped command is superseded by the next tick's. A link that
        // fell silent may still carry commands: its Stop goes out before the reconnect drops
        // it, so the program brakes now rather than one program watchdog later.
        if link.up() || out.command.mode == ServoMode::Stop {
            let _ = client.send(&out.command);
        }
        // The deadline slept until, not the last one the overrun skipped: the wake-up latency
        // then says how late the thread really ran.
        let deadline_ns = t.deadline_ns - t.missed * period_ns;
        ports.outbox.push(Outbound::State(RobotState {
            wake_latency_ns: t.woke_ns.saturating_sub(deadline_ns),
            ..out.state
        }));
        if let Some(request) = out.infer_request {
            ports.outbox.push(Outbound::Request(request));
        }
        for &event in out.events() {
            publish_event(&mut ports, &mut recorder, event);
        }
        if out.program_needed {
            recorder.push(Record::ProgramNeeded);
        }
        // A tick on which the link died took the link-down path: its error values may allocate.
        let allocations = if link.dead {
            0
        } else {
            thread_allocations() - allocations_before
        };
        recorder.push(Record::Tick(TickTiming {
            deadline_ns,
            woke_ns: t.woke_ns,
            done_ns: now_ns(),
            missed: t.missed,
            allocations,
        }));
        if let Some(since) = stopping_since {
            // Stop mode: at rest after the deceleration, or faulted.
            let overdue = out.state.seq - since > MAX_SHUTDOWN_TICKS;
            if out.command.mode == ServoMode::Stop || overdue {
                stop_ticks += 1;
            }
        }
        if link.dead && stopping_since.is_none() {
            if !reconnect(&mut client, stop, &heartbeat, &mut recorder) {
                break;
            }
            link = Link::new(&client);
            pacer = Pacer::new(cfg.servo.clock, period_ns);
        }
    }
    let stopped = ServoEvent::new(EventKind::Stopped, Reason::Shutdown, 0, now_ns(), 0.0);
    publish_event(&mut ports, &mut recorder, stopped);
    // The arm is at rest: stop the program, then close the link (dropping the client).
    let stopped = Dashboard::connect(ep.dashboard, IO_TIMEOUT).and_then(|mut d| d.stop());
    if let Err(e) = stopped {
        tracing::warn!("the servo program could not be stopped (it may not run): {e}");
    }
    Ok(report.fifo_priority)
}

fn publish_event(ports: &mut Rings, recorder: &mut Recorder, event: ServoEvent) {
    ports.outbox.push(Outbound::Event(event));
    recorder.push(Record::Event(event));
}

/// Reconnects with exponential backoff until it works or a stop is asked for; true on success.
/// Each attempt is bounded by the client's timeouts; the backoff sleeps in heartbeat slices.
fn reconnect(
    client: &mut Client,
    stop: &AtomicBool,
    heartbeat: &AtomicU64,
    recorder: &mut Recorder,
) -> bool {
    client.shutdown();
    let mut backoff = Backoff::new(BACKOFF_INITIAL, BACKOFF_MAX);
    let mut attempts = 0;
    while !stop.load(Ordering::Relaxed) {
        attempts += 1;
        heartbeat.fetch_add(1, Ordering::Relaxed);
        if client.reconnect().is_ok() {
            recorder.push(Record::Reconnected { attempts });
            return true;
        }
        let until = Instant::now() + backoff.next_delay();
        while Instant::now() < until && !stop.load(Ordering::Relaxed) {
            heartbeat.fetch_add(1, Ordering::Relaxed);
            std::thread::sleep(BACKOFF_SLICE.min(until - Instant::now()));
        }
    }
    false
}
