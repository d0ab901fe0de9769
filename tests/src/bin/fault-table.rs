//! Turns `target/fault-reactions.jsonl` (appended by the fault tests) into the table of docs/faults.md:
//! fault | expected behaviour | test | measured reaction time, the newest line per test, by test.
//!
//! `cargo run --release -p flowrt-tests --bin fault-table [FILE]`

use std::collections::{BTreeMap, BTreeSet};

fn main() -> anyhow::Result<()> {
    let path = std::env::args_os()
        .nth(1)
        .map(std::path::PathBuf::from)
        .unwrap_or_else(flowrt_tests::fault::reactions_path);
    let text = std::fs::read_to_string(&path).map_err(|e| {
        anyhow::anyhow!(
            "cannot read {}: {e}; run the fault tests first (cargo test --release -p flowrt-tests --test faults)",
            path.display()
        )
    })?;
    let mut lines = Vec::new();
    for (n, line) in text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
    {
        let v: serde_json::Value = serde_json::from_str(line)
            .map_err(|e| anyhow::anyhow!("{}:{}: not a JSON line: {e}", path.display(), n + 1))?;
        lines.push(v);
    }
    // Each test reports one fault, so the newest line of a test stands for it, and a line whose
    // fault or test a newer line names again is from before a rename of the one or the other.
    let field = |v: &serde_json::Value, k: &str| v[k].as_str().unwrap_or_default().to_owned();
    let (mut faults, mut rows) = (BTreeSet::new(), BTreeMap::new());
    for v in lines.iter().rev() {
        let (fault, test) = (field(v, "fault"), field(v, "test"));
        if !rows.contains_key(&test) && faults.insert(fault.clone()) {
            rows.insert(test, (fault, v));
        }
    }
    println!("| fault | expected behaviour | test | reaction | budget |");
    println!("| --- | --- | --- | ---: | ---: |");
    for (test, (fault, v)) in &rows {
        let reaction = match (v["reaction_ms"].as_f64(), v["detail"].as_str()) {
            (Some(ms), Some(detail)) => format!("{ms:.0} ms ({detail})"),
            (Some(ms), None) => format!("{ms:.0} ms"),
            (None, Some(detail)) => detail.to_owned(),
            (None, None) => "-".to_owned(),
        };
        let expected = v["expected"].as_str().unwrap_or_default();
        let budget = match (v["budget_ms"].as_f64(), v["allowance_ms"].as_f64()) {
            (Some(ms), Some(allowed)) => format!("{ms:.0} ms + {allowed:.0} ms measured"),
            (Some(ms), None) => format!("{ms:.0} ms"),
            (None, _) => "-".to_owned(),
        };
        println!("| {fault} | {expected} | `{test}` | {reaction} | {budget} |");
    }
    Ok(())
}
