//! flowrt's servo program (runtime/src/flowrt_servo.script) emulated one loop iteration per
//! controller period, on the register map of `flowrt_runtime::robot_program`.

use super::arm::{Arm, Violation};
use super::registers::Registers;
use flowrt_runtime::robot_program::{
    ProgramState, REG_IN_GAIN, REG_IN_LOOKAHEAD_S, REG_IN_MODE, REG_IN_SEQ,
    REG_IN_STOP_DECEL_RAD_S2, REG_IN_TARGET, REG_IN_WATCHDOG_S, REG_OUT_SEQ, REG_OUT_STATE,
    ServoMode,
};

/// The program's variables (`last_seq` and `stale_s` in the script; its `moving` is implicit
/// here, as stopping an arm that stands is a no-op).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ServoProgram {
    last_seq: i32,
    stale_s: f64,
}

impl ServoProgram {
    /// The script's preamble: the watchdog starts expired, so what an earlier session left in the
    /// registers moves nothing until a new sequence number arrives.
    pub fn start(regs: &mut Registers) -> ServoProgram {
        let last_seq = regs.input_int[REG_IN_SEQ as usize];
        regs.output_int[REG_OUT_STATE as usize] = ProgramState::Idle as i32;
        regs.output_int[REG_OUT_SEQ as usize] = last_seq;
        ServoProgram {
            last_seq,
            stale_s: regs.input_double[REG_IN_WATCHDOG_S as usize] + 1.0,
        }
    }

    /// One iteration of the script's loop, lasting one step time `dt_s`.
    pub fn step(
        &mut self,
        regs: &mut Registers,
        arm: &mut Arm,
        dt_s: f64,
    ) -> Result<(), Violation> {
        let seq = regs.input_int[REG_IN_SEQ as usize];
        let mode =
            ServoMode::from_code(regs.input_int[REG_IN_MODE as usize]).unwrap_or(ServoMode::Idle);
        if seq != self.last_seq {
            self.last_seq = seq;
            self.stale_s = 0.0;
        } else {
            self.stale_s += dt_s;
        }
        regs.output_int[REG_OUT_SEQ as usize] = self.last_seq;
        let double = |r: u32| regs.input_double[r as usize];
        let watchdog_expired = self.stale_s > double(REG_IN_WATCHDOG_S);
        let target: [f64; 6] = std::array::from_fn(|i| double(REG_IN_TARGET + i as u32));
        let (lookahead_s, gain) = (double(REG_IN_LOOKAHEAD_S), double(REG_IN_GAIN));
        let state = if watchdog_expired || mode == ServoMode::Stop {
            arm.stop_step(double(REG_IN_STOP_DECEL_RAD_S2), dt_s);
            if watchdog_expired {
                ProgramState::WatchdogStopped
            } else {
                ProgramState::Stopped
            }
        } else if mode.moves() {
            let q = if mode == ServoMode::ServoL {
                arm.joints_for(&target)?
            } else {
                target
            };
            arm.servo_step(&q, lookahead_s, gain, dt_s)?;
            ProgramState::Servoing
        } else {
            arm.stop_step(double(REG_IN_STOP_DECEL_RAD_S2), dt_s);
            ProgramState::Idle
        };
        regs.output_int[REG_OUT_STATE as usize] = state as i32;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::{JointLimits, Workspace};
    use flowrt_runtime::{kinematics::UrModel, motion::TcpPose};

    const START: [f64; 6] = [0.0, -1.57, 1.57, -1.57, -1.57, 0.0];

    fn setup() -> (Registers, Arm) {
        let ws = Workspace {
            min_m: [-2.0; 3],
            max_m: [2.0; 3],
        };
        let arm = Arm::new(
            UrModel::Ur5e,
            TcpPose::IDENTITY,
            JointLimits::default(),
            ws,
            START,
        );
        let mut regs = Registers::default();
        regs.input_double[REG_IN_LOOKAHEAD_S as usize] = 0.1;
        regs.input_double[REG_IN_GAIN as usize] = 300.0;
        regs.input_double[REG_IN_WATCHDOG_S as usize] = 0.02;
        regs.input_double[REG_IN_STOP_DECEL_RAD_S2 as usize] = 10.0;
        (regs, arm)
    }

    #[test]
    fn servoj_moves_while_seq_changes_and_the_watchdog_stops_it() {
        let (mut regs, mut arm) = setup();
        let mut program = ServoProgram::start(&mut regs);
        regs.input_int[REG_IN_MODE as usize] = ServoMode::ServoJ as i32;
        for (i, r) in (REG_IN_TARGET..REG_IN_TARGET + 6).enumerate() {
            regs.input_double[r as usize] = START[i] + if i == 0 { 0.5 } else { 0.0 };
        }
        for seq in 1..=100 {
            regs.input_int[REG_IN_SEQ as usize] = seq;
            program.step(&mut regs, &mut arm, 0.002).unwrap();
        }
        assert_eq!(
            regs.output_int[REG_OUT_STATE as usize],
            ProgramState::Servoing as i32
        );
        assert_eq!(regs.output_int[REG_OUT_SEQ as usize], 100);
        assert!(arm.qd_rad_s()[0] > 0.1);
        for _ in 0..500 {
            program.step(&mut regs, &mut arm, 0.002).unwrap();
        }
        assert_eq!(
            regs.output_int[REG_OUT_STATE as usize],
            ProgramState::WatchdogStopped as i32
        );
        assert_eq!(arm.qd_rad_s(), [0.0; 6]);
    }

    #[test]
    fn a_restarted_program_ignores_the_target_a_dead_session_left_in_the_registers() {
        let (mut regs, mut arm) = setup();
        // What a killed servo leaves: servoJ toward a target half a radian away, seq 7.
        regs.input_int[REG_IN_MODE as usize] = ServoMode::ServoJ as i32;
        regs.input_int[REG_IN_SEQ as usize] = 7;
        for (i, r) in (REG_IN_TARGET..REG_IN_TARGET + 6).enumerate() {
            regs.input_double[r as usize] = START[i] + if i == 0 { 0.5 } else { 0.0 };
        }
        let mut program = ServoProgram::start(&mut regs);
        for _ in 0..100 {
            program.step(&mut regs, &mut arm, 0.002).unwrap();
            assert_eq!(arm.q_rad(), START, "moved on a stale command");
        }
        assert_eq!(
            regs.output_int[REG_OUT_STATE as usize],
            ProgramState::WatchdogStopped as i32
        );
        // A fresh sequence number is a command of a live session: it moves.
        regs.input_int[REG_IN_SEQ as usize] = 8;
        program.step(&mut regs, &mut arm, 0.002).unwrap();
        assert_eq!(
            regs.output_int[REG_OUT_STATE as usize],
            ProgramState::Servoing as i32
        );
    }
}
