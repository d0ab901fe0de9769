//! `flowrt eval --table`: the paper's Table I for this world. Rows: BC-0 (the policy without
//! flow), OF (object flow, predictor trained on robot demos), OF with human demos added to the
//! predictor's data; columns: success (and jerkiness) per task on seen and unseen starts. Every
//! number is measured, by running the listed checkpoints or read from an earlier run's
//! `--json` report; a cell without either prints "n/a".
//!
//! ```toml
//! episodes = 20              # per cell
//! seed = 1000                # episode k of a cell draws its world from seed + k
//! scenarios = ["seen", "unseen"]
//!
//! [[checkpoint]]             # run for every scenario
//! method = "bc0"             # "bc0" | "of" | "of_human"
//! task = 1
//! policy = "/tmp/ckpt/task1-bc0-policy.safetensors"
//!
//! [[checkpoint]]
//! method = "of"
//! task = 1
//! policy = "weights/task1/policy.safetensors"
//! predictor = "weights/task1/predictor.safetensors"
//!
//! [[report]]                 # a cell measured before (`flowrt eval ... --json FILE`)
//! method = "of_human"
//! file = "/tmp/eval/task1-of_human-unseen.json"
//! ```

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::error::EvalError;
use super::report::{EvalReport, jerk};

/// A row of the table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Behaviour cloning without flow: the policy alone, no predictor.
    Bc0,
    /// Object flow, the predictor trained on robot demos.
    Of,
    /// Object flow, human demos of other behaviours added to the predictor's data.
    OfHuman,
}

impl Method {
    /// All rows, in the table's order.
    pub const ALL: [Method; 3] = [Method::Bc0, Method::Of, Method::OfHuman];

    /// The row's label.
    pub fn label(self) -> &'static str {
        match self {
            Method::Bc0 => "BC-0",
            Method::Of => "OF (robot demos)",
            Method::OfHuman => "OF (+ human demos)",
        }
    }
}

/// Checkpoints to run for one method and task.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Checkpoint {
    pub method: Method,
    pub task: u32,
    pub policy: String,
    pub predictor: Option<String>,
}

/// A cell measured before.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasuredReport {
    pub method: Method,
    pub file: PathBuf,
}

/// The `--table` listing.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableSpec {
    pub episodes: usize,
    #[serde(default = "default_seed")]
    pub seed: u64,
    #[serde(default = "both_scenarios")]
    pub scenarios: Vec<String>,
    #[serde(default)]
    pub checkpoint: Vec<Checkpoint>,
    #[serde(default)]
    pub report: Vec<MeasuredReport>,
}

fn default_seed() -> u64 {
    super::run::DEFAULT_SEED
}

fn both_scenarios() -> Vec<String> {
    vec!["seen".into(), "unseen".into()]
}

/// A table's cell key: method, task, scenario.
pub type Cell = (Method, u32, String);

impl TableSpec {
    /// Reads and checks a listing; errors name the file and the entry.
    pub fn load(path: &Path) -> Result<Self, EvalError> {
        let fail = |message: String| EvalError::Table {
            path: path.to_owned(),
            message,
        };
        let text = std::fs::read_to_string(path).map_err(EvalError::io(path))?;
        let spec: TableSpec = toml::from_str(&text).map_err(|e| fail(e.to_string()))?;
        if spec.episodes == 0 {
            return Err(fail(
                "episodes = 0: give at least 1 episode per cell".into(),
            ));
        }
        for s in &spec.scenarios {
            if s != "seen" && s != "unseen" {
                return Err(fail(format!(
                    "scenarios: {s:?} must be \"seen\" or \"unseen\""
                )));
            }
        }
        for (i, c) in spec.checkpoint.iter().enumerate() {
            match (c.method, &c.predictor) {
                (Method::Bc0, Some(_)) => {
                    return Err(fail(format!(
                        "checkpoint {i}: method \"bc0\" runs without flow; remove its predictor"
                    )));
                }
                (Method::Of | Method::OfHuman, None) => {
                    return Err(fail(format!(
                        "checkpoint {i}: method {:?} needs a predictor",
                        c.method
                    )));
                }
                _ => {}
            }
        }
        Ok(spec)
    }

    /// The measured reports it names, by cell.
    pub fn measured(&self) -> Result<BTreeMap<Cell, EvalReport>, EvalError> {
        let mut cells = BTreeMap::new();
        for r in &self.report {
            let text = std::fs::read_to_string(&r.file).map_err(EvalError::io(&r.file))?;
            let report: EvalReport = serde_json::from_str(&text).map_err(|e| EvalError::Table {
                path: r.file.clone(),
                message: format!("not a `flowrt eval --json` report: {e}"),
            })?;
            cells.insert((r.method, report.task, report.scenario.clone()), report);
        }
        Ok(cells)
    }
}

/// The table as Markdown: one row per method, per task a seen and an unseen column (those
/// listed), each "successes/episodes (rate), J".
pub fn render(scenarios: &[String], cells: &BTreeMap<Cell, EvalReport>) -> String {
    let tasks: BTreeSet<u32> = cells.keys().map(|(_, t, _)| *t).collect();
    let mut out = String::from("| method |");
    let mut rule = String::from("| --- |");
    for t in &tasks {
        for s in scenarios {
            let _ = write!(out, " task {t} {s} |");
            rule.push_str(" --- |");
        }
    }
    let _ = writeln!(out, "\n{rule}");
    for method in Method::ALL {
        let _ = write!(out, "| {} |", method.label());
        for &t in &tasks {
            for s in scenarios {
                let cell = match cells.get(&(method, t, s.clone())) {
                    Some(r) => format!(
                        "{}/{} ({:.0}%), J {}",
                        r.totals.successes,
                        r.totals.episodes,
                        r.totals.success_rate * 100.0,
                        jerk(r.totals.jerkiness_mean)
                    ),
                    None => "n/a".into(),
                };
                let _ = write!(out, " {cell} |");
            }
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::report::Totals;

    fn write(text: &str) -> (tempfile::TempDir, PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("table.toml");
        std::fs::write(&path, text).unwrap();
        (dir, path)
    }

    #[test]
    fn listings_are_checked_naming_the_entry() {
        let (_d, p) =
            write("episodes = 2\n[[checkpoint]]\nmethod = \"of\"\ntask = 1\npolicy = \"p\"\n");
        let e = TableSpec::load(&p).unwrap_err().to_string();
        assert!(
            e.contains("checkpoint 0") && e.contains("needs a predictor"),
            "{e}"
        );
        let (_d, p) = write("episodes = 2\nscenarios = [\"both\"]\n");
        assert!(
            TableSpec::load(&p)
                .unwrap_err()
                .to_string()
                .contains("\"both\"")
        );
        let (_d, p) =
            write("episodes = 2\n[[checkpoint]]\nmethod = \"bc1\"\ntask = 1\npolicy = \"p\"\n");
        assert!(TableSpec::load(&p).unwrap_err().to_string().contains("bc1"));
        let (_d, p) =
            write("episodes = 3\n[[checkpoint]]\nmethod = \"bc0\"\ntask = 3\npolicy = \"p\"\n");
        let spec = TableSpec::load(&p).unwrap();
        assert_eq!((spec.episodes, spec.seed), (3, 1000));
        assert_eq!(spec.scenarios, ["seen", "unseen"]);
    }

    #[test]
    fn missing_cells_print_n_a_and_measured_ones_their_numbers() {
        let report = EvalReport {
            task: 1,
            scenario: "seen".into(),
            policy: "p".into(),
            predictor: Some("f".into()),
            time_limit_s: 30.0,
            episodes: vec![],
            totals: Totals {
                episodes: 20,
                successes: 17,
                success_rate: 0.85,
                jerkiness_mean: Some(1.5e-4),
                accepted: 0,
                rejected: 0,
                late: 0,
                starved: 0,
                restart_s_mean: 0.0,
            },
        };
        let cells = BTreeMap::from([((Method::Of, 1, "seen".to_owned()), report)]);
        let table = render(&both_scenarios(), &cells);
        let lines: Vec<&str> = table.lines().collect();
        assert_eq!(lines[0], "| method | task 1 seen | task 1 unseen |");
        assert_eq!(lines[2], "| BC-0 | n/a | n/a |");
        assert_eq!(
            lines[3],
            "| OF (robot demos) | 17/20 (85%), J 1.500e-4 | n/a |"
        );
        assert_eq!(lines[4], "| OF (+ human demos) | n/a | n/a |");
    }
}
