//! `[cadence]`: the control timeline of DESIGN.md (h_o, h_f, h_a, h_e and the action period).

use serde::Serialize;

use crate::reader::{Choice, Reader, Section};

/// How observation, inference and execution interleave.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Infer the successor while the current chunk executes (default).
    Pipelined,
    /// The paper's formulation: observe, infer, execute h_e, stop, observe again.
    Sync,
}
impl Choice for Mode {
    const CHOICES: &'static [(&'static str, Self)] =
        &[("pipelined", Mode::Pipelined), ("sync", Mode::Sync)];
}

/// `[cadence]`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Cadence {
    /// Observation frames the predictor and policy see (paper: 3).
    pub h_o: u32,
    /// Future flow masks predicted (paper: 16).
    pub h_f: u32,
    /// Actions per chunk (paper: 16); a multiple of 4 (the UNet halves the horizon twice).
    pub h_a: u32,
    /// Actions executed from each chunk (paper: 4).
    pub h_e: u32,
    /// Period between actions, ms (default 100).
    pub action_dt_ms: f64,
    /// Pipelined or sync.
    pub mode: Mode,
    /// Time from "the servo picks an action" to "the arm starts moving toward it", ms; actions due
    /// sooner than this are skipped in pipelined mode.
    pub exec_latency_ms: f64,
    /// A chunk whose observation is older than this on arrival is rejected, ms.
    pub max_obs_age_ms: f64,
    /// Extra lead on top of the measured inference latency when requesting the successor, ms.
    pub request_margin_ms: f64,
}

impl Section for Cadence {
    fn read(r: &mut Reader<'_>) -> Self {
        Self {
            h_o: r.uint("h_o", 3, 1..=8) as u32,
            h_f: r.uint("h_f", 16, 1..=32) as u32,
            h_a: r.uint("h_a", 16, 4..=32) as u32,
            h_e: r.uint("h_e", 4, 1..=32) as u32,
            action_dt_ms: r.float("action_dt_ms", 100.0, 1.0..=1000.0),
            mode: r.choice("mode", Mode::Pipelined),
            exec_latency_ms: r.float("exec_latency_ms", 20.0, 0.0..=1000.0),
            max_obs_age_ms: r.float("max_obs_age_ms", 500.0, 1.0..=10_000.0),
            request_margin_ms: r.float("request_margin_ms", 30.0, 0.0..=1000.0),
        }
    }
}

impl Cadence {
    /// The action period in ns.
    pub fn action_dt_ns(&self) -> u64 {
        (self.action_dt_ms * 1e6).round() as u64
    }
}
