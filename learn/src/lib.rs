//! flowrt's offline toolchain, above the services: demonstrations ([`demos`], robot and human),
//! the metadata a demo episode carries ([`meta`]), the dataset loader ([`dataset`]), training
//! ([`train`]) and closed-loop evaluation ([`eval`]).
//!
//! A demo episode is a recording in flowrt-recorder's format (one MCAP file per episode) whose
//! summary metadata also names the task, scenario, seed, embodiment, behaviour, instruction and
//! whether it succeeded ([`meta::EpisodeMeta`]).

pub mod dataset;
pub mod demos;
mod error;
pub mod eval;
mod executed;
pub mod human;
pub mod human_masks;
pub mod label;
pub mod lerobot;
mod mask;
pub mod meta;
pub mod record;
pub mod teleop;
pub mod train;
pub mod video;

pub use dataset::{DatasetError, Episode, LoadOptions, Step, load};
pub use meta::{Embodiment, EpisodeMeta, Labels, instruction, task_labels};
