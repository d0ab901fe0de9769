//! PNG encoding of what the label page shows and saves: frames (RGB), mask overlays (RGBA) and
//! the saved masks (grey, 255 = object).

use super::Mask;

/// The overlay's colour where the mask is set: a translucent magenta, seen over both the table
/// and the box colours of the synthetic world and real scenes.
const OVERLAY_RGBA: [u8; 4] = [255, 0, 200, 110];

/// `data` (`width * height` pixels of `color`) as a PNG file, compressed fast (frames are
/// encoded on every scrub). Fails only where `data` does not hold that many pixels.
pub fn png_bytes(
    width: usize,
    height: usize,
    color: png::ColorType,
    data: &[u8],
) -> Result<Vec<u8>, png::EncodingError> {
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, width as u32, height as u32);
    encoder.set_color(color);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_compression(png::Compression::Fast);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(data)?;
    writer.finish()?;
    Ok(out)
}

/// The saved form of a mask: 1 byte grey per pixel, 255 on the object.
pub fn mask_png(mask: &Mask) -> Result<Vec<u8>, png::EncodingError> {
    let grey: Vec<u8> = mask
        .data
        .iter()
        .map(|&v| if v != 0 { 255 } else { 0 })
        .collect();
    png_bytes(mask.width, mask.height, png::ColorType::Grayscale, &grey)
}

/// The page's overlay of a mask: [`OVERLAY_RGBA`] on the object, transparent elsewhere.
pub fn overlay_png(mask: &Mask) -> Result<Vec<u8>, png::EncodingError> {
    let rgba: Vec<u8> = mask
        .data
        .iter()
        .flat_map(|&v| if v != 0 { OVERLAY_RGBA } else { [0; 4] })
        .collect();
    png_bytes(mask.width, mask.height, png::ColorType::Rgba, &rgba)
}
