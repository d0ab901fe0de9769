//! The scheduler and the interpolator together, as the servo tick runs them, with the arm
//! following the commanded pose exactly and a producer answering each request after 150 ms:
//! after the start-up transient every waypoint is passed at its due time, velocity never steps at
//! chunk boundaries,
//! and a silent producer ends in a stop at zero velocity from which a fresh chunk resumes smoothly.

use flowrt_runtime::motion::{
    CartesianInterpolator, CartesianTarget, MotionLimits, TcpPose, rotation,
};
use flowrt_runtime::msg::{ActionChunk, EventKind, RobotState};
use flowrt_runtime::schedule::{Command, ScheduleConfig, Scheduler, Waypoint};
use glam::DVec3;

const HOME: [f64; 6] = [0.0, -0.5, 0.3, 0.0, 3.1, 0.0];
const LATENCY_NS: u64 = 150_000_000;
const DT_NS: u64 = 100_000_000;
/// The nominal path starts here `[ns]`.
const START_NS: u64 = 1_300_000_000;

/// Where the TCP should be at `t_ns` on a path leaving `start` at `start_ns`: 20 mm/s along x
/// and y, turning 0.2 rad/s about z.
fn nominal(start_ns: u64, start: &TcpPose, t_ns: u64) -> TcpPose {
    let t_s = t_ns.saturating_sub(start_ns) as f64 * 1e-9;
    TcpPose {
        position_m: start.position_m + DVec3::new(0.016, 0.012, 0.0) * t_s,
        orientation: rotation::exp(DVec3::Z * 0.2 * t_s) * start.orientation,
    }
}

struct Servo {
    sched: Scheduler,
    interp: CartesianInterpolator,
    limits: MotionLimits,
    state: RobotState,
    period_ns: u64,
    now_ns: u64,
    prev_v: DVec3,
    max_dv_m_s: f64,
    kinds: Vec<EventKind>,
    /// (waypoint, the pose commanded for its due time, the planned lag) of every active waypoint.
    passed: Vec<(Waypoint, TcpPose, u64)>,
    in_flight: Option<(u64, ActionChunk)>,
    /// Where and when the producer's nominal path starts.
    path: (u64, TcpPose),
    next_id: u64,
}

impl Servo {
    fn new() -> Self {
        let config = rt_config::Config::embedded();
        let period_ns = config.servo.period_ns();
        let limits = MotionLimits::from_config(&config.servo);
        Self {
            sched: Scheduler::new(ScheduleConfig::from_config(&config)),
            interp: CartesianInterpolator::new(&limits, period_ns, TcpPose::from_ur(HOME)).unwrap(),
            limits,
            state: RobotState {
                tcp_pose: HOME,
                ..Default::default()
            },
            period_ns,
            now_ns: 1_000_000_000,
            prev_v: DVec3::ZERO,
            max_dv_m_s: 0.0,
            kinds: Vec::new(),
            passed: Vec::new(),
            in_flight: None,
            path: (START_NS, TcpPose::from_ur(HOME)),
            next_id: 1,
        }
    }

    /// One tick; the producer answers requests while `answering`.
    fn tick(&mut self, answering: bool) {
        self.now_ns += self.period_ns;
        self.state.host_ns = self.now_ns;
        let delivery = match self.in_flight {
            Some((at, _)) if at <= self.now_ns => self.in_flight.take().map(|(_, c)| c),
            _ => None,
        };
        let out = self.sched.tick(self.now_ns, &self.state, delivery.as_ref());
        self.kinds.extend(
            out.events()
                .iter()
                .map(|e| EventKind::try_from(e.kind).unwrap()),
        );
        if let Some(req) = out.infer_request
            && answering
        {
            let mut c = ActionChunk {
                chunk_id: self.next_id,
                t_obs_ns: req.request_ns,
                dt_ns: DT_NS,
                ..Default::default()
            };
            c.timing.request_seq = req.seq;
            // A policy steering the TCP along the nominal path: the first delta from the observed
            // pose, then the path's own steps.
            let mut from = TcpPose::from_ur(self.state.tcp_pose);
            for k in 0..16 {
                let to = nominal(self.path.0, &self.path.1, req.request_ns + (k + 1) * DT_NS);
                let d = to.position_m - from.position_m;
                let r = rotation::log(to.orientation * from.orientation.inverse());
                c.push([d.x, d.y, d.z, r.x, r.y, r.z, 0.04]).unwrap();
                from = to;
            }
            self.in_flight = Some((self.now_ns + LATENCY_NS, c));
            self.next_id += 1;
        }
        let command = out.command;
        match command {
            Command::Track(w) => {
                let target = CartesianTarget {
                    pose: w.pose,
                    twist: w.twist,
                    due_ns: w.due_ns,
                };
                self.interp.track(&target, self.now_ns);
            }
            Command::Hold | Command::Stop => self.interp.stop(),
        }
        let step = self.interp.update();
        assert!(!step.result.is_error(), "{:?}", step.result);
        if let Command::Track(w) = command
            && w.due_ns == self.now_ns + self.period_ns
        {
            self.passed.push((w, step.pose, step.lag_ns));
        }
        let v = step.twist.linear_m_s;
        self.max_dv_m_s = self.max_dv_m_s.max((v - self.prev_v).length());
        self.prev_v = v;
        self.state.tcp_pose = step.pose.to_ur();
    }

    fn dv_bound_m_s(&self) -> f64 {
        // Per-axis limit, so the norm of one cycle's change stays within sqrt(3) of it.
        3f64.sqrt()
            * self.limits.max_acceleration_m_s2
            * self.period_ns as f64
            * 1e-9
            * (1.0 + 1e-9)
    }
}

#[test]
fn waypoints_are_passed_on_time_without_velocity_steps_then_starve_and_resume() {
    let mut servo = Servo::new();
    for _ in 0..5_000 {
        servo.tick(true);
    }
    assert!(
        servo.passed.len() >= 80,
        "{} waypoints passed",
        servo.passed.len()
    );
    // From rest, the arm cannot keep up with the path's start within the jerk limit: those
    // waypoints are reported late, by less and less. From the eighth chunk (after 3 s) every
    // waypoint is passed at its due time.
    let lags: Vec<u64> = servo.passed.iter().map(|(_, _, lag_ns)| *lag_ns).collect();
    assert!(
        lags[1..].windows(2).all(|w| w[1] <= w[0]),
        "lag grew: {lags:?}"
    );
    for (w, pose, lag_ns) in servo.passed.iter().filter(|(w, ..)| w.chunk_id >= 8) {
        let off_m = (pose.position_m - w.pose.position_m).length();
        let off_rad = rotation::log(pose.orientation * w.pose.orientation.inverse()).length();
        assert!(
            *lag_ns == 0 && off_m < 1e-6 && off_rad < 1e-6,
            "chunk {} action {}: {off_m} m, {off_rad} rad off at its due time, lag {lag_ns} ns",
            w.chunk_id,
            w.action_index
        );
    }
    assert!(
        servo.max_dv_m_s <= servo.dv_bound_m_s(),
        "velocity step {}",
        servo.max_dv_m_s
    );
    assert!(!servo.kinds.contains(&EventKind::Late));

    // Producer goes silent: late, then starved, ending at rest.
    for _ in 0..1_500 {
        servo.tick(false);
    }
    let tail: Vec<_> = servo
        .kinds
        .iter()
        .rev()
        .filter(|k| **k != EventKind::Requested)
        .take(2)
        .collect();
    assert_eq!(tail, [&EventKind::Starved, &EventKind::Late]);
    assert!(
        servo.interp.twist().linear_m_s.length() < 1e-9,
        "not at rest"
    );
    assert!(
        servo.max_dv_m_s <= servo.dv_bound_m_s(),
        "velocity step {}",
        servo.max_dv_m_s
    );

    // A fresh chunk resumes from rest without a jump.
    let before = servo.state.tcp_pose;
    servo.path = (servo.now_ns + 300_000_000, TcpPose::from_ur(before));
    for _ in 0..1_000 {
        servo.tick(true);
    }
    assert!(servo.kinds.contains(&EventKind::Resumed));
    assert!(
        servo.max_dv_m_s <= servo.dv_bound_m_s(),
        "velocity step {}",
        servo.max_dv_m_s
    );
    let moved_m =
        (DVec3::from_slice(&servo.state.tcp_pose[..3]) - DVec3::from_slice(&before[..3])).length();
    assert!(moved_m > 0.01, "did not resume: moved {moved_m} m");
}
