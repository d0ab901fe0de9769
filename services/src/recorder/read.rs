//! Reading episodes back: the summary, per-topic counts, metrics, and recovery of a file whose
//! recorder died before writing its index.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use enumset::enum_set;
use mcap::read::Options;

use super::episode::SUMMARY_METADATA;
use super::json;

/// An episode could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be opened or mapped.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// Not an MCAP file, or damaged before its first chunk.
    #[error("{path} is not a readable MCAP recording: {source}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// mcap's error.
        source: mcap::McapError,
    },
}

/// A recording mapped into memory.
pub struct Recording {
    path: PathBuf,
    map: memmap2::Mmap,
}

/// What `flowrt episode info` prints.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeInfo {
    /// Whether the file has its index and summary (false: the recorder died; recover it).
    pub complete: bool,
    /// The recorder's summary (empty when incomplete).
    pub summary: BTreeMap<String, String>,
    /// Messages per topic.
    pub messages: BTreeMap<String, u64>,
    /// First and last log time, Unix ns.
    pub span_unix_ns: (u64, u64),
}

impl Recording {
    /// Maps `path`.
    pub fn open(path: &Path) -> Result<Self, ReadError> {
        let io = |source| ReadError::Io {
            path: path.to_owned(),
            source,
        };
        let file = std::fs::File::open(path).map_err(io)?;
        // SAFETY: the mapping is read-only; a recorder still appending to the file only adds bytes
        // past the length mapped here.
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(io)?;
        Ok(Self {
            path: path.to_owned(),
            map,
        })
    }

    fn mcap_err(&self, source: mcap::McapError) -> ReadError {
        ReadError::Mcap {
            path: self.path.clone(),
            source,
        }
    }

    /// Every readable message in file order; a truncated tail ends the stream.
    pub fn messages(&self) -> Result<impl Iterator<Item = mcap::Message<'static>> + '_, ReadError> {
        let stream =
            mcap::MessageStream::new_with_options(&self.map, enum_set!(Options::IgnoreEndMagic))
                .map_err(|e| self.mcap_err(e))?;
        Ok(stream.map_while(Result::ok))
    }

    /// The summary and counts.
    pub fn info(&self) -> Result<EpisodeInfo, ReadError> {
        let summary = mcap::Summary::read(&self.map).ok().flatten();
        let mut info = EpisodeInfo {
            complete: summary.is_some(),
            summary: BTreeMap::new(),
            messages: BTreeMap::new(),
            span_unix_ns: (0, 0),
        };
        if let Some(s) = &summary {
            for index in s
                .metadata_indexes
                .iter()
                .filter(|i| i.name == SUMMARY_METADATA)
            {
                if let Ok(m) = mcap::read::metadata(&self.map, index) {
                    info.summary = m.metadata;
                }
            }
        }
        let (mut first, mut last) = (u64::MAX, 0);
        for m in self.messages()? {
            *info.messages.entry(m.channel.topic.clone()).or_default() += 1;
            first = first.min(m.log_time);
            last = last.max(m.log_time);
        }
        if first <= last {
            info.span_unix_ns = (first, last);
        }
        Ok(info)
    }

    /// Rewrites every readable message into a complete file at `out` (with index and summary).
    pub fn recover(&self, out: &Path) -> Result<u64, ReadError> {
        self.copy_to(out, |n| {
            let mut meta = BTreeMap::new();
            meta.insert("recovered_from".to_owned(), self.path.display().to_string());
            meta.insert("messages".to_owned(), n.to_string());
            meta
        })
    }

    /// Rewrites the episode into `out` with `extra` added to its summary (e.g. what a demo was).
    pub fn with_summary(
        &self,
        out: &Path,
        extra: &BTreeMap<String, String>,
    ) -> Result<u64, ReadError> {
        let mut summary = self.info()?.summary;
        summary.extend(extra.iter().map(|(k, v)| (k.clone(), v.clone())));
        self.copy_to(out, |_| summary)
    }

    /// Copies every readable message into `out`, then the summary `summary(messages)`.
    fn copy_to(
        &self,
        out: &Path,
        summary: impl FnOnce(u64) -> BTreeMap<String, String>,
    ) -> Result<u64, ReadError> {
        let io = |source| ReadError::Io {
            path: out.to_owned(),
            source,
        };
        let file = std::fs::File::create(out).map_err(io)?;
        let mut writer =
            mcap::Writer::new(std::io::BufWriter::new(file)).map_err(|e| self.mcap_err(e))?;
        let mut n = 0;
        for m in self.messages()? {
            writer.write(&m).map_err(|e| self.mcap_err(e))?;
            n += 1;
        }
        writer
            .write_metadata(&mcap::records::Metadata {
                name: SUMMARY_METADATA.to_owned(),
                metadata: summary(n),
            })
            .map_err(|e| self.mcap_err(e))?;
        writer.finish().map_err(|e| self.mcap_err(e))?;
        Ok(n)
    }

    /// The JSON messages of `topic`, decoded as `T` (undecodable ones are skipped).
    pub fn json<T: serde::de::DeserializeOwned>(&self, topic: &str) -> Result<Vec<T>, ReadError> {
        Ok(self
            .messages()?
            .filter(|m| m.channel.topic == topic)
            .filter_map(|m| serde_json::from_slice(&m.data).ok())
            .collect())
    }
}

/// What `flowrt episode metrics` prints.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct EpisodeMetrics {
    /// Actions executed, in order.
    pub executed_actions: usize,
    /// Action jerkiness J of the executed actions (Eq. 14); None with fewer than 3.
    pub jerkiness: Option<f64>,
    /// Chunks of which at least one action was executed.
    pub chunks_executed: usize,
    /// How many of those contributed exactly h_e actions.
    pub chunks_with_h_e: usize,
    /// Fewest and most actions one chunk contributed.
    pub actions_per_chunk_min_max: (usize, usize),
    /// Intervals between accepted chunks, ms: p50 and max.
    pub accept_interval_ms_p50_max: (f64, f64),
    /// Events by kind.
    pub events: BTreeMap<String, u64>,
    /// Rejections by reason.
    pub rejections: BTreeMap<String, u64>,
}

/// Computes the metrics of a recording, for chunks of which `h_e` actions should execute.
pub fn metrics(rec: &Recording, h_e: usize) -> Result<EpisodeMetrics, ReadError> {
    let chunks: BTreeMap<u64, json::ActionChunk> = rec
        .json::<json::ActionChunk>("/actions")?
        .into_iter()
        .map(|c| (c.chunk_id, c))
        .collect();
    let states: Vec<json::RobotState> = rec.json("/robot/state")?;
    let events: Vec<json::ServoEvent> = rec.json("/servo/events")?;

    // Executed actions: each (chunk, index) the servo reported, once, in order.
    let mut executed: Vec<(u64, u32)> = Vec::new();
    for s in &states {
        if let Some(i) = s.action_index {
            if executed.last() != Some(&(s.chunk_id, i)) {
                executed.push((s.chunk_id, i));
            }
        }
    }
    let actions: Vec<[f64; 7]> = executed
        .iter()
        .filter_map(|(c, i)| {
            chunks
                .get(c)
                .and_then(|chunk| chunk.actions.get(*i as usize))
                .copied()
        })
        .collect();
    let mut per_chunk: BTreeMap<u64, usize> = BTreeMap::new();
    for (c, _) in &executed {
        *per_chunk.entry(*c).or_default() += 1;
    }
    let min_max = (
        per_chunk.values().copied().min().unwrap_or(0),
        per_chunk.values().copied().max().unwrap_or(0),
    );

    let mut by_kind = BTreeMap::new();
    let mut rejections = BTreeMap::new();
    let mut accepted_ns = Vec::new();
    for e in &events {
        *by_kind.entry(e.kind.clone()).or_default() += 1;
        if e.kind == "Rejected" {
            *rejections.entry(e.reason.clone()).or_default() += 1;
        }
        if e.kind == "Accepted" {
            accepted_ns.push(e.t_ns);
        }
    }
    let mut intervals: Vec<f64> = accepted_ns
        .windows(2)
        .map(|w| (w[1].saturating_sub(w[0])) as f64 / 1e6)
        .collect();
    intervals.sort_by(f64::total_cmp);
    let p50 = intervals.get(intervals.len() / 2).copied().unwrap_or(0.0);
    let max = intervals.last().copied().unwrap_or(0.0);

    Ok(EpisodeMetrics {
        executed_actions: actions.len(),
        jerkiness: flowrt_models::metrics::jerkiness(&actions),
        chunks_executed: per_chunk.len(),
        chunks_with_h_e: per_chunk.values().filter(|&&n| n == h_e).count(),
        actions_per_chunk_min_max: min_max,
        accept_interval_ms_p50_max: (p50, max),
        events: by_kind,
        rejections,
    })
}
