//! The live status line of `flowrt up`, composed from the `key=value` STATUS lines the services
//! send: what the user watches is the loop (chunks, misses, latencies, drops), not six services.

/// What the line needs of one service.
pub struct ServiceStatus<'a> {
    pub name: &'a str,
    /// "up", "starting", "restarting" or "stopped".
    pub state: &'a str,
    pub restarts: u32,
    /// Its newest STATUS line.
    pub status: Option<&'a str>,
}

/// The value of `key=` in a status line.
pub fn field<'a>(status: Option<&'a str>, key: &str) -> Option<&'a str> {
    status?
        .split_whitespace()
        .find_map(|t| t.strip_prefix(key)?.strip_prefix('='))
}

/// `[  12 s] chunks 31 | late 2 starved 0 rejected 0 | servo wake-up p99 240 us ...`; a value a
/// service did not report (yet) shows as `-`.
pub fn line(elapsed_s: f64, services: &[ServiceStatus<'_>]) -> String {
    let of = |name: &str| {
        services
            .iter()
            .find(|s| s.name == name)
            .and_then(|s| s.status)
    };
    let servo = of("servo");
    let get = |status: Option<&str>, key: &str| field(status, key).unwrap_or("-").to_owned();
    let dropped: Option<u64> = ["agent_dropped", "hand_dropped"]
        .iter()
        .map(|k| field(of("camera"), k)?.parse::<u64>().ok())
        .sum();
    let dropped = dropped.map_or("-".to_owned(), |n| n.to_string());
    let mut line = format!(
        "[{elapsed_s:>5.0} s] chunks {} | late {} starved {} rejected {} | servo wake-up p99 {} us, missed periods {}, faults {} | inference p50 predictor {} ms, policy {} ms | frames dropped {}, recorder lost {}",
        get(servo, "chunks"),
        get(servo, "late"),
        get(servo, "starved"),
        get(servo, "rejected"),
        get(servo, "wake_p99_us"),
        get(servo, "missed"),
        get(servo, "faults"),
        get(of("predictor"), "p50_ms"),
        get(of("policy"), "p50_ms"),
        dropped,
        get(of("recorder"), "lost"),
    );
    // The synthetic world's progress: what `flowrt up` on the default is for.
    match (
        field(of("camera"), "goal_m"),
        field(of("camera"), "success"),
    ) {
        (_, Some("1")) => line.push_str(" | task done"),
        (Some(m), _) => line.push_str(&format!(" | box {m} m from its goal")),
        _ => {}
    }
    if let Some(live) = of("live") {
        line.push_str(&format!(
            " | live viewers {}, lost {}",
            get(Some(live), "viewers"),
            get(Some(live), "lost")
        ));
    }
    // The recorder's STATUS starts with STOPPED after a write error (a full disk); its log says why.
    if of("recorder").is_some_and(|s| s.starts_with("STOPPED")) {
        line.push_str(", recording STOPPED (see flowrt-recorder's error)");
    }
    for s in services {
        if s.state != "up" || s.restarts > 0 {
            line.push_str(&format!(" | {} {}", s.name, s.state));
            if s.restarts > 0 {
                line.push_str(&format!(" (restarts {})", s.restarts));
            }
        }
    }
    line
}

/// `line` cut to `width` columns (characters), with `…` where it was cut.
pub fn fit(line: &str, width: usize) -> String {
    if line.chars().count() <= width {
        return line.to_owned();
    }
    let mut cut: String = line.chars().take(width.saturating_sub(1)).collect();
    cut.push('…');
    cut
}

#[cfg(test)]
mod tests {
    use super::*;

    fn up<'a>(name: &'a str, status: &'a str) -> ServiceStatus<'a> {
        ServiceStatus {
            name,
            state: "up",
            restarts: 0,
            status: Some(status),
        }
    }

    #[test]
    fn takes_each_number_from_the_service_that_reports_it() {
        let services = [
            up(
                "servo",
                "ticks=9 chunks=31 late=2 starved=1 rejected=0 faults=0 missed=7 wake_p99_us=240 compute_p99_us=60",
            ),
            up(
                "camera",
                "ok agent_frames=90 agent_dropped=1 hand_dropped=2",
            ),
            up("predictor", "n=10 p50_ms=41.20 p99_ms=60.00 max_ms=61.00"),
            up("policy", "n=9 p50_ms=120.50 p99_ms=150.00 max_ms=160.00"),
            up("recorder", "recording frames=180 lost=0 unwritten=0"),
            ServiceStatus {
                name: "ursim",
                state: "restarting",
                restarts: 1,
                status: None,
            },
        ];
        assert_eq!(
            line(12.0, &services),
            "[   12 s] chunks 31 | late 2 starved 1 rejected 0 | servo wake-up p99 240 us, missed periods 7, faults 0 | inference p50 predictor 41.20 ms, policy 120.50 ms | frames dropped 3, recorder lost 0 | ursim restarting (restarts 1)"
        );
    }

    #[test]
    fn the_live_view_shows_its_viewers_and_losses_only_when_it_runs() {
        let live = up(
            "live",
            "serving ws://127.0.0.1:8765 viewers=2 logged=900 lost=3",
        );
        assert!(line(1.0, &[live]).ends_with(" | live viewers 2, lost 3"));
        assert!(!line(1.0, &[up("servo", "chunks=1")]).contains("live"));
    }

    #[test]
    fn a_recorder_that_stopped_recording_is_shown() {
        let stopped = "STOPPED (cannot write /rec/e.mcap: No space left on device (os error 28)) frames=9 lost=0 unwritten=4";
        let line = line(3.0, &[up("recorder", stopped)]);
        assert!(
            line.ends_with("recorder lost 0, recording STOPPED (see flowrt-recorder's error)"),
            "{line}"
        );
    }

    #[test]
    fn the_synthetic_worlds_progress_is_shown() {
        let camera =
            |tail: &str| format!("ok agent_frames=90 agent_dropped=0 hand_dropped=0 {tail}");
        let pushing = line(5.0, &[up("camera", &camera("goal_m=0.214 success=0"))]);
        assert!(
            pushing.ends_with(" | box 0.214 m from its goal"),
            "{pushing}"
        );
        let done = line(9.0, &[up("camera", &camera("goal_m=0.021 success=1"))]);
        assert!(done.ends_with(" | task done"), "{done}");
        // A real camera has no world.
        let real = line(9.0, &[up("camera", &camera(""))]);
        assert!(!real.contains("goal") && !real.contains("task"), "{real}");
    }

    #[test]
    fn a_line_wider_than_the_terminal_is_cut_to_its_width() {
        assert_eq!(fit("chunks 31 | late 2", 80), "chunks 31 | late 2");
        let cut = fit("chunks 31 | late 2", 10);
        assert_eq!(cut, "chunks 31…");
        assert_eq!(cut.chars().count(), 10);
    }

    #[test]
    fn a_value_not_reported_yet_is_a_dash() {
        let line = line(1.0, &[up("servo", "ticks=3")]);
        assert!(line.contains("chunks - | late - "), "{line}");
        assert!(line.contains("frames dropped -,"), "{line}");
    }
}
