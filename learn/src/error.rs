//! Why a demo directory or episode could not be loaded: the leaf the loader, the metadata and
//! the external masks share.

use std::path::PathBuf;

use flowrt_episode::ReadError;
use flowrt_infer::preprocess::FrameError;

/// A demo directory or episode could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("cannot list demo directory {dir}: {source}")]
    Dir {
        dir: PathBuf,
        source: std::io::Error,
    },
    #[error("no demo episodes (*.mcap) in {dirs}; generate some with `flowrt demos --out DIR`")]
    NoEpisodes { dirs: String },
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error(
        "{path} has no summary (its recorder died); `flowrt episode recover` it, then add the demo keys"
    )]
    Incomplete { path: PathBuf },
    #[error(
        "{path} is not a demo episode: its summary lacks `{key}` (record demos with `flowrt demos`)"
    )]
    NotADemo { path: PathBuf, key: &'static str },
    #[error("{path}: summary {key} = {value:?} cannot be read")]
    BadMeta {
        path: PathBuf,
        key: &'static str,
        value: String,
    },
    #[error("{path}: {detail}")]
    Image { path: PathBuf, detail: String },
    #[error("{path}: {source}")]
    Frame { path: PathBuf, source: FrameError },
    #[error("{path} has no agent-view frames")]
    NoFrames { path: PathBuf },
}
