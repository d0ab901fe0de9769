//! UR's published RTDE field table: which names exist in which direction, with which type.
//!
//! Register families (`*_int_register_N`, ...) are matched by pattern instead of being listed,
//! with UR's index ranges: int and double registers 0..=47, single bit registers 64..=127 (bits
//! 0..=63 travel as the two UINT32 words `*_bit_registers0_to_31` / `*_bit_registers32_to_63`).

use super::FieldType;
use FieldType::*;

/// Fields the controller sends (setup outputs).
const OUTPUTS: &[(&str, FieldType)] = &[
    ("timestamp", Double),
    ("target_q", Vector6d),
    ("target_qd", Vector6d),
    ("target_qdd", Vector6d),
    ("target_current", Vector6d),
    ("target_moment", Vector6d),
    ("actual_q", Vector6d),
    ("actual_qd", Vector6d),
    ("actual_current", Vector6d),
    ("actual_current_window", Vector6d),
    ("joint_control_output", Vector6d),
    ("actual_TCP_pose", Vector6d),
    ("actual_TCP_speed", Vector6d),
    ("actual_TCP_force", Vector6d),
    ("target_TCP_pose", Vector6d),
    ("target_TCP_speed", Vector6d),
    ("actual_digital_input_bits", Uint64),
    ("joint_temperatures", Vector6d),
    ("actual_execution_time", Double),
    ("robot_mode", Int32),
    ("joint_mode", Vector6Int32),
    ("safety_mode", Int32),
    ("safety_status", Int32),
    ("actual_tool_accelerometer", Vector3d),
    ("speed_scaling", Double),
    ("target_speed_fraction", Double),
    ("actual_momentum", Double),
    ("actual_main_voltage", Double),
    ("actual_robot_voltage", Double),
    ("actual_robot_current", Double),
    ("actual_joint_voltage", Vector6d),
    ("actual_digital_output_bits", Uint64),
    ("runtime_state", Uint32),
    ("elbow_position", Vector3d),
    ("elbow_velocity", Vector3d),
    ("robot_status_bits", Uint32),
    ("safety_status_bits", Uint32),
    ("analog_io_types", Uint32),
    ("standard_analog_input0", Double),
    ("standard_analog_input1", Double),
    ("standard_analog_output0", Double),
    ("standard_analog_output1", Double),
    ("io_current", Double),
    ("euromap67_input_bits", Uint32),
    ("euromap67_output_bits", Uint32),
    ("euromap67_24V_voltage", Double),
    ("euromap67_24V_current", Double),
    ("tool_mode", Uint32),
    ("tool_analog_input_types", Uint32),
    ("tool_analog_input0", Double),
    ("tool_analog_input1", Double),
    ("tool_output_voltage", Int32),
    ("tool_output_current", Double),
    ("tool_temperature", Double),
    ("tcp_force_scalar", Double),
    ("output_bit_registers0_to_31", Uint32),
    ("output_bit_registers32_to_63", Uint32),
    ("tool_output_mode", Uint8),
    ("tool_digital_output0_mode", Uint8),
    ("tool_digital_output1_mode", Uint8),
    ("payload", Double),
    ("payload_cog", Vector3d),
    ("payload_inertia", Vector6d),
    ("script_control_line", Uint32),
    ("ft_raw_wrench", Vector6d),
    ("joint_position_deviation_ratio", Double),
    ("collision_detection_ratio", Double),
    ("time_scale_source", Uint32),
];

/// Fields a client may write (setup inputs). The input registers are also readable as outputs.
const INPUTS: &[(&str, FieldType)] = &[
    ("speed_slider_mask", Uint32),
    ("speed_slider_fraction", Double),
    ("standard_digital_output_mask", Uint8),
    ("standard_digital_output", Uint8),
    ("configurable_digital_output_mask", Uint8),
    ("configurable_digital_output", Uint8),
    ("tool_digital_output_mask", Uint8),
    ("tool_digital_output", Uint8),
    ("standard_analog_output_mask", Uint8),
    ("standard_analog_output_type", Uint8),
    ("standard_analog_output_0", Double),
    ("standard_analog_output_1", Double),
    ("input_bit_registers0_to_31", Uint32),
    ("input_bit_registers32_to_63", Uint32),
    ("external_force_torque", Vector6d),
];

/// Highest int/double register index.
pub const MAX_REGISTER: u32 = 47;
/// Single-bit registers are 64..=127.
pub const BIT_REGISTERS: std::ops::RangeInclusive<u32> = 64..=127;

/// The type of a register name with the given prefix (`input` or `output`), if it is one.
fn register_type(name: &str, prefix: &str) -> Option<FieldType> {
    let rest = name.strip_prefix(prefix)?.strip_prefix('_')?;
    let (ty, index) = if let Some(n) = rest.strip_prefix("int_register_") {
        (Int32, n)
    } else if let Some(n) = rest.strip_prefix("double_register_") {
        (Double, n)
    } else if let Some(n) = rest.strip_prefix("bit_register_") {
        (Bool, n)
    } else {
        return None;
    };
    // Reject "07", "+7" and the like: UR spells indices plainly.
    if index.is_empty()
        || !index.bytes().all(|b| b.is_ascii_digit())
        || (index.len() > 1 && index.starts_with('0'))
    {
        return None;
    }
    let i: u32 = index.parse().ok()?;
    let valid = if ty == Bool {
        BIT_REGISTERS.contains(&i)
    } else {
        i <= MAX_REGISTER
    };
    valid.then_some(ty)
}

/// The type of an output field, `None` where the controller would answer NOT_FOUND.
pub fn output_type(name: &str) -> Option<FieldType> {
    OUTPUTS
        .iter()
        .chain(
            INPUTS
                .iter()
                .filter(|(n, _)| n.starts_with("input_bit_registers")),
        )
        .find(|(n, _)| *n == name)
        .map(|&(_, t)| t)
        .or_else(|| register_type(name, "output"))
        .or_else(|| register_type(name, "input"))
}

/// The type of an input field, `None` where the controller would answer NOT_FOUND.
pub fn input_type(name: &str) -> Option<FieldType> {
    INPUTS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|&(_, t)| t)
        .or_else(|| register_type(name, "input"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fields_flowrt_uses_have_ur_types() {
        assert_eq!(output_type("timestamp"), Some(Double));
        assert_eq!(output_type("actual_q"), Some(Vector6d));
        assert_eq!(output_type("actual_TCP_pose"), Some(Vector6d));
        assert_eq!(output_type("robot_mode"), Some(Int32));
        assert_eq!(output_type("safety_mode"), Some(Int32));
        assert_eq!(output_type("runtime_state"), Some(Uint32));
        assert_eq!(output_type("robot_status_bits"), Some(Uint32));
        assert_eq!(output_type("safety_status_bits"), Some(Uint32));
        assert_eq!(output_type("joint_mode"), Some(Vector6Int32));
        assert_eq!(output_type("actual_digital_input_bits"), Some(Uint64));
        assert_eq!(output_type("tool_output_mode"), Some(Uint8));
        assert_eq!(output_type("output_int_register_24"), Some(Int32));
        assert_eq!(output_type("input_double_register_47"), Some(Double));
        assert_eq!(input_type("input_int_register_0"), Some(Int32));
        assert_eq!(input_type("input_bit_register_64"), Some(Bool));
        assert_eq!(input_type("speed_slider_fraction"), Some(Double));
    }

    #[test]
    fn names_outside_the_table_are_not_found() {
        for name in [
            "actual_tcp_pose",
            "output_int_register_48",
            "output_int_register_07",
            "output_int_register_",
            "output_bit_register_63",
            "output_bit_register_128",
            "input_int_register_-1",
            "",
        ] {
            assert_eq!(output_type(name), None, "{name}");
        }
        // Outputs cannot be written.
        assert_eq!(input_type("actual_q"), None);
        assert_eq!(input_type("output_int_register_24"), None);
    }
}
