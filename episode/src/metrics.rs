//! What a recording says about the run: the executed actions' jerkiness J (Eq. 14), the chunk
//! cadence and the servo's verdicts (`flowrt episode metrics`, `flowrt eval`).

use std::collections::BTreeMap;
use std::fmt;

use super::json;
use super::read::{ReadError, Recording};

/// What `flowrt episode metrics` prints.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct EpisodeMetrics {
    /// Actions executed, in order.
    pub executed_actions: usize,
    /// Action jerkiness J of the executed actions (Eq. 14); None with fewer than 3.
    pub jerkiness: Option<f64>,
    /// Chunks of which at least one action was executed.
    pub chunks_executed: usize,
    /// How many of those contributed exactly h_e actions.
    pub chunks_with_h_e: usize,
    /// Fewest and most actions one chunk contributed.
    pub actions_per_chunk_min_max: (usize, usize),
    /// Intervals between accepted chunks, ms: p50 and max.
    pub accept_interval_ms_p50_max: (f64, f64),
    /// Events by kind.
    pub events: BTreeMap<String, u64>,
    /// Rejections by reason.
    pub rejections: BTreeMap<String, u64>,
}

/// Computes the metrics of a recording, for chunks of which `h_e` actions should execute.
pub fn metrics(rec: &Recording, h_e: usize) -> Result<EpisodeMetrics, ReadError> {
    let chunks: BTreeMap<u64, json::ActionChunk> = rec
        .json::<json::ActionChunk>("/actions")?
        .into_iter()
        .map(|c| (c.chunk_id, c))
        .collect();
    let states: Vec<json::RobotState> = rec.json("/robot/state")?;
    let events: Vec<json::ServoEvent> = rec.json("/servo/events")?;

    // Executed actions: each (chunk, index) the servo reported, once, in order.
    let mut executed: Vec<(u64, u32)> = Vec::new();
    for s in &states {
        if let Some(i) = s.action_index {
            if executed.last() != Some(&(s.chunk_id, i)) {
                executed.push((s.chunk_id, i));
            }
        }
    }
    let actions: Vec<[f64; 7]> = executed
        .iter()
        .filter_map(|(c, i)| {
            chunks
                .get(c)
                .and_then(|chunk| chunk.actions.get(*i as usize))
                .copied()
        })
        .collect();
    let mut per_chunk: BTreeMap<u64, usize> = BTreeMap::new();
    for (c, _) in &executed {
        *per_chunk.entry(*c).or_default() += 1;
    }
    let min_max = (
        per_chunk.values().copied().min().unwrap_or(0),
        per_chunk.values().copied().max().unwrap_or(0),
    );

    let mut by_kind = BTreeMap::new();
    let mut rejections = BTreeMap::new();
    let mut accepted_ns = Vec::new();
    for e in &events {
        *by_kind.entry(e.kind.clone()).or_default() += 1;
        if e.kind == "Rejected" {
            *rejections.entry(e.reason.clone()).or_default() += 1;
        }
        if e.kind == "Accepted" {
            accepted_ns.push(e.t_ns);
        }
    }
    let mut intervals: Vec<f64> = accepted_ns
        .windows(2)
        .map(|w| (w[1].saturating_sub(w[0])) as f64 / 1e6)
        .collect();
    intervals.sort_by(f64::total_cmp);
    let p50 = intervals.get(intervals.len() / 2).copied().unwrap_or(0.0);
    let max = intervals.last().copied().unwrap_or(0.0);

    Ok(EpisodeMetrics {
        executed_actions: actions.len(),
        jerkiness: jerkiness(&actions),
        chunks_executed: per_chunk.len(),
        chunks_with_h_e: per_chunk.values().filter(|&&n| n == h_e).count(),
        actions_per_chunk_min_max: min_max,
        accept_interval_ms_p50_max: (p50, max),
        events: by_kind,
        rejections,
    })
}

impl EpisodeMetrics {
    /// The report `flowrt episode metrics` prints, for chunks that should contribute `h_e`.
    pub fn report(&self, h_e: usize) -> impl fmt::Display + '_ {
        Report { m: self, h_e }
    }
}

struct Report<'a> {
    m: &'a EpisodeMetrics,
    h_e: usize,
}

impl fmt::Display for Report<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (m, h_e) = (self.m, self.h_e);
        match m.jerkiness {
            Some(j) => writeln!(
                f,
                "jerkiness: {j:.6e} over {} executed actions",
                m.executed_actions
            )?,
            None => writeln!(
                f,
                "jerkiness: n/a ({} executed actions, 3 needed)",
                m.executed_actions
            )?,
        }
        let (lo, hi) = m.actions_per_chunk_min_max;
        writeln!(
            f,
            "cadence: {} chunks executed, {} with exactly h_e = {h_e} actions (min {lo}, max {hi}); accepted every {:.1} ms (p50), max gap {:.1} ms",
            m.chunks_executed,
            m.chunks_with_h_e,
            m.accept_interval_ms_p50_max.0,
            m.accept_interval_ms_p50_max.1
        )?;
        let count = |k: &str| m.events.get(k).copied().unwrap_or(0);
        writeln!(
            f,
            "events: accepted {}, rejected {}, late {}, starved {}, resumed {}, faults {}",
            count("Accepted"),
            count("Rejected"),
            count("Late"),
            count("Starved"),
            count("Resumed"),
            count("Fault")
        )?;
        for (reason, n) in &m.rejections {
            writeln!(f, "  rejected {reason}: {n}")?;
        }
        Ok(())
    }
}

/// Eq. 14: `1/(T-2) Σ_{t=2}^{T-1} ||a_{t+1} - 2 a_t + a_{t-1}||²` over a sequence of actions;
/// `None` for fewer than three.
pub fn jerkiness<A: AsRef<[f64]>>(actions: &[A]) -> Option<f64> {
    if actions.len() < 3 {
        return None;
    }
    let sum: f64 = actions
        .windows(3)
        .map(|w| {
            let (a, b, c) = (w[0].as_ref(), w[1].as_ref(), w[2].as_ref());
            a.iter()
                .zip(b)
                .zip(c)
                .map(|((a, b), c)| (c - 2.0 * b + a).powi(2))
                .sum::<f64>()
        })
        .sum();
    Some(sum / (actions.len() - 2) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jerkiness_is_zero_for_constant_velocity_and_known_for_a_kink() {
        let line: Vec<[f64; 2]> = (0..5).map(|t| [t as f64, 2.0 * t as f64]).collect();
        assert_eq!(jerkiness(&line), Some(0.0));
        // 0, 0, 1: one second difference of 1 over T - 2 = 1.
        assert_eq!(jerkiness(&[[0.0], [0.0], [1.0]]), Some(1.0));
        assert_eq!(jerkiness(&[[0.0], [1.0]]), None);
    }
}
