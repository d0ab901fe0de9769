//! The robot's state as the servo sees it, every tick.

use iceoryx2::prelude::ZeroCopySend;

use super::CONTRACT_VERSION;

/// Published on `robot/state` every servo tick; the policy reads it as proprioception and the
/// camera's synthetic world as the tool pose.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("flowrt::RobotState")]
#[repr(C)]
pub struct RobotState {
    /// [`CONTRACT_VERSION`] of the writer.
    pub contract: u32,
    /// RTDE `robot_mode` (7 = running).
    pub robot_mode: i32,
    /// RTDE `safety_mode` (1 = normal, 3 = protective stop, 6/7 = e-stop).
    pub safety_mode: i32,
    /// RTDE `runtime_state` (2 = playing).
    pub runtime_state: u32,
    /// RTDE `safety_status_bits`.
    pub safety_status_bits: u32,
    /// The action of the active chunk being executed (0-based; `u32::MAX` when holding).
    pub action_index: u32,
    /// Servo tick counter.
    pub seq: u64,
    /// When the servo received the controller's package, CLOCK_MONOTONIC ns.
    pub host_ns: u64,
    /// The controller's own `timestamp`, seconds since it started.
    pub controller_time_s: f64,
    /// Actual TCP pose in the base frame: x, y, z in m, then a rotation vector in rad.
    pub tcp_pose: [f64; 6],
    /// Actual TCP speed: m/s then rad/s.
    pub tcp_speed: [f64; 6],
    /// Actual joint positions, rad.
    pub q: [f64; 6],
    /// Actual joint speeds, rad/s.
    pub qd: [f64; 6],
    /// The pose the servo commanded this tick (same convention as `tcp_pose`).
    pub target_pose: [f64; 6],
    /// Measured gripper width, m.
    pub gripper_width_m: f64,
    /// Commanded gripper width, m.
    pub gripper_target_m: f64,
    /// RTDE `speed_scaling` (0..=1): the speed slider and Reduced mode together; the servo's
    /// chunk timeline runs at it.
    pub speed_scaling: f64,
    /// The chunk being executed (0 when none).
    pub chunk_id: u64,
    /// How late the servo thread woke for this tick, after the deadline it slept until, ns:
    /// the wake-up latency of every tick, plottable beside the motion (the status line's p99
    /// is the same measurement).
    pub wake_latency_ns: u64,
}
const _: () = assert!(size_of::<RobotState>() == 24 + 24 + 5 * 48 + 40);
const _: () = assert!(align_of::<RobotState>() == 8);

impl Default for RobotState {
    fn default() -> Self {
        Self {
            contract: CONTRACT_VERSION,
            robot_mode: 0,
            safety_mode: 0,
            runtime_state: 0,
            safety_status_bits: 0,
            action_index: u32::MAX,
            seq: 0,
            host_ns: 0,
            controller_time_s: 0.0,
            tcp_pose: [0.0; 6],
            tcp_speed: [0.0; 6],
            q: [0.0; 6],
            qd: [0.0; 6],
            target_pose: [0.0; 6],
            gripper_width_m: 0.0,
            gripper_target_m: 0.0,
            // Full speed until a controller says otherwise: the scheduler's timeline runs on it.
            speed_scaling: 1.0,
            chunk_id: 0,
            wake_latency_ns: 0,
        }
    }
}
