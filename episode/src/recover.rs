//! Recovery of a damaged recording: every record that still reads, past corrupt ones.
//!
//! A recorder killed mid-write leaves a file without its index; a bad disk or a copy cut short
//! leaves corrupt bytes in the middle. `mcap`'s streams stop at the first bad record, so this
//! walks the top-level records itself: a chunk that does not decode whole is skipped and
//! counted, and where the framing itself is broken the walk resynchronises on the next record
//! that frames and decodes (a chunk, or a schema, channel or message outside chunks).

use std::ops::Range;

use mcap::read::{ChannelAccumulator, parse_record};
use mcap::records::{Record, op};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

/// Opcode (1 byte) and record length (u64 LE) before each record's body.
const RECORD_HEADER: usize = 9;

/// What a recovery read.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct RecoveryStats {
    /// Messages written to the recovered file.
    pub messages: u64,
    /// Stretches of the file that were skipped because they did not decode.
    pub corrupt_regions: u64,
    /// Bytes in those stretches.
    pub skipped_bytes: u64,
}

/// Every message of an MCAP file that still decodes, in file order: the walk above. Lengths
/// read from the file are checked before `mcap` sees them (its chunk readers trust them: a
/// fuzzer found panics and a 72 PB allocation there), and a chunk that makes `mcap` panic is a
/// corrupt one. [`Salvage::stats`] says what was skipped.
pub struct Salvage<'a> {
    file: &'a [u8],
    at: usize,
    channels: ChannelAccumulator<'a>,
    pending: std::collections::VecDeque<mcap::Message<'a>>,
    corrupt_from: Option<usize>,
    stats: RecoveryStats,
    done: bool,
}

impl<'a> Salvage<'a> {
    /// Walks `file` (an MCAP file; its start magic is checked by the caller).
    pub fn new(file: &'a [u8]) -> Self {
        Self {
            file,
            at: mcap::MAGIC.len(),
            channels: ChannelAccumulator::default(),
            pending: std::collections::VecDeque::new(),
            corrupt_from: None,
            stats: RecoveryStats::default(),
            done: false,
        }
    }

    /// What the walk read and skipped so far (all of it once the iterator is exhausted).
    pub fn stats(&self) -> RecoveryStats {
        self.stats
    }

    /// Reads the next top-level record that decodes into `pending`; false at the end.
    fn advance(&mut self) -> bool {
        let file = self.file;
        while self.at + RECORD_HEADER <= file.len() {
            let at = self.at;
            let Some(body) = framed(file, at) else {
                self.corrupt_from.get_or_insert(at);
                self.at += 1;
                continue;
            };
            let op = file[at];
            if matches!(op, op::DATA_END | op::FOOTER) && self.corrupt_from.is_none() {
                break;
            }
            let mut out = Vec::new();
            // Unwind-safe in fact: the accumulator changes by whole inserts only, and `out` is
            // dropped when the record fails.
            let channels = &mut self.channels;
            let read = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                read_record(op, &file[at..body.end], channels, &mut out)
            }));
            let Ok(Ok(())) = read else {
                self.corrupt_from.get_or_insert(at);
                self.at += 1;
                continue;
            };
            if let Some(from) = self.corrupt_from.take() {
                self.stats.corrupt_regions += 1;
                self.stats.skipped_bytes += (at - from) as u64;
            }
            self.stats.messages += out.len() as u64;
            self.pending.extend(out);
            self.at = body.end;
            return true;
        }
        if let Some(from) = self.corrupt_from.take() {
            self.stats.corrupt_regions += 1;
            self.stats.skipped_bytes += (file.len() - from) as u64;
        }
        false
    }
}

impl<'a> Iterator for Salvage<'a> {
    type Item = mcap::Message<'a>;

    fn next(&mut self) -> Option<mcap::Message<'a>> {
        while self.pending.is_empty() && !self.done {
            self.done = !self.advance();
        }
        self.pending.pop_front()
    }
}

/// Hands every message [`Salvage`] finds in `file` to `emit`; returns what it read.
pub fn salvage(
    file: &[u8],
    mut emit: impl FnMut(&mcap::Message<'_>) -> mcap::McapResult<()>,
) -> mcap::McapResult<RecoveryStats> {
    let mut walk = Salvage::new(file);
    for m in walk.by_ref() {
        emit(&m)?;
    }
    Ok(walk.stats())
}

/// The body of the record at `at`, if its length fits the file.
fn framed(file: &[u8], at: usize) -> Option<Range<usize>> {
    let len = u64::from_le_bytes(file.get(at + 1..at + RECORD_HEADER)?.try_into().ok()?);
    let start = at + RECORD_HEADER;
    let end = start.checked_add(usize::try_from(len).ok()?)?;
    (end <= file.len()).then_some(start..end)
}

/// Decodes one top-level record (`record`: opcode, length and body); a chunk's messages go to
/// `out` only if the whole chunk decodes.
fn read_record<'a>(
    op: u8,
    record: &'a [u8],
    channels: &mut ChannelAccumulator<'a>,
    out: &mut Vec<mcap::Message<'a>>,
) -> mcap::McapResult<()> {
    if op == op::CHUNK {
        // An uncompressed chunk's records must each fit in it: mcap's reader subtracts their
        // lengths from what is left unchecked (an overflow the fuzzer hit).
        if let Record::Chunk { header, data } = parse_record(op, &record[RECORD_HEADER..])?
            && header.compression.is_empty()
        {
            let mut at = 0;
            while at < data.len() {
                at = framed(&data, at).ok_or(mcap::McapError::UnexpectedEoc)?.end;
            }
        }
        for r in chunk_records(record)? {
            take(r, channels, out)?;
        }
        return Ok(());
    }
    match parse_record(op, &record[RECORD_HEADER..])? {
        Record::Unknown { .. } => Err(mcap::McapError::UnexpectedEoc),
        r => take(r, channels, out),
    }
}

/// The largest chunk (and record) taken apart: a recorder's chunk is `recorder.chunk_kib`, at
/// most 1 GiB, and `mcap` allocates what a length claims before it reads.
const MAX_CHUNK_BYTES: usize = 1 << 30;

/// The records inside one chunk record, decompressed and CRC-checked by `mcap`'s sans-io reader
/// with every length it reads (the chunk's, each record's) held to [`MAX_CHUNK_BYTES`]: its
/// plain chunk readers trust them (a fuzzer found panics and a 72 PB allocation there).
fn chunk_records(record: &[u8]) -> mcap::McapResult<Vec<Record<'static>>> {
    let options = LinearReaderOptions::default()
        .with_skip_start_magic(true)
        .with_skip_end_magic(true)
        .with_emit_chunks(false)
        .with_validate_chunk_crcs(true)
        .with_record_length_limit(MAX_CHUNK_BYTES);
    let mut reader = LinearReader::new_with_options(options);
    let (mut rest, mut records) = (record, Vec::new());
    while let Some(event) = reader.next_event() {
        match event? {
            LinearReadEvent::ReadRequest(need) => {
                let n = need.min(rest.len());
                reader.insert(n).copy_from_slice(&rest[..n]);
                reader.notify_read(n);
                rest = &rest[n..];
            }
            LinearReadEvent::Record { data, opcode } => {
                records.push(parse_record(opcode, data)?.into_owned());
            }
        }
    }
    Ok(records)
}

/// Schemas and channels are remembered; a message is resolved against them.
fn take<'a>(
    record: Record<'a>,
    channels: &mut ChannelAccumulator<'a>,
    out: &mut Vec<mcap::Message<'a>>,
) -> mcap::McapResult<()> {
    match record {
        Record::Schema { header, data } => channels.add_schema(header, data),
        Record::Channel(c) => channels.add_channel(c),
        Record::Message { header, data } => {
            let channel =
                channels
                    .get(header.channel_id)
                    .ok_or(mcap::McapError::UnknownChannel(
                        header.sequence,
                        header.channel_id,
                    ))?;
            out.push(mcap::Message {
                channel,
                sequence: header.sequence,
                log_time: header.log_time,
                publish_time: header.publish_time,
                data,
            });
            Ok(())
        }
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use crate::{Channel, EpisodeWriter, ReadError, Recording};

    /// An episode of 2000 JSON states in 1 KiB zstd chunks.
    fn episode(dir: &std::path::Path) -> std::path::PathBuf {
        let path = dir.join("episode.mcap");
        let mut w = EpisodeWriter::create(&path, rt_config::Compression::Zstd, 1).unwrap();
        for i in 0..2000u64 {
            let state = serde_json::json!({ "seq": i, "x": (i as f64 * 0.37).sin() });
            w.write_json(Channel::RobotState, &state, 1_000 + i, 1_000 + i)
                .unwrap();
        }
        w.finish(&BTreeMap::new()).unwrap()
    }

    fn states(path: &std::path::Path) -> Vec<u64> {
        let rec = Recording::open(path).unwrap();
        rec.json::<serde_json::Value>("/robot/state")
            .unwrap()
            .iter()
            .map(|v| v["seq"].as_u64().unwrap())
            .collect()
    }

    #[test]
    fn recovery_reads_past_corrupt_bytes_in_the_middle_and_counts_them() {
        let dir = tempfile::tempdir().unwrap();
        let path = episode(dir.path());
        let mut bytes = std::fs::read(&path).unwrap();
        // Damage the middle of the data section: part of one chunk and the next one's framing.
        let mid = bytes.len() / 3;
        bytes[mid..mid + 700].fill(0xa5);
        let broken = dir.path().join("broken.mcap");
        std::fs::write(&broken, &bytes).unwrap();
        // mcap's own stream stops at the damage; the recording's reader goes on past it.
        let before = mcap::MessageStream::new(&bytes)
            .unwrap()
            .map_while(Result::ok)
            .count();
        assert!(
            before < 1000,
            "the stream read {before} states past the damage"
        );
        let read = states(&broken);

        let fixed = dir.path().join("fixed.mcap");
        let stats = Recording::open(&broken).unwrap().recover(&fixed).unwrap();
        let after = states(&fixed);
        assert_eq!(stats.messages as usize, after.len());
        assert!(
            stats.corrupt_regions >= 1 && stats.skipped_bytes >= 700,
            "{stats:?}"
        );
        // Everything after the damaged chunks is back, in order; only their states are lost.
        assert!(
            after.len() > before + 1000,
            "{} of 2000 states",
            after.len()
        );
        assert!(after.len() < 2000, "{stats:?}");
        assert!(after.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(after.last(), Some(&1999));
        assert_eq!(read, after, "reading and recovering skip the same damage");
        assert!(
            mcap::Summary::read(&std::fs::read(&fixed).unwrap())
                .unwrap()
                .is_some()
        );
    }

    #[test]
    fn an_undamaged_file_recovers_whole_and_a_file_never_into_itself() {
        let dir = tempfile::tempdir().unwrap();
        let path = episode(dir.path());
        let fixed = dir.path().join("fixed.mcap");
        let stats = Recording::open(&path).unwrap().recover(&fixed).unwrap();
        assert_eq!((stats.messages, stats.corrupt_regions), (2000, 0));
        // The same file under another name: it is mapped while the copy is written.
        let alias = dir.path().join(".").join("episode.mcap");
        let e = Recording::open(&path).unwrap().recover(&alias).unwrap_err();
        assert!(matches!(e, ReadError::InPlace { .. }), "{e}");
        assert!(e.to_string().contains("give --out another file"), "{e}");
        assert_eq!(states(&path).len(), 2000, "the source was touched");
    }

    #[test]
    fn lengths_a_damaged_file_claims_are_checked_before_mcap_reads_them() {
        // Found by the AFL++ target fuzz/src/bin/mcap_reader.rs in mcap 0.26's chunk readers:
        // an uncompressed chunk whose record claims u64::MAX bytes (a panic), an lz4 chunk whose
        // inner record claims 2^56 (a 72 PB allocation that aborted the process), a top-level
        // record of u64::MAX bytes.
        let hex = [
            "894d434150300d0a06310000000000000000000000000000000000000000000000090000000000000000000000000000000900000000000000ffffffffffffffffff00000000000000000000000000000000",
            "894d434150300d0a06470000000000000000000000000000000000000000000000090000000000000000000000030000006c7a341c0000000000000004224d186440a7090000800500ffffffffffff0000000000b42baa2d",
            "894d434150300d0a0108000000000000000000000000000000ffffffffffffffffff",
        ];
        let dir = tempfile::tempdir().unwrap();
        for (i, h) in hex.iter().enumerate() {
            let bytes: Vec<u8> = (0..h.len() / 2)
                .map(|k| u8::from_str_radix(&h[2 * k..2 * k + 2], 16).unwrap())
                .collect();
            let path = dir.path().join(format!("crash-{i}.mcap"));
            std::fs::write(&path, &bytes).unwrap();
            let rec = Recording::open(&path).unwrap();
            assert_eq!(rec.messages().unwrap().count(), 0);
            assert!(!rec.info().unwrap().complete);
            let stats = rec
                .recover(&dir.path().join(format!("fixed-{i}.mcap")))
                .unwrap();
            assert_eq!((stats.messages, stats.corrupt_regions), (0, 1), "{h}");
        }
    }
}
