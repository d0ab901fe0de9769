//! Splits a TCP byte stream into RTDE packages in a buffer allocated once.

use super::error::DecodeError;
use super::package::{MAX_PACKAGE_LEN, peek_size};
use std::io::{self, Read};

/// Bytes received but not yet handed out as packages. Room for two maximal packages, so a
/// partial package plus a full read always fit.
pub struct Framer {
    buf: Box<[u8]>,
    start: usize,
    end: usize,
}

impl Default for Framer {
    fn default() -> Self {
        Framer {
            buf: vec![0; 2 * MAX_PACKAGE_LEN].into_boxed_slice(),
            start: 0,
            end: 0,
        }
    }
}

impl Framer {
    pub fn new() -> Self {
        Self::default()
    }

    /// One `read` into the free space. `Ok(0)` is end of stream; `WouldBlock` passes through
    /// from a non-blocking socket.
    pub fn fill(&mut self, r: &mut impl Read) -> io::Result<usize> {
        self.compact();
        if self.end == self.buf.len() {
            return Err(io::Error::other(
                "RTDE framer is full: take packages out before reading more",
            ));
        }
        let n = r.read(&mut self.buf[self.end..])?;
        self.end += n;
        Ok(n)
    }

    /// Appends as much of `bytes` as fits; returns how many were taken.
    pub fn push(&mut self, bytes: &[u8]) -> usize {
        self.compact();
        let n = bytes.len().min(self.buf.len() - self.end);
        self.buf[self.end..self.end + n].copy_from_slice(&bytes[..n]);
        self.end += n;
        n
    }

    /// The next complete package, `Ok(None)` when more bytes are needed. A header with an
    /// impossible size means the stream cannot be split any more: the buffer is dropped and the
    /// error returned, and the caller should close the connection.
    pub fn next_package(&mut self) -> Result<Option<&[u8]>, DecodeError> {
        let pending = &self.buf[self.start..self.end];
        match peek_size(pending) {
            Err(e) => {
                self.clear();
                Err(e)
            }
            Ok(Some(size)) if pending.len() >= size => {
                let at = self.start;
                self.start += size;
                Ok(Some(&self.buf[at..at + size]))
            }
            Ok(_) => Ok(None),
        }
    }

    /// Bytes waiting to form a package.
    pub fn pending_len(&self) -> usize {
        self.end - self.start
    }

    pub fn clear(&mut self) {
        self.start = 0;
        self.end = 0;
    }

    fn compact(&mut self) {
        if self.start > 0 {
            self.buf.copy_within(self.start..self.end, 0);
            self.end -= self.start;
            self.start = 0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_packages_across_reads() {
        let stream = [0u8, 3, b'S', 0, 4, b'S', 1, 0, 3];
        let mut f = Framer::new();
        let mut r = &stream[..];
        f.fill(&mut r).unwrap();
        assert_eq!(f.next_package(), Ok(Some(&[0u8, 3, b'S'][..])));
        assert_eq!(f.next_package(), Ok(Some(&[0u8, 4, b'S', 1][..])));
        assert_eq!(f.next_package(), Ok(None));
        assert_eq!(f.pending_len(), 2);
        f.push(b"P");
        assert_eq!(f.next_package(), Ok(Some(&[0u8, 3, b'P'][..])));
    }

    #[test]
    fn impossible_size_drops_the_buffer() {
        let mut f = Framer::new();
        f.push(&[0, 1, b'S', 0, 3, b'S']);
        assert_eq!(
            f.next_package(),
            Err(DecodeError::Undersized { declared: 1 })
        );
        assert_eq!(f.pending_len(), 0);
    }
}
