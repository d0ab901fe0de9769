//! LeRobot datasets (format v3.0, as the `lerobot` library reads them from a local root) in and
//! out of flowrt's demo episodes: `flowrt export lerobot` and `flowrt import lerobot`.
//!
//! A dataset is `meta/info.json` (features, fps, path templates), `meta/stats.json`,
//! `meta/tasks.parquet` (the task strings), `meta/episodes/chunk-000/file-000.parquet` (one row
//! per episode: its frames' range, its span in each video, its stats),
//! `data/chunk-000/file-000.parquet` (one row per frame: state, action, indices, timestamp) and one
//! MP4 per camera under `videos/KEY/chunk-000/file-000.mp4`, the episodes one after another.
//!
//! Export resamples each robot demo to the dataset's fps on the recorded clocks (frames nearest,
//! proprioception interpolated, the action the executed waypoint one frame later); import writes
//! each dataset episode back as a demo episode whose labels are the executed actions
//! ([`crate::Labels::Executed`]). docs/lerobot.md has the details and the measurements.
//!
//! ```
//! use flowrt_learn::lerobot::{info, resample};
//! // 10 Hz over 0.35 s of recording: frames at 0, 0.1, 0.2 and 0.3 s.
//! assert_eq!(resample::grid_ns(0, 350_000_000, 10).len(), 4);
//! assert_eq!(info::CODEBASE_VERSION, "v3.0");
//! ```

use std::path::PathBuf;

pub mod export;
pub mod import;
pub mod info;
pub mod map;
pub mod parquet;
pub mod resample;
pub mod stats;

/// `flowrt export FORMAT`.
#[derive(Debug, clap::Subcommand)]
pub enum ExportFormat {
    /// Write demo episodes as a LeRobotDataset (v3.0): parquet, MP4 per camera, meta/.
    Lerobot(export::ExportArgs),
}

/// `flowrt import FORMAT`.
#[derive(Debug, clap::Subcommand)]
pub enum ImportFormat {
    /// Turn a LeRobotDataset (v3.0) into demo episodes `flowrt train` reads.
    Lerobot(import::ImportArgs),
}

/// Runs `flowrt export ...` and prints what it wrote.
pub fn export_main(format: &ExportFormat) -> Result<(), LeRobotError> {
    match format {
        ExportFormat::Lerobot(args) => {
            let report = export::run(args)?;
            println!(
                "{}",
                serde_json::to_string_pretty(&report).unwrap_or_default()
            );
            Ok(())
        }
    }
}

/// Runs `flowrt import ...` and prints what it wrote.
pub fn import_main(format: &ImportFormat) -> Result<(), LeRobotError> {
    match format {
        ImportFormat::Lerobot(args) => {
            let report = import::run(args)?;
            println!(
                "{}",
                serde_json::to_string_pretty(&report).unwrap_or_default()
            );
            Ok(())
        }
    }
}

/// Exporting or importing failed; each variant names the file or key and, where there is one,
/// the fix.
#[derive(Debug, thiserror::Error)]
pub enum LeRobotError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {detail}")]
    Parquet { path: PathBuf, detail: String },
    #[error("{path}: {detail}")]
    Json { path: PathBuf, detail: String },
    #[error("{path}: {detail}")]
    Video { path: PathBuf, detail: String },
    #[error("{path}: {detail}")]
    Map { path: PathBuf, detail: String },
    /// The dataset lacks a feature the map names (or the default map expects).
    #[error(
        "{dataset}: no feature {key:?} for the {role} (map key `{map_key}`); the dataset has:\n{features}\nwrite a map file naming yours and pass it with --map (docs/lerobot.md, \"The map file\"), e.g.\n  {map_key} = \"{example}\""
    )]
    MissingFeature {
        dataset: PathBuf,
        role: &'static str,
        map_key: &'static str,
        key: String,
        /// One line per feature: key, dtype, shape.
        features: String,
        example: String,
    },
    #[error("{dataset}: feature {key:?} {detail}")]
    BadFeature {
        dataset: PathBuf,
        key: String,
        detail: String,
    },
    #[error(
        "none of the {count} episode(s) given is a robot demo with actions (human demos have no state or action; export robot demos, e.g. `flowrt demos --embodiment robot`)"
    )]
    NoRobotEpisodes { count: usize },
    #[error("{path}: {detail}")]
    Episode { path: PathBuf, detail: String },
    /// An option that cannot work.
    #[error("{0}")]
    Usage(String),
    #[error(transparent)]
    Dataset(#[from] crate::DatasetError),
    #[error(transparent)]
    Record(#[from] flowrt_episode::RecordError),
    #[error(transparent)]
    Read(#[from] flowrt_episode::ReadError),
}

impl LeRobotError {
    pub(crate) fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.into();
        move |source| LeRobotError::Io { path, source }
    }

    pub(crate) fn parquet(path: impl Into<PathBuf>) -> impl FnOnce(String) -> Self {
        let path = path.into();
        move |detail| LeRobotError::Parquet { path, detail }
    }
}
