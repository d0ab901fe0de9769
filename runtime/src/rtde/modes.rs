//! The controller's robot, safety and program states, with RTDE's numbers and the dashboard's
//! words, so the client, the dashboard and the simulator share one spelling.

macro_rules! controller_enum {
    ($(#[$doc:meta])* $name:ident : $repr:ty { $($variant:ident = $value:literal, $word:literal;)* }) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
        pub enum $name {
            $($variant,)*
        }

        impl $name {
            pub const ALL: &'static [$name] = &[$($name::$variant,)*];

            /// The number RTDE carries.
            pub const fn code(self) -> $repr {
                match self {
                    $($name::$variant => $value,)*
                }
            }

            pub fn from_code(code: $repr) -> Option<$name> {
                match code {
                    $($value => Some($name::$variant),)*
                    _ => None,
                }
            }

            /// The dashboard's word for it.
            pub const fn word(self) -> &'static str {
                match self {
                    $($name::$variant => $word,)*
                }
            }

            pub fn from_word(word: &str) -> Option<$name> {
                $name::ALL.iter().copied().find(|m| m.word() == word)
            }
        }
    };
}

controller_enum! {
    /// RTDE `robot_mode`.
    RobotMode: i32 {
        NoController = -1, "NO_CONTROLLER";
        Disconnected = 0, "DISCONNECTED";
        ConfirmSafety = 1, "CONFIRM_SAFETY";
        Booting = 2, "BOOTING";
        PowerOff = 3, "POWER_OFF";
        PowerOn = 4, "POWER_ON";
        Idle = 5, "IDLE";
        Backdrive = 6, "BACKDRIVE";
        Running = 7, "RUNNING";
    }
}

controller_enum! {
    /// RTDE `safety_mode`.
    SafetyMode: i32 {
        Normal = 1, "NORMAL";
        Reduced = 2, "REDUCED";
        ProtectiveStop = 3, "PROTECTIVE_STOP";
        Recovery = 4, "RECOVERY";
        SafeguardStop = 5, "SAFEGUARD_STOP";
        SystemEmergencyStop = 6, "SYSTEM_EMERGENCY_STOP";
        RobotEmergencyStop = 7, "ROBOT_EMERGENCY_STOP";
        Violation = 8, "VIOLATION";
        Fault = 9, "FAULT";
    }
}

controller_enum! {
    /// RTDE `runtime_state`: the program's state.
    RuntimeState: u32 {
        Stopping = 0, "STOPPING";
        Stopped = 1, "STOPPED";
        Playing = 2, "PLAYING";
        Pausing = 3, "PAUSING";
        Paused = 4, "PAUSED";
        Resuming = 5, "RESUMING";
    }
}

impl SafetyMode {
    /// Whether the arm may be commanded to move (normal or reduced mode).
    pub const fn allows_motion(self) -> bool {
        matches!(self, SafetyMode::Normal | SafetyMode::Reduced)
    }
}

/// `safety_status_bits`: bit 2 is set while protective stopped.
pub const SAFETY_BIT_PROTECTIVE_STOPPED: u32 = 1 << 2;
/// `safety_status_bits`: bit 7 is set while emergency stopped.
pub const SAFETY_BIT_EMERGENCY_STOPPED: u32 = 1 << 7;
/// `safety_status_bits`: bit 0 is set in normal mode.
pub const SAFETY_BIT_NORMAL: u32 = 1 << 0;
/// `safety_status_bits`: Reduced mode.
pub const SAFETY_BIT_REDUCED: u32 = 1 << 1;
/// `robot_status_bits`: bit 0 power on, 1 program running, 2 teach button, 3 power button.
pub const ROBOT_BIT_POWER_ON: u32 = 1 << 0;
pub const ROBOT_BIT_PROGRAM_RUNNING: u32 = 1 << 1;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_and_words_round_trip() {
        for m in RobotMode::ALL {
            assert_eq!(RobotMode::from_code(m.code()), Some(*m));
            assert_eq!(RobotMode::from_word(m.word()), Some(*m));
        }
        for m in SafetyMode::ALL {
            assert_eq!(SafetyMode::from_code(m.code()), Some(*m));
        }
        assert_eq!(RobotMode::Running.code(), 7);
        assert_eq!(SafetyMode::ProtectiveStop.code(), 3);
        assert_eq!(RuntimeState::Playing.code(), 2);
        assert_eq!(SafetyMode::from_code(0), None);
        assert!(!SafetyMode::ProtectiveStop.allows_motion());
    }
}
