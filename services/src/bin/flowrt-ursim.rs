//! flowrt-ursim: a UR5/UR5e controller on loopback (RTDE, dashboard, URScript, fault injection).
//!
//! Listens on the controller's standard ports of 127.0.0.1 unless told otherwise; port 0 picks a
//! free one. Once every port is bound it prints one line to stdout,
//! `flowrt-ursim ready rtde=ADDR dashboard=ADDR script=ADDR[,ADDR..] [control=ADDR]`,
//! which tests wait for.

use anyhow::{Context, Result, bail};
use clap::Parser;
use flowrt_runtime::kinematics::{Pose, UrModel};
use flowrt_runtime::rtde::ControllerVersion;
use flowrt_runtime::rtde::modes::{RobotMode, SafetyMode};
use flowrt_services::ursim::arm::{JointLimits, Workspace};
use flowrt_services::ursim::controller::ControllerConfig;
use flowrt_services::ursim::faults::Faults;
use flowrt_services::ursim::sim::{self, Ports};
use std::f64::consts::FRAC_PI_2;
use std::io::Write;
use std::net::IpAddr;
use std::path::PathBuf;
use std::time::Duration;

#[derive(Parser, Debug)]
#[command(version, about = "UR5/UR5e controller simulator for flowrt")]
struct Cli {
    /// flowrt.toml: `[robot]` gives model, host, ports and TCP offset (flags override it).
    #[arg(long)]
    config: Option<PathBuf>,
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
    #[arg(long, default_value_t = 30001)]
    primary_port: u16,
    #[arg(long, default_value_t = 30003)]
    realtime_port: u16,
    /// Fault-injection control channel (off unless given).
    #[arg(long)]
    control_port: Option<u16>,
    /// major.minor.bugfix.build; default 5.11.0.0 for ur5e, 3.15.0.0 for ur5.
    #[arg(long)]
    controller_version: Option<String>,
    /// Joint angles at start, rad (six, comma-separated).
    #[arg(long, value_delimiter = ',', num_args = 6)]
    start_q: Option<Vec<f64>>,
    /// TCP workspace box, m: min x,y,z. Motion that leaves it raises a protective stop.
    #[arg(long, value_delimiter = ',', num_args = 3, default_values_t = [-1.0, -1.0, -0.05])]
    workspace_min: Vec<f64>,
    #[arg(long, value_delimiter = ',', num_args = 3, default_values_t = [1.0, 1.0, 1.2])]
    workspace_max: Vec<f64>,
    /// Seconds after a protective stop before it may be unlocked (5 on the real arm).
    #[arg(long, default_value_t = 5.0)]
    unlock_delay_s: f64,
    /// Start powered off, as a real controller boots (default: powered, brakes released).
    #[arg(long)]
    power_off: bool,
    /// Start in a protective stop.
    #[arg(long)]
    protective_stop: bool,
    /// Start emergency stopped.
    #[arg(long)]
    estop: bool,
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

fn main() -> Result<()> {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .init();
    let cli = Cli::parse();
    let robot = match &cli.config {
        Some(path) => Some(
            rt_config::Config::from_file(path)
                .map_err(|e| anyhow::anyhow!("{e}"))?
                .robot,
        ),
        None => None,
    };
    let model_name = match (&cli.model, &robot) {
        (Some(m), _) => m.clone(),
        (None, Some(r)) => match r.model {
            rt_config::Model::Ur5e => "ur5e".into(),
            rt_config::Model::Ur5 => "ur5".into(),
        },
        (None, None) => "ur5e".into(),
    };
    let model = UrModel::parse(&model_name)
        .with_context(|| format!("--model '{model_name}': expected ur5e or ur5"))?;
    let host: IpAddr = match (cli.host, &robot) {
        (Some(h), _) => h,
        (None, Some(r)) => r.host.parse().with_context(|| {
            format!(
                "robot.host '{}' is not an IP address flowrt-ursim can listen on",
                r.host
            )
        })?,
        (None, None) => IpAddr::from([127, 0, 0, 1]),
    };
    let pick = |flag: Option<u16>, from_config: Option<u16>, standard: u16| {
        flag.or(from_config).unwrap_or(standard)
    };
    let ports = Ports {
        rtde: pick(cli.rtde_port, robot.as_ref().map(|r| r.rtde_port), 30004),
        dashboard: pick(
            cli.dashboard_port,
            robot.as_ref().map(|r| r.dashboard_port),
            29999,
        ),
        script: vec![
            pick(
                cli.script_port,
                robot.as_ref().map(|r| r.script_port),
                30002,
            ),
            cli.primary_port,
            cli.realtime_port,
        ],
        control: cli.control_port,
    };
    let version = match &cli.controller_version {
        Some(v) => parse_version(v)?,
        None if model == UrModel::Ur5e => ControllerVersion {
            major: 5,
            minor: 11,
            bugfix: 0,
            build: 0,
        },
        None => ControllerVersion {
            major: 3,
            minor: 15,
            bugfix: 0,
            build: 0,
        },
    };
    let tcp_offset = robot
        .as_ref()
        .map(|r| Pose::from_ur(&r.tcp_offset))
        .unwrap_or(Pose::from_ur(&[0.0, 0.0, 0.1, 0.0, 0.0, 0.0]));
    let start_q_rad = match &cli.start_q {
        Some(q) => {
            <[f64; 6]>::try_from(q.as_slice()).context("--start-q needs six joint angles")?
        }
        None => [
            FRAC_PI_2, -FRAC_PI_2, FRAC_PI_2, -FRAC_PI_2, -FRAC_PI_2, 0.0,
        ],
    };
    let workspace = Workspace {
        min_m: <[f64; 3]>::try_from(cli.workspace_min.as_slice())
            .context("--workspace-min needs x,y,z")?,
        max_m: <[f64; 3]>::try_from(cli.workspace_max.as_slice())
            .context("--workspace-max needs x,y,z")?,
    };
    let start_safety = if cli.estop {
        SafetyMode::RobotEmergencyStop
    } else if cli.protective_stop {
        SafetyMode::ProtectiveStop
    } else {
        SafetyMode::Normal
    };
    let cfg = ControllerConfig {
        model,
        version,
        tcp_offset,
        start_q_rad,
        limits: JointLimits::default(),
        workspace,
        start_mode: if cli.power_off || cli.estop {
            RobotMode::PowerOff
        } else {
            RobotMode::Running
        },
        start_safety,
        unlock_delay_s: cli.unlock_delay_s,
        gripper_speed_m_s: 0.1,
        gripper_max_m: 0.085,
    };
    let faults = Faults {
        delay: millis(cli.delay_ms, "--delay-ms")?,
        jitter: millis(cli.jitter_ms, "--jitter-ms")?,
        drop_remaining: cli.drop,
        frozen: cli.freeze,
        refuse: cli.refuse_connections,
    };
    let (_sim, running) = sim::start(host, &ports, cfg, faults)?;
    let script: Vec<String> = running.script.iter().map(ToString::to_string).collect();
    let mut ready = format!(
        "flowrt-ursim ready rtde={} dashboard={} script={}",
        running.rtde,
        running.dashboard,
        script.join(",")
    );
    if let Some(c) = running.control {
        ready += &format!(" control={c}");
    }
    tracing::info!(?model, ?version, "{ready}");
    let mut out = std::io::stdout().lock();
    writeln!(out, "{ready}")?;
    out.flush()?;
    drop(out);
    loop {
        std::thread::park();
    }
}
