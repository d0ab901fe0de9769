//! What can stop an evaluation, each naming the thing to fix.

use std::path::PathBuf;

use flowrt_runtime::bus::BusError;

/// An evaluation could not run or finish.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// The deployment drives a real arm or real cameras.
    #[error(
        "flowrt eval runs in the synthetic world: {what} (use a configuration with [robot] kind = \"sim\" and synthetic cameras, or none for the embedded default)"
    )]
    NotSynthetic {
        /// The key that is not synthetic.
        what: String,
    },
    /// A weights file does not exist.
    #[error(
        "{model} weights {path}: no such file (give a .safetensors file from `flowrt train`, or \"random\")"
    )]
    MissingWeights {
        /// `policy` or `predictor`.
        model: &'static str,
        /// The path given.
        path: PathBuf,
    },
    /// The task number.
    #[error("--task {task}: {source}")]
    Task {
        /// The number given.
        task: u32,
        /// The world's explanation.
        source: flowrt_world::WorldError,
    },
    /// The derived configuration was rejected (a base configuration that contradicts the flags).
    #[error("the evaluation's configuration is invalid: {0}")]
    Config(#[from] rt_config::ConfigErrors),
    /// The bus.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// A file or directory of the run.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The services could not start or died.
    #[error("{stage}: {message}")]
    Services {
        /// What was running (`the models`, `episode 3`).
        stage: String,
        /// The supervisor's explanation.
        message: String,
    },
    /// The episode's recording is missing or unreadable.
    #[error("episode {index}: its recording: {message}")]
    Recording {
        /// The episode.
        index: usize,
        /// What went wrong.
        message: String,
    },
    /// A command-line flag.
    #[error("{flag}: {message}")]
    Flag {
        /// The flag.
        flag: &'static str,
        /// What is wrong with its value.
        message: String,
    },
    /// The `--table` listing.
    #[error("{path}: {message}")]
    Table {
        /// The listing (or a report it names).
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
}

impl EvalError {
    /// An I/O error on `path`.
    pub fn io(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> Self + '_ {
        move |source| EvalError::Io {
            path: path.to_owned(),
            source,
        }
    }
}
