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
        let records: Vec<[u8; 24]> = (0..6u16).map(|c| record(EV_ABS, c, counts[c as usize])).collect();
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

/// Speeds of the TCP (m/s, from `tcp_speed`) sampled for `d`, with their times.
fn speeds(sub: &Subscriber<RobotState>, d: Duration) -> Vec<(u64, f64)> {
    let since = Instant::now();
    let mut out = Vec::new();
    while since.elapsed() < d {
        while let Some(s) = sub.receive().unwrap() {
            let v = &s.tcp_speed;
            out.push((s.host_ns, (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()));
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

#[test]
fn a_spacemouse_stream_drives_the_arm_records_episodes_and_its_loss_stops_the_arm() {
    let _one = flowrt_tests::exclusive();
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("spacemouse");
    mkfifo(&fifo);
    let out = dir.path().join("demos");
    let namespace = unique_namespace("teleop");
    let config = dir.path().join("teleop.toml");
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
    let stderr = File::create(dir.path().join("teleop.err")).unwrap();
    let child = command("flowrt")
        .args(["teleop", "--task", "1", "--seconds", "240"])
        .arg("--out")
        .arg(&out)
        .arg("--device")
        .arg(&fifo)
        .arg("--config")
        .arg(&config)
        .arg("--log-dir")
        .arg(dir.path().join("logs"))
        .stdout(std::process::Stdio::piped())
        .stderr(stderr)
        .spawn()
        .unwrap();
    let mut child = KillOnDrop(child);
    // Blocks until flowrt teleop opens the device, which it does before anything starts.
    let mut mouse = SpaceMouse(File::options().write(true).open(&fifo).unwrap());
    let bus = Bus::builder().namespace(&namespace).name("teleop_test").create().unwrap();
    let sub: Subscriber<RobotState> = bus.subscriber(topic::ROBOT_STATE).create().unwrap();
    state(&sub, Duration::from_secs(240));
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
    assert!(top > 0.05, "moving at {top} m/s before the loss\n{}", log());
    assert!(
        top <= cfg.teleop.max_lin_m_s * 1.05,
        "{top} m/s is above teleop.max_lin_m_s"
    );
    let lost_ns = now_ns();
    drop(mouse);
    let after = speeds(&sub, Duration::from_secs(3));
    let rest_ns = after
        .iter()
        .rev()
        .find(|s| s.1 > 0.001)
        .map_or(lost_ns, |s| s.0);
    let stopped_ms = rest_ns.saturating_sub(lost_ns) as f64 * 1e-6;
    // One action period for the chunk in progress, then braking at half the servo's
    // acceleration limit, plus the servo's own jerk-limited tail and this VM's wake-ups.
    let dt_ms = cfg.cadence.action_dt_ms * f64::from(cfg.teleop.h_e);
    let brake_ms = 1e3 * cfg.teleop.max_lin_m_s / (0.5 * cfg.servo.max_lin_acc_m_s2);
    let budget_ms = dt_ms + brake_ms + 300.0;
    eprintln!("teleop: device lost -> arm at rest in {stopped_ms:.0} ms (budget {budget_ms:.0} ms)");
    assert!(stopped_ms <= budget_ms, "{stopped_ms} ms > {budget_ms} ms\n{}", log());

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
    let kept: f64 = stdout.lines().next().and_then(|l| l.split("kept_s=").nth(1))
        .and_then(|v| v.split_whitespace().next()).and_then(|v| v.parse().ok()).unwrap();
    assert!(kept < 4.5, "the static head and tail stayed: {stdout}");
    let fault = Recording::open(&files[1]).unwrap().info().unwrap().summary;
    assert!(fault.get("fault").is_some_and(|f| f.contains("input device lost")), "{fault:?}");

    // Training reads episode 1 as robot steps with chunk labels, and skips the faulted one.
    let episodes = load(&[out.clone()], &LoadOptions::tiny()).unwrap();
    assert_eq!(episodes.len(), 1);
    let steps = &episodes[0].steps;
    let labelled: Vec<_> = steps.iter().filter_map(|s| s.chunk.as_ref()).collect();
    assert!(labelled.len() >= 10, "{} labelled steps of {}", labelled.len(), steps.len());
    assert!(steps.iter().all(|s| s.proprio.is_some() && s.hand.is_some()));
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
}
