//! Starts the real `flowrt-servo` against the real `flowrt-ursim` on free ports and a unique bus
//! namespace, records what the servo publishes, and plays a scripted chunk producer.

use crate::ursim::Ursim;
use crate::{KillOnDrop, command, unique_namespace};
use flowrt_runtime::bus::{Bus, Publisher, Subscriber};
use flowrt_runtime::msg::{ActionChunk, EventKind, InferRequest, RobotState, ServoEvent, topic};
use flowrt_runtime::time::now_ns;
use std::process::{ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// Slack on the limits for the finite differences of the commanded path.
const LIMIT_MARGIN: f64 = 1.05;

/// The translation of a UR pose `[m]`.
pub fn position(pose: &[f64; 6]) -> [f64; 3] {
    [pose[0], pose[1], pose[2]]
}

/// Euclidean distance `[m]`.
pub fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Commanded velocities between consecutive ticks `[m/s]` (pairs with a lost sample skipped).
pub fn velocities(states: &[Published], dt_s: f64) -> Vec<(u64, [f64; 3])> {
    states
        .windows(2)
        .filter(|w| w[1].state.seq == w[0].state.seq + 1)
        .map(|w| {
            let (a, b) = (
                position(&w[0].state.target_pose),
                position(&w[1].state.target_pose),
            );
            (
                w[1].state.seq,
                std::array::from_fn(|i| (b[i] - a[i]) / dt_s),
            )
        })
        .collect()
}

/// One `robot/state` sample, when the servo's bus thread published it, and when its tick ran.
#[derive(Clone, Copy, Debug)]
pub struct Published {
    pub state: RobotState,
    /// The bus thread's send: half a millisecond after the tick, far more while that normal
    /// thread waits for a CPU. Order, not timing.
    pub publish_ns: u64,
    /// The tick's time (its wake-up, the scheduler's `now`): the servo stamps a sample with the
    /// tick that first read it, so a fresh `host_ns` is exact; a tick that read nothing new is
    /// placed a period per tick after the last known one.
    pub tick_ns: u64,
}

/// A running servo with its simulator and the test's bus ports (see [`Observer`], which it
/// dereferences to).
pub struct Rig {
    pub sim: Ursim,
    servo: Option<KillOnDrop>,
    /// The deployment file the servo runs.
    config_path: std::path::PathBuf,
    /// Where the servo writes its run summary at exit (`--summary-json`).
    pub summary: std::path::PathBuf,
    _dir: tempfile::TempDir,
    observer: Observer,
    /// Last, so it is released after the servo and the simulator are gone.
    _exclusive: std::sync::MutexGuard<'static, ()>,
}

/// What a servo publishes on one namespace (states, events, requests), recorded as it arrives,
/// and the `actions` port a scripted producer answers on.
pub struct Observer {
    pub config: rt_config::Config,
    bus: Bus,
    state_sub: Subscriber<RobotState>,
    event_sub: Subscriber<ServoEvent>,
    request_sub: Subscriber<InferRequest>,
    pub actions: Publisher<ActionChunk>,
    pub states: Vec<Published>,
    pub events: Vec<ServoEvent>,
    pub requests: Vec<InferRequest>,
}

impl std::ops::Deref for Rig {
    type Target = Observer;
    fn deref(&self) -> &Observer {
        &self.observer
    }
}

impl std::ops::DerefMut for Rig {
    fn deref_mut(&mut self) -> &mut Observer {
        &mut self.observer
    }
}

impl Rig {
    /// Starts the simulator (with `ursim_args`) and the servo, on SCHED_FIFO where permitted (a
    /// busy 2-core box stalls a normal thread for more than an action period); `cadence` holds
    /// extra `[cadence]` lines. Returns once the servo published `Ready`.
    pub fn start(test: &str, cadence: &str, ursim_args: &[&str]) -> Rig {
        let rt = "priority = 80\nmlock = false\nrequired = false";
        Self::start_with(test, cadence, rt, ursim_args)
    }

    /// [`Rig::start`] with `rt_servo` as the `[rt.servo]` lines.
    pub fn start_with(test: &str, cadence: &str, rt_servo: &str, ursim_args: &[&str]) -> Rig {
        Self::start_sections(test, "", cadence, rt_servo, ursim_args)
    }

    /// [`Rig::start_with`] with `servo` as extra `[servo]` lines.
    pub fn start_sections(
        test: &str,
        servo: &str,
        cadence: &str,
        rt_servo: &str,
        ursim_args: &[&str],
    ) -> Rig {
        let exclusive = crate::exclusive();
        let sim = Ursim::start(ursim_args);
        let namespace = unique_namespace(test);
        // The shipped servo.watchdog_ms (50 ms): the fault tests measure what a deployment runs.
        let toml = format!(
            "[robot]\nrtde_port = {}\ndashboard_port = {}\nscript_port = {}\n\n[bus]\nnamespace = \"{namespace}\"\n\n[servo]\n{servo}\n\n[cadence]\n{cadence}\n\n[rt.servo]\n{rt_servo}\n",
            sim.rtde.port(),
            sim.dashboard.port(),
            sim.script.port()
        );
        let dir = tempfile::tempdir().expect("a temp dir");
        let path = dir.path().join("flowrt.toml");
        std::fs::write(&path, &toml).expect("writing the test config");
        let config = rt_config::Config::from_file(&path).expect("the test config is valid");
        let observer = Observer::new(&namespace, config);
        let mut rig = Rig {
            sim,
            servo: None,
            summary: dir.path().join("summary.json"),
            config_path: path,
            _dir: dir,
            observer,
            _exclusive: exclusive,
        };
        rig.start_servo();
        rig
    }

    /// Starts a servo on the rig's deployment and waits for its `Ready` event.
    pub fn start_servo(&mut self) {
        assert!(self.servo.is_none(), "a servo runs already");
        let ready_before = self.of(EventKind::Ready).len();
        let servo = command("flowrt-servo")
            .arg("--config")
            .arg(&self.config_path)
            .arg("--summary-json")
            .arg(&self.summary)
            .env(
                "RUST_LOG",
                std::env::var("RUST_LOG").unwrap_or_else(|_| "warn".into()),
            )
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("flowrt-servo starts");
        self.servo = Some(KillOnDrop(servo));
        self.until(
            Duration::from_secs(30),
            "the servo's Ready event",
            None,
            |r| r.of(EventKind::Ready).len() > ready_before,
        );
    }

    /// SIGKILLs the servo (no clean stop: the robot program is left running on its registers);
    /// returns when, `[ns]`.
    pub fn kill9_servo(&mut self) -> u64 {
        let mut servo = self.servo.take().expect("the servo runs");
        let t = now_ns();
        servo.0.kill().expect("SIGKILL to the servo");
        servo.0.wait().expect("reaping the servo");
        t
    }

    /// SIGTERM, then waits for the exit (killing it after 15 s).
    pub fn stop(&mut self) -> ExitStatus {
        let mut servo = self.servo.take().expect("the servo runs");
        // SAFETY: kill(2) on the pid of a child this rig started and has not reaped.
        unsafe { libc::kill(servo.0.id() as libc::pid_t, libc::SIGTERM) };
        let end = Instant::now() + Duration::from_secs(15);
        loop {
            self.pump();
            if let Some(status) = servo.0.try_wait().expect("waiting for the servo") {
                return status;
            }
            assert!(Instant::now() < end, "flowrt-servo did not exit on SIGTERM");
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

impl Observer {
    /// Subscribes to `robot/state`, `servo/events` and `infer/request` of `namespace` and opens
    /// its `actions`; `config` is the deployment the servo runs.
    pub fn new(namespace: &str, config: rt_config::Config) -> Observer {
        let bus = Bus::builder()
            .namespace(namespace)
            .name("servo-test")
            .create()
            .expect("the test bus");
        let state_sub = bus
            .subscriber(topic::ROBOT_STATE)
            .create()
            .expect("robot/state");
        let event_sub = bus
            .subscriber(topic::SERVO_EVENTS)
            .create()
            .expect("servo/events");
        let request_sub = bus
            .subscriber(topic::INFER_REQUEST)
            .create()
            .expect("infer/request");
        let actions = bus.publisher(topic::ACTIONS).create().expect("actions");
        Observer {
            config,
            bus,
            state_sub,
            event_sub,
            request_sub,
            actions,
            states: Vec::new(),
            events: Vec::new(),
            requests: Vec::new(),
        }
    }

    /// Replaces the `actions` publisher with a new one, as a restarted policy does: to the servo
    /// it is a publisher that came after it.
    pub fn reopen_actions(&mut self) {
        self.actions = self
            .bus
            .publisher(topic::ACTIONS)
            .create()
            .expect("actions");
    }

    /// Reads everything the servo published since the last call.
    pub fn pump(&mut self) {
        let period_ns = self.config.servo.period_ns();
        while let Ok(Some(s)) = self.state_sub.receive() {
            let tick_ns = match self.states.last() {
                Some(p) if p.state.host_ns == s.host_ns => {
                    p.tick_ns + s.seq.saturating_sub(p.state.seq) * period_ns
                }
                _ => s.host_ns,
            };
            self.states.push(Published {
                state: *s,
                publish_ns: s.stamp().publish_ns,
                tick_ns,
            });
        }
        while let Ok(Some(e)) = self.event_sub.receive() {
            self.events.push(*e);
        }
        while let Ok(Some(r)) = self.request_sub.receive() {
            self.requests.push(*r);
        }
    }

    /// Pumps (and lets `producer` answer) until `done` holds; panics after `limit`, naming `what`.
    pub fn until(
        &mut self,
        limit: Duration,
        what: &str,
        mut producer: Option<&mut Producer>,
        done: impl Fn(&Observer) -> bool,
    ) {
        let end = Instant::now() + limit;
        loop {
            self.pump();
            if let Some(p) = producer.as_deref_mut() {
                p.step(self);
            }
            if done(self) {
                return;
            }
            assert!(
                Instant::now() < end,
                "{what} did not happen within {limit:?}; events: {:?}",
                self.kinds()
            );
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// Pumps (and lets `producer` answer) for `d`.
    pub fn run_for(&mut self, d: Duration, producer: Option<&mut Producer>) {
        let end = Instant::now() + d;
        self.until(d + Duration::from_secs(1), "the run", producer, |_| {
            Instant::now() >= end
        });
    }

    /// Event kinds so far, in order (Requested and Accepted left out: they are many).
    pub fn kinds(&self) -> Vec<EventKind> {
        self.events
            .iter()
            .filter_map(|e| EventKind::try_from(e.kind).ok())
            .filter(|k| !matches!(k, EventKind::Requested | EventKind::Accepted))
            .collect()
    }

    /// Whether an event of `kind` was published.
    pub fn has(&self, kind: EventKind) -> bool {
        self.events.iter().any(|e| e.kind == kind.code())
    }

    /// The events of `kind`.
    pub fn of(&self, kind: EventKind) -> Vec<ServoEvent> {
        self.events
            .iter()
            .filter(|e| e.kind == kind.code())
            .copied()
            .collect()
    }

    /// The newest state.
    pub fn newest(&self) -> RobotState {
        self.states.last().expect("a robot/state sample").state
    }

    /// Velocity, per-tick velocity change and acceleration of the commanded path within
    /// `[servo]`'s limits (with a margin for the finite differences), over every state so far.
    pub fn assert_within_limits(&self) {
        let s = &self.config.servo;
        let dt_s = s.period_ns() as f64 * 1e-9;
        let v = velocities(&self.states, dt_s);
        assert!(v.len() > 1000, "too few consecutive ticks: {}", v.len());
        let norm = |x: [f64; 3]| distance(x, [0.0; 3]);
        let (mut max_v, mut max_dv, mut at_seq) = (0.0f64, 0.0f64, 0);
        for w in v.windows(2).filter(|w| w[1].0 == w[0].0 + 1) {
            if norm(w[1].1) > max_v {
                (max_v, at_seq) = (norm(w[1].1), w[1].0);
            }
            max_dv = max_dv.max(distance(w[1].1, w[0].1));
        }
        assert!(
            max_v <= s.max_lin_vel_m_s * LIMIT_MARGIN,
            "velocity {max_v} m/s at tick {at_seq}: {:?}",
            self.states
                .iter()
                .filter(|p| p.state.seq + 1 >= at_seq && p.state.seq <= at_seq)
                .map(|p| (p.state.seq, p.state.target_pose, p.state.tcp_pose))
                .collect::<Vec<_>>()
        );
        let dv_bound = s.max_lin_acc_m_s2 * dt_s * LIMIT_MARGIN;
        assert!(
            max_dv <= dv_bound,
            "a tick changed velocity by {max_dv} m/s (bound {dv_bound})"
        );
        assert!(max_v > 0.005, "the arm hardly moved: {max_v} m/s");
    }
}

/// A scripted policy: answers each inference request after `latency`, with a chunk of `len`
/// copies of `action` observed at the newest state it had when the request came.
pub struct Producer {
    pub latency: Duration,
    pub action: [f64; 7],
    pub len: usize,
    pub answering: bool,
    next_id: u64,
    seen_requests: usize,
    in_flight: Vec<(Instant, ActionChunk)>,
    /// Every chunk published, in order.
    pub sent: Vec<ActionChunk>,
    /// When the inputs of the answer to request `seq` were observed, once they are there (see
    /// [`Producer::gated`]).
    gate: Option<Box<dyn FnMut(u64) -> Option<u64>>>,
}

/// How long a gated answer waits for its gate before it is dropped (the request skipped).
const GATE_WAIT: Duration = Duration::from_secs(2);

impl Producer {
    /// Answers after `latency` with `h_a = 16` copies of `action`.
    pub fn new(latency: Duration, action: [f64; 7]) -> Self {
        Self {
            latency,
            action,
            len: 16,
            answering: true,
            next_id: 1,
            seen_requests: 0,
            in_flight: Vec::new(),
            sent: Vec::new(),
            gate: None,
        }
    }

    /// Holds each answer until `open(request_seq)` gives the observation time of its inputs
    /// (e.g. of the frame behind the real predictor's flow for that request), and answers as
    /// observed then, as a policy that waits for its inputs would; an answer still held after
    /// [`GATE_WAIT`] is dropped.
    pub fn gated(mut self, open: impl FnMut(u64) -> Option<u64> + 'static) -> Self {
        self.gate = Some(Box::new(open));
        self
    }

    /// A chunk of `self.len` copies of `action`, observed at `t_obs_ns`, with the next id.
    pub fn chunk(&mut self, t_obs_ns: u64, dt_ns: u64, action: [f64; 7]) -> ActionChunk {
        let mut c = ActionChunk {
            chunk_id: self.next_id,
            t_obs_ns,
            dt_ns,
            ..ActionChunk::default()
        };
        self.next_id += 1;
        for _ in 0..self.len {
            c.push(action).expect("len is within MAX_ACTIONS");
        }
        c
    }

    /// Publishes `c` now.
    pub fn publish(&mut self, rig: &Observer, c: ActionChunk) {
        let mut c = c;
        c.timing.end_ns = now_ns();
        rig.actions.send(c).expect("publishing a chunk");
        self.sent.push(c);
    }

    /// Takes new requests and publishes the answers that are due.
    pub fn step(&mut self, rig: &Observer) {
        let dt_ns = rig.config.cadence.action_dt_ns();
        while self.seen_requests < rig.requests.len() {
            let request = rig.requests[self.seen_requests];
            self.seen_requests += 1;
            if !self.answering || rig.states.is_empty() {
                continue;
            }
            let mut c = self.chunk(rig.newest().host_ns, dt_ns, self.action);
            c.timing.request_seq = request.seq;
            self.in_flight.push((Instant::now() + self.latency, c));
        }
        let now = Instant::now();
        let mut i = 0;
        while i < self.in_flight.len() {
            let (at, mut c) = self.in_flight[i];
            let observed = match self.gate.as_mut() {
                None => Some(c.t_obs_ns),
                Some(g) => g(c.timing.request_seq),
            };
            if let (true, Some(t_obs_ns)) = (at <= now, observed) {
                self.in_flight.remove(i);
                c.t_obs_ns = t_obs_ns;
                self.publish(rig, c);
            } else if at + GATE_WAIT <= now {
                self.in_flight.remove(i);
            } else {
                i += 1;
            }
        }
    }
}
