//! `flowrt teleop` driven as a SpaceMouse drives it: a FIFO carries `struct input_event` records
//! in the layout an event device delivers (EV_ABS axes, EV_KEY buttons, SYN_REPORT frames). The
//! simulated arm moves as commanded and within the teleop speed, a vanished device stops it
//! within a budget derived from the configuration, and the recorded episodes load as robot demos
//! with chunk labels, the faulted one skipped unless asked for.

use std::fs::File;
use std::io::Write;
use std::os::unix::ffi::OsStrExt;
use std::path::Path;
use std::time::{Duration, Instant};

use flowrt_episode::Recording;
use flowrt_learn::{LoadOptions, load};
use flowrt_runtime::bus::{Bus, Subscriber};
use flowrt_runtime::msg::{RobotState, topic};
use flowrt_runtime::time::now_ns;
use flowrt_tests::{KillOnDrop, command, free_port, unique_namespace};

const EV_SYN: u16 = 0;
const EV_KEY: u16 = 1;
const EV_ABS: u16 = 3;
const BTN_1: u16 = 0x101;
/// A SpaceMouse's full deflection, counts.
const FULL: i32 = 350;

/// One `struct input_event` (64-bit layout: timeval, type, code, value).
fn record(kind: u16, code: u16, value: i32) -> [u8; 24] {
    let mut r = [0u8; 24];
    r[16..18].copy_from_slice(&kind.to_ne_bytes());
    r[18..20].copy_from_slice(&code.to_ne_bytes());
    r[20..24].copy_from_slice(&value.to_ne_bytes());
    r
}

/// The device end of the FIFO.
struct SpaceMouse(File);

impl SpaceMouse {
    fn frame(&mut self, records: &[[u8; 24]]) {
        let mut bytes: Vec<u8> = records.iter().flatten().copied().collect();
        bytes.extend(record(EV_SYN, 0, 0));
        self.0.write_all(&bytes).expect("writing the FIFO");
    }

    /// All six axes, raw counts as a 3Dconnexion device reports them (x right, y toward the
    /// operator, z down: the input layer turns them into its right/forward/up frame).
    fn axes(&mut self, counts: [i32; 6]) {
        let records: Vec<[u8; 24]> = (0..6u16)
            .map(|c| record(EV_ABS, c, counts[c as usize]))
            .collect();
        self.frame(&records);
    }

    /// Presses and releases button 2 (episode start/stop).
    fn click_button_2(&mut self) {
        self.frame(&[record(EV_KEY, BTN_1, 1)]);
        self.frame(&[record(EV_KEY, BTN_1, 0)]);
    }

    /// Holds `counts` for `d`, reporting at the ~60 Hz a deflected SpaceMouse reports at.
    fn hold(&mut self, counts: [i32; 6], d: Duration) {
        let since = Instant::now();
        while since.elapsed() < d {
            self.axes(counts);
            std::thread::sleep(Duration::from_millis(16));
        }
    }
}

fn mkfifo(path: &Path) {
    let c = std::ffi::CString::new(path.as_os_str().as_bytes()).unwrap();
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0, "mkfifo");
}

/// The newest robot state, waiting up to `limit` for one.
fn state(sub: &Subscriber<RobotState>, limit: Duration) -> RobotState {
    let since = Instant::now();
    loop {
        if let Some(s) = sub.latest().unwrap()
            && s.tcp_pose.iter().any(|v| *v != 0.0)
        {
            return *s;
        }
        assert!(since.elapsed() < limit, "no robot state within {limit:?}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// One robot state as the stop is judged: its time, the arm's speed (m/s, `tcp_speed`), the
/// servo's commanded position, and the chunk and action it executed (u32::MAX: holding).
type Sample = (u64, f64, [f64; 3], (u64, u32));

/// The robot states of the next `d`.
fn speeds(sub: &Subscriber<RobotState>, d: Duration) -> Vec<Sample> {
    let since = Instant::now();
    let mut out = Vec::new();
    while since.elapsed() < d {
        while let Some(s) = sub.receive().unwrap() {
            let v = &s.tcp_speed;
            let speed = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            let t = &s.target_pose;
            let executing = (s.chunk_id, s.action_index);
            out.push((s.host_ns, speed, [t[0], t[1], t[2]], executing));
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    out
}

fn demos(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    v.sort();
    v
}

/// A deployment on its own bus namespace and ports, in `dir`: its file, namespace and contents.
fn deployment(dir: &Path) -> (std::path::PathBuf, String, rt_config::Config) {
    let namespace = unique_namespace("teleop");
    let config = dir.join("teleop.toml");
    std::fs::write(
        &config,
        format!(
            "[bus]\nnamespace = \"{namespace}\"\n\
             [robot]\nrtde_port = {}\ndashboard_port = {}\nscript_port = {}\n\
             [ursim]\nprimary_port = 0\nrealtime_port = 0\n\
             [servo]\nwatchdog_ms = 200.0\n",
            free_port(),
            free_port(),
            free_port()
        ),
    )
    .unwrap();
    let cfg = rt_config::Config::from_file(&config).unwrap();
    (config, namespace, cfg)
}

/// `flowrt teleop` of task 1 on `config`, reading `device`, demos into `out`, stderr into
/// `dir/teleop.err`.
fn teleop(dir: &Path, config: &Path, device: &str, out: &Path) -> std::process::Command {
    let stderr = File::create(dir.join("teleop.err")).unwrap();
    let mut cmd = command("flowrt");
    cmd.args([
        "teleop",
        "--task",
        "1",
        "--seconds",
        "240",
        "--device",
        device,
    ])
    .arg("--out")
    .arg(out)
    .arg("--config")
    .arg(config)
    .arg("--log-dir")
    .arg(dir.join("logs"))
    .stdout(std::process::Stdio::piped())
    .stderr(stderr);
    cmd
}

/// `flowrt teleop` reading a FIFO, up and publishing robot state.
struct FifoSession {
    dir: tempfile::TempDir,
    out: std::path::PathBuf,
    cfg: rt_config::Config,
    child: KillOnDrop,
    mouse: SpaceMouse,
    sub: Subscriber<RobotState>,
    _bus: Bus,
}

impl FifoSession {
    fn start() -> Self {
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("spacemouse");
        mkfifo(&fifo);
        let out = dir.path().join("demos");
        let (config, namespace, cfg) = deployment(dir.path());
        let child = teleop(dir.path(), &config, fifo.to_str().unwrap(), &out)
            .spawn()
            .unwrap();
        let child = KillOnDrop(child);
        // Blocks until flowrt teleop opens the device, which it does before anything starts.
        let mouse = SpaceMouse(File::options().write(true).open(&fifo).unwrap());
        let bus = Bus::builder()
            .namespace(&namespace)
            .name("teleop_test")
            .create()
            .unwrap();
        let sub: Subscriber<RobotState> = bus.subscriber(topic::ROBOT_STATE).create().unwrap();
        state(&sub, Duration::from_secs(240));
        Self {
            dir,
            out,
            cfg,
            child,
            mouse,
            sub,
            _bus: bus,
        }
    }

    /// What flowrt teleop wrote to stderr so far.
    fn log(&self) -> String {
        std::fs::read_to_string(self.dir.path().join("teleop.err")).unwrap_or_default()
    }
}

#[test]
fn a_spacemouse_stream_drives_the_arm_records_episodes_and_its_loss_stops_the_arm() {
    let _one = flowrt_tests::exclusive();
    let FifoSession {
        dir,
        out,
        cfg,
        mut child,
        mut mouse,
        sub,
        ..
    } = FifoSession::start();
    let log = || std::fs::read_to_string(dir.path().join("teleop.err")).unwrap_or_default();

    // Episode 1: rest, push the cap forward for 2 s, rest.
    mouse.click_button_2();
    mouse.hold([0; 6], Duration::from_secs(1));
    let p0 = state(&sub, Duration::from_secs(1)).tcp_pose;
    while sub.receive().unwrap().is_some() {}
    let forward = [0, -FULL, 0, 0, 0, 0];
    mouse.hold(forward, Duration::from_secs(2));
    mouse.hold([0; 6], Duration::from_millis(1500));
    let p1 = state(&sub, Duration::from_secs(1)).tcp_pose;
    mouse.click_button_2();
    let d = [p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]];
    // Forward is base +x (teleop.yaw_deg = 0); 2 s at up to 0.1 m/s less the ramps.
    assert!(d[0] > 0.08, "moved {d:?}\n{}", log());
    assert!(d[1].abs() < 0.01 && d[2].abs() < 0.01, "moved {d:?}");

    // Episode 2: push right, and the device vanishes mid-motion.
    mouse.click_button_2();
    mouse.hold([FULL, 0, 0, 0, 0, 0], Duration::from_millis(1500));
    let moving = speeds(&sub, Duration::from_millis(200));
    let top = moving.iter().map(|s| s.1).fold(0.0, f64::max);
    // 0.05 m/s, not the 0.1 asked for: the chunks lead the trailing arm only as far as the
    // servo's step limit allows.
    assert!(top > 0.05, "moving at {top} m/s before the loss\n{}", log());
    assert!(
        top <= cfg.teleop.max_lin_m_s * 1.05,
        "{top} m/s is above teleop.max_lin_m_s"
    );
    let lost_ns = now_ns();
    drop(mouse);
    let after = speeds(&sub, Duration::from_secs(3));
    // The command: the last time the servo's target moved more than 1 mm/s over 10 ms.
    let command_rest_ns = after
        .windows(5)
        .filter(|w| {
            let (a, b) = (w[0].2, w[4].2);
            let d = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2) + (b[2] - a[2]).powi(2)).sqrt();
            d / ((w[4].0 - w[0].0) as f64 * 1e-9) > 0.001
        })
        .last()
        .map_or(lost_ns, |w| w[4].0);
    // The arm, as the controller reports it.
    let arm_rest_ns = after
        .iter()
        .rev()
        .find(|s| s.1 > 0.001)
        .map_or(lost_ns, |s| s.0);
    let ms = |t: u64| t.saturating_sub(lost_ns) as f64 * 1e-6;
    // The time this VM stalled the servo (its robot/state went quiet for longer than a
    // period), measured, goes on top of each budget.
    let period_ns = cfg.servo.period_ns();
    let stalled_ms = |until: u64| -> f64 {
        after
            .windows(2)
            .filter(|w| w[1].0 <= until)
            .map(|w| (w[1].0 - w[0].0).saturating_sub(period_ns) as f64 * 1e-6)
            .filter(|gap| *gap > 1.0)
            .sum::<f64>()
            + 0.0
    };
    let (command_ms, arm_ms) = (ms(command_rest_ns), ms(arm_rest_ns));
    let (command_stall, arm_stall) = (stalled_ms(command_rest_ns), stalled_ms(arm_rest_ns));
    let status = child.0.wait().unwrap();
    assert!(!status.success(), "a lost device is a failed session");
    let mut stdout = String::new();
    std::io::Read::read_to_string(child.0.stdout.as_mut().unwrap(), &mut stdout).unwrap();
    let err = log();
    assert!(err.contains("input device is gone"), "{err}");

    let files = demos(&out);
    assert_eq!(files.len(), 2, "{stdout}\n{err}");
    let info = Recording::open(&files[0]).unwrap().info().unwrap();
    let s = &info.summary;
    assert_eq!(s.get("embodiment").map(String::as_str), Some("robot"));
    assert_eq!(s.get("labels").map(String::as_str), Some("executed"));
    assert!(s.contains_key("trimmed_to_unix_ns"), "{s:?}");
    let kept: f64 = stdout
        .lines()
        .next()
        .and_then(|l| l.split("kept_s=").nth(1))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap();
    assert!(kept < 4.5, "the static head and tail stayed: {stdout}");
    let fault = Recording::open(&files[1]).unwrap().info().unwrap().summary;
    assert!(
        fault
            .get("fault")
            .is_some_and(|f| f.contains("input device lost")),
        "{fault:?}"
    );
    // The teleop process's own lateness under this VM's load: when the braking chunk (the
    // faulted episode's last) went out, beyond the loop's 5 ms tick.
    let chunks: Vec<flowrt_episode::json::ActionChunk> = Recording::open(&files[1])
        .unwrap()
        .json(flowrt_episode::Channel::Actions.topic())
        .unwrap();
    let braking = chunks.iter().max_by_key(|c| c.chunk_id).unwrap();
    let sent_ns = braking.producer_start_ns;
    let late_ms = (ms(sent_ns) - 5.0).max(0.0);
    // The braking chunk's first waypoint the servo executed, and when it was due.
    let first = after
        .iter()
        .find(|s| s.3.0 == braking.chunk_id && s.3.1 != u32::MAX)
        .map(|s| s.3.1)
        .expect("the servo executed the braking chunk");
    let due_ns = braking.t_obs_ns + (u64::from(first) + 1) * braking.dt_ns;
    // flowrt's part: the braking chunk goes out at the next loop tick and its first waypoint is
    // due one action period after its observation; from there the servo's jerk-limited
    // trajectory settles within two more periods and the braking at half its acceleration
    // limit (measured: at rest 100-220 ms after that due time, which the schedule alone does
    // not explain; see the closing note).
    let due_ms = ms(due_ns);
    assert!(
        due_ms <= cfg.cadence.action_dt_ms + 10.0 + late_ms,
        "the braking waypoint was due {due_ms} ms after the loss"
    );
    let brake_ms = 1e3 * cfg.teleop.max_lin_m_s / (0.5 * cfg.servo.max_lin_acc_m_s2);
    let command_budget_ms = due_ms + 2.0 * cfg.cadence.action_dt_ms + brake_ms;
    // The controller's part on top: the arm follows the command through two lags of the
    // lookahead time each (flowrt-ursim's servoj model; it still sped up for 120 ms after the
    // loss), taken as four time constants to settle below 1 mm/s.
    let arm_budget_ms = command_budget_ms + 4e3 * cfg.servo.lookahead_time_s;
    eprintln!(
        "teleop: device lost -> braking chunk sent after {:.0} ms, its waypoint due at {due_ms:.0} ms, command at rest in {command_ms:.0} ms (budget {command_budget_ms:.0} + {command_stall:.0} stalled + {late_ms:.0} late), arm in {arm_ms:.0} ms (budget {arm_budget_ms:.0} + {arm_stall:.0} + {late_ms:.0})",
        ms(sent_ns)
    );
    assert!(
        command_ms <= command_budget_ms + command_stall + late_ms,
        "{err}"
    );
    assert!(arm_ms <= arm_budget_ms + arm_stall + late_ms, "{err}");

    // Training reads episode 1 as robot steps with chunk labels, and skips the faulted one.
    let episodes = load(&[out.clone()], &LoadOptions::tiny()).unwrap();
    assert_eq!(episodes.len(), 1);
    let steps = &episodes[0].steps;
    let labelled: Vec<_> = steps.iter().filter_map(|s| s.chunk.as_ref()).collect();
    assert!(
        labelled.len() >= 10,
        "{} labelled steps of {}",
        labelled.len(),
        steps.len()
    );
    assert!(
        steps
            .iter()
            .all(|s| s.proprio.is_some() && s.hand.is_some())
    );
    // Somewhere the label pushes along +x, as the operator did.
    assert!(labelled.iter().any(|c| c[0][0] > 0.005), "{labelled:?}");
    let all = load(
        &[out.clone()],
        &LoadOptions {
            include_faulted: true,
            ..LoadOptions::tiny()
        },
    )
    .unwrap();
    assert_eq!(all.len(), 2);
    // And `flowrt train` takes it: a policy step on the teleoperated demo (BC-0, no predictor).
    crate::train_one_step(
        "policy",
        &["--flow", "none", "--batch", "2"],
        &out,
        &dir.path().join("policy.safetensors"),
    );
}

#[test]
fn the_keyboard_in_a_terminal_drives_the_arm_and_q_ends_the_session() {
    let _one = flowrt_tests::exclusive();
    let dir = tempfile::tempdir().unwrap();
    let (config, namespace, _) = deployment(dir.path());
    let (mut master, slave) = pty();
    let child = teleop(dir.path(), &config, "keyboard", &dir.path().join("demos"))
        .stdin(slave)
        .spawn()
        .unwrap();
    let mut child = KillOnDrop(child);
    let bus = Bus::builder()
        .namespace(&namespace)
        .name("teleop_keys")
        .create()
        .unwrap();
    let sub: Subscriber<RobotState> = bus.subscriber(topic::ROBOT_STATE).create().unwrap();
    let p0 = state(&sub, Duration::from_secs(240)).tcp_pose;
    // Holding `w` (forward): the terminal's auto-repeat, about 30 presses a second.
    let since = Instant::now();
    while since.elapsed() < Duration::from_secs(2) {
        master.write_all(b"w").unwrap();
        std::thread::sleep(Duration::from_millis(33));
    }
    std::thread::sleep(Duration::from_millis(1500));
    let p1 = state(&sub, Duration::from_secs(1)).tcp_pose;
    let err = || std::fs::read_to_string(dir.path().join("teleop.err")).unwrap_or_default();
    assert!(
        p1[0] - p0[0] > 0.08,
        "moved {:?}\n{}",
        [p1[0] - p0[0], p1[1] - p0[1]],
        err()
    );
    assert!((p1[1] - p0[1]).abs() < 0.01);
    master.write_all(b"q").unwrap();
    let status = child.0.wait().unwrap();
    assert!(status.success(), "q is a clean end\n{}", err());
}

/// A pseudo-terminal: the master end to type into, the slave end as the child's stdin.
fn pty() -> (File, std::process::Stdio) {
    use std::os::fd::FromRawFd;
    let (mut master, mut slave) = (0, 0);
    // SAFETY: openpty writes two fds it opened; null name, termios and winsize are allowed.
    let rc = unsafe {
        libc::openpty(
            &mut master,
            &mut slave,
            std::ptr::null_mut(),
            std::ptr::null(),
            std::ptr::null(),
        )
    };
    assert_eq!(rc, 0, "openpty");
    // SAFETY: both fds were just opened by openpty and are owned here alone.
    unsafe {
        (
            File::from_raw_fd(master),
            std::process::Stdio::from_raw_fd(slave),
        )
    }
}

#[test]
fn a_malformed_event_stream_ends_the_session_naming_it_and_keeps_the_episode() {
    let _one = flowrt_tests::exclusive();
    let mut session = FifoSession::start();
    let mouse = &mut session.mouse;
    mouse.click_button_2();
    mouse.hold([0, -FULL, 0, 0, 0, 0], Duration::from_millis(800));
    // An event type no kernel sends (types stop at EV_MAX = 0x1f).
    mouse.0.write_all(&record(0x7fff, 0, 1)).unwrap();
    let status = session.child.0.wait().unwrap();
    let err = session.log();
    assert!(!status.success());
    assert!(err.contains("malformed input_event"), "{err}");
    let files = demos(&session.out);
    assert_eq!(files.len(), 1, "the episode is kept: {err}");
    let summary = Recording::open(&files[0]).unwrap().info().unwrap().summary;
    assert!(
        summary
            .get("fault")
            .is_some_and(|f| f.contains("malformed")),
        "{summary:?}"
    );
}
