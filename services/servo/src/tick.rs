//! One servo tick over plain values, ros2_control style: `read` the newest controller sample into
//! a [`RobotState`], `update` (faults, scheduler, Ruckig, safety) into a [`ServoCommand`], and
//! leave the `write` (RTDE, bus) to the loop. No socket here, no allocation after
//! [`ServoTick::new`].

use flowrt_runtime::motion::{
    CartesianInterpolator, CartesianTarget, MotionError, MotionLimits, TcpPose,
};
use flowrt_runtime::msg::{
    ActionChunk, EventKind, InferRequest, Reason, RobotState, ServoEvent, topic,
};
use flowrt_runtime::robot_program::{ServoCommand, ServoMode};
use flowrt_runtime::rtde::RobotSample;
use flowrt_runtime::schedule::{Command, MAX_EVENTS_PER_TICK, ScheduleConfig, Scheduler};
use rt_config::Config;

use super::safety::{self, Envelope};

/// Most events one tick raises: the scheduler's, a fault or its clearing, and a verdict for each
/// chunk queued behind the tick's own (a flood).
pub const MAX_TICK_EVENTS: usize = MAX_EVENTS_PER_TICK + 2 + topic::ACTIONS.buffer;

/// Commanded speeds below which the interpolator counts as stopped `[m/s]`, `[rad/s]`.
const STOPPED_M_S: f64 = 1e-6;
const STOPPED_RAD_S: f64 = 1e-6;

/// What the loop read this tick.
#[derive(Clone, Copy, Debug)]
pub struct TickInput<'a> {
    /// The tick's time (its wake-up) `[ns, CLOCK_MONOTONIC]`.
    pub now_ns: u64,
    /// The newest controller sample.
    pub sample: &'a RobotSample,
    /// When that sample was received `[ns]`.
    pub sample_host_ns: u64,
    /// False while the RTDE link is closed or silent.
    pub link_up: bool,
    /// A chunk that arrived since the last tick.
    pub chunk: Option<&'a ActionChunk>,
}

/// What the loop writes this tick.
#[derive(Clone, Debug)]
pub struct TickOutput {
    /// Send to the servo program (a `Stop` while faulted).
    pub command: ServoCommand,
    /// Publish on `robot/state`.
    pub state: RobotState,
    /// Publish on `infer/request`.
    pub infer_request: Option<InferRequest>,
    /// The arm is fine but the servo program does not run: start it again.
    pub program_needed: bool,
    /// The commanded motion is at rest.
    pub stopped: bool,
    events: [ServoEvent; MAX_TICK_EVENTS],
    n_events: usize,
}

impl TickOutput {
    /// Events of this tick, numbered, in order.
    pub fn events(&self) -> &[ServoEvent] {
        &self.events[..self.n_events]
    }
}

/// The `read` stage: a controller sample as the state the servo publishes.
pub fn read_state(sample: &RobotSample, host_ns: u64, seq: u64) -> RobotState {
    RobotState {
        robot_mode: sample.robot_mode,
        safety_mode: sample.safety_mode,
        runtime_state: sample.runtime_state,
        safety_status_bits: sample.safety_status_bits,
        seq,
        host_ns,
        controller_time_s: sample.timestamp_s,
        tcp_pose: sample.actual_tcp_pose,
        tcp_speed: sample.actual_tcp_speed,
        q: sample.actual_q_rad,
        qd: sample.actual_qd_rad_s,
        gripper_width_m: sample.program.gripper_width_m,
        speed_scaling: sample.speed_scaling,
        ..RobotState::default()
    }
}

/// The servo's state between ticks: scheduler, interpolator, fault latch, counters.
pub struct ServoTick {
    sched: Scheduler,
    interp: CartesianInterpolator,
    envelope: Envelope,
    /// Lookahead, gain and watchdog from config; `seq`, mode and target change every tick.
    command: ServoCommand,
    ticks: u64,
    event_seq: u64,
    fault: Option<Reason>,
    /// What the arm was told to track last tick (None while faulted).
    commanded: Option<TcpPose>,
    gripper_target_m: f64,
    stopping: bool,
    /// The events in `out` went out with the last update: the next event starts a new list.
    events_sent: bool,
    /// The newest sample read while the link was up, and when it came: what `robot/state` keeps
    /// saying while the link is down (a fresh connection's sample is all zeros until its first
    /// package).
    last_sample: Option<(RobotSample, u64)>,
    out: TickOutput,
}

impl ServoTick {
    /// Holds `pose` (the measured TCP pose at start) with the gripper at `gripper_m`.
    pub fn new(cfg: &Config, pose: TcpPose, gripper_m: f64) -> Result<Self, MotionError> {
        let s = &cfg.servo;
        let limits = MotionLimits::from_config(s);
        let blank = ServoEvent::new(EventKind::Ready, Reason::None, 0, 0, 0.0);
        let command = ServoCommand {
            lookahead_time_s: s.lookahead_time_s,
            gain: s.gain,
            watchdog_s: s.watchdog_ms * 1e-3,
            ..ServoCommand::default()
        };
        Ok(Self {
            sched: Scheduler::new(ScheduleConfig::from_config(cfg)),
            interp: CartesianInterpolator::new(&limits, s.period_ns(), pose)?,
            envelope: Envelope::from_config(s),
            command,
            ticks: 0,
            event_seq: 0,
            fault: None,
            commanded: Some(pose),
            gripper_target_m: gripper_m,
            stopping: false,
            events_sent: true,
            last_sample: None,
            out: TickOutput {
                command,
                state: RobotState::default(),
                infer_request: None,
                program_needed: false,
                stopped: true,
                events: [blank; MAX_TICK_EVENTS],
                n_events: 0,
            },
        })
    }

    /// From now on decelerate to a stop and take no chunk (SIGTERM).
    pub fn begin_stop(&mut self) {
        self.stopping = true;
    }

    /// The fault that holds the arm, if any.
    pub fn fault(&self) -> Option<Reason> {
        self.fault
    }

    /// Ticks run so far.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Numbers and appends an event (a full list drops it: the scheduler's list is bounded too).
    pub fn push_event(&mut self, mut event: ServoEvent) {
        let out = &mut self.out;
        if let Some(slot) = out.events.get_mut(out.n_events) {
            self.event_seq += 1;
            event.seq = self.event_seq;
            *slot = event;
            out.n_events += 1;
        }
    }

    fn event(&mut self, kind: EventKind, reason: Reason, now_ns: u64, value: f64) {
        let chunk_id = self.out.state.chunk_id;
        self.push_event(ServoEvent::new(kind, reason, chunk_id, now_ns, value));
    }

    /// Validates a chunk that queued up behind the one the next `update` takes (more than one
    /// arrived this period), so that a flood cannot push a valid chunk out of the queue; its
    /// verdict is among the next update's events. Allocates nothing.
    pub fn offer(&mut self, chunk: &ActionChunk, now_ns: u64) {
        self.begin_events();
        let verdict = match self.fault {
            Some(reason) => {
                ServoEvent::new(EventKind::Rejected, reason, chunk.chunk_id, now_ns, 0.0)
            }
            None if self.stopping => return,
            None => self.sched.offer(chunk, now_ns),
        };
        self.push_event(verdict);
    }

    /// Forgets the previous tick's events before the first event of this one.
    fn begin_events(&mut self) {
        if self.events_sent {
            self.out.n_events = 0;
            self.events_sent = false;
        }
    }

    /// The `update` stage. Allocates nothing.
    pub fn update(&mut self, input: &TickInput<'_>) -> &TickOutput {
        self.ticks += 1;
        self.command.seq = self.command.seq.wrapping_add(1);
        self.begin_events();
        self.events_sent = true;
        self.out.infer_request = None;
        let read = (*input.sample, input.sample_host_ns);
        let kept = self.last_sample.get_or_insert(read);
        if input.link_up {
            *kept = read;
        }
        let (sample, sample_host_ns) = *kept;
        self.out.state = read_state(&sample, sample_host_ns, self.ticks);
        let now_ns = input.now_ns;
        let state = self.out.state;
        let measured = TcpPose::from_ur(state.tcp_pose);

        let detected = if input.link_up {
            safety::controller_fault(&state).or_else(|| {
                let commanded = self.commanded?;
                self.envelope
                    .following_error(&commanded, &measured)
                    .map(|_| Reason::FollowingError)
            })
        } else {
            Some(Reason::LinkLost)
        };
        match (self.fault, detected) {
            (old, Some(reason)) if old != Some(reason) => self.enter_fault(reason, now_ns),
            // Cleared only at rest on a finite measured pose: the interpolator re-anchors there.
            (Some(_), None) if safety::at_rest(&state) && finite(&measured) => {
                self.fault = None;
                self.sched.reset();
                self.interp.reset(measured);
                self.event(EventKind::FaultCleared, Reason::None, now_ns, 0.0);
            }
            _ => {}
        }
        self.out.program_needed =
            self.fault == Some(Reason::RobotNotRunning) && safety::program_missing(&state);

        if let Some(reason) = self.fault {
            if let Some(c) = input.chunk {
                // Motion waits for the fault to clear and a chunk observed after it.
                self.push_event(ServoEvent::new(
                    EventKind::Rejected,
                    reason,
                    c.chunk_id,
                    now_ns,
                    0.0,
                ));
            }
            // Without a link the sample is stale or blank (a fresh connection's zeros): keep the
            // last target rather than re-anchoring at it.
            self.hold_faulted(input.link_up.then_some(state.tcp_pose));
        } else {
            self.run_motion(input, &state, now_ns);
        }
        self.out.command = self.command;
        let o = &mut self.out;
        o.state.target_pose = self.command.target;
        o.state.gripper_target_m = self.command.gripper_target_m;
        &self.out
    }

    fn enter_fault(&mut self, reason: Reason, now_ns: u64) {
        self.fault = Some(reason);
        self.sched.reset();
        self.event(EventKind::Fault, reason, now_ns, 0.0);
    }

    /// Commands nothing that moves; the interpolator rests at the measured pose (when there is
    /// one) for the restart.
    fn hold_faulted(&mut self, measured_ur: Option<[f64; 6]>) {
        let measured = measured_ur.map(TcpPose::from_ur);
        if let (Some(ur), Some(pose)) = (measured_ur, measured)
            && finite(&pose)
        {
            self.interp.reset(pose);
            self.command.target = ur;
        }
        self.command.mode = ServoMode::Stop;
        self.commanded = None;
        self.out.stopped = true;
        self.out.state.action_index = u32::MAX;
    }

    fn run_motion(&mut self, input: &TickInput<'_>, state: &RobotState, now_ns: u64) {
        let chunk = if self.stopping { None } else { input.chunk };
        let sched = self.sched.tick(now_ns, state, chunk);
        self.out.infer_request = sched.infer_request;
        let command = sched.command;
        let (events, n) = (sched_events(sched), sched.events().len());
        for event in &events[..n] {
            self.push_event(*event);
        }
        let mut tracking = false;
        self.out.state.action_index = u32::MAX;
        match command {
            Command::Track(w) if !self.stopping => {
                self.interp.track(
                    &CartesianTarget {
                        pose: w.pose,
                        twist: w.twist,
                        due_ns: w.due_ns,
                    },
                    now_ns,
                );
                self.gripper_target_m = w.gripper_m;
                self.out.state.chunk_id = w.chunk_id;
                self.out.state.action_index = w.action_index;
                tracking = true;
            }
            _ => self.interp.stop(),
        }
        let step = self.interp.update();
        if tracking
            && let Some(value) = self
                .envelope
                .outside_workspace(step.pose.position_m, step.twist.linear_m_s)
        {
            self.enter_fault(Reason::OutsideWorkspace, now_ns);
            self.out.events[self.out.n_events - 1].value = value;
            self.hold_faulted(Some(state.tcp_pose));
            return;
        }
        self.out.stopped = step.twist.linear_m_s.length() < STOPPED_M_S
            && step.twist.angular_rad_s.length() < STOPPED_RAD_S;
        // Shutting down and at rest: the program stops servoing (stopj) before it is stopped.
        self.command.mode = if self.stopping && self.out.stopped {
            ServoMode::Stop
        } else {
            ServoMode::ServoL
        };
        self.command.target = step.pose.to_ur();
        self.command.gripper_target_m = self.gripper_target_m;
        self.commanded = Some(step.pose);
    }
}

/// Whether a pose is a place the interpolator can start from.
fn finite(pose: &TcpPose) -> bool {
    pose.position_m.is_finite() && pose.orientation.is_finite()
}

/// The scheduler's events, copied out so the tick can number them while the scheduler is borrowed.
fn sched_events(out: &flowrt_runtime::schedule::TickOutput) -> [ServoEvent; MAX_EVENTS_PER_TICK] {
    let blank = ServoEvent::new(EventKind::Ready, Reason::None, 0, 0, 0.0);
    let mut events = [blank; MAX_EVENTS_PER_TICK];
    events[..out.events().len()].copy_from_slice(out.events());
    events
}

#[cfg(test)]
mod tests {
    use super::*;
    use flowrt_runtime::schedule::{compose, delta_rotation};

    const HOME: [f64; 6] = [0.13, -0.49, 0.39, 0.0, 3.14, 0.0];
    const PERIOD_NS: u64 = 2_000_000;
    /// The producer answers each request 60 ms later, observed when the request was made.
    const LATENCY_TICKS: u64 = 30;

    /// Worst distance `[m]` + angle `[rad]` between a waypoint and the command meant for its due
    /// time (each tick commands where to be one period later), over the chunks after the first,
    /// for a stream of `action` from rest, on the default limits with an arm that follows exactly.
    fn worst_miss_after_the_first_chunk(action: [f64; 7]) -> f64 {
        let cfg = Config::embedded();
        assert_eq!(cfg.servo.period_ns(), PERIOD_NS);
        let mut tick = ServoTick::new(&cfg, TcpPose::from_ur(HOME), 0.0).unwrap();
        let mut sample = running_at_home();
        let mut now_ns = 1_000_000_000;
        let mut in_flight: Vec<(u64, ActionChunk)> = Vec::new();
        // (chunk, action index) -> the waypoint, composed from the pose at t_obs, and when due
        let mut waypoints = std::collections::BTreeMap::new();
        // (the time it is meant for, pose, the (chunk, action index) it heads for)
        let mut commanded: Vec<(u64, TcpPose, (u64, usize))> = Vec::new();
        let mut next_id = 1;
        for _ in 0..1_250 {
            now_ns += PERIOD_NS;
            let due = in_flight.iter().position(|(at, _)| *at <= now_ns);
            let chunk = due.map(|i| in_flight.remove(i).1);
            let out = tick.update(&TickInput {
                now_ns,
                sample: &sample,
                sample_host_ns: now_ns,
                link_up: true,
                chunk: chunk.as_ref(),
            });
            assert!(
                out.events()
                    .iter()
                    .all(|e| e.kind != EventKind::Late.code())
            );
            if let Some(r) = out.infer_request {
                let mut c = ActionChunk {
                    chunk_id: next_id,
                    t_obs_ns: now_ns,
                    dt_ns: cfg.cadence.action_dt_ns(),
                    ..ActionChunk::default()
                };
                c.timing.request_seq = r.seq;
                let mut pose = TcpPose::from_ur(sample.actual_tcp_pose);
                let d_m = glam::DVec3::from_slice(&action[..3]);
                let dq = delta_rotation([action[3], action[4], action[5]], cfg.robot.rotation);
                for k in 0..cfg.cadence.h_a as usize {
                    c.push(action).unwrap();
                    pose = compose(&pose, d_m, dq, cfg.robot.action_frame);
                    waypoints.insert((next_id, k), (pose, c.due_ns(k)));
                }
                next_id += 1;
                in_flight.push((now_ns + LATENCY_TICKS * PERIOD_NS, c));
            }
            let s = out.state;
            let running = (s.chunk_id, s.action_index as usize);
            commanded.push((now_ns + PERIOD_NS, TcpPose::from_ur(s.target_pose), running));
            sample.actual_tcp_pose = out.command.target;
        }
        let ran: std::collections::BTreeSet<(u64, usize)> = commanded.iter().map(|c| c.2).collect();
        assert!(ran.len() > 20, "only {} actions ran", ran.len());
        let mut worst = 0.0f64;
        let end_ns = commanded.last().unwrap().0;
        for (id_k, &(wp, due_ns)) in waypoints.range((2, 0)..) {
            if !ran.contains(id_k) || due_ns > end_ns {
                continue; // skipped (due too soon), beyond the h_e window or the run
            }
            let miss = commanded
                .iter()
                .filter(|c| c.0.abs_diff(due_ns) <= PERIOD_NS)
                .map(|c| {
                    (c.1.position_m - wp.position_m).length()
                        + c.1.orientation.angle_between(wp.orientation)
                })
                .fold(f64::INFINITY, f64::min);
            worst = worst.max(miss);
        }
        worst
    }

    #[test]
    fn default_limits_catch_up_within_the_first_chunk_from_rest() {
        // 10 mm and 20 mrad per 100 ms action, the rt-config defaults' claim (-x: 6 chunks stay in
        // the workspace box).
        let translation = worst_miss_after_the_first_chunk([-0.01, 0.0, 0.0, 0.0, 0.0, 0.0, 0.04]);
        assert!(translation < 1e-4, "missed a waypoint by {translation} m");
        let rotation = worst_miss_after_the_first_chunk([0.0, 0.0, 0.0, 0.0, 0.0, 0.02, 0.04]);
        assert!(rotation < 1e-4, "missed a waypoint by {rotation} rad");
    }

    /// A running controller's sample with the arm at `HOME`, at full speed.
    fn running_at_home() -> RobotSample {
        RobotSample {
            actual_tcp_pose: HOME,
            robot_mode: 7,
            safety_mode: 1,
            runtime_state: 2,
            safety_status_bits: 1,
            speed_scaling: 1.0,
            ..RobotSample::default()
        }
    }

    /// A tick's input without a chunk, the sample received at `now_ns`.
    fn input(sample: &RobotSample, link_up: bool, now_ns: u64) -> TickInput<'_> {
        TickInput {
            now_ns,
            sample,
            sample_host_ns: now_ns,
            link_up,
            chunk: None,
        }
    }

    #[test]
    fn a_fault_never_clears_onto_a_non_finite_measured_pose() {
        let cfg = Config::embedded();
        let mut tick = ServoTick::new(&cfg, TcpPose::from_ur(HOME), 0.0).unwrap();
        let live = running_at_home();
        tick.update(&input(&live, false, PERIOD_NS));
        assert_eq!(tick.fault(), Some(Reason::LinkLost));
        // Back, at rest, but the pose is garbage: stay faulted, command nothing non-finite.
        let mut broken = live;
        broken.actual_tcp_pose[1] = f64::NAN;
        let out = tick.update(&input(&broken, true, 2 * PERIOD_NS)).clone();
        assert_eq!(tick.fault(), Some(Reason::LinkLost), "cleared onto NaN");
        assert!(out.command.target.iter().all(|v| v.is_finite()));
        let out = tick.update(&input(&live, true, 3 * PERIOD_NS)).clone();
        assert_eq!(tick.fault(), None, "a finite pose at rest clears it");
        assert!(out.command.target.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn a_lost_link_keeps_the_last_target_instead_of_a_blank_sample() {
        let cfg = Config::embedded();
        let mut tick = ServoTick::new(&cfg, TcpPose::from_ur(HOME), 0.0).unwrap();
        let live = running_at_home();
        tick.update(&input(&live, true, PERIOD_NS));
        // A reconnected client holds a blank sample until its first package.
        let blank = RobotSample::default();
        let out = tick.update(&input(&blank, false, 2 * PERIOD_NS)).clone();
        assert_eq!(tick.fault(), Some(Reason::LinkLost));
        assert_eq!(out.command.mode, ServoMode::Stop);
        assert_eq!(
            out.state.target_pose, HOME,
            "the target jumped to the blank sample"
        );
        // robot/state keeps the last measured state, aged: consumers (the policy's proprioception,
        // the world) must not see the blank pose.
        assert_eq!(
            out.state.tcp_pose, HOME,
            "robot/state carried the blank pose"
        );
        assert_eq!(out.state.host_ns, PERIOD_NS, "the kept state looks fresh");
        assert_eq!(out.state.robot_mode, 7);
        // Back up: the fresh connection's first package is published.
        let mut moved = live;
        moved.actual_tcp_pose[0] += 0.01;
        let out = tick.update(&input(&moved, true, 3 * PERIOD_NS));
        assert_eq!(out.state.tcp_pose, moved.actual_tcp_pose);
        assert_eq!(out.state.host_ns, 3 * PERIOD_NS);
    }
}
