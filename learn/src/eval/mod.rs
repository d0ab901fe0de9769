//! `flowrt eval`: closed-loop rollouts of trained weights through the real services in the
//! synthetic world, as the paper evaluates on the real arm.
//!
//! Every episode starts the deployment afresh: flowrt-ursim (the arm at its start pose),
//! flowrt-servo, the predictor, the policy, flowrt-recorder and, last, the synthetic camera with
//! the episode's world seed. Keeping the models up across episodes would save well under a second
//! each, but every service would carry state of the previous world into the next (the frame
//! windows, the flow held for a timeout), and each episode's recording should cover exactly it.
//! Success is the world's own check, read from `sim/world` as the camera steps it; an episode
//! ends at success or at the task's time limit. Jerkiness (Eq. 14) and the servo's late/starved
//! counts come from the episode's recording through the recorder's metrics, so
//! `flowrt episode metrics` on a kept recording prints the same numbers.
//!
//! `--table` runs (or reads back) the three methods of the paper's Table I, BC-0, OF on robot
//! demos and OF with human demos, on seen and unseen starts ([`table`]).

mod cli;
mod deployment;
mod episode;
mod error;
mod report;
mod run;
mod supervised;
pub mod table;

pub use cli::{EvalArgs, main};
pub use deployment::{Deployment, Variant, Weights};
pub use error::EvalError;
pub use report::{EpisodeResult, EvalReport, Totals};
pub use run::{DEFAULT_SEED, EvalPlan, default_time_limit, evaluate};
