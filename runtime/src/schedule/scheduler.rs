//! The chunk cadence: which waypoint is active, when to ask for the next chunk, and what to tell.

use rt_config::Mode;

use super::plan::{Plan, Rejection, Waypoint, plan_chunk};
use super::{Anchor, ChunkOrder, LatencyEstimate, Now, ScaledClock, ScheduleConfig, StateHistory};
use crate::motion::{TcpPose, TcpTwist};
use crate::msg::{ActionChunk, EventKind, InferRequest, Reason, RobotState, ServoEvent};

/// Most events one tick can raise (accepted or rejected, late, starved, resumed, requested).
pub const MAX_EVENTS_PER_TICK: usize = 8;

/// What the motion layer should do this tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Command {
    /// No chunk yet: keep the pose.
    Hold,
    /// Head for this waypoint: due in CLOCK_MONOTONIC and passed at the velocity the speed
    /// scaling allows now.
    Track(Waypoint),
    /// Decelerate to a stop within limits (starved, waiting in sync mode, or the robot paused).
    Stop,
}

/// The scheduler's output for one tick.
#[derive(Clone, Debug)]
pub struct TickOutput {
    /// What to do.
    pub command: Command,
    /// Publish this request for the next chunk now.
    pub infer_request: Option<InferRequest>,
    events: [ServoEvent; MAX_EVENTS_PER_TICK],
    n_events: usize,
}

impl TickOutput {
    /// Events raised this tick, in order (`seq` is 0: the publisher numbers them).
    pub fn events(&self) -> &[ServoEvent] {
        &self.events[..self.n_events]
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    /// No chunk accepted yet.
    Idle,
    /// Inside the current chunk's h_e window.
    Executing,
    /// Pipelined: the window is done and no successor came; running the chunk's remaining actions.
    Late,
    /// Pipelined: nothing left to run; stopping.
    Starved,
    /// Sync: the window is done; stopping while the next chunk is inferred.
    Waiting,
}

#[derive(Clone, Copy, Debug)]
struct Outstanding {
    seq: u64,
    sent_ns: u64,
}

/// The chunk cadence of DESIGN.md over plain values; allocates only in [`Scheduler::new`].
///
/// Every chunk that runs contributes exactly h_e actions (fewer only if its end comes first); an
/// accepted chunk that has not started yet is replaced by a newer one. Waypoints fall due on the
/// timeline of [`ScaledClock`], which runs at the controller's speed scaling.
pub struct Scheduler {
    cfg: ScheduleConfig,
    clock: ScaledClock,
    history: StateHistory,
    latency: LatencyEstimate,
    phase: Phase,
    current: Plan,
    /// Index of the active waypoint of `current`.
    next: usize,
    /// End (exclusive) of the current h_e window.
    window_end: usize,
    pending: Option<Plan>,
    scratch: Plan,
    order: ChunkOrder,
    /// The newest measured joints, seeding the chunks' inverse kinematics.
    q_rad: [f64; 6],
    outstanding: Option<Outstanding>,
    /// The chunk whose successor was requested while it executed.
    requested_for: Option<u64>,
    out: TickOutput,
}

impl Scheduler {
    /// Holds until the first chunk; the state history is sized for `cfg.max_obs_age_ns`.
    pub fn new(cfg: ScheduleConfig) -> Self {
        let blank = ServoEvent::new(EventKind::Ready, Reason::None, 0, 0, 0.0);
        Self {
            history: StateHistory::new(cfg.history_len(), 2 * cfg.period_ns),
            clock: ScaledClock::default(),
            cfg,
            latency: LatencyEstimate::default(),
            phase: Phase::Idle,
            current: Plan::default(),
            next: 0,
            window_end: 0,
            pending: None,
            scratch: Plan::default(),
            order: ChunkOrder::default(),
            q_rad: [0.0; 6],
            outstanding: None,
            requested_for: None,
            out: TickOutput {
                command: Command::Hold,
                infer_request: None,
                events: [blank; MAX_EVENTS_PER_TICK],
                n_events: 0,
            },
        }
    }

    /// Forgets the current and the pending chunk (after a fault or a reconnect): stops, asks for a
    /// fresh chunk and raises `Resumed` when one runs. Keeps the history, the latency estimate and
    /// the chunk order.
    pub fn reset(&mut self) {
        self.pending = None;
        if self.phase != Phase::Idle {
            self.phase = Phase::Starved;
        }
    }

    /// The moving estimate of the inference latency `[ns]`.
    pub fn latency_estimate_ns(&self) -> u64 {
        self.latency.ns()
    }

    /// One tick at `now_ns`: advances the timeline at the state's speed scaling, records `state`
    /// in the history, takes `chunk` if one arrived, and says what to do. Allocates nothing.
    pub fn tick(
        &mut self,
        now_ns: u64,
        state: &RobotState,
        chunk: Option<&ActionChunk>,
    ) -> &TickOutput {
        self.out.n_events = 0;
        self.out.infer_request = None;
        let now = self.clock.tick(now_ns, state.speed_scaling);
        let anchor = Anchor {
            pose: TcpPose::from_ur(state.tcp_pose),
            behind_ns: self.clock.behind_ns_at(state.host_ns),
        };
        self.history.push(state.host_ns, anchor);
        self.q_rad = state.q;
        if let Some(chunk) = chunk {
            let verdict = self.offer(chunk, now_ns);
            self.push(verdict);
        }
        self.advance(now);
        self.maybe_request(now);
        self.out.command = match self.phase {
            Phase::Idle => Command::Hold,
            Phase::Executing | Phase::Late if now.paused() => Command::Stop,
            Phase::Executing | Phase::Late => Command::Track(self.active(now)),
            Phase::Starved | Phase::Waiting => Command::Stop,
        };
        &self.out
    }

    fn event(&mut self, kind: EventKind, reason: Reason, chunk_id: u64, now_ns: u64, value: f64) {
        self.push(ServoEvent::new(kind, reason, chunk_id, now_ns, value));
    }

    fn push(&mut self, event: ServoEvent) {
        if let Some(slot) = self.out.events.get_mut(self.out.n_events) {
            *slot = event;
            self.out.n_events += 1;
        }
    }

    /// Validates `chunk` and returns its verdict (`Accepted` or `Rejected` with the reason); an
    /// accepted one becomes the pending successor (a newer one replaces it). [`Scheduler::tick`]
    /// offers the chunk it is given; the servo also offers every chunk queued behind that one, so
    /// a flood of chunks cannot push a valid one out of the queue. Allocates nothing.
    pub fn offer(&mut self, chunk: &ActionChunk, now_ns: u64) -> ServoEvent {
        let history = &self.history;
        match plan_chunk(
            chunk,
            history,
            self.clock.at(now_ns),
            &self.order,
            &self.q_rad,
            &self.cfg,
            &mut self.scratch,
        ) {
            Err(Rejection { reason, value }) => {
                ServoEvent::new(EventKind::Rejected, reason, chunk.chunk_id, now_ns, value)
            }
            Ok(()) => {
                self.order.accept(chunk);
                if let Some(o) = self.outstanding.take()
                    && self.scratch.request_seq == o.seq
                {
                    self.latency.add(now_ns.saturating_sub(o.sent_ns));
                }
                self.pending = Some(self.scratch.clone());
                ServoEvent::new(
                    EventKind::Accepted,
                    Reason::None,
                    chunk.chunk_id,
                    now_ns,
                    0.0,
                )
            }
        }
    }

    /// The active waypoint, due in CLOCK_MONOTONIC and passed at the scaled velocity.
    fn active(&self, now: Now) -> Waypoint {
        let mut w = self.current.waypoints()[self.next];
        if self.cfg.mode == Mode::Sync && self.next + 1 == self.window_end {
            // The arm stops after the window: reach its last waypoint at rest.
            w.twist = TcpTwist::default();
        }
        w.due_ns = now.real_at(w.due_ns);
        w.twist.linear_m_s *= now.scaling;
        w.twist.angular_rad_s *= now.scaling;
        w
    }

    fn advance(&mut self, now: Now) {
        let now_ns = now.real_ns;
        if matches!(self.phase, Phase::Idle | Phase::Starved | Phase::Waiting) {
            let resumed = self.phase == Phase::Starved;
            if self.activate(now) && resumed {
                let id = self.current.chunk_id;
                self.event(EventKind::Resumed, Reason::None, id, now_ns, 0.0);
            }
            return;
        }
        let id = self.current.chunk_id;
        if self.phase == Phase::Executing {
            self.pass_due(self.window_end, now.scaled_ns);
            if self.next < self.window_end {
                return;
            }
            if self.activate(now) {
                return;
            }
            if self.cfg.mode == Mode::Sync {
                self.phase = Phase::Waiting;
                return;
            }
            self.event(EventKind::Late, Reason::None, id, now_ns, 0.0);
            self.phase = Phase::Late;
        }
        // Late: the successor takes over as soon as it is in.
        if self.activate(now) {
            return;
        }
        let len = self.current.waypoints().len();
        self.pass_due(len, now.scaled_ns);
        if self.next == len {
            self.event(EventKind::Starved, Reason::None, id, now_ns, 0.0);
            self.phase = Phase::Starved;
        }
    }

    /// Moves past the waypoints before `end` that are due at `scaled_ns` on the timeline.
    fn pass_due(&mut self, end: usize, scaled_ns: u64) {
        let wps = self.current.waypoints();
        while self.next < end && wps[self.next].due_ns <= scaled_ns {
            self.next += 1;
        }
    }

    /// Makes the pending plan current, if any; returns whether it has an action to run.
    fn activate(&mut self, now: Now) -> bool {
        let Some(plan) = self.pending.take() else {
            return false;
        };
        self.current = plan;
        let len = self.current.waypoints().len();
        let now_ns = now.real_ns;
        let first = match self.cfg.mode {
            Mode::Pipelined => {
                let earliest_ns = now.scaled_at(now_ns + self.cfg.exec_latency_ns);
                let wps = self.current.waypoints();
                wps.iter()
                    .position(|w| w.due_ns >= earliest_ns)
                    .unwrap_or(len)
            }
            Mode::Sync => {
                // The arm waited at rest: run the chunk from its start, timed from now.
                self.current.retime(now.scaled_ns, self.cfg.action_dt_ns);
                0
            }
        };
        self.next = first;
        self.window_end = (first + self.cfg.h_e).min(len);
        if first < len {
            self.phase = Phase::Executing;
            return true;
        }
        if self.phase != Phase::Starved {
            let id = self.current.chunk_id;
            self.event(EventKind::Starved, Reason::None, id, now_ns, 0.0);
        }
        self.phase = Phase::Starved;
        false
    }

    fn maybe_request(&mut self, now: Now) {
        if self.pending.is_some() {
            return;
        }
        let now_ns = now.real_ns;
        let lead_ns = self.latency.ns() + self.cfg.request_margin_ns;
        let wps = self.current.waypoints();
        let (due, needed_by_ns) = match self.phase {
            // Early enough that the successor is in before the window runs out.
            Phase::Executing => {
                let needed_by_ns = now.real_at(wps[self.window_end - 1].due_ns);
                let due = self.cfg.mode == Mode::Pipelined
                    && self.requested_for != Some(self.current.chunk_id)
                    && now_ns + lead_ns >= needed_by_ns;
                (due, needed_by_ns)
            }
            // Nothing coming: ask now, and again once an answer would be too old anyway.
            phase => {
                let retry_ns = (2 * lead_ns).max(self.cfg.max_obs_age_ns);
                let due = self
                    .outstanding
                    .is_none_or(|o| now_ns.saturating_sub(o.sent_ns) > retry_ns);
                let needed_by_ns = if phase == Phase::Late {
                    now.real_at(wps[wps.len() - 1].due_ns)
                } else {
                    now_ns
                };
                (due, needed_by_ns)
            }
        };
        if !due {
            return;
        }
        let current_chunk_id = if self.phase == Phase::Idle {
            0
        } else {
            self.current.chunk_id
        };
        self.order.issued += 1;
        self.outstanding = Some(Outstanding {
            seq: self.order.issued,
            sent_ns: now_ns,
        });
        self.requested_for = (self.phase != Phase::Idle).then_some(current_chunk_id);
        self.out.infer_request = Some(InferRequest {
            seq: self.order.issued,
            request_ns: now_ns,
            needed_by_ns,
            current_chunk_id,
            ..InferRequest::default()
        });
        let lead_s = lead_ns as f64 * 1e-9;
        self.event(
            EventKind::Requested,
            Reason::None,
            current_chunk_id,
            now_ns,
            lead_s,
        );
    }
}
