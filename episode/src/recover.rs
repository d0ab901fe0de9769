//! Recovery of a damaged recording: every record that still reads, past corrupt ones.
//!
//! A recorder killed mid-write leaves a file without its index; a bad disk or a copy cut short
//! leaves corrupt bytes in the middle. `mcap`'s streams stop at the first bad record, so this
//! walks the top-level records itself: a chunk that does not decode whole is skipped and
//! counted, and where the framing itself is broken the walk resynchronises on the next record
//! that frames and decodes (a chunk, or a schema, channel or message outside chunks).

use std::borrow::Cow;
use std::ops::Range;

use mcap::read::{ChannelAccumulator, ChunkReader, parse_record};
use mcap::records::{Record, op};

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

/// Reads every message of `file` (an MCAP file, its start magic checked by the caller) that still
/// decodes, in file order, handing each to `emit`; returns what it read.
pub fn salvage(
    file: &[u8],
    mut emit: impl FnMut(&mcap::Message<'_>) -> mcap::McapResult<()>,
) -> mcap::McapResult<RecoveryStats> {
    let mut stats = RecoveryStats::default();
    let mut channels = ChannelAccumulator::default();
    let mut at = mcap::MAGIC.len();
    let mut corrupt_from: Option<usize> = None;
    while at + RECORD_HEADER <= file.len() {
        let Some(body) = framed(file, at) else {
            corrupt_from.get_or_insert(at);
            at += 1;
            continue;
        };
        let next = body.end;
        let op = file[at];
        if matches!(op, op::DATA_END | op::FOOTER) && corrupt_from.is_none() {
            break;
        }
        let mut pending = Vec::new();
        let Ok(()) = read_record(op, &file[body], &mut channels, &mut pending) else {
            corrupt_from.get_or_insert(at);
            at += 1;
            continue;
        };
        if let Some(from) = corrupt_from.take() {
            stats.corrupt_regions += 1;
            stats.skipped_bytes += (at - from) as u64;
        }
        for m in &pending {
            emit(m)?;
            stats.messages += 1;
        }
        at = next;
    }
    if let Some(from) = corrupt_from {
        stats.corrupt_regions += 1;
        stats.skipped_bytes += (file.len() - from) as u64;
    }
    Ok(stats)
}

/// The body of the record at `at`, if its length fits the file.
fn framed(file: &[u8], at: usize) -> Option<Range<usize>> {
    let len = u64::from_le_bytes(file.get(at + 1..at + RECORD_HEADER)?.try_into().ok()?);
    let start = at + RECORD_HEADER;
    let end = start.checked_add(usize::try_from(len).ok()?)?;
    (end <= file.len()).then_some(start..end)
}

/// Decodes one top-level record; a chunk's messages go to `out` only if the whole chunk decodes.
fn read_record<'a>(
    op: u8,
    body: &'a [u8],
    channels: &mut ChannelAccumulator<'a>,
    out: &mut Vec<mcap::Message<'a>>,
) -> mcap::McapResult<()> {
    match parse_record(op, body)? {
        Record::Chunk { header, data } => {
            let Cow::Borrowed(data) = data else {
                return Err(mcap::McapError::UnexpectedEoc);
            };
            for record in ChunkReader::new(header, data)? {
                take(record?, channels, out)?;
            }
            Ok(())
        }
        Record::Unknown { .. } => Err(mcap::McapError::UnexpectedEoc),
        record => take(record, channels, out),
    }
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
        // mcap's own stream stops at the damage.
        let before = states(&broken).len();
        assert!(
            before < 1000,
            "the stream read {before} states past the damage"
        );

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
}
