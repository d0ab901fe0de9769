//! The simulated controller: robot and safety modes, the program, the arm and the registers,
//! advanced one period at a time.

use super::arm::{Arm, JointLimits, Violation, Workspace};
use super::program::ServoProgram;
use super::registers::Registers;
use flowrt_runtime::robot_program::{REG_IN_GRIPPER_M, REG_OUT_GRIPPER_M};
use flowrt_runtime::rtde::ControllerVersion;
use flowrt_runtime::rtde::modes::{
    ROBOT_BIT_POWER_ON, ROBOT_BIT_PROGRAM_RUNNING, RobotMode, RuntimeState,
    SAFETY_BIT_EMERGENCY_STOPPED, SAFETY_BIT_NORMAL, SAFETY_BIT_PROTECTIVE_STOPPED,
    SAFETY_BIT_REDUCED, SafetyMode,
};
use flowrt_runtime::{kinematics::UrModel, motion::TcpPose};

/// Deceleration of a stop the controller itself makes (protective stop, program stopped), rad/s².
pub const SAFETY_STOP_DECEL_RAD_S2: f64 = 20.0;

/// Everything the controller is configured with at start.
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerConfig {
    pub model: UrModel,
    pub version: ControllerVersion,
    pub tcp_offset: TcpPose,
    pub start_q_rad: [f64; 6],
    pub limits: JointLimits,
    pub workspace: Workspace,
    pub start_mode: RobotMode,
    pub start_safety: SafetyMode,
    /// UR refuses to unlock a protective stop until this long after it (5 s on the real arm).
    pub unlock_delay_s: f64,
    pub gripper_speed_m_s: f64,
    pub gripper_max_m: f64,
    /// The speed slider at start (`target_speed_fraction`, 0..=1).
    pub speed_slider: f64,
    /// Start in Reduced mode.
    pub start_reduced: bool,
    /// The speed scaling Reduced mode applies on top of the slider: a fixed stand-in for the
    /// controller's Reduced limits, which slow a motion only as far as they require.
    pub reduced_speed_fraction: f64,
}

/// One period's outputs, copied out under the lock and encoded outside it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Snapshot {
    pub time_s: f64,
    pub q_rad: [f64; 6],
    pub qd_rad_s: [f64; 6],
    pub target_q_rad: [f64; 6],
    pub tcp_pose: [f64; 6],
    pub tcp_speed: [f64; 6],
    pub target_tcp_pose: [f64; 6],
    pub robot_mode: RobotMode,
    pub safety_mode: SafetyMode,
    pub runtime_state: RuntimeState,
    pub robot_status_bits: u32,
    pub safety_status_bits: u32,
    /// The slider (`target_speed_fraction`).
    pub target_speed_fraction: f64,
    /// What motion runs at: the slider, times Reduced mode's fraction (`speed_scaling`).
    pub speed_scaling: f64,
    pub regs: Registers,
}

pub struct Controller {
    cfg: ControllerConfig,
    period_s: f64,
    tick: u64,
    robot_mode: RobotMode,
    safety_mode: SafetyMode,
    stopped_at_tick: u64,
    program: Option<ServoProgram>,
    program_loaded: bool,
    arm: Arm,
    regs: Registers,
    gripper_width_m: f64,
    speed_slider: f64,
    reduced: bool,
}

impl Controller {
    pub fn new(cfg: ControllerConfig) -> Controller {
        let arm = Arm::new(
            cfg.model,
            cfg.tcp_offset,
            cfg.limits,
            cfg.workspace,
            cfg.start_q_rad,
        );
        Controller {
            period_s: 1.0 / cfg.version.max_frequency_hz(),
            tick: 0,
            robot_mode: cfg.start_mode,
            safety_mode: cfg.start_safety,
            stopped_at_tick: 0,
            program: None,
            program_loaded: false,
            arm,
            regs: Registers::default(),
            gripper_width_m: 0.0,
            speed_slider: cfg.speed_slider.clamp(0.0, 1.0),
            reduced: cfg.start_reduced,
            cfg,
        }
    }

    pub fn version(&self) -> ControllerVersion {
        self.cfg.version
    }

    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// Advances one period.
    pub fn step(&mut self) {
        self.tick += 1;
        self.arm.set_speed_scaling(self.speed_scaling());
        let target =
            self.regs.input_double[REG_IN_GRIPPER_M as usize].clamp(0.0, self.cfg.gripper_max_m);
        let max_step = self.cfg.gripper_speed_m_s * self.period_s;
        if let Some(program) = &mut self.program {
            self.gripper_width_m += (target - self.gripper_width_m).clamp(-max_step, max_step);
            self.regs.output_double[REG_OUT_GRIPPER_M as usize] = self.gripper_width_m;
            if let Err(v) = program.step(&mut self.regs, &mut self.arm, self.period_s) {
                self.protective_stop(&v);
            }
        } else {
            self.arm.stop_step(SAFETY_STOP_DECEL_RAD_S2, self.period_s);
        }
    }

    pub fn registers_mut(&mut self) -> &mut Registers {
        &mut self.regs
    }

    /// The pendant's speed slider (or RTDE's `speed_slider_fraction`), 0..=1.
    pub fn set_speed_slider(&mut self, fraction: f64) -> Result<(), String> {
        if !(0.0..=1.0).contains(&fraction) {
            return Err(format!("speed slider {fraction} is outside 0..=1"));
        }
        self.speed_slider = fraction;
        Ok(())
    }

    /// Enters or leaves Reduced mode (a safety input or a trigger plane, on the real arm).
    pub fn set_reduced(&mut self, on: bool) {
        self.reduced = on;
    }

    /// The fraction of full speed that motion runs at now.
    pub fn speed_scaling(&self) -> f64 {
        let reduced = if self.reduced {
            self.cfg.reduced_speed_fraction
        } else {
            1.0
        };
        self.speed_slider * reduced
    }

    /// The safety mode as reported: Normal reads REDUCED while Reduced mode is on.
    fn reported_safety_mode(&self) -> SafetyMode {
        match self.safety_mode {
            SafetyMode::Normal if self.reduced => SafetyMode::Reduced,
            mode => mode,
        }
    }

    pub fn snapshot(&self) -> Snapshot {
        let mut robot_status_bits = 0;
        if matches!(
            self.robot_mode,
            RobotMode::Idle | RobotMode::Running | RobotMode::PowerOn | RobotMode::Backdrive
        ) {
            robot_status_bits |= ROBOT_BIT_POWER_ON;
        }
        if self.program.is_some() {
            robot_status_bits |= ROBOT_BIT_PROGRAM_RUNNING;
        }
        let safety_mode = self.reported_safety_mode();
        let safety_status_bits = match safety_mode {
            SafetyMode::Normal => SAFETY_BIT_NORMAL,
            SafetyMode::Reduced => SAFETY_BIT_REDUCED,
            SafetyMode::ProtectiveStop => SAFETY_BIT_PROTECTIVE_STOPPED,
            SafetyMode::SystemEmergencyStop | SafetyMode::RobotEmergencyStop => {
                SAFETY_BIT_EMERGENCY_STOPPED
            }
            _ => 0,
        };
        Snapshot {
            time_s: self.tick as f64 * self.period_s,
            q_rad: self.arm.q_rad(),
            qd_rad_s: self.arm.qd_rad_s(),
            target_q_rad: self.arm.target_q_rad(),
            tcp_pose: self.arm.tcp_pose(),
            tcp_speed: self.arm.tcp_speed(),
            target_tcp_pose: self.arm.target_tcp_pose(),
            robot_mode: self.robot_mode,
            safety_mode,
            runtime_state: self.runtime_state(),
            robot_status_bits,
            safety_status_bits,
            target_speed_fraction: self.speed_slider,
            speed_scaling: self.speed_scaling(),
            regs: self.regs,
        }
    }

    pub fn runtime_state(&self) -> RuntimeState {
        if self.program.is_some() {
            RuntimeState::Playing
        } else {
            RuntimeState::Stopped
        }
    }

    /// Why a program cannot run now, if it cannot.
    fn motion_blocker(&self) -> Option<String> {
        if self.robot_mode != RobotMode::Running {
            return Some(format!(
                "robot mode is {}, not RUNNING: power on and release the brakes",
                self.robot_mode.word()
            ));
        }
        if !self.safety_mode.allows_motion() {
            return Some(format!("safety mode is {}", self.safety_mode.word()));
        }
        None
    }

    /// The script port received flowrt's servo program: run it.
    pub fn start_program(&mut self) -> Result<(), String> {
        self.program_loaded = true;
        if let Some(why) = self.motion_blocker() {
            return Err(format!("cannot start flowrt_servo: {why}"));
        }
        self.program = Some(ServoProgram::start(&mut self.regs));
        Ok(())
    }

    pub fn stop_program(&mut self) -> bool {
        self.program.take().is_some()
    }

    /// A pendant jog (or freedrive) by `dq_rad`: like the real controller, refused while a
    /// program runs or the arm moves; the registers keep their values.
    pub fn jog(&mut self, dq_rad: &[f64; 6]) -> Result<(), String> {
        if self.program.is_some() {
            return Err("a program is running: stop it before jogging".into());
        }
        if self.arm.qd_rad_s().iter().any(|v| *v != 0.0) {
            return Err("the arm is moving".into());
        }
        if let Some(why) = self.motion_blocker() {
            return Err(why);
        }
        self.arm.jog(dq_rad);
        Ok(())
    }

    pub fn protective_stop(&mut self, why: &Violation) {
        tracing::warn!(%why, "protective stop");
        self.enter_safety_stop(SafetyMode::ProtectiveStop);
    }

    /// A protective stop injected from outside (the control channel).
    pub fn inject_protective_stop(&mut self) {
        tracing::warn!("protective stop injected");
        self.enter_safety_stop(SafetyMode::ProtectiveStop);
    }

    pub fn emergency_stop(&mut self) {
        tracing::warn!("emergency stop");
        self.enter_safety_stop(SafetyMode::RobotEmergencyStop);
        self.robot_mode = RobotMode::PowerOff;
    }

    /// Releasing the e-stop button: the arm stays powered off until `power on`.
    pub fn release_emergency_stop(&mut self) -> bool {
        let stopped = matches!(
            self.safety_mode,
            SafetyMode::RobotEmergencyStop | SafetyMode::SystemEmergencyStop
        );
        if stopped {
            self.safety_mode = SafetyMode::Normal;
        }
        stopped
    }

    fn enter_safety_stop(&mut self, mode: SafetyMode) {
        self.safety_mode = mode;
        self.stopped_at_tick = self.tick;
        self.program = None;
    }

    /// Answers one dashboard command line with the controller's wording.
    pub fn dashboard(&mut self, line: &str) -> String {
        let cmd = line.trim();
        let estopped = matches!(
            self.safety_mode,
            SafetyMode::RobotEmergencyStop | SafetyMode::SystemEmergencyStop
        );
        match cmd {
            "power on" if estopped => "Failed to execute: power on".into(),
            "power on" => {
                if self.robot_mode == RobotMode::PowerOff {
                    self.robot_mode = RobotMode::Idle;
                }
                "Powering on".into()
            }
            "power off" => {
                self.program = None;
                self.robot_mode = RobotMode::PowerOff;
                "Powering off".into()
            }
            "brake release" => {
                if matches!(self.robot_mode, RobotMode::Idle | RobotMode::PowerOn) && !estopped {
                    self.robot_mode = RobotMode::Running;
                }
                "Brake releasing".into()
            }
            "play" => {
                if self.program_loaded && self.program.is_none() && self.start_program().is_ok() {
                    "Starting program".into()
                } else {
                    "Failed to execute: play".into()
                }
            }
            "stop" => {
                if self.stop_program() {
                    "Stopped".into()
                } else {
                    "Failed to execute: stop".into()
                }
            }
            "pause" => {
                if self.stop_program() {
                    "Pausing program".into()
                } else {
                    "Failed to execute: pause".into()
                }
            }
            "robotmode" => format!("Robotmode: {}", self.robot_mode.word()),
            "safetymode" => format!("Safetymode: {}", self.reported_safety_mode().word()),
            "safetystatus" => format!("Safetystatus: {}", self.reported_safety_mode().word()),
            "running" => format!("Program running: {}", self.program.is_some()),
            "programState" => {
                let name = if self.program_loaded {
                    "flowrt_servo"
                } else {
                    "<unnamed>"
                };
                format!("{} {name}", self.runtime_state().word())
            }
            "close safety popup" => "closing safety popup".into(),
            "close popup" => "closing popup".into(),
            "unlock protective stop" => self.unlock_protective_stop(),
            "quit" => "Disconnected".into(),
            _ => format!("could not understand: '{cmd}'"),
        }
    }

    fn unlock_protective_stop(&mut self) -> String {
        if self.safety_mode != SafetyMode::ProtectiveStop {
            return "Protective stop releasing".into();
        }
        let since_s = (self.tick - self.stopped_at_tick) as f64 * self.period_s;
        if since_s < self.cfg.unlock_delay_s {
            return "Cannot unlock protective stop until 5s after occurrence. Always inspect cause of protective stop before unlocking".into();
        }
        self.safety_mode = SafetyMode::Normal;
        "Protective stop releasing".into()
    }
}

/// A UR5e, powered off, in a big workspace, with a short unlock delay.
#[cfg(test)]
pub(crate) fn test_config() -> ControllerConfig {
    ControllerConfig {
        model: UrModel::Ur5e,
        version: ControllerVersion {
            major: 5,
            minor: 11,
            bugfix: 0,
            build: 0,
        },
        tcp_offset: TcpPose::IDENTITY,
        start_q_rad: [0.0, -1.57, 1.57, -1.57, -1.57, 0.0],
        limits: JointLimits::default(),
        workspace: Workspace {
            min_m: [-2.0; 3],
            max_m: [2.0; 3],
        },
        start_mode: RobotMode::PowerOff,
        start_safety: SafetyMode::Normal,
        unlock_delay_s: 0.1,
        gripper_speed_m_s: 0.1,
        gripper_max_m: 0.085,
        speed_slider: 1.0,
        start_reduced: false,
        reduced_speed_fraction: 0.5,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn power_on_brake_release_then_run() {
        let mut c = Controller::new(test_config());
        assert!(c.start_program().is_err());
        assert_eq!(c.dashboard("robotmode"), "Robotmode: POWER_OFF");
        assert_eq!(c.dashboard("power on"), "Powering on");
        assert_eq!(c.dashboard("robotmode"), "Robotmode: IDLE");
        assert_eq!(c.dashboard("brake release"), "Brake releasing");
        assert_eq!(c.dashboard("robotmode"), "Robotmode: RUNNING");
        assert_eq!(c.dashboard("play"), "Starting program");
        assert_eq!(c.snapshot().runtime_state, RuntimeState::Playing);
        assert_eq!(c.dashboard("stop"), "Stopped");
        assert_eq!(c.dashboard("stop"), "Failed to execute: stop");
        assert_eq!(c.dashboard("bogus"), "could not understand: 'bogus'");
    }

    #[test]
    fn protective_stop_unlocks_only_after_the_delay() {
        let mut c = Controller::new(ControllerConfig {
            start_mode: RobotMode::Running,
            ..test_config()
        });
        c.start_program().unwrap();
        c.inject_protective_stop();
        let s = c.snapshot();
        assert_eq!(
            (s.safety_mode, s.safety_status_bits),
            (SafetyMode::ProtectiveStop, SAFETY_BIT_PROTECTIVE_STOPPED)
        );
        assert_eq!(s.runtime_state, RuntimeState::Stopped);
        assert!(
            c.dashboard("unlock protective stop")
                .starts_with("Cannot unlock")
        );
        for _ in 0..100 {
            c.step();
        }
        assert_eq!(
            c.dashboard("unlock protective stop"),
            "Protective stop releasing"
        );
        assert_eq!(c.dashboard("safetymode"), "Safetymode: NORMAL");
    }

    #[test]
    fn an_emergency_stop_needs_a_release_and_a_power_on() {
        let mut c = Controller::new(ControllerConfig {
            start_mode: RobotMode::Running,
            ..test_config()
        });
        c.start_program().unwrap();
        c.emergency_stop();
        let s = c.snapshot();
        assert_eq!(
            (s.safety_mode, s.robot_mode),
            (SafetyMode::RobotEmergencyStop, RobotMode::PowerOff)
        );
        assert_eq!(s.safety_status_bits, SAFETY_BIT_EMERGENCY_STOPPED);
        assert_eq!(s.runtime_state, RuntimeState::Stopped);
        assert_eq!(c.dashboard("power on"), "Failed to execute: power on");
        assert!(c.release_emergency_stop());
        assert_eq!(c.dashboard("power on"), "Powering on");
        assert_eq!(c.dashboard("brake release"), "Brake releasing");
        assert_eq!(c.dashboard("robotmode"), "Robotmode: RUNNING");
        assert!(!c.release_emergency_stop(), "nothing left to release");
    }

    #[test]
    fn the_slider_and_reduced_mode_scale_the_speed_and_are_reported() {
        let mut c = Controller::new(ControllerConfig {
            start_mode: RobotMode::Running,
            ..test_config()
        });
        assert_eq!(
            c.set_speed_slider(1.5).unwrap_err(),
            "speed slider 1.5 is outside 0..=1"
        );
        c.set_speed_slider(0.8).unwrap();
        c.set_reduced(true);
        let s = c.snapshot();
        assert_eq!((s.target_speed_fraction, s.speed_scaling), (0.8, 0.4));
        assert_eq!(
            (s.safety_mode, s.safety_status_bits),
            (SafetyMode::Reduced, SAFETY_BIT_REDUCED)
        );
        assert_eq!(c.dashboard("safetymode"), "Safetymode: REDUCED");
        // Reduced mode allows motion; a protective stop in it reads as one.
        assert!(c.start_program().is_ok());
        c.inject_protective_stop();
        assert_eq!(c.snapshot().safety_mode, SafetyMode::ProtectiveStop);
        c.set_reduced(false);
        assert_eq!(c.snapshot().speed_scaling, 0.8);
    }

    #[test]
    fn gripper_width_follows_its_target_at_the_rate_limit() {
        let mut c = Controller::new(ControllerConfig {
            start_mode: RobotMode::Running,
            ..test_config()
        });
        c.start_program().unwrap();
        c.registers_mut().input_double[REG_IN_GRIPPER_M as usize] = 0.08;
        c.step();
        let w = c.snapshot().regs.output_double[REG_OUT_GRIPPER_M as usize];
        assert!((w - 0.1 * 0.002).abs() < 1e-12, "{w}");
    }
}
