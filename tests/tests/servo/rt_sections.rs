//! Each service applies its own `[rt.<service>]` before its worker threads exist, so they inherit
//! it (flowrt-ursim, flowrt-predictor and flowrt-policy read theirs but never applied it). Where
//! this machine does not permit SCHED_FIFO, the service must say so in its log instead.

use flowrt_tests::service::Service;
use flowrt_tests::unique_namespace;
use flowrt_tests::ursim::Ursim;

/// (name, policy, rt_priority) of every thread of `pid`.
fn threads(pid: u32) -> Vec<(String, u32, u32)> {
    let dir = format!("/proc/{pid}/task");
    std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{dir}: {e}"))
        .filter_map(|t| {
            let path = t.ok()?.path();
            let stat = std::fs::read_to_string(path.join("stat")).ok()?;
            let name = std::fs::read_to_string(path.join("comm")).ok()?;
            // Fields after the command's ')': state is field 3, rt_priority 40, policy 41.
            let fields: Vec<&str> = stat.rsplit_once(") ")?.1.split_whitespace().collect();
            let field = |n: usize| fields.get(n - 3)?.parse().ok();
            Some((name.trim().to_owned(), field(41)?, field(40)?))
        })
        .collect()
}

/// Whether this process may use SCHED_FIFO (root or CAP_SYS_NICE with an RT budget).
fn fifo_permitted() -> bool {
    std::thread::spawn(|| {
        let param = libc::sched_param { sched_priority: 1 };
        // SAFETY: sets the scheduling of this short-lived thread only.
        unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0 }
    })
    .join()
    .unwrap_or(false)
}

/// A config file holding `text`, in `dir`.
fn config(dir: &tempfile::TempDir, text: &str) -> std::path::PathBuf {
    let path = dir.path().join("flowrt.toml");
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn the_simulated_controller_runs_its_clock_as_rt_ursim_says() {
    let _one = flowrt_tests::exclusive();
    let dir = tempfile::tempdir().unwrap();
    let path = config(&dir, "[rt.ursim]\npriority = 70\nrequired = false\n");
    let sim = Ursim::start(&["--config", path.to_str().unwrap()]);
    let threads = threads(sim.pid());
    let clock = threads
        .iter()
        .find(|t| t.0 == "ursim-clock")
        .unwrap_or_else(|| panic!("no ursim-clock thread in {threads:?}"));
    if fifo_permitted() {
        assert_eq!(
            (clock.1, clock.2),
            (libc::SCHED_FIFO as u32, 70),
            "{threads:?}"
        );
    } else {
        eprintln!("SCHED_FIFO is not permitted here; the clock runs on {clock:?}");
        assert_eq!(clock.1, libc::SCHED_OTHER as u32);
    }
}

#[test]
fn the_predictor_applies_its_rt_section_or_says_why_not() {
    let _one = flowrt_tests::exclusive();
    let dir = tempfile::tempdir().unwrap();
    let toml = format!(
        "[bus]\nnamespace = \"{}\"\n\n[rt.predictor]\npriority = 7\nrequired = false\n",
        unique_namespace("rt_sections")
    );
    let predictor = Service::start("flowrt-predictor", &config(&dir, &toml));
    let threads = threads(predictor.pid());
    if fifo_permitted() {
        // The main thread and every thread it started after (the model's) inherit it.
        assert!(
            threads
                .iter()
                .all(|t| (t.1, t.2) == (libc::SCHED_FIFO as u32, 7)),
            "{threads:?}"
        );
    } else {
        assert!(
            predictor.log().contains("[rt.predictor] not applied"),
            "{}",
            predictor.log()
        );
    }
}
