//! Rules between fields: each one a contradiction a single key's range cannot catch.

use crate::error::Problem;
use crate::{Config, Model, RobotKind};

/// The contract's largest chunk (`flowrt_runtime::msg::MAX_ACTIONS`; rt-config sits below the
/// runtime, so the number is repeated here and a runtime test pins the two together).
pub const MAX_ACTIONS: u32 = 32;

fn push(problems: &mut Vec<Problem>, key: &str, value: impl ToString, message: String) {
    problems.push(Problem {
        key: key.to_owned(),
        value: Some(value.to_string()),
        message,
    });
}

/// `cadence.exec_latency_ms` must leave a chunk of `h_e` actions (the key `h_e_key`) time to
/// run: otherwise every action of a chunk is due before it can run.
fn check_window(problems: &mut Vec<Problem>, c: &crate::Cadence, h_e_key: &str, h_e: u32) {
    let window_ms = f64::from(h_e) * c.action_dt_ms;
    if c.exec_latency_ms >= window_ms {
        let msg = format!(
            "must be shorter than {h_e_key} * cadence.action_dt_ms ({window_ms} ms): otherwise every action of a chunk is due before it can run"
        );
        push(problems, "cadence.exec_latency_ms", c.exec_latency_ms, msg);
    }
}

/// Appends a problem for every contradiction in `cfg`.
pub fn check(cfg: &Config, problems: &mut Vec<Problem>) {
    let c = &cfg.cadence;
    if c.h_e > c.h_a {
        let msg = format!(
            "must be <= cadence.h_a ({}): a chunk cannot execute more actions than it holds",
            c.h_a
        );
        push(problems, "cadence.h_e", c.h_e, msg);
    }
    if c.h_a % 4 != 0 || c.h_a > MAX_ACTIONS {
        let msg = format!(
            "must be a multiple of 4 (the diffusion UNet halves the horizon twice) and <= {MAX_ACTIONS}"
        );
        push(problems, "cadence.h_a", c.h_a, msg);
    }
    check_window(problems, c, "cadence.h_e", c.h_e);

    let t = &cfg.teleop;
    if t.h_e > c.h_a {
        let msg = format!("must be <= cadence.h_a ({})", c.h_a);
        push(problems, "teleop.h_e", t.h_e, msg);
    }
    check_window(problems, c, "teleop.h_e", t.h_e);
    if t.max_lin_m_s > cfg.servo.max_lin_vel_m_s {
        let msg = format!(
            "must be <= servo.max_lin_vel_m_s ({} m/s): the servo would never reach it",
            cfg.servo.max_lin_vel_m_s
        );
        push(problems, "teleop.max_lin_m_s", t.max_lin_m_s, msg);
    }
    if t.max_rot_rad_s > cfg.servo.max_rot_vel_rad_s {
        let msg = format!(
            "must be <= servo.max_rot_vel_rad_s ({} rad/s): the servo would never reach it",
            cfg.servo.max_rot_vel_rad_s
        );
        push(problems, "teleop.max_rot_rad_s", t.max_rot_rad_s, msg);
    }

    let s = &cfg.servo;
    if cfg.robot.kind == RobotKind::Ur {
        let allowed: &[u32] = match cfg.robot.model {
            Model::Ur5e => &[125, 500],
            Model::Ur5 => &[125],
        };
        if !allowed.contains(&s.rate_hz) {
            let msg = format!(
                "a real {:?} streams RTDE at {allowed:?} Hz (robot.kind = \"ur\", robot.model = \"{}\"); use one of those",
                cfg.robot.model,
                crate::Choice::name(cfg.robot.model)
            );
            push(problems, "servo.rate_hz", s.rate_hz, msg);
        }
    }
    for (axis, name) in ["x", "y", "z"].iter().enumerate() {
        let (lo, hi) = (s.workspace_min_m[axis], s.workspace_max_m[axis]);
        if lo >= hi {
            let msg = format!(
                "the workspace box is inverted or empty along {name}: servo.workspace_min_m[{axis}] = {lo} must be below servo.workspace_max_m[{axis}] = {hi}"
            );
            push(
                problems,
                "servo.workspace_min_m",
                format!("{:?}", s.workspace_min_m),
                msg,
            );
        }
    }
    if s.tool_axis.iter().map(|v| v * v).sum::<f64>() < 0.25 {
        let msg = "servo.tool_axis is the direction the tool's z axis points in the base frame and must be a unit vector, e.g. [0.0, 0.0, -1.0] for a tool pointing down".to_string();
        push(
            problems,
            "servo.tool_axis",
            format!("{:?}", s.tool_axis),
            msg,
        );
    }
    let u = &cfg.ursim;
    for (axis, name) in ["x", "y", "z"].iter().enumerate() {
        let (lo, hi) = (u.workspace_min_m[axis], u.workspace_max_m[axis]);
        if lo >= hi {
            let msg = format!(
                "the simulator's workspace box is inverted or empty along {name}: ursim.workspace_min_m[{axis}] = {lo} must be below ursim.workspace_max_m[{axis}] = {hi}"
            );
            push(
                problems,
                "ursim.workspace_min_m",
                format!("{:?}", u.workspace_min_m),
                msg,
            );
        }
    }
    if let Some(v) = u.controller_version {
        let e_series = v[0] >= 5;
        if e_series != (cfg.robot.model == Model::Ur5e) {
            let msg = format!(
                "a {:?} runs {} controller software (robot.model = \"{}\"): use a major version {}",
                cfg.robot.model,
                if cfg.robot.model == Model::Ur5e {
                    "e-Series 5.x"
                } else {
                    "CB3 3.x"
                },
                crate::Choice::name(cfg.robot.model),
                if cfg.robot.model == Model::Ur5e {
                    ">= 5"
                } else {
                    "below 5"
                },
            );
            push(problems, "ursim.controller_version", format!("{v:?}"), msg);
        }
    }
    if s.gripper_min_m > s.gripper_max_m {
        let msg = format!("must be <= servo.gripper_max_m ({})", s.gripper_max_m);
        push(problems, "servo.gripper_min_m", s.gripper_min_m, msg);
    }
    let period_ms = 1000.0 / f64::from(s.rate_hz);
    if s.watchdog_ms < 2.0 * period_ms {
        let msg = format!(
            "must be at least two servo periods ({} ms at servo.rate_hz = {}), or one late tick stops the arm",
            2.0 * period_ms,
            s.rate_hz
        );
        push(problems, "servo.watchdog_ms", s.watchdog_ms, msg);
    }

    let servo_rt = &cfg.rt.servo;
    if servo_rt.required {
        for (name, other) in cfg.rt.others() {
            let shared: Vec<u64> = other
                .cpus
                .iter()
                .copied()
                .filter(|c| servo_rt.cpus.contains(c))
                .collect();
            if !shared.is_empty() {
                let msg = format!(
                    "shares CPU {shared:?} with rt.servo.cpus while rt.servo.required = true; give the servo its own CPUs"
                );
                push(
                    problems,
                    &format!("rt.{name}.cpus"),
                    format!("{:?}", other.cpus),
                    msg,
                );
            }
        }
    }

    for (name, cam) in [("agent", &cfg.cameras.agent), ("hand", &cfg.cameras.hand)] {
        if cam.backend != crate::Backend::Synthetic && cam.device.is_empty() {
            let msg = format!(
                "cameras.{name}.backend = \"{}\" needs a device (a /dev/video path or a recording)",
                crate::Choice::name(cam.backend)
            );
            push(problems, &format!("cameras.{name}.device"), "\"\"", msg);
        }
    }
    let (agent_fps, hand_fps) = (cfg.cameras.agent.fps, cfg.cameras.hand.fps);
    if agent_fps != hand_fps {
        let msg = format!(
            "must equal cameras.agent.fps ({agent_fps}): flowrt-camera paces both views on one timer"
        );
        push(problems, "cameras.hand.fps", hand_fps, msg);
    }
    check_h264_sizes(cfg, problems);
}

/// H.264 (yuv420) holds only even frame sizes: a camera recorded as `h264` must have one.
fn check_h264_sizes(cfg: &Config, problems: &mut Vec<Problem>) {
    let r = &cfg.recorder;
    for (name, cam, encoding) in [
        ("agent", &cfg.cameras.agent, r.agent),
        ("hand", &cfg.cameras.hand, r.hand),
    ] {
        if encoding != crate::CameraEncoding::H264 {
            continue;
        }
        for (side, px) in [("width", cam.width), ("height", cam.height)] {
            if px % 2 != 0 {
                let msg = format!(
                    "must be even when recorder.{name} = \"h264\" (yuv420 video); record it as \"jpeg\" or \"raw\", or use an even size"
                );
                push(problems, &format!("cameras.{name}.{side}"), px, msg);
            }
        }
    }
}

/// What is valid but risky on the robot it names, one sentence each with the fix; `flowrt config
/// check` prints these and the servo logs them as warnings at start.
pub fn warnings(cfg: &Config) -> Vec<String> {
    let mut out = Vec::new();
    if cfg.robot.kind == RobotKind::Ur && !cfg.rt.servo.required {
        out.push(
            "[rt.servo] required = false with a real robot (robot.kind = \"ur\"): the servo runs even without SCHED_FIFO and locked memory, and under load its 500 Hz thread misses periods and the robot's watchdog stops the arm; set [rt.servo] required = true on the control PC".to_owned(),
        );
    }
    out
}
