//! `foxglove.CompressedImage` (JPEG) and `foxglove.CompressedVideo` (H.264) messages,
//! protobuf-encoded by hand like [`super::RawImage`], and the JPEG codec of a camera channel.

use std::borrow::Cow;

use super::proto::{self, bytes};

/// The schema record of `foxglove.CompressedImage`: (name, encoding, descriptor bytes).
pub fn image_schema() -> (String, String, Cow<'static, [u8]>) {
    proto::schema_of::<foxglove::messages::CompressedImage>()
}

/// The schema record of `foxglove.CompressedVideo`: (name, encoding, descriptor bytes).
pub fn video_schema() -> (String, String, Cow<'static, [u8]>) {
    proto::schema_of::<foxglove::messages::CompressedVideo>()
}

/// Replaces `out` with a `foxglove.CompressedImage` of `data` in `format` (`jpeg`).
pub fn encode_image(
    out: &mut Vec<u8>,
    stamp_unix_ns: u64,
    frame_id: &str,
    format: &str,
    data: &[u8],
) {
    out.clear();
    out.reserve(data.len() + 48);
    proto::timestamp(out, 1, stamp_unix_ns);
    bytes(out, 2, data);
    bytes(out, 3, format.as_bytes());
    bytes(out, 4, frame_id.as_bytes());
}

/// Replaces `out` with a `foxglove.CompressedVideo` of one access unit `data` in `format`
/// (`h264`: Annex B, a keyframe with its SPS/PPS).
pub fn encode_video(
    out: &mut Vec<u8>,
    stamp_unix_ns: u64,
    frame_id: &str,
    format: &str,
    data: &[u8],
) {
    out.clear();
    out.reserve(data.len() + 48);
    proto::timestamp(out, 1, stamp_unix_ns);
    bytes(out, 2, frame_id.as_bytes());
    bytes(out, 3, data);
    bytes(out, 4, format.as_bytes());
}

/// JPEG could not be encoded or decoded.
#[derive(Debug, thiserror::Error)]
#[error("JPEG: {0}")]
pub struct JpegError(pub String);

/// Encodes packed RGB8 (`width * height * 3` bytes) as a baseline JPEG of `quality` into `out`
/// (cleared first).
pub fn jpeg_encode(
    rgb: &[u8],
    width: u32,
    height: u32,
    quality: u8,
    out: &mut Vec<u8>,
) -> Result<(), JpegError> {
    out.clear();
    let (w, h) = (
        u16::try_from(width).map_err(|_| JpegError(format!("width {width} > 65535 px")))?,
        u16::try_from(height).map_err(|_| JpegError(format!("height {height} > 65535 px")))?,
    );
    jpeg_encoder::Encoder::new(&mut *out, quality)
        .encode(rgb, w, h, jpeg_encoder::ColorType::Rgb)
        .map_err(|e| JpegError(e.to_string()))
}

/// Decodes a JPEG into packed RGB8: (width, height, pixels).
pub fn jpeg_decode(jpeg: &[u8]) -> Result<(u32, u32, Vec<u8>), JpegError> {
    use zune_jpeg::zune_core::{
        bytestream::ZCursor, colorspace::ColorSpace, options::DecoderOptions,
    };
    let options = DecoderOptions::default().jpeg_set_out_colorspace(ColorSpace::RGB);
    let mut decoder = zune_jpeg::JpegDecoder::new_with_options(ZCursor::new(jpeg), options);
    decoder
        .decode_headers()
        .map_err(|e| JpegError(e.to_string()))?;
    let (w, h) = decoder
        .dimensions()
        .ok_or_else(|| JpegError("no frame header".to_owned()))?;
    let mut rgb = vec![0u8; w * h * 3];
    decoder
        .decode_into(&mut rgb)
        .map_err(|e| JpegError(e.to_string()))?;
    Ok((w as u32, h as u32, rgb))
}

#[cfg(test)]
mod tests {
    use super::*;
    use prost::Message;

    #[test]
    fn compressed_messages_decode_with_foxgloves_own_types() {
        let mut buf = Vec::new();
        encode_image(
            &mut buf,
            1_765_000_000_000_000_007,
            "agent",
            "jpeg",
            b"\xff\xd8abc",
        );
        let m = foxglove::messages::CompressedImage::decode(buf.as_slice()).unwrap();
        assert_eq!((m.frame_id.as_str(), m.format.as_str()), ("agent", "jpeg"));
        assert_eq!(&m.data[..], b"\xff\xd8abc");
        assert_eq!(m.timestamp.unwrap().nsec(), 7);
        encode_video(
            &mut buf,
            1_765_000_001_000_000_000,
            "hand",
            "h264",
            b"\0\0\0\x01\x67",
        );
        let m = foxglove::messages::CompressedVideo::decode(buf.as_slice()).unwrap();
        assert_eq!((m.frame_id.as_str(), m.format.as_str()), ("hand", "h264"));
        assert_eq!(&m.data[..], b"\0\0\0\x01\x67");
        assert_eq!(m.timestamp.unwrap().sec(), 1_765_000_001);
        assert_eq!(image_schema().0, "foxglove.CompressedImage");
        assert_eq!(video_schema().0, "foxglove.CompressedVideo");
    }

    #[test]
    fn jpeg_round_trips_close_to_the_original() {
        let (w, h) = (64u32, 48u32);
        let rgb: Vec<u8> = (0..w * h)
            .flat_map(|i| {
                let (x, y) = (i % w, i / w);
                [(x * 4) as u8, (y * 5) as u8, 128]
            })
            .collect();
        let mut jpeg = Vec::new();
        jpeg_encode(&rgb, w, h, 90, &mut jpeg).unwrap();
        assert!(jpeg.len() < rgb.len() / 4, "{} bytes", jpeg.len());
        let (dw, dh, back) = jpeg_decode(&jpeg).unwrap();
        assert_eq!((dw, dh), (w, h));
        let mae: f64 = rgb
            .iter()
            .zip(&back)
            .map(|(a, b)| f64::from(a.abs_diff(*b)))
            .sum::<f64>()
            / rgb.len() as f64;
        assert!(mae < 3.0, "mean abs error {mae}");
    }
}
