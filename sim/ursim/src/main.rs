//! flowrt-ursim: a UR5/UR5e controller on loopback (RTDE, dashboard, URScript, fault injection).
//!
//! Listens on the controller's standard ports of 127.0.0.1 unless told otherwise; port 0 picks a
//! free one. Once every port is bound it prints one line to stdout,
//! `flowrt-ursim ready rtde=ADDR dashboard=ADDR script=ADDR[,ADDR..] [control=ADDR]`,
//! which tests wait for.

use anyhow::{Context, Result, bail};
use flowrt_runtime::lifecycle::{self, Process, Service};
use flowrt_runtime::rtde::ControllerVersion;
use flowrt_runtime::rtde::modes::{RobotMode, SafetyMode};
use flowrt_runtime::{kinematics::UrModel, motion::TcpPose};
use flowrt_ursim::arm::{JointLimits, Workspace};
use flowrt_ursim::controller::ControllerConfig;
use flowrt_ursim::faults::Faults;
use flowrt_ursim::sim::{self, Listen};
use std::net::IpAddr;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::Duration;

/// The simulator's own flags; `--config FILE`'s `[robot]` gives model, host, ports and TCP
/// offset, `[ursim]` the start state, and these override both.
#[derive(clap::Args, Debug)]
struct Cli {
    #[arg(long)]
    host: Option<IpAddr>,
    /// ur5e (e-Series, 500 Hz) or ur5 (CB3, 125 Hz unless --controller-version says otherwise).
    #[arg(long)]
    model: Option<String>,
    #[arg(long)]
    rtde_port: Option<u16>,
    #[arg(long)]
    dashboard_port: Option<u16>,
    /// Secondary interface, where flowrt uploads its servo program.
    #[arg(long)]
    script_port: Option<u16>,
    /// Primary interface (default: ursim.primary_port, 30001).
    #[arg(long)]
    primary_port: Option<u16>,
    /// Real-time interface (default: ursim.realtime_port, 30003).
    #[arg(long)]
    realtime_port: Option<u16>,
    /// Fault-injection control channel (default: ursim.control_port; off when 0).
    #[arg(long)]
    control_port: Option<u16>,
    /// major.minor.bugfix.build (default: ursim.controller_version, else 5.11.0.0 for ur5e,
    /// 3.15.0.0 for ur5).
    #[arg(long)]
    controller_version: Option<String>,
    /// Joint angles at start, rad, comma-separated (default: ursim.start_q_rad).
    #[arg(long, value_delimiter = ',')]
    start_q: Option<Vec<f64>>,
    /// TCP workspace box, m: min x,y,z; motion that leaves it raises a protective stop
    /// (default: ursim.workspace_min_m).
    #[arg(long, value_delimiter = ',')]
    workspace_min: Option<Vec<f64>>,
    /// Upper corner x,y,z, m (default: ursim.workspace_max_m).
    #[arg(long, value_delimiter = ',')]
    workspace_max: Option<Vec<f64>>,
    /// Seconds after a protective stop before it may be unlocked (default: ursim.unlock_delay_s,
    /// 5 as on the real arm).
    #[arg(long)]
    unlock_delay_s: Option<f64>,
    /// Start powered off, as a real controller boots (default: ursim.powered_off, else powered
    /// with the brakes released).
    #[arg(long)]
    power_off: bool,
    /// Start in a protective stop.
    #[arg(long)]
    protective_stop: bool,
    /// Start emergency stopped.
    #[arg(long)]
    estop: bool,
    /// The speed slider at start, 0..=1 (default: ursim.speed_slider, 1).
    #[arg(long)]
    speed_slider: Option<f64>,
    /// Start in Reduced mode.
    #[arg(long)]
    reduced: bool,
    /// Added delay of every RTDE package, ms.
    #[arg(long, default_value_t = 0.0)]
    delay_ms: f64,
    /// Random extra delay up to this, ms.
    #[arg(long, default_value_t = 0.0)]
    jitter_ms: f64,
    /// Drop this many output data packages first.
    #[arg(long, default_value_t = 0)]
    drop: u64,
    /// Start with the output stream frozen.
    #[arg(long)]
    freeze: bool,
    /// Close new RTDE connections at once.
    #[arg(long)]
    refuse_connections: bool,
}

fn parse_version(s: &str) -> Result<ControllerVersion> {
    let parts: Vec<u32> = s
        .split('.')
        .map(|p| {
            p.parse()
                .with_context(|| format!("--controller-version '{s}': '{p}' is not a number"))
        })
        .collect::<Result<_>>()?;
    let &[major, minor, bugfix, build] = parts.as_slice() else {
        bail!("--controller-version '{s}': expected major.minor.bugfix.build, e.g. 5.11.0.0");
    };
    Ok(ControllerVersion {
        major,
        minor,
        bugfix,
        build,
    })
}

fn millis(ms: f64, flag: &str) -> Result<Duration> {
    Duration::try_from_secs_f64(ms / 1000.0)
        .with_context(|| format!("{flag} {ms}: expected milliseconds >= 0"))
}

/// What the simulator did, at its stop.
#[derive(Debug, serde::Serialize)]
struct Summary {
    /// Controller time `[s]`.
    controller_s: f64,
    /// RTDE packages that were not RTDE.
    garbage: u64,
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "controller_s={:.1} garbage={}",
            self.controller_s, self.garbage
        )
    }
}

fn main() -> ExitCode {
    let service = Service::new("flowrt-ursim", "ursim")
        .about("UR5/UR5e controller simulator for flowrt (RTDE, dashboard, URScript, faults)");
    lifecycle::main_with(service, run)
}

fn run(process: &mut Process, cli: Cli) -> Result<Summary> {
    let config = process.config().clone();
    let (robot, ursim) = (&config.robot, &config.ursim);
    let model = match &cli.model {
        Some(m) => {
            UrModel::parse(m).with_context(|| format!("--model '{m}': expected ur5e or ur5"))?
        }
        None => match robot.model {
            rt_config::Model::Ur5e => UrModel::Ur5e,
            rt_config::Model::Ur5 => UrModel::Ur5,
        },
    };
    let host: IpAddr = match cli.host {
        Some(h) => h,
        None => robot.host.parse().with_context(|| {
            format!(
                "robot.host '{}' is not an IP address flowrt-ursim can listen on",
                robot.host
            )
        })?,
    };
    let ports = Listen {
        rtde: cli.rtde_port.unwrap_or(robot.rtde_port),
        dashboard: cli.dashboard_port.unwrap_or(robot.dashboard_port),
        script: vec![
            cli.script_port.unwrap_or(robot.script_port),
            cli.primary_port.unwrap_or(ursim.primary_port),
            cli.realtime_port.unwrap_or(ursim.realtime_port),
        ],
        control: cli
            .control_port
            .or((ursim.control_port != 0).then_some(ursim.control_port)),
    };
    let version = match &cli.controller_version {
        Some(v) => parse_version(v)?,
        None => {
            let config_model = match model {
                UrModel::Ur5e => rt_config::Model::Ur5e,
                UrModel::Ur5 => rt_config::Model::Ur5,
            };
            let [major, minor, bugfix, build] = ursim.controller_version_for(config_model);
            ControllerVersion {
                major,
                minor,
                bugfix,
                build,
            }
        }
    };
    let start_q_rad = match &cli.start_q {
        Some(q) => {
            <[f64; 6]>::try_from(q.as_slice()).context("--start-q needs six joint angles")?
        }
        None => ursim.start_q_rad,
    };
    let corner = |flag: &Option<Vec<f64>>, from_config: [f64; 3], name: &str| -> Result<[f64; 3]> {
        match flag {
            Some(v) => {
                <[f64; 3]>::try_from(v.as_slice()).with_context(|| format!("{name} needs x,y,z"))
            }
            None => Ok(from_config),
        }
    };
    let workspace = Workspace {
        min_m: corner(&cli.workspace_min, ursim.workspace_min_m, "--workspace-min")?,
        max_m: corner(&cli.workspace_max, ursim.workspace_max_m, "--workspace-max")?,
    };
    let start_safety = if cli.estop {
        SafetyMode::RobotEmergencyStop
    } else if cli.protective_stop {
        SafetyMode::ProtectiveStop
    } else {
        SafetyMode::Normal
    };
    let powered_off = cli.power_off || ursim.powered_off || cli.estop;
    let cfg = ControllerConfig {
        model,
        version,
        tcp_offset: TcpPose::from_ur(robot.tcp_offset),
        start_q_rad,
        limits: JointLimits::default(),
        workspace,
        start_mode: if powered_off {
            RobotMode::PowerOff
        } else {
            RobotMode::Running
        },
        start_safety,
        unlock_delay_s: cli.unlock_delay_s.unwrap_or(ursim.unlock_delay_s),
        gripper_speed_m_s: ursim.gripper_speed_m_s,
        gripper_max_m: config.servo.gripper_max_m,
        speed_slider: cli.speed_slider.unwrap_or(ursim.speed_slider),
        start_reduced: cli.reduced,
        reduced_speed_fraction: ursim.reduced_speed_fraction,
    };
    if !(0.0..=1.0).contains(&cfg.speed_slider) {
        bail!(
            "--speed-slider {}: expected a fraction of full speed in 0..=1",
            cfg.speed_slider
        );
    }
    let faults = Faults {
        delay: millis(cli.delay_ms, "--delay-ms")?,
        jitter: millis(cli.jitter_ms, "--jitter-ms")?,
        drop_remaining: cli.drop,
        frozen: cli.freeze,
        refuse: cli.refuse_connections,
        garbage: false,
    };
    let (sim, running) = sim::start(host, &ports, cfg, faults)?;
    let script: Vec<String> = running.script.iter().map(ToString::to_string).collect();
    let mut ready = format!(
        "rtde={} dashboard={} script={}",
        running.rtde,
        running.dashboard,
        script.join(",")
    );
    if let Some(c) = running.control {
        ready += &format!(" control={c}");
    }
    tracing::info!(?model, ?version, "simulating");
    // Ready for `flowrt up` / systemd; the watchdog is petted only while the clock advances, so a
    // stuck controller clock gets the simulator restarted.
    process.ready(&ready);
    let every = process
        .health()
        .watchdog_period()
        .map_or(Duration::from_secs(1), |p| {
            (p / 4).min(Duration::from_secs(1))
        });
    let mut last_time_s = -1.0;
    while !process.stop_requested() {
        std::thread::sleep(every);
        let snap = sim.controller().snapshot();
        if snap.time_s > last_time_s {
            process.health().watchdog();
            last_time_s = snap.time_s;
        }
        process.health().status(&format!(
            "t={:.1}s robot={} safety={} program={} clients={} garbage={}",
            snap.time_s,
            snap.robot_mode.word(),
            snap.safety_mode.word(),
            snap.runtime_state.word(),
            sim.session_count(),
            sim.counters.garbage.load(Ordering::Relaxed),
        ));
    }
    // The other threads only serve sockets and the clock: nothing to flush, so leave at once.
    Ok(Summary {
        controller_s: sim.controller().snapshot().time_s,
        garbage: sim.counters.garbage.load(Ordering::Relaxed),
    })
}
