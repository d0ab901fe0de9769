//! One rollout: start the services with the episode's world seed, watch `sim/world` until the
//! task succeeds or the time limit passes, stop, and read the episode's measures from its
//! recording (the recorder's own metrics, so `flowrt episode metrics` agrees).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use flowrt_runtime::bus::Subscriber;
use flowrt_runtime::msg::{CONTRACT_VERSION, WorldState};

use super::deployment::{Deployment, write_config};
use super::error::EvalError;
use super::report::EpisodeResult;
use super::supervised::Running;
use flowrt_episode::{Recording, metrics};

/// How long one wait on `sim/world` lasts before the clock and the services are looked at.
const WATCH_WAIT: Duration = Duration::from_millis(50);

/// What the world said during an episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Watched {
    pub success: bool,
    pub duration: Duration,
    pub start_distance_m: Option<f64>,
    pub final_distance_m: Option<f64>,
}

/// Everything an episode needs from its run.
pub struct Episodes<'a> {
    pub deployment: &'a Deployment,
    /// `sim/world`, subscribed once for the whole run.
    pub world: &'a Subscriber<WorldState>,
    pub time_limit: Duration,
    /// Where episode directories go.
    pub dir: &'a Path,
    /// Keep the recordings (otherwise each is deleted once read).
    pub keep: bool,
    /// Set by SIGINT/SIGTERM.
    pub interrupted: &'a AtomicBool,
}

impl Episodes<'_> {
    /// Runs episode `index` on the world drawn from `seed`.
    pub fn run(&self, index: usize, seed: u64) -> Result<EpisodeResult, EvalError> {
        let dir = self.dir.join(format!("episode-{index:03}"));
        std::fs::create_dir_all(&dir).map_err(EvalError::io(&dir))?;
        let cfg = self.deployment.for_episode(seed, &dir)?;
        let config = dir.join("flowrt.toml");
        write_config(&cfg, &config)?;
        // Whatever the last episode's camera published is not this episode's world.
        while self.world.receive()?.is_some() {}

        let (services, setup) = Running::start(
            format!("episode {index}"),
            &self.deployment.plan,
            &config,
            &dir,
            self.interrupted,
        )?;
        let watched = self.watch(cfg.world.task, &services);
        let teardown_started = Instant::now();
        let outcome = services.stop();
        let watched = watched?;
        if !outcome?.clean {
            tracing::warn!(episode = index, "a service did not stop cleanly");
        }
        let recording = find_recording(index, &dir.join("recording"))?;
        let rec = Recording::open(&recording).map_err(|e| EvalError::Recording {
            index,
            message: e.to_string(),
        })?;
        let m = metrics(&rec, cfg.cadence.h_e as usize).map_err(|e| EvalError::Recording {
            index,
            message: e.to_string(),
        })?;
        drop(rec);
        let kept = if self.keep {
            Some(recording.display().to_string())
        } else {
            std::fs::remove_dir_all(&dir).map_err(EvalError::io(&dir))?;
            None
        };
        Ok(EpisodeResult {
            index,
            seed,
            success: watched.success,
            timed_out: !watched.success,
            duration_s: watched.duration.as_secs_f64(),
            start_distance_m: watched.start_distance_m,
            final_distance_m: watched.final_distance_m,
            jerkiness: m.jerkiness,
            executed_actions: m.executed_actions,
            events: m.events,
            rejections: m.rejections,
            setup_s: setup.as_secs_f64(),
            teardown_s: teardown_started.elapsed().as_secs_f64(),
            recording: kept,
        })
    }

    /// Reads `sim/world` from the complete deployment on, until success or the time limit.
    fn watch(&self, task: u32, services: &Running) -> Result<Watched, EvalError> {
        let started = Instant::now();
        let mut watched = Watched {
            success: false,
            duration: Duration::ZERO,
            start_distance_m: None,
            final_distance_m: None,
        };
        let mut seen_any = false;
        loop {
            while let Some(state) = self.world.receive()? {
                if state.contract != CONTRACT_VERSION || state.task != task {
                    continue;
                }
                let distance = Some(state.distance_to_goal_m).filter(|d| d.is_finite());
                if !seen_any {
                    watched.start_distance_m = distance;
                    seen_any = true;
                }
                watched.final_distance_m = distance;
                if state.succeeded() {
                    watched.success = true;
                    watched.duration = started.elapsed();
                    return Ok(watched);
                }
            }
            watched.duration = started.elapsed();
            if watched.duration >= self.time_limit {
                return Ok(watched);
            }
            if !services.alive() {
                return Err(EvalError::Services {
                    stage: "flowrt eval".into(),
                    message: "the services stopped during the episode".into(),
                });
            }
            if self.interrupted.load(Ordering::Relaxed) {
                return Err(EvalError::Services {
                    stage: "flowrt eval".into(),
                    message: "interrupted".into(),
                });
            }
            self.world.wait(WATCH_WAIT)?;
        }
    }
}

/// The one MCAP file the episode's recorder wrote into `dir`.
fn find_recording(index: usize, dir: &Path) -> Result<PathBuf, EvalError> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(EvalError::io(dir))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    files.sort();
    match files.as_slice() {
        [one] => Ok(one.clone()),
        _ => Err(EvalError::Recording {
            index,
            message: format!(
                "expected one .mcap file in {}, found {}",
                dir.display(),
                files.len()
            ),
        }),
    }
}
