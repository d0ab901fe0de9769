//! Learning from demonstrations in the synthetic world: the metadata a demo episode carries, and
//! the dataset loader training reads them with ([`dataset`]).
//!
//! A demo episode is a recording in flowrt-recorder's format (one MCAP file per episode) whose
//! summary metadata also names the task, scenario, seed, embodiment, behaviour, instruction and
//! whether it succeeded ([`meta::EpisodeMeta`]).

pub mod action;
pub mod dataset;
pub mod human;
pub mod human_masks;
pub mod meta;

pub use dataset::{DatasetError, Episode, LoadOptions, Step, load};
pub use meta::{Embodiment, EpisodeMeta, instruction, task_labels};
