//! Shared pieces of the fault-injection suite (`tests/tests/fault_*.rs`): a whole `flowrt up`
//! deployment in a temp dir, the arm as the controller sees it, a stop detector, the iceoryx2
//! nodes of a namespace, and the reaction-time log the table of docs/faults.md is made from.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::PathBuf;
use std::process::{ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use flowrt_runtime::msg::{EventKind, Reason};
use flowrt_runtime::time::now_ns;
use iceoryx2::prelude::*;

use crate::servo::{Observer, Producer, Published, Rig};
use crate::{KillOnDrop, command, free_port, unique_namespace};

/// Below this TCP speed the arm counts as at rest `[m/s]`.
pub const REST_M_S: f64 = 1e-3;
/// The arm counts as at rest once it stayed below [`REST_M_S`] this long (controller time) `[s]`.
const REST_FOR_S: f64 = 0.1;
/// How often [`ArmWatch`] polls the controller.
const POLL: Duration = Duration::from_millis(4);
/// Longest wait for a service of `flowrt up` to come (back) up: model warm-up on 2 loaded cores.
pub const UP_WAIT: Duration = Duration::from_secs(120);

/// `flowrt up` on a deployment of its own: free robot ports, a unique bus namespace, the
/// simulator's control channel on, recordings in the temp dir. Dereferences to the [`Observer`]
/// of its bus; killed (with every child) on drop.
pub struct Up {
    child: Option<KillOnDrop>,
    log: Arc<Mutex<Vec<String>>>,
    /// The deployment file `flowrt up` runs.
    pub config_path: PathBuf,
    /// flowrt-ursim's fault-injection control channel.
    pub control: SocketAddr,
    /// The temp dir holding the file and `rec/`, the recordings.
    pub dir: tempfile::TempDir,
    observer: Observer,
}

impl std::ops::Deref for Up {
    type Target = Observer;
    fn deref(&self) -> &Observer {
        &self.observer
    }
}

impl std::ops::DerefMut for Up {
    fn deref_mut(&mut self) -> &mut Observer {
        &mut self.observer
    }
}

/// The deployment text: the rig's lines, then `sections` (`("servo", "watchdog_ms = 100.0")`),
/// a key given in both taking the caller's value.
fn deployment(base: &[(&str, String)], sections: &[(&str, &str)]) -> String {
    let mut tables: BTreeMap<String, BTreeMap<String, String>> = BTreeMap::new();
    let lines = base
        .iter()
        .map(|(t, l)| (*t, l.as_str()))
        .chain(sections.iter().copied());
    for (table, text) in lines {
        for line in text.lines().filter(|l| !l.trim().is_empty()) {
            let key = line.split('=').next().unwrap_or(line).trim().to_owned();
            tables
                .entry(table.to_owned())
                .or_default()
                .insert(key, line.to_owned());
        }
    }
    let mut toml = String::new();
    for (table, keys) in tables {
        toml += &format!("[{table}]\n");
        for line in keys.values() {
            toml += line;
            toml.push('\n');
        }
        toml.push('\n');
    }
    toml
}

impl Up {
    /// Writes the deployment (with `sections` on top, see [`deployment`]) and starts
    /// `flowrt up` on it; returns at once (wait with [`Up::wait_ready`]). The servo runs with the
    /// limits of [`crate::servo::Rig`] and the shipped watchdog, on SCHED_FIFO where permitted.
    pub fn start(test: &str, sections: &[(&str, &str)]) -> Up {
        let namespace = unique_namespace(test);
        let dir = tempfile::tempdir().expect("a temp dir");
        let control = free_port();
        let base = [
            ("bus", format!("namespace = \"{namespace}\"")),
            (
                "robot",
                format!(
                    "rtde_port = {}\ndashboard_port = {}\nscript_port = {}",
                    free_port(),
                    free_port(),
                    free_port()
                ),
            ),
            (
                "ursim",
                format!("primary_port = 0\nrealtime_port = 0\ncontrol_port = {control}"),
            ),
            (
                "servo",
                "max_lin_acc_m_s2 = 3.0\nmax_lin_jerk_m_s3 = 200.0".into(),
            ),
            (
                "rt.servo",
                "priority = 80\nmlock = false\nrequired = false".into(),
            ),
            (
                "recorder",
                format!("directory = \"{}\"", dir.path().join("rec").display()),
            ),
        ];
        let toml = deployment(&base, sections);
        let config_path = dir.path().join("flowrt.toml");
        std::fs::write(&config_path, &toml).expect("writing the deployment");
        let config = rt_config::Config::from_file(&config_path)
            .unwrap_or_else(|e| panic!("the test deployment is valid: {e}\n{toml}"));
        let observer = Observer::new(&namespace, config);
        let mut child = command("flowrt")
            .args(["up", "--verbose", "--config"])
            .arg(&config_path)
            .env(
                "RUST_LOG",
                std::env::var("RUST_LOG").unwrap_or_else(|_| "warn".into()),
            )
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("flowrt up starts");
        let stderr = child.stderr.take().expect("piped stderr");
        let log = Arc::new(Mutex::new(Vec::new()));
        let sink = Arc::clone(&log);
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                sink.lock().unwrap().push(line);
            }
        });
        Up {
            child: Some(KillOnDrop(child)),
            log,
            config_path,
            control: SocketAddr::from(([127, 0, 0, 1], control)),
            dir,
            observer,
        }
    }

    /// Everything `flowrt up` and its children wrote to stderr so far.
    pub fn log(&self) -> String {
        self.log.lock().unwrap().join("\n")
    }

    /// Lines logged so far (an index for [`Up::until_log`]).
    pub fn log_len(&self) -> usize {
        self.log.lock().unwrap().len()
    }

    /// Pumps the bus (and lets `producer` answer) until a line logged at index `from` or later
    /// satisfies `matches`; returns it. Panics after `limit` with the log.
    pub fn until_log(
        &mut self,
        limit: Duration,
        from: usize,
        producer: Option<&mut Producer>,
        matches: impl Fn(&str) -> bool,
    ) -> String {
        let log = Arc::clone(&self.log);
        let find = move || {
            let lines = log.lock().unwrap();
            lines.iter().skip(from).find(|l| matches(l)).cloned()
        };
        let end = Instant::now() + limit;
        let mut producer = producer;
        loop {
            self.observer.pump();
            if let Some(p) = producer.as_deref_mut() {
                p.step(&self.observer);
            }
            if let Some(line) = find() {
                return line;
            }
            assert!(
                Instant::now() < end,
                "no such line within {limit:?}; the log:\n{}",
                self.log()
            );
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// Waits until `service` reported ready (or restarted) at line `from` or later; its pid.
    pub fn wait_up(&mut self, service: &str, from: usize, producer: Option<&mut Producer>) -> i32 {
        let ready = format!("flowrt up: {service} ready after");
        let restarted = format!("flowrt up: {service} restarted");
        let line = self.until_log(UP_WAIT, from, producer, |l| {
            l.starts_with(&ready) || l.starts_with(&restarted)
        });
        pid_in(&line)
    }

    /// Waits until the whole deployment is up (its last service, the live view, the recorder or
    /// the policy, reported ready).
    pub fn wait_all_ready(&mut self) {
        let last = if self.config.live.enabled {
            "live"
        } else if self.config.recorder.enabled {
            "recorder"
        } else if self.config.policy.backend == rt_config::PolicyBackend::Rust {
            "policy"
        } else {
            "predictor"
        };
        self.wait_up(last, 0, None);
    }

    /// Whether `flowrt up` reported a restart of `service` in its log lines from `from` on.
    pub fn restarted_since(&self, service: &str, from: usize) -> bool {
        let restarted = format!("flowrt up: {service} restarted");
        self.log.lock().unwrap()[from..]
            .iter()
            .any(|l| l.starts_with(&restarted))
    }

    /// The pid `service` runs as now (the newest ready/restarted line).
    pub fn pid(&self, service: &str) -> i32 {
        let ready = format!("flowrt up: {service} ready after");
        let restarted = format!("flowrt up: {service} restarted");
        let lines = self.log.lock().unwrap();
        let line = lines
            .iter()
            .rev()
            .find(|l| l.starts_with(&ready) || l.starts_with(&restarted))
            .unwrap_or_else(|| panic!("{service} never came up"));
        pid_in(line)
    }

    /// SIGKILLs `service`, as a crash would; returns when (CLOCK_MONOTONIC ns).
    pub fn kill9(&self, service: &str) -> u64 {
        let pid = self.pid(service);
        let t0 = now_ns();
        // SAFETY: kill(2) on a pid flowrt up reported for its child.
        assert_eq!(unsafe { libc::kill(pid, libc::SIGKILL) }, 0, "kill {pid}");
        t0
    }

    /// Sends one fault-injection command to flowrt-ursim and returns the answer line.
    pub fn ursim(&self, command: &str) -> String {
        control(self.control, command)
    }

    /// SIGTERM to `flowrt up` (it stops the servo first, then the rest); its exit status.
    pub fn stop(&mut self) -> ExitStatus {
        let mut up = self.child.take().expect("flowrt up runs");
        // SAFETY: kill(2) on the pid of our own, unreaped child.
        unsafe { libc::kill(up.0.id() as libc::pid_t, libc::SIGTERM) };
        let end = Instant::now() + Duration::from_secs(60);
        loop {
            self.observer.pump();
            if let Some(status) = up.0.try_wait().expect("waiting for flowrt up") {
                return status;
            }
            assert!(
                Instant::now() < end,
                "flowrt up did not exit on SIGTERM; the log:\n{}",
                self.log()
            );
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

/// The pid of a `... (pid N)` or `... pid N)` line of `flowrt up`: the digits after the first
/// `pid ` (a child's log line, perhaps naming a pid of its own, may be interleaved right behind
/// them, as the children share the stream).
fn pid_in(line: &str) -> i32 {
    line.split("pid ")
        .nth(1)
        .map(|p| p.split(|c: char| !c.is_ascii_digit()).next().unwrap_or(""))
        .and_then(|digits| digits.parse().ok())
        .unwrap_or_else(|| panic!("no pid in {line:?}"))
}

/// One fault-injection command to flowrt-ursim's control channel at `addr`; the answer line.
pub fn control(addr: SocketAddr, command: &str) -> String {
    let mut stream = TcpStream::connect(addr).expect("the control channel accepts");
    stream
        .set_read_timeout(Some(Duration::from_secs(5)))
        .expect("setting a timeout");
    stream
        .write_all(format!("{command}\n").as_bytes())
        .expect("sending a control command");
    let mut answer = String::new();
    BufReader::new(stream)
        .read_line(&mut answer)
        .expect("the control channel answers");
    answer.trim_end().to_string()
}

/// The iceoryx2 nodes registered at the services of one namespace, by state.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Nodes {
    /// Registrations of live processes.
    pub alive: usize,
    /// Registrations of processes that died and were not reclaimed yet.
    pub dead: usize,
    /// The namespace's services (each backed by files in `/dev/shm` and `/tmp/iceoryx2`).
    pub services: usize,
}

/// Counts the node registrations of every service whose name starts with `namespace/`.
pub fn nodes(namespace: &str) -> Nodes {
    let prefix = format!("{namespace}/");
    let mut n = Nodes::default();
    ipc::Service::list(Config::global_config(), |service| {
        if service.static_details.name().as_str().starts_with(&prefix) {
            n.services += 1;
            for node in service.dynamic_details.iter().flat_map(|d| &d.nodes) {
                match node {
                    NodeState::Alive(_) => n.alive += 1,
                    NodeState::Dead(_) => n.dead += 1,
                    NodeState::Inaccessible(_) | NodeState::Undefined(_) => {}
                }
            }
        }
        CallbackProgression::Continue
    })
    .expect("listing the iceoryx2 services");
    n
}

/// Host time (ns) of the first sample at or after `t0_ns` that starts [`REST_FOR_S`] of samples
/// (by their own clock) below [`REST_M_S`]. Samples are `(host_ns, clock_s, speed_m_s)`.
pub fn rest_start(samples: &[(u64, f64, f64)], t0_ns: u64) -> Option<u64> {
    let first = samples.iter().position(|s| s.0 >= t0_ns)?;
    let s = &samples[first..];
    // The stretch runs up to and including the first sample REST_FOR_S after s[i], so it covers
    // REST_FOR_S whatever the spacing of the samples.
    (0..s.len()).find_map(|i| {
        let end = i + s[i..].iter().position(|x| x.1 - s[i].1 >= REST_FOR_S)?;
        s[i..=end].iter().all(|x| x.2 < REST_M_S).then_some(s[i].0)
    })
}

/// The servo's `robot/state` as rest-detector samples: publish time, controller time, actual
/// TCP speed.
pub fn state_speeds(states: &[Published]) -> Vec<(u64, f64, f64)> {
    states
        .iter()
        .map(|p| {
            let v = &p.state.tcp_speed;
            let speed = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            (p.publish_ns, p.state.controller_time_s, speed)
        })
        .collect()
}

/// One poll of the controller: when (host), the controller's own time and the TCP position.
#[derive(Clone, Copy, Debug)]
struct ArmSample {
    host_ns: u64,
    time_s: f64,
    position_m: [f64; 3],
}

/// The arm as the controller (flowrt-ursim) sees it, polled from its control channel, so a test
/// sees the arm stop even while the servo is dead or its link is down.
pub struct ArmWatch {
    samples: Arc<Mutex<Vec<ArmSample>>>,
}

impl ArmWatch {
    /// Polls the controller behind `control` every few ms until dropped (the thread ends when the
    /// simulator goes).
    pub fn start(control: SocketAddr) -> ArmWatch {
        let samples = Arc::new(Mutex::new(Vec::new()));
        let sink = Arc::downgrade(&samples);
        let stream = TcpStream::connect(control).expect("the control channel accepts");
        std::thread::spawn(move || {
            let mut writer = stream.try_clone().expect("cloning the control stream");
            let mut reader = BufReader::new(stream);
            let mut line = String::new();
            while let Some(sink) = sink.upgrade() {
                line.clear();
                if writer.write_all(b"state\n").is_err() || reader.read_line(&mut line).is_err() {
                    return;
                }
                if let Some(s) = parse_state(&line) {
                    sink.lock().unwrap().push(s);
                }
                drop(sink);
                std::thread::sleep(POLL);
            }
        });
        ArmWatch { samples }
    }

    /// `(host_ns, controller time, speed since the previous poll)` per poll.
    fn speeds(&self) -> Vec<(u64, f64, f64)> {
        let s = self.samples.lock().unwrap();
        s.windows(2)
            .filter(|w| w[1].time_s > w[0].time_s)
            .map(|w| {
                let d = crate::servo::distance(w[1].position_m, w[0].position_m);
                (w[1].host_ns, w[1].time_s, d / (w[1].time_s - w[0].time_s))
            })
            .collect()
    }

    /// The first host time after `t0_ns` from which the arm stays at rest; waits up to `limit`
    /// for it and panics without.
    pub fn at_rest_after(&self, t0_ns: u64, limit: Duration) -> u64 {
        let end = Instant::now() + limit;
        loop {
            if let Some(t) = rest_start(&self.speeds(), t0_ns) {
                return t;
            }
            assert!(
                Instant::now() < end,
                "the arm did not come to rest within {limit:?}"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// The longest gap between two polls that end between host times `from_ns` and `to_ns`: how
    /// late this test may see the arm come to rest `[ns]`.
    pub fn max_poll_gap_ns(&self, from_ns: u64, to_ns: u64) -> u64 {
        let s = self.samples.lock().unwrap();
        s.windows(2)
            .filter(|w| w[1].host_ns >= from_ns && w[0].host_ns <= to_ns)
            .map(|w| w[1].host_ns - w[0].host_ns)
            .max()
            .unwrap_or(0)
    }

    /// The largest TCP speed the controller showed between host times `from_ns` and `to_ns` `[m/s]`.
    pub fn max_speed(&self, from_ns: u64, to_ns: u64) -> f64 {
        self.speeds()
            .iter()
            .filter(|s| s.0 >= from_ns && s.0 <= to_ns)
            .map(|s| s.2)
            .fold(0.0, f64::max)
    }
}

/// `ok time_s=T ... tcp=[x, y, z, rx, ry, rz]` -> a sample.
fn parse_state(line: &str) -> Option<ArmSample> {
    let time_s = line
        .split_whitespace()
        .find_map(|w| w.strip_prefix("time_s="))?
        .parse()
        .ok()?;
    let tcp = line.split("tcp=[").nth(1)?.split(']').next()?;
    let v: Vec<f64> = tcp
        .split(',')
        .map(|x| x.trim().parse())
        .collect::<Result<_, _>>()
        .ok()?;
    Some(ArmSample {
        host_ns: now_ns(),
        time_s,
        position_m: [*v.first()?, *v.get(1)?, *v.get(2)?],
    })
}

/// The workspace's `target/` (the test executable runs from `target/<profile>/deps`).
fn target_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("the test executable knows its own path");
    exe.ancestors()
        .find(|p| p.file_name().is_some_and(|n| n == "target"))
        .map(PathBuf::from)
        .unwrap_or_else(|| std::env::temp_dir())
}

/// Where [`Reaction::append`] writes: `target/fault-reactions.jsonl`.
pub fn reactions_path() -> PathBuf {
    target_dir().join("fault-reactions.jsonl")
}

/// One line of `target/fault-reactions.jsonl`: how long a fault took to reach its controlled
/// state, and the budget the configuration gives it.
pub struct Reaction {
    fault: &'static str,
    test: &'static str,
    expected: &'static str,
    reaction_ms: Option<f64>,
    budget_ms: Option<f64>,
    allowance_ms: Option<f64>,
    detail: Option<String>,
}

impl Reaction {
    /// The reaction to `fault`, measured by `test` (its function name).
    pub fn new(fault: &'static str, test: &'static str) -> Reaction {
        Reaction {
            fault,
            test,
            expected: "",
            reaction_ms: None,
            budget_ms: None,
            allowance_ms: None,
            detail: None,
        }
    }

    /// The budget the configuration gives the reaction `[ns]`.
    pub fn budget(mut self, budget_ns: u64) -> Reaction {
        self.budget_ms = Some(budget_ns as f64 * 1e-6);
        self
    }

    /// What the test allowed on top of the budget because this run measured it (the servo's
    /// worst wake-up, the gaps between the test's polls) `[ns]`.
    pub fn allowance(mut self, allowance_ns: u64) -> Reaction {
        self.allowance_ms = Some(allowance_ns as f64 * 1e-6);
        self
    }

    /// What the table shows where there is no reaction time (e.g. missed periods under stress).
    pub fn detail(mut self, detail: impl Into<String>) -> Reaction {
        self.detail = Some(detail.into());
        self
    }

    /// The controlled state the fault must end in, in words.
    pub fn expected(mut self, expected: &'static str) -> Reaction {
        self.expected = expected;
        self
    }

    /// From the fault at `t0_ns` to the controlled state at `t1_ns` (CLOCK_MONOTONIC).
    pub fn measured(mut self, t0_ns: u64, t1_ns: u64) -> Reaction {
        self.reaction_ms = Some(t1_ns.saturating_sub(t0_ns) as f64 * 1e-6);
        self
    }

    /// Prints the line and appends it to [`reactions_path`].
    pub fn append(self) {
        let mut line = serde_json::json!({
            "fault": self.fault,
            "test": self.test,
            "reaction_ms": self.reaction_ms,
            "budget_ms": self.budget_ms,
            "allowance_ms": self.allowance_ms,
            "expected": self.expected,
            "unix_s": std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_secs()),
        });
        if let Some(d) = self.detail {
            line["detail"] = d.into();
        }
        println!("fault reaction: {line}");
        let path = reactions_path();
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .unwrap_or_else(|e| panic!("opening {}: {e}", path.display()));
        writeln!(f, "{line}").expect("appending a reaction");
    }
}

/// Whether an action of a chunk was executed in a state published after `t_ns`.
pub fn moving_after(o: &Observer, t_ns: u64) -> bool {
    o.states
        .iter()
        .any(|p| p.publish_ns > t_ns && p.state.action_index != u32::MAX)
}

/// Position in `events` of the first event of `kind` published after `t_ns`.
pub fn first_after(o: &Observer, t_ns: u64, kind: EventKind) -> Option<usize> {
    o.events
        .iter()
        .position(|e| e.t_ns > t_ns && e.kind == kind.code())
}

/// The scripted stream of the servo fault tests: 20 mm/s along +x, 10 mm/s along -y at 100 ms
/// per action, gripper half open.
pub const STREAM_ACTION: [f64; 7] = [0.002, -0.001, 0.0, 0.0, 0.0, 0.0, 0.04];

/// A servo [`Rig`] (simulator arguments `ursim_args`) moving on a scripted stream of
/// [`STREAM_ACTION`] for 1.5 s, its controller watched: the start of a servo fault test.
pub fn moving_rig(test: &str, ursim_args: &[&str]) -> (Rig, Producer, ArmWatch) {
    let mut rig = Rig::start(test, "", ursim_args);
    let watch = ArmWatch::start(rig.sim.control);
    let mut producer = Producer::new(Duration::from_millis(60), STREAM_ACTION);
    rig.run_for(Duration::from_millis(1500), Some(&mut producer));
    assert!(moving_after(&rig, 0), "no motion before the fault");
    (rig, producer, watch)
}

/// Waits for the servo's first `Fault` after `t0_ns` (the injection), checks its `reason` and
/// waits for the arm to rest on the controller; returns the event's index and the rest's start.
pub fn faulted(
    o: &mut Observer,
    producer: &mut Producer,
    watch: &ArmWatch,
    t0_ns: u64,
    reason: Reason,
) -> (usize, u64) {
    o.until(Duration::from_secs(5), "the fault", Some(producer), |o| {
        first_after(o, t0_ns, EventKind::Fault).is_some()
    });
    let at = first_after(o, t0_ns, EventKind::Fault).expect("the fault");
    assert_eq!(o.events[at].reason, reason.code(), "{:?}", o.kinds());
    (at, watch.at_rest_after(t0_ns, Duration::from_secs(5)))
}

/// How long joints moving as in the newest state received at or before `t_ns` take to stop at
/// `decel_rad_s2` (the program's stopj: `ServoCommand::stop_decel_rad_s2`; the controller's own
/// stops: `flowrt_ursim::controller::SAFETY_STOP_DECEL_RAD_S2`) `[ns]`.
pub fn braking_ns(o: &Observer, t_ns: u64, decel_rad_s2: f64) -> u64 {
    let state = o
        .states
        .iter()
        .filter(|p| p.state.host_ns <= t_ns)
        .max_by_key(|p| p.state.host_ns)
        .expect("a state before the stop")
        .state;
    let qd_max = state.qd.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    (qd_max / decel_rad_s2 * 1e9) as u64
}

/// [`braking_ns`] at the robot program's stopj deceleration.
pub fn stopj_braking_ns(o: &Observer, t_ns: u64) -> u64 {
    let decel = flowrt_runtime::robot_program::ServoCommand::default().stop_decel_rad_s2;
    braking_ns(o, t_ns, decel)
}

/// The servo's worst wake-up lateness in the run whose summary (written at exit) is `summary`,
/// counting a tick that overran from the deadline it slept until: what this VM's scheduling
/// adds to any budget, measured rather than hidden in a constant `[ns]`.
pub fn worst_wake_up_ns(summary: &std::path::Path) -> u64 {
    let text = std::fs::read_to_string(summary).expect("the servo's summary");
    let v: serde_json::Value = serde_json::from_str(&text).expect("the summary is JSON");
    v["wake_latency_ns"]["max"]
        .as_u64()
        .expect("wake_latency_ns.max")
}

/// Asserts that a (re)started servo, from its `Ready` at `ready_ns`, publishes state and holds
/// where the arm stands: no action executed, the target within 1 mm of the measured pose. Returns
/// those states.
pub fn assert_holds_where_it_stands(o: &Observer, ready_ns: u64) -> Vec<crate::servo::Published> {
    let holding: Vec<_> = o
        .states
        .iter()
        .filter(|p| p.publish_ns > ready_ns)
        .copied()
        .collect();
    assert!(holding.len() > 100, "the servo publishes no state");
    for p in &holding {
        assert_eq!(p.state.action_index, u32::MAX, "executing without a chunk");
        let off = crate::servo::distance(
            crate::servo::position(&p.state.target_pose),
            crate::servo::position(&p.state.tcp_pose),
        );
        assert!(
            off < 1e-3,
            "commanding {off} m away from where the arm stands"
        );
    }
    holding
}

/// Asserts that no tick that read a controller sample newer than `t_ns` tracked a waypoint (the
/// servo holds). By the sample's time, not the publish time: the servo's bus thread may publish
/// a tick from before `t_ns` well after it.
pub fn assert_held_after(o: &Observer, t_ns: u64, why: &str) {
    assert!(
        o.states
            .iter()
            .filter(|p| p.state.host_ns > t_ns)
            .all(|p| p.state.action_index == u32::MAX),
        "the servo commanded motion {why}"
    );
}

/// Waits until the servo clears the fault of `fault_ns` and resumes on a chunk newer than
/// `newer_than` (a chunk id), and checks that the arm moves again; returns the index of the
/// `FaultCleared` event.
pub fn resumes_after(
    o: &mut Observer,
    producer: &mut Producer,
    fault_ns: u64,
    newer_than: u64,
) -> usize {
    o.until(
        Duration::from_secs(15),
        "the fault clearing",
        Some(producer),
        |o| first_after(o, fault_ns, EventKind::FaultCleared).is_some(),
    );
    let cleared = first_after(o, fault_ns, EventKind::FaultCleared).expect("the clearing");
    let t = o.events[cleared].t_ns - 1;
    o.until(Duration::from_secs(5), "resumed", Some(producer), |o| {
        first_after(o, t, EventKind::Resumed).is_some()
    });
    let resumed = first_after(o, t, EventKind::Resumed).expect("resumed");
    let accepted = first_after(o, t, EventKind::Accepted).expect("a chunk accepted");
    assert!(accepted <= resumed, "resumed before a chunk was accepted");
    assert!(
        o.events[accepted].chunk_id > newer_than,
        "a chunk from before the fault ran"
    );
    o.run_for(Duration::from_millis(500), Some(producer));
    assert!(
        moving_after(o, o.events[resumed].t_ns),
        "no motion after resuming"
    );
    cleared
}

/// Runs the fault tests of one test binary one at a time: each starts a simulator, a SCHED_FIFO
/// servo and pollers, and several at once on two cores starve the simulator past the servo's
/// watchdog (a fault nobody injected).
pub fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    static ONE: Mutex<()> = Mutex::new(());
    ONE.lock().unwrap_or_else(|e| e.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `(host_ns, clock_s, speed)` samples every `dt_s`, moving until `stop_s`.
    fn samples(dt_s: f64, stop_s: f64) -> Vec<(u64, f64, f64)> {
        (0..(1.0 / dt_s) as usize)
            .map(|i| i as f64 * dt_s)
            .map(|t| ((t * 1e9) as u64, t, if t < stop_s { 0.02 } else { 0.0 }))
            .collect()
    }

    #[test]
    fn rest_is_found_whatever_the_spacing_of_the_samples() {
        for dt_s in [0.004, 0.048, 0.07, 0.15] {
            let t = rest_start(&samples(dt_s, 0.3), 0).expect("the rest");
            let first_still = (0.3 / dt_s).ceil() * dt_s;
            assert!((t as f64 * 1e-9 - first_still).abs() < 1e-6, "{dt_s}: {t}");
        }
    }

    #[test]
    fn a_rest_shorter_than_rest_for_s_is_not_a_rest() {
        let mut s = samples(0.004, 2.0);
        for x in s.iter_mut().filter(|x| x.1 > 0.5 && x.1 < 0.55) {
            x.2 = 0.0;
        }
        assert_eq!(rest_start(&s, 0), None);
    }
}
