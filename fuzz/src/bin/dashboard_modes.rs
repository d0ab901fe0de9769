//! The dashboard's answers: the mode words `RobotMode`, `SafetyMode` and `RuntimeState` parse
//! (`from_word`, the parser `Dashboard::robot_mode`/`safety_mode` apply to an answer after its
//! prefix) and the RTDE codes (`from_code`). A word or code that parses names the mode that spells
//! or numbers it. The answer-line handling itself (`Dashboard::read_line`, `check`, `mode`) is
//! private and needs a socket, so it is not fuzzed here.

use flowrt_runtime::rtde::dashboard::GREETING;
use flowrt_runtime::rtde::modes::{RobotMode, RuntimeState, SafetyMode};

fn main() {
    afl::fuzz!(|data: &[u8]| {
        // The dashboard reads answers as lossy UTF-8 and trims them.
        let text = String::from_utf8_lossy(data);
        let mut words = vec![text.trim()];
        // An answer as the client sees it: "Robotmode: RUNNING", "Safetymode: NORMAL".
        for prefix in ["Robotmode: ", "Safetymode: "] {
            if let Some(rest) = text.trim_end().strip_prefix(prefix) {
                words.push(rest.trim());
            }
        }
        for word in words {
            if let Some(m) = RobotMode::from_word(word) {
                assert_eq!(m.word(), word);
                assert_eq!(RobotMode::from_code(m.code()), Some(m));
            }
            if let Some(m) = SafetyMode::from_word(word) {
                assert_eq!(m.word(), word);
                assert_eq!(SafetyMode::from_code(m.code()), Some(m));
                let _ = m.allows_motion();
            }
            if let Some(m) = RuntimeState::from_word(word) {
                assert_eq!(m.word(), word);
                assert_eq!(RuntimeState::from_code(m.code()), Some(m));
            }
        }
        let _ = text.starts_with(GREETING);

        // The codes RTDE carries: every 4 bytes an i32 (robot, safety) and a u32 (runtime state).
        for w in data.chunks_exact(4) {
            let code = i32::from_be_bytes([w[0], w[1], w[2], w[3]]);
            if let Some(m) = RobotMode::from_code(code) {
                assert_eq!(m.code(), code);
                assert_eq!(RobotMode::from_word(m.word()), Some(m));
            }
            if let Some(m) = SafetyMode::from_code(code) {
                assert_eq!(m.code(), code);
                assert_eq!(SafetyMode::from_word(m.word()), Some(m));
            }
            let code = code as u32;
            if let Some(m) = RuntimeState::from_code(code) {
                assert_eq!(m.code(), code);
                assert_eq!(RuntimeState::from_word(m.word()), Some(m));
            }
        }
    });
}
