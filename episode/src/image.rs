//! `foxglove.RawImage` messages, protobuf-encoded by hand into a reused buffer.
//!
//! foxglove's generated `RawImage` holds its pixels in `Bytes`, which would cost one more copy of
//! every frame; the wire format of the seven fields is small enough to write directly. The schema
//! (the descriptor Foxglove and the mcap CLI read) comes from the foxglove crate, and a test
//! decodes our bytes with its prost type.

use std::borrow::Cow;

use super::proto::{self, bytes, fixed32};

/// The schema record of `foxglove.RawImage`: (name, encoding, descriptor bytes).
pub fn schema() -> (String, String, Cow<'static, [u8]>) {
    proto::schema_of::<foxglove::messages::RawImage>()
}

/// One image to encode.
#[derive(Debug, Clone, Copy)]
pub struct RawImage<'a> {
    /// Capture time, ns since the Unix epoch.
    pub stamp_unix_ns: u64,
    /// Frame id (the camera).
    pub frame_id: &'a str,
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// `rgb8` or `mono8`.
    pub encoding: &'a str,
    /// Bytes per row.
    pub step: u32,
    /// Pixels.
    pub data: &'a [u8],
}

impl<'a> RawImage<'a> {
    /// Tightly packed `rgb8` pixels (stamped by the writer).
    pub fn rgb8(frame_id: &'a str, width: u32, height: u32, data: &'a [u8]) -> Self {
        Self {
            stamp_unix_ns: 0,
            frame_id,
            width,
            height,
            encoding: "rgb8",
            step: width * 3,
            data,
        }
    }

    /// Tightly packed `mono8` pixels (a label image; stamped by the writer).
    pub fn mono8(frame_id: &'a str, width: u32, height: u32, data: &'a [u8]) -> Self {
        Self {
            encoding: "mono8",
            step: width,
            ..Self::rgb8(frame_id, width, height, data)
        }
    }
}

impl RawImage<'_> {
    /// Replaces `out` with the protobuf encoding (the buffer keeps its capacity across frames).
    pub fn encode_into(&self, out: &mut Vec<u8>) {
        out.clear();
        out.reserve(self.data.len() + 64);
        proto::timestamp(out, 1, self.stamp_unix_ns);
        fixed32(out, 2, self.width);
        fixed32(out, 3, self.height);
        bytes(out, 4, self.encoding.as_bytes());
        fixed32(out, 5, self.step);
        bytes(out, 6, self.data);
        bytes(out, 7, self.frame_id.as_bytes());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use prost::Message;

    #[test]
    fn hand_encoding_decodes_with_foxgloves_own_type() {
        let pixels: Vec<u8> = (0..4 * 3 * 3).map(|i| i as u8).collect();
        let img = RawImage {
            stamp_unix_ns: 1_765_000_000_123_456_789,
            frame_id: "agent",
            width: 4,
            height: 3,
            encoding: "rgb8",
            step: 12,
            data: &pixels,
        };
        let mut buf = Vec::new();
        img.encode_into(&mut buf);
        let decoded = foxglove::messages::RawImage::decode(buf.as_slice()).unwrap();
        assert_eq!((decoded.width, decoded.height, decoded.step), (4, 3, 12));
        assert_eq!(decoded.encoding, "rgb8");
        assert_eq!(decoded.frame_id, "agent");
        assert_eq!(&decoded.data[..], &pixels[..]);
        let ts = decoded.timestamp.unwrap();
        assert_eq!((ts.sec(), ts.nsec()), (1_765_000_000, 123_456_789));
        let (name, encoding, data) = schema();
        assert_eq!(
            (name.as_str(), encoding.as_str()),
            ("foxglove.RawImage", "protobuf")
        );
        assert!(!data.is_empty());
    }
}
