//! The deployment an evaluation runs: the base configuration with the task, the weights under
//! test, a bus namespace and robot ports of its own, and per episode the world's seed and a
//! recording directory.

use std::net::TcpListener;
use std::path::{Path, PathBuf};

use rt_config::{Backend, Config, PolicyBackend, RobotKind, Scenario};

use super::error::EvalError;
use flowrt_up::{Plan, ServiceSpec};

/// Model weights: a `.safetensors` file, or the seeded random initialisation.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
#[serde(into = "String")]
pub enum Weights {
    Random,
    File(PathBuf),
}

impl From<Weights> for String {
    fn from(w: Weights) -> String {
        match w {
            Weights::Random => "random".to_owned(),
            Weights::File(p) => p.display().to_string(),
        }
    }
}

impl Weights {
    /// `"random"` or a path, made absolute (the children run in another directory).
    pub fn parse(model: &'static str, value: &str) -> Result<Self, EvalError> {
        if value == "random" {
            return Ok(Weights::Random);
        }
        let path = Path::new(value);
        if !path.is_file() {
            return Err(EvalError::MissingWeights {
                model,
                path: path.to_owned(),
            });
        }
        let absolute = std::path::absolute(path).map_err(EvalError::io(path))?;
        Ok(Weights::File(absolute))
    }
}

/// What is evaluated.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Variant {
    /// flowrt-policy's weights; None: a node of the user's own answers the servo's requests
    /// (`[policy] backend = "external"`, e.g. a Python policy) on the base configuration's bus
    /// namespace.
    pub policy: Option<Weights>,
    /// The predictor's weights; None: no predictor runs and the policy sees no flow (BC-0).
    pub predictor: Option<Weights>,
}

impl Variant {
    /// The policy as reports name it: a path, "random" or "external".
    pub fn policy_name(&self) -> String {
        self.policy
            .clone()
            .map_or_else(|| "external".to_owned(), Into::into)
    }
}

/// The configuration of one evaluation run and the services of each of its episodes.
#[derive(Debug, Clone)]
pub struct Deployment {
    /// Everything but the per-episode keys (`world.seed`, `recorder.directory`).
    pub config: Config,
    /// Started for every episode, in this order: simulator, servo, predictor (unless BC-0),
    /// policy (unless external), recorder, camera. The camera comes last, so the world exists
    /// only once everything that acts on it and records it is up.
    pub plan: Plan,
}

impl Deployment {
    /// Derives the run's configuration from `base` for `task` and `scenario`.
    pub fn new(
        base: &Config,
        variant: &Variant,
        task: u32,
        scenario: Scenario,
    ) -> Result<Self, EvalError> {
        let world_task = flowrt_world::Task::try_from(task)
            .map_err(|source| EvalError::Task { task, source })?;
        if base.robot.kind != RobotKind::Sim {
            return Err(EvalError::NotSynthetic {
                what: "[robot] kind is not \"sim\"".into(),
            });
        }
        for (name, camera) in [("agent", &base.cameras.agent), ("hand", &base.cameras.hand)] {
            if camera.backend != Backend::Synthetic {
                return Err(EvalError::NotSynthetic {
                    what: format!("[cameras.{name}] backend is not \"synthetic\""),
                });
            }
        }
        let mut cfg = base.clone();
        cfg.world.task = task;
        cfg.world.scenario = scenario;
        match &variant.policy {
            Some(weights) => {
                cfg.policy.backend = PolicyBackend::Rust;
                cfg.policy.model.weights = weights.clone().into();
                // Its own namespace: evaluations, tests and a `flowrt up` share one host.
                cfg.bus.namespace = format!("eval{}", std::process::id());
            }
            // The external node finds the deployment on the namespace it was told.
            None => cfg.policy.backend = PolicyBackend::External,
        }
        match &variant.predictor {
            Some(weights) => {
                cfg.predictor.model.weights = weights.clone().into();
                cfg.predictor.instruction = crate::instruction(world_task).to_owned();
            }
            // No predictor runs: the policy proceeds at once with an all-zero flow.
            None => cfg.policy.flow_deadline_ms = 0.0,
        }
        // Ports of its own: evaluations, tests and a `flowrt up` share one host.
        cfg.robot.rtde_port = free_port()?;
        cfg.robot.dashboard_port = free_port()?;
        cfg.robot.script_port = free_port()?;
        cfg.ursim.primary_port = 0;
        cfg.ursim.realtime_port = 0;
        // The metrics need chunks, states and events; frames only cost disk and CPU here.
        cfg.recorder.enabled = true;
        cfg.recorder.frame_every = 1000;
        cfg.recorder.episode_s = 0.0;
        let config = revalidated(&cfg)?;

        let mut services: Vec<ServiceSpec> = Plan::for_config(&config).services;
        if variant.predictor.is_none() {
            services.retain(|s| s.name != "predictor");
        }
        // Plan::for_config starts the camera before the models; here it goes last.
        let camera = services.iter().position(|s| s.name == "camera");
        if let Some(camera) = camera {
            let spec = services.remove(camera);
            services.push(spec);
        }
        Ok(Self {
            config,
            plan: Plan { services },
        })
    }

    /// Episode `index`'s configuration: the world drawn from `seed`, recorded into `dir`.
    pub fn for_episode(&self, seed: u64, dir: &Path) -> Result<Config, EvalError> {
        let mut cfg = self.config.clone();
        cfg.world.seed = seed;
        cfg.recorder.directory = dir.join("recording").display().to_string();
        revalidated(&cfg)
    }
}

/// `cfg` as its children will read it back, so a contradiction shows here rather than as a
/// service that refuses to start.
fn revalidated(cfg: &Config) -> Result<Config, EvalError> {
    Ok(Config::from_toml_str(
        &cfg.to_toml(),
        "<evaluation configuration>",
    )?)
}

/// Writes `cfg` where every child of a supervisor reads it.
pub fn write_config(cfg: &Config, path: &Path) -> Result<(), EvalError> {
    std::fs::write(path, cfg.to_toml()).map_err(EvalError::io(path))
}

/// A loopback TCP port that was free a moment ago.
fn free_port() -> Result<u16, EvalError> {
    let loopback = Path::new("127.0.0.1:0");
    let io = EvalError::io(loopback);
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random() -> Variant {
        Variant {
            policy: Some(Weights::Random),
            predictor: Some(Weights::Random),
        }
    }

    fn names(plan: &Plan) -> Vec<&str> {
        plan.services.iter().map(|s| s.name).collect()
    }

    #[test]
    fn episodes_start_every_service_and_the_camera_last() {
        let d = Deployment::new(&Config::embedded(), &random(), 3, Scenario::Unseen).unwrap();
        assert_eq!(
            names(&d.plan),
            [
                "ursim",
                "servo",
                "predictor",
                "policy",
                "recorder",
                "camera"
            ]
        );
        assert_eq!(d.config.world.task, 3);
        assert_eq!(
            d.config.predictor.instruction,
            "push the black box to the right blue point"
        );
        let dir = Path::new("/tmp/ep");
        let ep = d.for_episode(7, dir).unwrap();
        assert_eq!(ep.world.seed, 7);
        assert_eq!(ep.world.scenario, Scenario::Unseen);
        assert_eq!(ep.recorder.directory, "/tmp/ep/recording");
    }

    #[test]
    fn without_a_predictor_the_policy_runs_without_waiting_for_flow() {
        let bc0 = Variant {
            policy: Some(Weights::Random),
            predictor: None,
        };
        let d = Deployment::new(&Config::embedded(), &bc0, 1, Scenario::Seen).unwrap();
        assert_eq!(
            names(&d.plan),
            ["ursim", "servo", "policy", "recorder", "camera"]
        );
        assert_eq!(d.config.policy.flow_deadline_ms, 0.0);
        assert_ne!(d.config.bus.namespace, Config::embedded().bus.namespace);
    }

    #[test]
    fn an_external_policy_starts_no_flowrt_policy_and_keeps_the_namespace() {
        let external = Variant {
            policy: None,
            predictor: Some(Weights::Random),
        };
        let base = Config::from_toml_str("[bus]\nnamespace = \"mine\"\n", "t").unwrap();
        let d = Deployment::new(&base, &external, 1, Scenario::Seen).unwrap();
        assert_eq!(
            names(&d.plan),
            ["ursim", "servo", "predictor", "recorder", "camera"]
        );
        assert_eq!(d.config.bus.namespace, "mine");
        assert_eq!(external.policy_name(), "external");
    }

    #[test]
    fn a_real_robot_or_camera_is_refused_naming_the_key() {
        let ur =
            Config::from_toml_str("[robot]\nkind = \"ur\"\nhost = \"192.0.2.1\"\n", "t").unwrap();
        let e = Deployment::new(&ur, &random(), 1, Scenario::Seen).unwrap_err();
        assert!(e.to_string().contains("[robot] kind"), "{e}");
        let replay = Config::from_toml_str(
            "[cameras.hand]\nbackend = \"replay\"\ndevice = \"x.mcap\"\n",
            "t",
        )
        .unwrap();
        let e = Deployment::new(&replay, &random(), 1, Scenario::Seen).unwrap_err();
        assert!(e.to_string().contains("[cameras.hand]"), "{e}");
    }

    #[test]
    fn bad_tasks_and_missing_weights_are_named() {
        let e = Deployment::new(&Config::embedded(), &random(), 9, Scenario::Seen).unwrap_err();
        assert!(e.to_string().contains("--task 9"), "{e}");
        let e = Weights::parse("policy", "/nonexistent/policy.safetensors").unwrap_err();
        assert!(
            e.to_string()
                .contains("policy weights /nonexistent/policy.safetensors"),
            "{e}"
        );
        assert_eq!(Weights::parse("policy", "random").unwrap(), Weights::Random);
    }
}
