//! What an evaluation measured: one record per episode and their totals, printed and as JSON.

use std::collections::BTreeMap;
use std::fmt;

use serde::{Deserialize, Serialize};

/// One rollout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeResult {
    /// 0-based, in run order.
    pub index: usize,
    /// `[world] seed`: which start the world drew.
    pub seed: u64,
    /// `sim/world` reported the task's success condition before the time limit.
    pub success: bool,
    /// Ended by the time limit.
    pub timed_out: bool,
    /// From the complete deployment to success or the time limit, s.
    pub duration_s: f64,
    /// The task's distance to done at the first and the last world state, m
    /// (`World::distance_to_goal_m`; null when the box fell off the table).
    pub start_distance_m: Option<f64>,
    pub final_distance_m: Option<f64>,
    /// Action jerkiness J of the executed actions (Eq. 14); null with fewer than 3.
    pub jerkiness: Option<f64>,
    /// Actions the servo executed.
    pub executed_actions: usize,
    /// Servo events by kind (Accepted, Rejected, Late, Starved, Resumed, Fault).
    pub events: BTreeMap<String, u64>,
    /// Rejected chunks by reason.
    pub rejections: BTreeMap<String, u64>,
    /// Starting this episode's services until all reported ready (model warm-up included), s.
    pub setup_s: f64,
    /// Stopping them and reading the recording, s.
    pub teardown_s: f64,
    /// The episode's recording, when kept (`--recordings`).
    pub recording: Option<String>,
}

impl EpisodeResult {
    /// Events of `kind` (`Late`, `Starved`, ...).
    pub fn count(&self, kind: &str) -> u64 {
        self.events.get(kind).copied().unwrap_or(0)
    }
}

/// Totals over the episodes of one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Totals {
    pub episodes: usize,
    pub successes: usize,
    /// successes / episodes.
    pub success_rate: f64,
    /// Mean of the episodes' J (those with one); null when none has one.
    pub jerkiness_mean: Option<f64>,
    pub accepted: u64,
    pub rejected: u64,
    pub late: u64,
    pub starved: u64,
    /// Mean per-episode restart cost (setup + teardown), s.
    pub restart_s_mean: f64,
}

impl Totals {
    /// The totals of `episodes`.
    pub fn of(episodes: &[EpisodeResult]) -> Self {
        let n = episodes.len();
        let successes = episodes.iter().filter(|e| e.success).count();
        let js: Vec<f64> = episodes.iter().filter_map(|e| e.jerkiness).collect();
        let sum = |kind: &str| episodes.iter().map(|e| e.count(kind)).sum();
        let mean = |v: f64| if n == 0 { 0.0 } else { v / n as f64 };
        Self {
            episodes: n,
            successes,
            success_rate: mean(successes as f64),
            jerkiness_mean: (!js.is_empty()).then(|| js.iter().sum::<f64>() / js.len() as f64),
            accepted: sum("Accepted"),
            rejected: sum("Rejected"),
            late: sum("Late"),
            starved: sum("Starved"),
            restart_s_mean: mean(episodes.iter().map(|e| e.setup_s + e.teardown_s).sum()),
        }
    }
}

/// One `flowrt eval` run: what was evaluated, where, and what it measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    /// The paper's task number.
    pub task: u32,
    /// `seen` or `unseen`.
    pub scenario: String,
    /// The policy's weights (a path or "random"), or "external".
    pub policy: String,
    /// The predictor's weights; null: no predictor (BC-0, the policy sees no flow).
    pub predictor: Option<String>,
    /// Each episode's time limit, s.
    pub time_limit_s: f64,
    pub episodes: Vec<EpisodeResult>,
    pub totals: Totals,
}

fn opt(v: Option<f64>, precision: usize) -> String {
    v.map_or("n/a".to_owned(), |v| format!("{v:.precision$}"))
}

/// J in the paper's style: scientific, three digits.
pub fn jerk(v: Option<f64>) -> String {
    v.map_or("n/a".to_owned(), |v| format!("{v:.3e}"))
}

impl fmt::Display for EpisodeResult {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "episode {:>3} seed {:>5}: {} in {:.1} s, distance {} -> {} m, J {}, {} actions, accepted {} rejected {} late {} starved {}, restart {:.1} s",
            self.index,
            self.seed,
            if self.success { "success" } else { "FAILED " },
            self.duration_s,
            opt(self.start_distance_m, 3),
            opt(self.final_distance_m, 3),
            jerk(self.jerkiness),
            self.executed_actions,
            self.count("Accepted"),
            self.count("Rejected"),
            self.count("Late"),
            self.count("Starved"),
            self.setup_s + self.teardown_s,
        )?;
        for (reason, n) in &self.rejections {
            write!(f, "; rejected {reason}: {n}")?;
        }
        Ok(())
    }
}

impl fmt::Display for EvalReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let t = &self.totals;
        writeln!(
            f,
            "task {} {}: success {}/{} ({:.0}%), jerkiness J {} (mean over episodes), accepted {} rejected {} late {} starved {}",
            self.task,
            self.scenario,
            t.successes,
            t.episodes,
            t.success_rate * 100.0,
            jerk(t.jerkiness_mean),
            t.accepted,
            t.rejected,
            t.late,
            t.starved
        )?;
        write!(
            f,
            "  policy {}, predictor {}, time limit {:.0} s; {:.1} s per episode to start and stop the services",
            self.policy,
            self.predictor.as_deref().unwrap_or("none (BC-0)"),
            self.time_limit_s,
            t.restart_s_mean
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn episode(success: bool, j: Option<f64>, late: u64) -> EpisodeResult {
        EpisodeResult {
            index: 0,
            seed: 0,
            success,
            timed_out: !success,
            duration_s: 1.0,
            start_distance_m: Some(0.2),
            final_distance_m: Some(0.01),
            jerkiness: j,
            executed_actions: 10,
            events: BTreeMap::from([("Late".to_owned(), late), ("Accepted".to_owned(), 3)]),
            rejections: BTreeMap::new(),
            setup_s: 2.0,
            teardown_s: 1.0,
            recording: None,
        }
    }

    #[test]
    fn totals_count_successes_and_average_only_defined_jerkiness() {
        let t = Totals::of(&[
            episode(true, Some(1.0), 1),
            episode(false, None, 2),
            episode(true, Some(3.0), 0),
            episode(false, Some(2.0), 0),
        ]);
        assert_eq!((t.episodes, t.successes), (4, 2));
        assert_eq!(t.success_rate, 0.5);
        assert_eq!(t.jerkiness_mean, Some(2.0));
        assert_eq!((t.late, t.accepted, t.starved), (3, 12, 0));
        assert_eq!(t.restart_s_mean, 3.0);
        let none = Totals::of(&[]);
        assert_eq!((none.success_rate, none.jerkiness_mean), (0.0, None));
    }
}
