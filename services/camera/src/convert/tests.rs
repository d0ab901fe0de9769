//! Conversions on synthetic driver buffers (there is no camera on the build machine).

use super::*;

/// A YUYV buffer of `width` x `height` whose every pixel pair is `(y0, u, y1, v)`, rows padded to
/// `stride_bytes` with 0xEE (which must never show up in the output).
fn yuyv(width: usize, height: usize, stride_bytes: usize, pair: [u8; 4]) -> Vec<u8> {
    let mut buf = vec![0xEE; stride_bytes * height];
    for row in buf.chunks_exact_mut(stride_bytes) {
        for px in row[..width * 2].chunks_exact_mut(4) {
            px.copy_from_slice(&pair);
        }
    }
    buf
}

fn close(a: [u8; 3], b: [u8; 3], tolerance: u8) -> bool {
    a.iter().zip(b).all(|(x, y)| x.abs_diff(y) <= tolerance)
}

#[test]
fn yuyv_video_levels_map_to_full_range_rgb() {
    let cases = [
        ([235, 128, 235, 128], [255, 255, 255]),
        ([16, 128, 16, 128], [0, 0, 0]),
        ([126, 128, 126, 128], [128, 128, 128]),
        // BT.601 red, green and blue at video levels.
        ([81, 90, 81, 240], [255, 0, 0]),
        ([145, 54, 145, 34], [0, 255, 0]),
        ([41, 240, 41, 110], [0, 0, 255]),
    ];
    for (pair, expected) in cases {
        let (w, h, stride) = (8, 3, 20);
        let mut rgb = vec![0; w * h * 3];
        yuyv_to_rgb8(&yuyv(w, h, stride, pair), w, h, stride, &mut rgb).unwrap();
        for px in rgb.chunks_exact(3) {
            let px = [px[0], px[1], px[2]];
            assert!(
                close(px, expected, 2),
                "{pair:?} gave {px:?}, expected {expected:?}"
            );
        }
    }
}

#[test]
fn yuyv_uses_each_luma_for_its_own_pixel_and_skips_row_padding() {
    let (w, h, stride) = (4, 2, 12);
    let buf = yuyv(w, h, stride, [16, 128, 235, 128]);
    let mut rgb = vec![0; w * h * 3];
    yuyv_to_rgb8(&buf, w, h, stride, &mut rgb).unwrap();
    for pair in rgb.chunks_exact(6) {
        assert_eq!(pair, [0, 0, 0, 255, 255, 255]);
    }
}

#[test]
fn short_or_odd_yuyv_and_wrong_destinations_are_errors() {
    let mut rgb = vec![0; 4 * 2 * 3];
    let short = vec![0; 4 * 2 * 2 - 1];
    assert!(matches!(
        yuyv_to_rgb8(&short, 4, 2, 8, &mut rgb),
        Err(ConvertError::ShortYuyv {
            needed: 16,
            got: 15,
            ..
        })
    ));
    assert!(matches!(
        yuyv_to_rgb8(&[0; 24], 3, 2, 6, &mut [0; 18]),
        Err(ConvertError::OddWidth { width: 3 })
    ));
    assert!(matches!(
        yuyv_to_rgb8(&[0; 16], 4, 2, 8, &mut [0; 5]),
        Err(ConvertError::Destination {
            needed: 24,
            got: 5,
            ..
        })
    ));
}

/// A smooth test image: red ramps along x, green along y, blue constant.
fn gradient(width: usize, height: usize) -> Vec<u8> {
    let mut rgb = Vec::with_capacity(width * height * 3);
    for y in 0..height {
        for x in 0..width {
            rgb.extend([(x * 255 / width) as u8, (y * 255 / height) as u8, 96]);
        }
    }
    rgb
}

fn encode(rgb: &[u8], width: usize, height: usize) -> Vec<u8> {
    let mut jpeg = Vec::new();
    jpeg_encoder::Encoder::new(&mut jpeg, 95)
        .encode(
            rgb,
            width as u16,
            height as u16,
            jpeg_encoder::ColorType::Rgb,
        )
        .unwrap();
    jpeg
}

fn mean_abs_error(a: &[u8], b: &[u8]) -> f64 {
    let sum: u64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| u64::from(x.abs_diff(*y)))
        .sum();
    sum as f64 / a.len() as f64
}

/// The frame as a UVC camera sends it: no DHT segments, an `AVI1` APP0 segment instead.
fn as_uvc_mjpeg(jpeg: &[u8]) -> Vec<u8> {
    let mut out = vec![0xFF, 0xD8];
    out.extend([0xFF, 0xE0, 0x00, 0x10]);
    out.extend(b"AVI1\0");
    out.extend([0; 9]);
    let mut at = 2;
    while jpeg[at] == 0xFF && jpeg[at + 1] != 0xDA {
        let len = usize::from(u16::from_be_bytes([jpeg[at + 2], jpeg[at + 3]]));
        let is_app0 = jpeg[at + 1] == 0xE0;
        if jpeg[at + 1] != 0xC4 && !is_app0 {
            out.extend(&jpeg[at..at + 2 + len]);
        }
        at += 2 + len;
    }
    out.extend(&jpeg[at..]);
    out
}

#[test]
fn mjpeg_decodes_into_the_destination_close_to_the_source() {
    let (w, h) = (64, 48);
    let source = gradient(w, h);
    let mut rgb = vec![0; w * h * 3];
    mjpeg_to_rgb8(&encode(&source, w, h), w, h, &mut rgb).unwrap();
    let err = mean_abs_error(&rgb, &source);
    assert!(err < 3.0, "mean abs error {err}");
}

#[test]
fn uvc_mjpeg_without_huffman_tables_decodes_with_the_standard_ones() {
    let (w, h) = (64, 48);
    let jpeg = encode(&gradient(w, h), w, h);
    let uvc = as_uvc_mjpeg(&jpeg);
    assert!(!uvc.windows(2).any(|m| m == [0xFF, 0xC4]), "DHT stripped");
    let (mut with_tables, mut without) = (vec![0; w * h * 3], vec![1; w * h * 3]);
    mjpeg_to_rgb8(&jpeg, w, h, &mut with_tables).unwrap();
    mjpeg_to_rgb8(&uvc, w, h, &mut without).unwrap();
    assert_eq!(with_tables, without);
}

#[test]
fn bad_mjpeg_frames_are_errors_not_panics() {
    let (w, h) = (64, 48);
    let jpeg = encode(&gradient(w, h), w, h);
    let mut rgb = vec![0; w * h * 3];
    assert!(matches!(
        mjpeg_to_rgb8(&jpeg, 32, 24, &mut vec![0; 32 * 24 * 3]),
        Err(ConvertError::JpegSize {
            got_width: 64,
            got_height: 48,
            ..
        })
    ));
    assert!(matches!(
        mjpeg_to_rgb8(&jpeg[..40], w, h, &mut rgb),
        Err(ConvertError::Jpeg { .. })
    ));
    assert!(matches!(
        mjpeg_to_rgb8(b"not a jpeg", w, h, &mut rgb),
        Err(ConvertError::Jpeg { .. })
    ));
}
