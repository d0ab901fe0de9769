//! UVC pixel formats to RGB8, written straight into the destination (the loaned sample): YUYV by
//! BT.601 integer arithmetic, MJPEG by zune-jpeg (which fills in the Huffman tables UVC frames
//! leave out).

use zune_jpeg::JpegDecoder;
use zune_jpeg::zune_core::bytestream::ZCursor;
use zune_jpeg::zune_core::colorspace::ColorSpace;
use zune_jpeg::zune_core::options::DecoderOptions;

/// A driver buffer that does not hold the frame it should.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ConvertError {
    #[error(
        "YUYV frame of {width}x{height} (row stride {stride_bytes} bytes) needs {needed} bytes but the buffer holds {got}"
    )]
    ShortYuyv {
        width: usize,
        height: usize,
        stride_bytes: usize,
        needed: usize,
        got: usize,
    },
    #[error("YUYV needs an even width, got {width}")]
    OddWidth { width: usize },
    #[error("RGB8 destination holds {got} bytes, a {width}x{height} frame needs {needed}")]
    Destination {
        width: usize,
        height: usize,
        needed: usize,
        got: usize,
    },
    #[error("MJPEG frame does not decode: {reason}")]
    Jpeg { reason: String },
    #[error("MJPEG frame is {got_width}x{got_height}, expected {width}x{height}")]
    JpegSize {
        width: usize,
        height: usize,
        got_width: usize,
        got_height: usize,
    },
}

fn check_destination(rgb: &[u8], width: usize, height: usize) -> Result<(), ConvertError> {
    let needed = width * height * 3;
    if rgb.len() == needed {
        Ok(())
    } else {
        Err(ConvertError::Destination {
            width,
            height,
            needed,
            got: rgb.len(),
        })
    }
}

/// One BT.601 limited-range (video levels, as UVC sends) YUV sample to RGB.
#[inline]
fn yuv_to_rgb(y: u8, u: u8, v: u8) -> [u8; 3] {
    let c = 298 * (i32::from(y) - 16) + 128;
    let d = i32::from(u) - 128;
    let e = i32::from(v) - 128;
    let clamp = |x: i32| (x >> 8).clamp(0, 255) as u8;
    [
        clamp(c + 409 * e),
        clamp(c - 100 * d - 208 * e),
        clamp(c + 516 * d),
    ]
}

/// Converts packed YUYV 4:2:2 (Y0 U Y1 V per two pixels, rows `stride_bytes` apart) to RGB8.
pub fn yuyv_to_rgb8(
    yuyv: &[u8],
    width: usize,
    height: usize,
    stride_bytes: usize,
    rgb: &mut [u8],
) -> Result<(), ConvertError> {
    if !width.is_multiple_of(2) {
        return Err(ConvertError::OddWidth { width });
    }
    check_destination(rgb, width, height)?;
    let row_bytes = width * 2;
    let needed = if height == 0 {
        0
    } else {
        stride_bytes.max(row_bytes) * (height - 1) + row_bytes
    };
    if yuyv.len() < needed || stride_bytes < row_bytes {
        return Err(ConvertError::ShortYuyv {
            width,
            height,
            stride_bytes,
            needed,
            got: yuyv.len(),
        });
    }
    for (row, out) in rgb.chunks_exact_mut(width * 3).enumerate() {
        let src = &yuyv[row * stride_bytes..row * stride_bytes + row_bytes];
        for (pair, px) in src.chunks_exact(4).zip(out.chunks_exact_mut(6)) {
            let (y0, u, y1, v) = (pair[0], pair[1], pair[2], pair[3]);
            px[..3].copy_from_slice(&yuv_to_rgb(y0, u, v));
            px[3..].copy_from_slice(&yuv_to_rgb(y1, u, v));
        }
    }
    Ok(())
}

/// Decodes one MJPEG frame into RGB8; the frame must be `width` x `height`.
pub fn mjpeg_to_rgb8(
    jpeg: &[u8],
    width: usize,
    height: usize,
    rgb: &mut [u8],
) -> Result<(), ConvertError> {
    check_destination(rgb, width, height)?;
    let options = DecoderOptions::default().jpeg_set_out_colorspace(ColorSpace::RGB);
    let mut decoder = JpegDecoder::new_with_options(ZCursor::new(jpeg), options);
    let jpeg_error = |e: zune_jpeg::errors::DecodeErrors| ConvertError::Jpeg {
        reason: e.to_string(),
    };
    decoder.decode_headers().map_err(jpeg_error)?;
    let (got_width, got_height) = decoder.dimensions().ok_or_else(|| ConvertError::Jpeg {
        reason: "no frame header".to_owned(),
    })?;
    if (got_width, got_height) != (width, height) {
        return Err(ConvertError::JpegSize {
            width,
            height,
            got_width,
            got_height,
        });
    }
    decoder.decode_into(rgb).map_err(jpeg_error)
}

#[cfg(test)]
mod tests;
