//! The fault-injection control channel: one command per line, answered `ok ...` or `error: ...`.
//!
//! Commands: `protective-stop`, `estop`, `estop-release`, `delay MS [JITTER_MS]`, `drop N`,
//! `freeze on|off`, `garbage on|off` (framed packages of no recipe instead of data), `close`,
//! `refuse on|off`, `jog DQ0 .. DQ5` (rad, with no program running, as
//! from the pendant), `speed-slider FRACTION` (0..=1, the pendant's slider), `reduced on|off`
//! (Reduced mode), `counters`, `state`.

use super::line_server::{self, After};
use super::state::Sim;
use std::net::TcpStream;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

pub fn serve(sim: Arc<Sim>, stream: TcpStream) {
    line_server::serve(stream, None, |line| {
        let answer = command(&sim, line);
        tracing::info!(command = line, answer, "control");
        (answer, After::Continue)
    });
}

fn on_off(arg: Option<&str>) -> Result<bool, String> {
    match arg {
        Some("on") => Ok(true),
        Some("off") => Ok(false),
        other => Err(format!("error: expected on|off, got {other:?}")),
    }
}

fn millis(arg: Option<&str>) -> Result<Duration, String> {
    let ms: f64 = arg
        .and_then(|a| a.parse().ok())
        .ok_or(format!("error: expected milliseconds, got {arg:?}"))?;
    if !(0.0..=60_000.0).contains(&ms) {
        return Err(format!("error: {ms} ms is outside 0..=60000"));
    }
    Ok(Duration::from_secs_f64(ms / 1000.0))
}

/// Runs one control command and returns the answer line.
pub fn command(sim: &Sim, line: &str) -> String {
    let mut words = line.split_whitespace();
    let result = match words.next() {
        Some("protective-stop") => {
            sim.controller().inject_protective_stop();
            Ok("ok".to_string())
        }
        Some("estop") => {
            sim.controller().emergency_stop();
            Ok("ok".into())
        }
        Some("estop-release") => {
            if sim.controller().release_emergency_stop() {
                Ok("ok".into())
            } else {
                Err("error: not emergency stopped".into())
            }
        }
        Some("delay") => millis(words.next()).and_then(|delay| {
            let jitter = match words.next() {
                Some(j) => millis(Some(j))?,
                None => Duration::ZERO,
            };
            let mut f = sim.faults();
            f.delay = delay;
            f.jitter = jitter;
            Ok("ok".into())
        }),
        Some("drop") => match words.next().and_then(|n| n.parse::<u64>().ok()) {
            Some(n) => {
                sim.faults().drop_remaining = n;
                Ok("ok".into())
            }
            None => Err("error: expected a package count".into()),
        },
        Some("freeze") => on_off(words.next()).map(|on| {
            sim.faults().frozen = on;
            "ok".into()
        }),
        Some("refuse") => on_off(words.next()).map(|on| {
            sim.faults().refuse = on;
            "ok".into()
        }),
        Some("garbage") => on_off(words.next()).map(|on| {
            sim.faults().garbage = on;
            "ok".into()
        }),
        Some("close") => {
            sim.close_sessions();
            Ok("ok".into())
        }
        Some("jog") => {
            let dq: Vec<f64> = words.by_ref().filter_map(|w| w.parse().ok()).collect();
            match <[f64; 6]>::try_from(dq) {
                Ok(dq) if dq.iter().all(|d| d.is_finite()) => sim
                    .controller()
                    .jog(&dq)
                    .map(|()| "ok".into())
                    .map_err(|e| format!("error: cannot jog: {e}")),
                _ => Err("error: expected six finite joint offsets in rad".into()),
            }
        }
        Some("speed-slider") => match words.next().and_then(|f| f.parse::<f64>().ok()) {
            Some(f) => sim
                .controller()
                .set_speed_slider(f)
                .map(|()| "ok".into())
                .map_err(|e| format!("error: {e}")),
            None => Err("error: expected a fraction of full speed in 0..=1".into()),
        },
        Some("reduced") => on_off(words.next()).map(|on| {
            sim.controller().set_reduced(on);
            "ok".into()
        }),
        Some("counters") => {
            let c = &sim.counters;
            Ok(format!(
                "ok garbage={} sessions={} data_sent={} data_dropped={} refused={}",
                c.garbage.load(Ordering::Relaxed),
                c.sessions.load(Ordering::Relaxed),
                c.data_sent.load(Ordering::Relaxed),
                c.data_dropped.load(Ordering::Relaxed),
                c.refused.load(Ordering::Relaxed),
            ))
        }
        Some("state") => {
            let s = sim.controller().snapshot();
            Ok(format!(
                "ok time_s={} robot_mode={} safety_mode={} runtime_state={} speed_scaling={} q={:?} tcp={:?}",
                s.time_s,
                s.robot_mode.word(),
                s.safety_mode.word(),
                s.runtime_state.word(),
                s.speed_scaling,
                s.q_rad,
                s.tcp_pose
            ))
        }
        other => Err(format!(
            "error: unknown command {other:?}; try protective-stop, estop, estop-release, delay, drop, freeze, garbage, close, refuse, jog, speed-slider, reduced, counters, state"
        )),
    };
    result.unwrap_or_else(|e| e)
}
