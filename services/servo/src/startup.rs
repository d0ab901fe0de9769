//! Start-up, before the servo thread turns real-time: open the RTDE link, start the servo program
//! and wait until the arm runs it. Blocking calls belong here, not in the loop.

use std::net::{SocketAddr, ToSocketAddrs};
use std::time::{Duration, Instant};

use flowrt_runtime::robot_program::{self, ProgramState, ServoCommand, ServoMode};
use flowrt_runtime::rtde::modes::RuntimeState;
use flowrt_runtime::rtde::{Client, ClientConfig, RobotSample};
use rt_config::Robot;

use super::ServoError;

/// How long the arm may take to run the servo program after it was sent.
pub const READY_TIMEOUT: Duration = Duration::from_secs(20);
/// Bound of each blocking setup exchange (connect, upload, dashboard).
pub const IO_TIMEOUT: Duration = Duration::from_secs(2);

/// The controller's addresses, from `[robot]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Endpoints {
    /// RTDE.
    pub rtde: SocketAddr,
    /// Dashboard server.
    pub dashboard: SocketAddr,
    /// Where the servo program is sent (secondary interface).
    pub script: SocketAddr,
}

impl Endpoints {
    /// Resolves `robot.host` with each port.
    pub fn from_config(robot: &Robot) -> Result<Self, ServoError> {
        let addr = |port: u16| -> Result<SocketAddr, ServoError> {
            let fail = |reason: String| ServoError::Address {
                host: robot.host.clone(),
                port,
                reason,
            };
            (robot.host.as_str(), port)
                .to_socket_addrs()
                .map_err(|e| fail(e.to_string()))?
                .next()
                .ok_or_else(|| fail("it resolves to no address".into()))
        };
        Ok(Self {
            rtde: addr(robot.rtde_port)?,
            dashboard: addr(robot.dashboard_port)?,
            script: addr(robot.script_port)?,
        })
    }
}

/// The RTDE client settings of the servo: the stream runs at `servo.rate_hz` (not the
/// controller's maximum, which an e-Series would pick for a 125 Hz servo), and the link counts
/// as silent once the robot program's watchdog would have stopped the arm (`servo.watchdog_ms`,
/// whatever the rate); one attempt per reconnect call, so the loop runs its own backoff and can
/// stop between attempts.
pub fn client_config(rtde: SocketAddr, servo: &rt_config::Servo) -> ClientConfig {
    let mut c = ClientConfig::new(rtde);
    let rate_hz = f64::from(servo.rate_hz.max(1));
    c.frequency_hz = Some(rate_hz);
    c.silent_periods = (servo.watchdog_ms * 1e-3 * rate_hz).ceil().max(1.0) as u32;
    c.connect_timeout = IO_TIMEOUT;
    c.reply_timeout = IO_TIMEOUT;
    c.reconnect_attempts = 1;
    c.backoff_initial = Duration::ZERO;
    c
}

/// Whether the newest sample shows the servo program running on an arm that may move.
pub fn runs_servo_program(s: &RobotSample) -> bool {
    s.motion_allowed()
        && RuntimeState::from_code(s.runtime_state) == Some(RuntimeState::Playing)
        && s.program
            .state
            .is_some_and(|p| p != ProgramState::NotRunning)
}

/// Connects, sends the servo program and waits until the arm runs it. Before the upload the
/// registers are set to `Stop` at the measured pose, so that what an earlier session left in them
/// (the controller keeps input registers) is no command the new program could act on.
pub fn connect(ep: &Endpoints, servo: &rt_config::Servo) -> Result<Client, ServoError> {
    let mut client = Client::connect(client_config(ep.rtde, servo))?;
    wait_until(&mut client, "the first state package", |_| true)?;
    let s = client.sample();
    let stop = ServoCommand {
        // The sequence number the running program (if any) saw last: not a fresh command.
        seq: s.program.last_seq,
        mode: ServoMode::Stop,
        target: s.actual_tcp_pose,
        gripper_target_m: s.program.gripper_width_m,
        watchdog_s: servo.watchdog_ms * 1e-3,
        ..ServoCommand::default()
    };
    client.send(&stop).map_err(ServoError::StopBeforeUpload)?;
    robot_program::upload(ep.script, IO_TIMEOUT)?;
    wait_until(
        &mut client,
        "the arm to run the servo program",
        runs_servo_program,
    )?;
    Ok(client)
}

/// Polls the link until `done` holds for a fresh sample, or [`READY_TIMEOUT`] passes.
pub fn wait_until(
    client: &mut Client,
    what: &'static str,
    done: impl Fn(&RobotSample) -> bool,
) -> Result<(), ServoError> {
    let end = Instant::now() + READY_TIMEOUT;
    let start = client.samples();
    loop {
        client.poll()?;
        if client.samples() > start && done(client.sample()) {
            return Ok(());
        }
        if Instant::now() > end {
            let s = client.sample();
            return Err(ServoError::NotReady {
                what,
                timeout: READY_TIMEOUT,
                robot_mode: s.robot_mode,
                safety_mode: s.safety_mode,
                runtime_state: s.runtime_state,
            });
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_silent_link_threshold_is_the_watchdog_at_every_rate() {
        let addr: SocketAddr = "127.0.0.1:30004".parse().unwrap();
        for (rate_hz, watchdog_ms) in [(500, 50.0), (125, 50.0), (125, 20.0), (500, 7.0)] {
            let servo = rt_config::Config::from_toml_str(
                &format!("[servo]\nrate_hz = {rate_hz}\nwatchdog_ms = {watchdog_ms}\n"),
                "t.toml",
            )
            .unwrap()
            .servo;
            let c = client_config(addr, &servo);
            assert_eq!(
                c.frequency_hz,
                Some(f64::from(rate_hz)),
                "streams at the servo rate"
            );
            let silent_ms = f64::from(c.silent_periods) * 1e3 / f64::from(rate_hz);
            let period_ms = 1e3 / f64::from(rate_hz);
            assert!(
                silent_ms >= watchdog_ms && silent_ms < watchdog_ms + period_ms,
                "{rate_hz} Hz, watchdog {watchdog_ms} ms: silent after {silent_ms} ms"
            );
        }
    }
}
