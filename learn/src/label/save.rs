//! Saving an episode's masks where `flowrt train predictor` reads them (`NAME.masks/000000.png`,
//! docs/demos.md) with a `label.json` of how they were made.
//!
//! The set is written into a hidden temporary directory beside the episode and renamed into
//! place, so a crash or a full disk never leaves a half-written set that the loader would take
//! for a whole one; a set already there is kept as `NAME.masks.bak-<unix seconds>`.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use super::encode::mask_png;
use super::{Click, Mask};

/// The file `label.json` in a saved masks directory: what the masks came from and how long
/// they took.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LabelRecord {
    /// The episode's file name.
    pub episode: String,
    pub frames: usize,
    pub width: usize,
    pub height: usize,
    /// The frames clicked on, in frame order, each with its clicks; every other frame's mask
    /// was propagated from the last of them before it (frames before the first: from the first).
    pub keyframes: Vec<KeyframeRecord>,
    /// Labelling time of the episode, from its first click to this save, s.
    pub seconds: f64,
    pub segmenter: String,
    pub tracker: String,
    /// When it was saved, s since the Unix epoch.
    pub saved_unix_s: u64,
}

/// One keyframe of [`LabelRecord::keyframes`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct KeyframeRecord {
    /// The frame's index (0-based, capture order).
    pub frame: usize,
    /// Its clicks in the order made, pixels.
    pub clicks: Vec<ClickRecord>,
}

/// One click of [`KeyframeRecord::clicks`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ClickRecord {
    pub x: f64,
    pub y: f64,
    pub positive: bool,
}

impl From<Click> for ClickRecord {
    fn from(c: Click) -> Self {
        Self {
            x: c.x,
            y: c.y,
            positive: c.positive,
        }
    }
}

/// Where a save went.
#[derive(Debug, Clone, PartialEq)]
pub struct Saved {
    pub dir: PathBuf,
    /// Where the set it replaced went, if there was one.
    pub backup: Option<PathBuf>,
}

/// The masks could not be saved; the episode's previous masks, if any, are where they were.
#[derive(Debug, thiserror::Error)]
pub enum SaveError {
    #[error(
        "cannot save the masks of {episode}: {what} {path}: {source}; check that its \
         directory is writable and has space"
    )]
    Io {
        episode: PathBuf,
        what: &'static str,
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot save the masks of {episode}: frame {index}: {source}")]
    Encode {
        episode: PathBuf,
        index: usize,
        source: png::EncodingError,
    },
}

/// The masks directory of `episode` (`NAME.mcap` -> `NAME.masks`), as the loader looks for it.
pub fn masks_dir(episode: &Path) -> PathBuf {
    episode.with_extension("masks")
}

/// Writes `masks` (one per agent frame, in capture order) and `record` as `episode`'s masks.
pub fn save(episode: &Path, masks: &[Mask], record: &LabelRecord) -> Result<Saved, SaveError> {
    let io = |what: &'static str, path: &Path| {
        let (episode, path) = (episode.to_owned(), path.to_owned());
        move |source| SaveError::Io {
            episode,
            what,
            path,
            source,
        }
    };
    let dir = masks_dir(episode);
    let parent = match episode.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_owned(),
        _ => PathBuf::from("."),
    };
    let name = dir
        .file_name()
        .map_or_else(|| "masks".to_owned(), |n| n.to_string_lossy().into_owned());
    let tmp = tempfile::Builder::new()
        .prefix(&format!(".{name}.tmp-"))
        .tempdir_in(&parent)
        .map_err(io("create a temporary directory in", &parent))?;
    for (index, mask) in masks.iter().enumerate() {
        let bytes = mask_png(mask).map_err(|source| SaveError::Encode {
            episode: episode.to_owned(),
            index,
            source,
        })?;
        let path = tmp.path().join(format!("{index:06}.png"));
        write_synced(&path, &bytes).map_err(io("write", &path))?;
    }
    let json = tmp.path().join("label.json");
    // A struct of strings and numbers always serialises.
    let text = serde_json::to_vec_pretty(record).unwrap_or_default();
    write_synced(&json, &text).map_err(io("write", &json))?;

    let backup = if dir.exists() {
        let backup = backup_path(&dir);
        std::fs::rename(&dir, &backup).map_err(io("move the previous masks aside to", &backup))?;
        Some(backup)
    } else {
        None
    };
    let written = tmp.keep();
    if let Err(source) = std::fs::rename(&written, &dir) {
        // Put the previous set back, and leave no temporary directory behind.
        if let Some(b) = &backup {
            let _ = std::fs::rename(b, &dir);
        }
        let _ = std::fs::remove_dir_all(&written);
        return Err(io("rename the new masks to", &dir)(source));
    }
    File::open(&parent)
        .and_then(|d| d.sync_all())
        .map_err(io("sync the directory", &parent))?;
    Ok(Saved { dir, backup })
}

/// `NAME.masks.bak-<unix seconds>`, with `-2`, `-3`, ... where that is taken.
fn backup_path(dir: &Path) -> PathBuf {
    let now_s = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let base = format!("{}.bak-{now_s}", dir.display());
    (1..)
        .map(|n| match n {
            1 => PathBuf::from(&base),
            n => PathBuf::from(format!("{base}-{n}")),
        })
        .find(|p| !p.exists())
        .unwrap_or_else(|| PathBuf::from(base))
}

fn write_synced(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut file = File::create(path)?;
    file.write_all(bytes)?;
    file.sync_all()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::human_masks::{ExternalMasks, read_mask};

    fn record(frames: usize) -> LabelRecord {
        LabelRecord {
            episode: "e.mcap".into(),
            frames,
            width: 3,
            height: 2,
            keyframes: vec![KeyframeRecord {
                frame: 0,
                clicks: vec![ClickRecord {
                    x: 1.0,
                    y: 0.5,
                    positive: true,
                }],
            }],
            seconds: 4.5,
            segmenter: "s".into(),
            tracker: "t".into(),
            saved_unix_s: 0,
        }
    }

    fn mask(data: [u8; 6]) -> Mask {
        Mask {
            width: 3,
            height: 2,
            data: data.to_vec(),
        }
    }

    #[test]
    fn saved_masks_are_where_and_what_the_loader_reads() {
        let dir = tempfile::tempdir().unwrap();
        let episode = dir.path().join("e.mcap");
        let masks = [mask([0, 1, 0, 0, 1, 1]), mask([1, 0, 0, 0, 0, 0])];
        let saved = save(&episode, &masks, &record(2)).unwrap();
        assert_eq!(saved.backup, None);
        let found = ExternalMasks::find(&episode).expect("the loader finds the directory");
        for (i, m) in masks.iter().enumerate() {
            assert_eq!(read_mask(&found.path(i)).unwrap(), (m.data.clone(), 3, 2));
        }
        // The files are 8-bit grey with 255 on the object.
        let decoder =
            png::Decoder::new(std::io::BufReader::new(File::open(found.path(0)).unwrap()));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!(
            (info.color_type, info.bit_depth),
            (png::ColorType::Grayscale, png::BitDepth::Eight)
        );
        assert_eq!(&buf[..6], &[0, 255, 0, 0, 255, 255]);
        let json: LabelRecord =
            serde_json::from_slice(&std::fs::read(saved.dir.join("label.json")).unwrap()).unwrap();
        assert_eq!(json, record(2));
        // Nothing but the set and its episode is left in the directory.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn a_second_save_keeps_the_first_set_as_a_backup() {
        let dir = tempfile::tempdir().unwrap();
        let episode = dir.path().join("e.mcap");
        save(&episode, &[mask([1; 6])], &record(1)).unwrap();
        let saved = save(&episode, &[mask([0; 6])], &record(1)).unwrap();
        let backup = saved.backup.expect("a backup");
        assert!(
            backup.to_string_lossy().contains("e.masks.bak-"),
            "{backup:?}"
        );
        assert_eq!(read_mask(&backup.join("000000.png")).unwrap().0, vec![1; 6]);
        assert_eq!(
            read_mask(&saved.dir.join("000000.png")).unwrap().0,
            vec![0; 6]
        );
    }

    #[test]
    fn a_failed_save_leaves_the_previous_set_and_no_temporary_files() {
        let dir = tempfile::tempdir().unwrap();
        let episode = dir.path().join("e.mcap");
        save(&episode, &[mask([1; 6])], &record(1)).unwrap();
        // A mask smaller than its size says cannot be encoded.
        let broken = Mask {
            width: 3,
            height: 2,
            data: vec![1],
        };
        let err = save(&episode, &[mask([0; 6]), broken], &record(2)).unwrap_err();
        assert!(err.to_string().contains("frame 1"), "{err}");
        assert_eq!(
            read_mask(&masks_dir(&episode).join("000000.png"))
                .unwrap()
                .0,
            vec![1; 6]
        );
        let left: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(left, vec![std::ffi::OsString::from("e.masks")]);
    }
}
