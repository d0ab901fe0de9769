//! Where each RTDE output field's value comes from, resolved once per recipe at setup.

use super::controller::Snapshot;
use super::registers::{Register, parse_register};
use flowrt_runtime::rtde::{FieldType, Value, output_type};

/// The source of one output field.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Source {
    Timestamp,
    ActualQ,
    ActualQd,
    TargetQ,
    ActualTcpPose,
    ActualTcpSpeed,
    TargetTcpPose,
    RobotMode,
    SafetyMode,
    RuntimeState,
    RobotStatusBits,
    SafetyStatusBits,
    SpeedScaling,
    TargetSpeedFraction,
    Register {
        input: bool,
        reg: Register,
    },
    /// A field of UR's table the simulator does not model: zero of its type.
    Zero(FieldType),
}

impl Source {
    /// `None` where the controller would answer NOT_FOUND.
    pub fn resolve(name: &str) -> Option<(Source, FieldType)> {
        let ty = output_type(name)?;
        let source = match name {
            "timestamp" => Source::Timestamp,
            "actual_q" => Source::ActualQ,
            "actual_qd" => Source::ActualQd,
            "target_q" => Source::TargetQ,
            "actual_TCP_pose" => Source::ActualTcpPose,
            "actual_TCP_speed" => Source::ActualTcpSpeed,
            "target_TCP_pose" => Source::TargetTcpPose,
            "robot_mode" => Source::RobotMode,
            "safety_mode" | "safety_status" => Source::SafetyMode,
            "runtime_state" => Source::RuntimeState,
            "robot_status_bits" => Source::RobotStatusBits,
            "safety_status_bits" => Source::SafetyStatusBits,
            "speed_scaling" => Source::SpeedScaling,
            "target_speed_fraction" => Source::TargetSpeedFraction,
            _ => match parse_register(name) {
                Some((input, reg)) => Source::Register { input, reg },
                None => Source::Zero(ty),
            },
        };
        Some((source, ty))
    }

    pub fn value(&self, s: &Snapshot) -> Value {
        match *self {
            Source::Timestamp => Value::Double(s.time_s),
            Source::ActualQ => Value::Vector6d(s.q_rad),
            Source::ActualQd => Value::Vector6d(s.qd_rad_s),
            Source::TargetQ => Value::Vector6d(s.target_q_rad),
            Source::ActualTcpPose => Value::Vector6d(s.tcp_pose),
            Source::ActualTcpSpeed => Value::Vector6d(s.tcp_speed),
            Source::TargetTcpPose => Value::Vector6d(s.target_tcp_pose),
            Source::RobotMode => Value::Int32(s.robot_mode.code()),
            Source::SafetyMode => Value::Int32(s.safety_mode.code()),
            Source::RuntimeState => Value::Uint32(s.runtime_state.code()),
            Source::RobotStatusBits => Value::Uint32(s.robot_status_bits),
            Source::SafetyStatusBits => Value::Uint32(s.safety_status_bits),
            Source::SpeedScaling => Value::Double(s.speed_scaling),
            Source::TargetSpeedFraction => Value::Double(s.target_speed_fraction),
            Source::Register { input, reg } => s.regs.read(input, reg),
            Source::Zero(ty) => zero(ty),
        }
    }
}

fn zero(ty: FieldType) -> Value {
    match ty {
        FieldType::Bool => Value::Bool(false),
        FieldType::Uint8 => Value::Uint8(0),
        FieldType::Uint32 => Value::Uint32(0),
        FieldType::Uint64 => Value::Uint64(0),
        FieldType::Int32 => Value::Int32(0),
        FieldType::Double => Value::Double(0.0),
        FieldType::Vector3d => Value::Vector3d([0.0; 3]),
        FieldType::Vector6d => Value::Vector6d([0.0; 6]),
        FieldType::Vector6Int32 => Value::Vector6Int32([0; 6]),
        FieldType::Vector6Uint32 => Value::Vector6Uint32([0; 6]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::{Controller, test_config};

    #[test]
    fn every_source_value_has_its_field_type() {
        let c = Controller::new(test_config()).snapshot();
        for name in [
            "timestamp",
            "actual_q",
            "robot_mode",
            "runtime_state",
            "joint_mode",
            "payload_cog",
            "output_bit_register_70",
            "input_bit_registers0_to_31",
            "actual_digital_input_bits",
        ] {
            let (source, ty) = Source::resolve(name).unwrap();
            assert_eq!(source.value(&c).field_type(), ty, "{name}");
        }
        assert_eq!(Source::resolve("actual_qq"), None);
    }
}
