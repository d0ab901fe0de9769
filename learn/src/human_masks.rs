//! Task-object masks from an external tracker, for real demonstrations whose recordings have no
//! ground-truth label images: one PNG per agent-view frame in a directory next to the episode
//! (layout in docs/demos.md). Where such a directory exists, the loader takes its masks in place
//! of the recorded labels.
//!
//! ```text
//! demos/episode-0007.mcap
//! demos/episode-0007.masks/000000.png   mask of the episode's first agent frame
//! demos/episode-0007.masks/000001.png   ... one per agent frame, in capture order
//! ```

use std::io::BufReader;
use std::path::{Path, PathBuf};

use super::error::DatasetError;
use super::mask::task_mask;

/// The mask directory of one episode.
#[derive(Debug, Clone, PartialEq)]
pub struct ExternalMasks {
    dir: PathBuf,
}

impl ExternalMasks {
    /// The masks next to `episode` (`NAME.mcap` -> `NAME.masks/`), if that directory exists.
    pub fn find(episode: &Path) -> Option<Self> {
        let dir = episode.with_extension("masks");
        dir.is_dir().then_some(Self { dir })
    }

    /// The file holding the mask of agent frame `index` (0-based, in capture order).
    pub fn path(&self, index: usize) -> PathBuf {
        self.dir.join(format!("{index:06}.png"))
    }

    /// The mask of agent frame `index` (`frame_wh` pixels) at each of `sizes` (height, width), 0
    /// or 1, resized as the recorded labels are. A mask must cover the frame's field of view: of
    /// its size, or scaled with its aspect ratio kept.
    pub fn masks(
        &self,
        index: usize,
        frame_wh: (usize, usize),
        sizes: &[(usize, usize)],
    ) -> Result<Vec<Vec<f32>>, DatasetError> {
        let path = self.path(index);
        let (mask, width, height) = read_mask(&path)?;
        let aspect = |(w, h): (usize, usize)| w as f64 / h.max(1) as f64;
        if (aspect((width, height)) / aspect(frame_wh) - 1.0).abs() > 0.01 {
            return Err(DatasetError::Image {
                path,
                detail: format!(
                    "the mask is {width}x{height} but its agent frame is {}x{}: a mask must cover the frame's field of view (write it at the frame's size; `flowrt label` does)",
                    frame_wh.0, frame_wh.1
                ),
            });
        }
        Ok(sizes
            .iter()
            .map(|&hw| task_mask(&mask, width, height, &[1], hw))
            .collect())
    }
}

/// One PNG mask as one byte per pixel, 1 where any colour channel is non-zero (alpha ignored).
pub fn read_mask(path: &Path) -> Result<(Vec<u8>, usize, usize), DatasetError> {
    let bad = |detail: String| DatasetError::Image {
        path: path.to_owned(),
        detail,
    };
    let file = std::fs::File::open(path).map_err(|e| {
        bad(format!(
            "cannot open the external mask: {e}; the tracker must write one PNG per agent frame (docs/demos.md)"
        ))
    })?;
    let mut decoder = png::Decoder::new(BufReader::new(file));
    decoder.set_transformations(png::Transformations::normalize_to_color8());
    let mut reader = decoder
        .read_info()
        .map_err(|e| bad(format!("not a readable PNG mask: {e}")))?;
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| bad("PNG mask too large to decode".to_owned()))?;
    let mut buf = vec![0u8; size];
    let info = reader
        .next_frame(&mut buf)
        .map_err(|e| bad(format!("not a readable PNG mask: {e}")))?;
    let (colours, samples) = match info.color_type {
        png::ColorType::Grayscale => (1, 1),
        png::ColorType::GrayscaleAlpha => (1, 2),
        png::ColorType::Rgb => (3, 3),
        png::ColorType::Rgba => (3, 4),
        // normalize_to_color8 expands a palette to RGB(A), so this is never the output.
        png::ColorType::Indexed => (1, 1),
    };
    let (width, height) = (info.width as usize, info.height as usize);
    let mut mask = Vec::with_capacity(width * height);
    for row in buf.chunks_exact(info.line_size).take(height) {
        mask.extend(
            row.chunks_exact(samples)
                .take(width)
                .map(|p| u8::from(p[..colours].iter().any(|&v| v != 0))),
        );
    }
    Ok((mask, width, height))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Writes a PNG of `color` and `depth`, with `palette` for an indexed one.
    fn write_png(
        path: &Path,
        (width, height): (u32, u32),
        (color, depth): (png::ColorType, png::BitDepth),
        palette: Option<Vec<u8>>,
        data: &[u8],
    ) {
        let file = std::fs::File::create(path).unwrap();
        let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), width, height);
        encoder.set_color(color);
        encoder.set_depth(depth);
        if let Some(p) = palette {
            encoder.set_palette(p);
        }
        encoder
            .write_header()
            .unwrap()
            .write_image_data(data)
            .unwrap();
    }

    #[test]
    fn non_zero_colour_is_the_object_in_every_png_format() {
        use png::{BitDepth, ColorType};
        let dir = tempfile::tempdir().unwrap();
        let file = |name: &str| dir.path().join(name);
        let grey = (ColorType::Grayscale, BitDepth::Eight);
        write_png(&file("g.png"), (3, 2), grey, None, &[0, 255, 7, 0, 0, 1]);
        assert_eq!(
            read_mask(&file("g.png")).unwrap(),
            (vec![0, 1, 1, 0, 0, 1], 3, 2)
        );
        // 16 bits: 0x0100 keeps its high byte when stripped to 8 bits.
        let deep = (ColorType::Grayscale, BitDepth::Sixteen);
        write_png(&file("g16.png"), (2, 1), deep, None, &[0, 0, 1, 0]);
        assert_eq!(read_mask(&file("g16.png")).unwrap(), (vec![0, 1], 2, 1));
        // Opaque black is background; a transparent red pixel is still the object.
        let rgba = (ColorType::Rgba, BitDepth::Eight);
        let pixels = [0, 0, 0, 255, 200, 0, 0, 0];
        write_png(&file("rgba.png"), (2, 1), rgba, None, &pixels);
        assert_eq!(read_mask(&file("rgba.png")).unwrap(), (vec![0, 1], 2, 1));
        // A palette of black and red, indices 1 0 1.
        let indexed = (ColorType::Indexed, BitDepth::Eight);
        let palette = Some(vec![0, 0, 0, 255, 0, 0]);
        write_png(&file("p.png"), (3, 1), indexed, palette, &[1, 0, 1]);
        assert_eq!(read_mask(&file("p.png")).unwrap(), (vec![1, 0, 1], 3, 1));
    }

    #[test]
    fn a_missing_or_broken_mask_names_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let episode = dir.path().join("episode-0001.mcap");
        assert!(ExternalMasks::find(&episode).is_none());
        std::fs::create_dir(dir.path().join("episode-0001.masks")).unwrap();
        let masks = ExternalMasks::find(&episode).unwrap();
        let e = masks.masks(4, (8, 8), &[(8, 8)]).unwrap_err().to_string();
        assert!(
            e.contains("000004.png") && e.contains("docs/demos.md"),
            "{e}"
        );
        std::fs::write(masks.path(0), b"not a png").unwrap();
        let e = masks.masks(0, (8, 8), &[(8, 8)]).unwrap_err().to_string();
        assert!(e.contains("000000.png") && e.contains("PNG"), "{e}");
    }

    #[test]
    fn a_mask_of_another_shape_than_its_frame_is_refused_and_a_scaled_one_taken() {
        let dir = tempfile::tempdir().unwrap();
        let episode = dir.path().join("episode-0001.mcap");
        std::fs::create_dir(dir.path().join("episode-0001.masks")).unwrap();
        let masks = ExternalMasks::find(&episode).unwrap();
        let grey = (png::ColorType::Grayscale, png::BitDepth::Eight);
        write_png(&masks.path(0), (4, 4), grey, None, &[255; 16]);
        let e = masks
            .masks(0, (640, 480), &[(8, 8)])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("000000.png") && e.contains("4x4") && e.contains("640x480"),
            "{e}"
        );
        // Half the frame's size, the same field of view.
        write_png(&masks.path(1), (4, 3), grey, None, &[255; 12]);
        let m = masks.masks(1, (640, 480), &[(3, 4)]).unwrap();
        assert!(m[0].iter().all(|v| *v == 1.0));
    }
}
