//! Reading episodes back: the summary, per-topic counts, metrics, and recovery of a file whose
//! recorder died before writing its index.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::decode::{DecodeError, FrameDecoder};
use super::recover::{RecoveryStats, Salvage, salvage};
use super::write::SUMMARY_METADATA;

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
    /// `recover` was asked to write over the file it reads.
    #[error(
        "cannot recover {path} into itself: it is read while the copy is written; give --out another file"
    )]
    InPlace {
        /// The file.
        path: PathBuf,
    },
    /// An image message that does not decode (a damaged JPEG or H.264 stream).
    #[error("{path}: {source}")]
    Frame {
        /// The file.
        path: PathBuf,
        /// The decoder's error.
        source: DecodeError,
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

/// One image of [`Recording::frames`]: its message and the image as rgb8 (or mono8).
pub struct DecodedFrame<'a> {
    /// The message (topic, times, the bytes as recorded).
    pub message: mcap::Message<'a>,
    /// The image, decoded whatever the channel's encoding.
    pub image: foxglove::messages::RawImage,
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

impl EpisodeInfo {
    /// What `flowrt episode info` prints for `file`.
    pub fn report<'a>(&'a self, file: &'a Path) -> impl std::fmt::Display + 'a {
        InfoReport { info: self, file }
    }

    /// The `h_e` the recorder ran with, if its summary says.
    pub fn h_e(&self) -> Option<usize> {
        self.summary.get("h_e").and_then(|v| v.parse().ok())
    }
}

struct InfoReport<'a> {
    info: &'a EpisodeInfo,
    file: &'a Path,
}

impl std::fmt::Display for InfoReport<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (info, file) = (self.info, self.file.display());
        writeln!(f, "{file}")?;
        if info.complete {
            for (k, v) in &info.summary {
                writeln!(f, "  {k}: {v}")?;
            }
        } else {
            writeln!(
                f,
                "  incomplete: the recorder stopped before writing its index and summary; \
                 `flowrt episode recover {file} --out FIXED.mcap` rewrites it (or `mcap recover`)"
            )?;
        }
        let (first, last) = info.span_unix_ns;
        writeln!(
            f,
            "  span_s: {:.3}",
            last.saturating_sub(first) as f64 / 1e9
        )?;
        for (topic, n) in &info.messages {
            writeln!(f, "  {topic}: {n} messages")?;
        }
        Ok(())
    }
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

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// A decoding error of this file's frames as a [`ReadError`].
    pub fn frame_err(&self, source: DecodeError) -> ReadError {
        ReadError::Frame {
            path: self.path.clone(),
            source,
        }
    }

    fn mcap_err(&self, source: mcap::McapError) -> ReadError {
        ReadError::Mcap {
            path: self.path.clone(),
            source,
        }
    }

    /// Every message that still decodes, in file order: a truncated tail ends the stream, corrupt
    /// records in between are skipped (and counted by `recover`). Lengths the file claims are
    /// checked before `mcap` reads them.
    pub fn messages(&self) -> Result<impl Iterator<Item = mcap::Message<'_>> + '_, ReadError> {
        if !self.map.starts_with(mcap::MAGIC) {
            return Err(self.mcap_err(mcap::McapError::BadMagic));
        }
        Ok(Salvage::new(&self.map))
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

    /// Rewrites every message that still decodes into a complete file at `out` (with index and
    /// summary), past corrupt records, which are skipped and counted. `out` must be another file:
    /// this one stays mapped while the copy is written.
    pub fn recover(&self, out: &Path) -> Result<RecoveryStats, ReadError> {
        if same_file(&self.path, out) {
            return Err(ReadError::InPlace {
                path: self.path.clone(),
            });
        }
        if !self.map.starts_with(mcap::MAGIC) {
            return Err(self.mcap_err(mcap::McapError::BadMagic));
        }
        let mut writer = self.writer(out)?;
        let stats = salvage(&self.map, |m| writer.write(m)).map_err(|e| self.mcap_err(e))?;
        let mut meta = BTreeMap::new();
        meta.insert("recovered_from".to_owned(), self.path.display().to_string());
        meta.insert("messages".to_owned(), stats.messages.to_string());
        meta.insert(
            "corrupt_regions".to_owned(),
            stats.corrupt_regions.to_string(),
        );
        meta.insert("skipped_bytes".to_owned(), stats.skipped_bytes.to_string());
        finish(writer, meta).map_err(|e| self.mcap_err(e))?;
        Ok(stats)
    }

    fn writer(
        &self,
        out: &Path,
    ) -> Result<mcap::Writer<std::io::BufWriter<std::fs::File>>, ReadError> {
        let file = std::fs::File::create(out).map_err(|source| ReadError::Io {
            path: out.to_owned(),
            source,
        })?;
        mcap::Writer::new(std::io::BufWriter::new(file)).map_err(|e| self.mcap_err(e))
    }

    /// Rewrites the episode into `out` with `extra` added to its summary (e.g. what a demo was).
    pub fn with_summary(
        &self,
        out: &Path,
        extra: &BTreeMap<String, String>,
    ) -> Result<u64, ReadError> {
        let mut summary = self.info()?.summary;
        summary.extend(extra.iter().map(|(k, v)| (k.clone(), v.clone())));
        self.copy_to(out, |_| true, |_| summary)
    }

    /// [`Recording::with_summary`] keeping only the messages logged within `log_ns` (Unix ns,
    /// both ends included): a demo without its static head and tail. Returns the messages kept.
    pub fn trimmed(
        &self,
        out: &Path,
        log_ns: (u64, u64),
        extra: &BTreeMap<String, String>,
    ) -> Result<u64, ReadError> {
        let mut summary = self.info()?.summary;
        summary.extend(extra.iter().map(|(k, v)| (k.clone(), v.clone())));
        let keep = |m: &mcap::Message<'_>| (log_ns.0..=log_ns.1).contains(&m.log_time);
        self.copy_to(out, keep, |_| summary)
    }

    /// Copies every readable message `keep` accepts into `out`, then the summary
    /// `summary(messages)`.
    fn copy_to(
        &self,
        out: &Path,
        keep: impl Fn(&mcap::Message<'_>) -> bool,
        summary: impl FnOnce(u64) -> BTreeMap<String, String>,
    ) -> Result<u64, ReadError> {
        if same_file(&self.path, out) {
            return Err(ReadError::InPlace {
                path: self.path.clone(),
            });
        }
        let mut writer = self.writer(out)?;
        let mut n = 0;
        for m in self.messages()?.filter(|m| keep(m)) {
            writer.write(&m).map_err(|e| self.mcap_err(e))?;
            n += 1;
        }
        finish(writer, summary(n)).map_err(|e| self.mcap_err(e))?;
        Ok(n)
    }

    /// The images of `topic` in file order, decoded whichever encoding the channel has
    /// (RawImage, JPEG CompressedImage, H.264 CompressedVideo; H.264 frames before the first
    /// keyframe are skipped). An undecodable message is an error item; iteration goes on.
    pub fn frames<'a>(
        &'a self,
        topic: &'a str,
    ) -> Result<impl Iterator<Item = Result<DecodedFrame<'a>, DecodeError>> + 'a, ReadError> {
        let mut decoder = FrameDecoder::new();
        Ok(self
            .messages()?
            .filter(move |m| m.channel.topic == topic)
            .filter_map(move |message| match decoder.decode(&message) {
                Ok(Some(image)) => Some(Ok(DecodedFrame { message, image })),
                Ok(None) => None,
                Err(e) => Some(Err(e)),
            }))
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

/// Writes the summary metadata and the index.
fn finish(
    mut writer: mcap::Writer<std::io::BufWriter<std::fs::File>>,
    summary: BTreeMap<String, String>,
) -> mcap::McapResult<()> {
    writer.write_metadata(&mcap::records::Metadata {
        name: SUMMARY_METADATA.to_owned(),
        metadata: summary,
    })?;
    writer.finish()?;
    Ok(())
}

/// Whether `out` names the file at `path` (through another spelling or a link): writing it
/// would truncate what is being read.
fn same_file(path: &Path, out: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (std::fs::metadata(path), std::fs::metadata(out)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}
