//! Which services a configuration needs, in start order.

use std::path::{Path, PathBuf};
use std::time::Duration;

use rt_config::{Config, PolicyBackend, RobotKind};

/// One service of a deployment.
#[derive(Debug, Clone, PartialEq)]
pub struct ServiceSpec {
    /// Short name (`servo`, `camera`, ...), used in messages and `[rt.<name>]`.
    pub name: &'static str,
    /// Binary name, found next to the `flowrt` binary.
    pub binary: &'static str,
    /// How long it may take to report ready (model warm-up is slow on 2 cores).
    pub ready_timeout: Duration,
    /// Its `$WATCHDOG_USEC`, as `WatchdogSec=` of its unit in deploy/systemd: once ready, a child
    /// that does not ping for this long is killed and restarted, as systemd would.
    pub watchdog: Duration,
    /// Stopped before everything else on shutdown (the servo: the arm stops first).
    pub stops_first: bool,
    /// Takes `--summary-json FILE` (see [`super::SUMMARY_DIR_ENV`]).
    pub summary_json: bool,
}

/// The services of a deployment, in start order.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Start order; shutdown runs the `stops_first` ones first, then the rest in reverse.
    pub services: Vec<ServiceSpec>,
}

const fn spec(
    name: &'static str,
    binary: &'static str,
    ready_s: u64,
    watchdog_s: u64,
    stops_first: bool,
) -> ServiceSpec {
    ServiceSpec {
        name,
        binary,
        ready_timeout: Duration::from_secs(ready_s),
        watchdog: Duration::from_secs(watchdog_s),
        stops_first,
        summary_json: false,
    }
}

/// The services this version of flowrt has, in dependency order, with the condition under which a
/// deployment needs each.
fn needed(cfg: &Config) -> Vec<ServiceSpec> {
    let mut services = Vec::new();
    if cfg.robot.kind == RobotKind::Sim {
        services.push(spec("ursim", "flowrt-ursim", 10, 10, false));
    }
    services.push(ServiceSpec {
        summary_json: true,
        ..spec("servo", "flowrt-servo", 30, 5, true)
    });
    services.push(spec("camera", "flowrt-camera", 30, 2, false));
    services.push(spec("predictor", "flowrt-predictor", 120, 10, false));
    if cfg.policy.backend == PolicyBackend::Rust {
        services.push(spec("policy", "flowrt-policy", 120, 10, false));
    }
    if cfg.recorder.enabled {
        services.push(spec("recorder", "flowrt-recorder", 10, 10, false));
    }
    if cfg.live.enabled {
        services.push(spec("live", "flowrt-live", 10, 10, false));
    }
    services
}

impl Plan {
    /// The plan for `cfg`.
    pub fn for_config(cfg: &Config) -> Self {
        Self {
            services: needed(cfg),
        }
    }

    /// The binaries' paths in `dir`, or the list of missing ones.
    pub fn binaries(&self, dir: &Path) -> Result<Vec<PathBuf>, Vec<PathBuf>> {
        let paths: Vec<PathBuf> = self.services.iter().map(|s| dir.join(s.binary)).collect();
        let missing: Vec<PathBuf> = paths.iter().filter(|p| !p.exists()).cloned().collect();
        if missing.is_empty() {
            Ok(paths)
        } else {
            Err(missing)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_watchdog_is_the_one_its_systemd_unit_sets() {
        let cfg = Config::from_toml_str(
            "[recorder]\nenabled = true\n[live]\nenabled = true\n",
            "t.toml",
        )
        .unwrap();
        let units = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/systemd");
        let plan = Plan::for_config(&cfg);
        let services: Vec<_> = plan.services.iter().filter(|s| s.name != "ursim").collect();
        assert_eq!(services.len(), 6, "{services:?}");
        for spec in services {
            let unit = std::fs::read_to_string(units.join(format!("{}.service", spec.binary)))
                .unwrap_or_else(|e| panic!("the unit of {}: {e}", spec.binary));
            let sec = unit
                .lines()
                .find_map(|l| l.strip_prefix("WatchdogSec="))
                .and_then(|v| v.strip_suffix('s')?.parse::<u64>().ok())
                .unwrap_or_else(|| panic!("{} has no WatchdogSec=Ns", spec.binary));
            assert_eq!(spec.watchdog, Duration::from_secs(sec), "{}", spec.binary);
        }
    }

    #[test]
    fn a_simulated_robot_starts_the_simulator_first() {
        let plan = Plan::for_config(&Config::embedded());
        assert_eq!(plan.services[0].name, "ursim");
    }

    #[test]
    fn a_real_robot_starts_no_simulator() {
        let cfg = Config::from_toml_str("[robot]\nkind = \"ur\"\nhost = \"192.0.2.1\"\n", "t.toml")
            .unwrap();
        assert!(
            Plan::for_config(&cfg)
                .services
                .iter()
                .all(|s| s.name != "ursim")
        );
    }

    #[test]
    fn the_cameras_start_after_the_simulator() {
        let plan = Plan::for_config(&Config::embedded());
        let names: Vec<&str> = plan.services.iter().map(|s| s.name).collect();
        let at = |name| names.iter().position(|&n| n == name);
        assert!(at("camera") > at("ursim"), "{names:?}");
    }

    #[test]
    fn an_external_policy_backend_starts_no_flowrt_policy() {
        let cfg = Config::from_toml_str("[policy]\nbackend = \"external\"\n", "t.toml").unwrap();
        let plan = Plan::for_config(&cfg);
        assert!(plan.services.iter().all(|s| s.binary != "flowrt-policy"));
    }

    #[test]
    fn missing_binaries_are_listed() {
        let plan = Plan::for_config(&Config::embedded());
        let missing = plan.binaries(Path::new("/nonexistent")).unwrap_err();
        assert_eq!(missing[0], Path::new("/nonexistent/flowrt-ursim"));
    }
}
