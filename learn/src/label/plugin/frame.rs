//! The plugin protocol's framing: a JSON header line, then `bytes` raw bytes
//! ([`super`] has the messages).

use std::io::{BufRead, Read, Write};

use serde_json::{Value, json};

/// Longest header line accepted, bytes.
pub const MAX_HEADER: usize = 64 * 1024;

/// A framing error: what the peer wrote is not a message.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    #[error("closed its output")]
    Closed,
    #[error("reading its output failed: {0}")]
    Io(#[from] std::io::Error),
    #[error("wrote a header line longer than {MAX_HEADER} bytes")]
    LongHeader,
    #[error("wrote {line:?}, which is not a JSON header ({detail})")]
    Garbage { line: String, detail: String },
    #[error("announced {bytes} payload bytes but closed after {got}")]
    Truncated { bytes: u64, got: u64 },
}

/// Writes one message: `header` (a JSON object; `bytes` is set to the payload's length) and the
/// payload parts in order.
pub fn write_message(w: &mut impl Write, header: &Value, payload: &[&[u8]]) -> std::io::Result<()> {
    let mut header = header.clone();
    let bytes: usize = payload.iter().map(|p| p.len()).sum();
    header["bytes"] = json!(bytes);
    let mut line = header.to_string();
    line.push('\n');
    w.write_all(line.as_bytes())?;
    for p in payload {
        w.write_all(p)?;
    }
    w.flush()
}

/// Reads one message: its header and its `bytes` of payload.
pub fn read_message(r: &mut impl BufRead) -> Result<(Value, Vec<u8>), FrameError> {
    let mut line = Vec::new();
    let n = r.take(MAX_HEADER as u64 + 1).read_until(b'\n', &mut line)?;
    if n == 0 {
        return Err(FrameError::Closed);
    }
    if line.last() != Some(&b'\n') {
        return Err(if n > MAX_HEADER {
            FrameError::LongHeader
        } else {
            FrameError::Truncated { bytes: 0, got: 0 }
        });
    }
    let text = String::from_utf8_lossy(&line).trim_end().to_owned();
    let garbage = |detail: String| FrameError::Garbage {
        line: text.chars().take(200).collect(),
        detail,
    };
    let header: Value = serde_json::from_str(&text).map_err(|e| garbage(e.to_string()))?;
    if !header.is_object() {
        return Err(garbage("not an object".to_owned()));
    }
    let bytes = match header.get("bytes") {
        None => 0,
        Some(b) => b
            .as_u64()
            .ok_or_else(|| garbage("`bytes` is not a count".to_owned()))?,
    };
    let mut payload = Vec::new();
    let got = r.take(bytes).read_to_end(&mut payload)? as u64;
    if got < bytes {
        return Err(FrameError::Truncated { bytes, got });
    }
    Ok((header, payload))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_message_reads_back_as_written_and_in_sequence() {
        let mut buf = Vec::new();
        let header = json!({"op": "segment", "width": 2});
        write_message(&mut buf, &header, &[b"abc", b"de"]).unwrap();
        write_message(&mut buf, &json!({"ok": true}), &[]).unwrap();
        let mut r = std::io::Cursor::new(buf);
        let (h, p) = read_message(&mut r).unwrap();
        assert_eq!(
            (h["op"].as_str(), h["bytes"].as_u64()),
            (Some("segment"), Some(5))
        );
        assert_eq!(p, b"abcde");
        let (h, p) = read_message(&mut r).unwrap();
        assert_eq!((h["ok"].as_bool(), p.len()), (Some(true), 0));
        assert!(matches!(read_message(&mut r), Err(FrameError::Closed)));
    }

    #[test]
    fn garbage_long_lines_and_short_payloads_are_framing_errors() {
        let read = |bytes: &[u8]| read_message(&mut std::io::Cursor::new(bytes.to_vec()));
        let e = read(b"Loading model weights...\n").unwrap_err();
        assert!(
            e.to_string().contains("\"Loading model weights...\""),
            "{e}"
        );
        assert!(matches!(read(b"[1, 2]\n"), Err(FrameError::Garbage { .. })));
        assert!(matches!(
            read(b"{\"bytes\": -3}\n"),
            Err(FrameError::Garbage { .. })
        ));
        let long = vec![b'x'; MAX_HEADER + 10];
        assert!(matches!(read(&long), Err(FrameError::LongHeader)));
        let e = read(b"{\"ok\": true, \"bytes\": 10}\nabc").unwrap_err();
        assert!(
            matches!(e, FrameError::Truncated { bytes: 10, got: 3 }),
            "{e}"
        );
    }
}
