//! MP4 video files as LeRobot datasets store camera streams: an H.264 (yuv420p) writer at a
//! constant integer frame rate, and a reader that returns every frame with its timestamp.
//!
//! The muxer and demuxer are written here (ftyp, mdat, then moov with one avc1 track), so the
//! writer streams samples to disk and keeps only the sample tables in memory. The reader decodes
//! H.264 with OpenH264 ([`flowrt_episode::h264`]); any other codec (LeRobot's default AV1, HEVC,
//! VP9, H.264 in a profile OpenH264 lacks) goes through an `ffmpeg` binary on `PATH`.
//!
//! ```no_run
//! use flowrt_learn::video::{Mp4Reader, Mp4Writer};
//! use std::path::Path;
//!
//! let path = Path::new("observation.images.front.mp4");
//! let mut w = Mp4Writer::create(path, 640, 480, 15)?;
//! w.push(&vec![128; 640 * 480 * 3])?;
//! let info = w.finish()?;
//! assert_eq!((info.codec.as_str(), info.frames), ("h264", 1));
//! let mut r = Mp4Reader::open(path)?;
//! while let Some((t_s, frame)) = r.next_frame()? {
//!     assert_eq!((frame.width, frame.height), (640, 480));
//!     let _ = t_s;
//! }
//! # Ok::<(), flowrt_learn::video::VideoFileError>(())
//! ```

use std::collections::VecDeque;
use std::fs::File;
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Stdio};

pub use flowrt_episode::h264::RgbFrame;
use flowrt_episode::h264::{Decoder, Encoder, VideoError, nal_type, nal_units};

/// The fix for a file the native reader cannot decode and no `ffmpeg` is around.
const FFMPEG_FIX: &str = "install ffmpeg (apt install ffmpeg) or re-encode the videos to H.264: \
    ffmpeg -i in.mp4 -c:v libx264 -pix_fmt yuv420p out.mp4";

/// Media timescale ticks per frame: ffmpeg's choice (15360 ticks/s at 15 fps).
const TICKS_PER_FRAME: u32 = 512;

/// Bits per pixel the writer aims at: about 38 dB PSNR on camera-like 640x480 scenes.
const BITS_PER_PIXEL: f64 = 0.25;

/// The largest moov box the reader loads, bytes.
const MAX_MOOV_BYTES: u64 = 512 << 20;

/// A video stream's description, as LeRobot's `info.json` records it.
#[derive(Debug, Clone, PartialEq)]
pub struct VideoInfo {
    /// `h264`, `av1`, `hevc`, `vp9`, ... (ffmpeg's codec names).
    pub codec: String,
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// Frames per second (frames over duration).
    pub fps: f64,
    /// Frame count.
    pub frames: u64,
    /// ffmpeg's pixel format name, e.g. `yuv420p`; `unknown` when neither the stream nor
    /// `ffprobe` says.
    pub pix_fmt: String,
}

/// Why a video file could not be written or read; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum VideoFileError {
    /// The file system refused.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The encoder or decoder refused (bad frame size, corrupt stream).
    #[error("{path}: {source}")]
    Video {
        /// The file.
        path: PathBuf,
        /// Why.
        source: VideoError,
    },
    /// A setting the writer cannot honour.
    #[error("{path}: {detail}")]
    Setting {
        /// The file.
        path: PathBuf,
        /// What and the fix.
        detail: String,
    },
    /// Not an MP4 file, or one cut short or damaged.
    #[error(
        "{path} is not a readable MP4 file: {detail} (truncated or damaged? re-export it, or `ffmpeg -i {path} -c:v libx264 -pix_fmt yuv420p fixed.mp4`)"
    )]
    Malformed {
        /// The file.
        path: PathBuf,
        /// What is wrong where.
        detail: String,
    },
    /// The MP4 holds no video track.
    #[error("{path} has no video track")]
    NoVideoTrack {
        /// The file.
        path: PathBuf,
    },
    /// A codec the native reader lacks and no ffmpeg to fall back on.
    #[error("{path}: video codec {codec} needs ffmpeg, and there is no `ffmpeg` on PATH: {fix}")]
    NeedsFfmpeg {
        /// The file.
        path: PathBuf,
        /// The codec found.
        codec: String,
        /// What to do.
        fix: &'static str,
    },
    /// ffmpeg ran and failed.
    #[error("{path}: ffmpeg could not decode the {codec} stream: {detail}")]
    Ffmpeg {
        /// The file.
        path: PathBuf,
        /// The codec found.
        codec: String,
        /// ffmpeg's stderr, or what went wrong with it.
        detail: String,
    },
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> VideoFileError + '_ {
    move |source| VideoFileError::Io {
        path: path.to_owned(),
        source,
    }
}

fn video_err(path: &Path) -> impl FnOnce(VideoError) -> VideoFileError + '_ {
    move |source| VideoFileError::Video {
        path: path.to_owned(),
        source,
    }
}

/// Writes packed RGB8 frames to an H.264 MP4 at a constant frame rate.
///
/// The file is playable once [`Mp4Writer::finish`] has written the index (moov); a writer
/// dropped before that leaves a file that readers refuse.
pub struct Mp4Writer {
    path: PathBuf,
    file: BufWriter<File>,
    encoder: Encoder,
    width: u32,
    height: u32,
    fps: u32,
    /// Offset of the mdat box header.
    mdat_at: u64,
    /// Where the next sample goes.
    pos: u64,
    access_unit: Vec<u8>,
    sample: Vec<u8>,
    sizes: Vec<u32>,
    offsets: Vec<u64>,
    /// 1-based sample numbers of keyframes.
    sync: Vec<u32>,
    sps: Vec<u8>,
    pps: Vec<u8>,
}

impl Mp4Writer {
    /// An H.264 MP4 at constant `fps` (integer, as LeRobot stores it); yuv420p, a keyframe every
    /// second, about 0.25 bit per pixel.
    pub fn create(path: &Path, width: u32, height: u32, fps: u32) -> Result<Self, VideoFileError> {
        if fps == 0 || fps > 1000 {
            return Err(VideoFileError::Setting {
                path: path.to_owned(),
                detail: format!("fps {fps}: give a frame rate in 1..=1000 frames per second"),
            });
        }
        let pixels_per_s = f64::from(width) * f64::from(height) * f64::from(fps);
        let bitrate_bps = (pixels_per_s * BITS_PER_PIXEL).clamp(100_000.0, 100e6) as u32;
        let mut encoder =
            Encoder::new(width, height, f64::from(fps), bitrate_bps).map_err(video_err(path))?;
        encoder.set_gop(fps).map_err(video_err(path))?;
        let mut file = BufWriter::with_capacity(1 << 20, File::create(path).map_err(io_err(path))?);
        let mut head = Vec::with_capacity(64);
        write_box(&mut head, b"ftyp", |b| {
            b.extend_from_slice(b"isom");
            b.extend_from_slice(&0x200u32.to_be_bytes());
            for brand in [b"isom", b"iso2", b"avc1", b"mp41"] {
                b.extend_from_slice(brand);
            }
        });
        let mdat_at = head.len() as u64;
        // mdat with a 64-bit size, patched by `finish`.
        head.extend_from_slice(&1u32.to_be_bytes());
        head.extend_from_slice(b"mdat");
        head.extend_from_slice(&0u64.to_be_bytes());
        file.write_all(&head).map_err(io_err(path))?;
        Ok(Self {
            path: path.to_owned(),
            file,
            encoder,
            width,
            height,
            fps,
            mdat_at,
            pos: head.len() as u64,
            access_unit: Vec::new(),
            sample: Vec::new(),
            sizes: Vec::new(),
            offsets: Vec::new(),
            sync: Vec::new(),
            sps: Vec::new(),
            pps: Vec::new(),
        })
    }

    /// Encodes and appends one frame, packed RGB8 (`width * height * 3` bytes).
    pub fn push(&mut self, rgb: &[u8]) -> Result<(), VideoFileError> {
        let keyframe = self
            .encoder
            .encode(rgb, false, &mut self.access_unit)
            .map_err(video_err(&self.path))?;
        // Length-prefixed NAL units; SPS and PPS go to avcC (kept in-band only if they change).
        self.sample.clear();
        for nal in nal_units(&self.access_unit) {
            let store = match nal_type(nal) {
                7 if self.sps.is_empty() => Some(&mut self.sps),
                8 if self.pps.is_empty() => Some(&mut self.pps),
                7 if self.sps == nal => continue,
                8 if self.pps == nal => continue,
                9 => continue,
                _ => None,
            };
            if let Some(store) = store {
                store.extend_from_slice(nal);
                continue;
            }
            self.sample
                .extend_from_slice(&(nal.len() as u32).to_be_bytes());
            self.sample.extend_from_slice(nal);
        }
        self.file
            .write_all(&self.sample)
            .map_err(io_err(&self.path))?;
        self.offsets.push(self.pos);
        self.sizes.push(self.sample.len() as u32);
        self.pos += self.sample.len() as u64;
        if keyframe {
            self.sync.push(self.sizes.len() as u32);
        }
        Ok(())
    }

    /// Frames pushed so far.
    pub fn frames(&self) -> u64 {
        self.sizes.len() as u64
    }

    /// Writes the index (moov) and closes the file; it is then playable by ffmpeg, PyAV and
    /// torchcodec. A writer with no frames removes its file and errs.
    pub fn finish(mut self) -> Result<VideoInfo, VideoFileError> {
        if self.sizes.is_empty() || self.sps.len() < 4 || self.pps.is_empty() {
            drop(self.file);
            let _ = std::fs::remove_file(&self.path);
            return Err(VideoFileError::Setting {
                path: self.path,
                detail: "no frames were pushed, so there is no video to write; push at least one"
                    .into(),
            });
        }
        let frames = self.sizes.len() as u64;
        let moov = self.moov().ok_or_else(|| VideoFileError::Setting {
            path: self.path.clone(),
            detail: format!(
                "{frames} frames at {} fps is longer than an MP4 track with 32-bit durations holds; split the video",
                self.fps
            ),
        })?;
        let path = self.path.clone();
        self.file.write_all(&moov).map_err(io_err(&path))?;
        let mdat_size = self.pos - self.mdat_at;
        self.file
            .seek(SeekFrom::Start(self.mdat_at + 8))
            .map_err(io_err(&path))?;
        self.file
            .write_all(&mdat_size.to_be_bytes())
            .map_err(io_err(&path))?;
        let file = self.file.into_inner().map_err(|e| VideoFileError::Io {
            path: path.clone(),
            source: e.into_error(),
        })?;
        file.sync_all().map_err(io_err(&path))?;
        Ok(VideoInfo {
            codec: "h264".into(),
            width: self.width,
            height: self.height,
            fps: f64::from(self.fps),
            frames,
            pix_fmt: "yuv420p".into(),
        })
    }

    /// The moov box; `None` when a duration overflows 32 bits.
    fn moov(&self) -> Option<Vec<u8>> {
        let n = self.sizes.len() as u64;
        let timescale = self.fps.checked_mul(TICKS_PER_FRAME)?;
        let media_duration = u32::try_from(n * u64::from(TICKS_PER_FRAME)).ok()?;
        let movie_duration = u32::try_from(n * 1000 / u64::from(self.fps)).ok()?;
        let (w, h) = (self.width, self.height);
        let large = self
            .offsets
            .last()
            .is_some_and(|&o| o > u64::from(u32::MAX));
        let mut out = Vec::with_capacity(1024 + self.sizes.len() * 16);
        write_box(&mut out, b"moov", |b| {
            write_full_box(b, b"mvhd", 0, 0, |b| {
                put32(b, &[0, 0, 1000, movie_duration, 0x0001_0000]);
                b.extend_from_slice(&0x0100u16.to_be_bytes());
                b.extend_from_slice(&[0; 10]);
                put_matrix(b);
                b.extend_from_slice(&[0; 24]);
                put32(b, &[2]);
            });
            write_box(b, b"trak", |b| {
                write_full_box(b, b"tkhd", 0, 3, |b| {
                    put32(b, &[0, 0, 1, 0, movie_duration, 0, 0]);
                    b.extend_from_slice(&[0; 8]); // layer, alternate group, volume, reserved
                    put_matrix(b);
                    put32(b, &[w << 16, h << 16]);
                });
                write_box(b, b"mdia", |b| {
                    write_full_box(b, b"mdhd", 0, 0, |b| {
                        put32(b, &[0, 0, timescale, media_duration]);
                        b.extend_from_slice(&0x55c4u16.to_be_bytes()); // "und"
                        b.extend_from_slice(&[0; 2]);
                    });
                    write_full_box(b, b"hdlr", 0, 0, |b| {
                        put32(b, &[0]);
                        b.extend_from_slice(b"vide");
                        b.extend_from_slice(&[0; 12]);
                        b.extend_from_slice(b"VideoHandler\0");
                    });
                    write_box(b, b"minf", |b| {
                        write_full_box(b, b"vmhd", 0, 1, |b| b.extend_from_slice(&[0; 8]));
                        write_box(b, b"dinf", |b| {
                            write_full_box(b, b"dref", 0, 0, |b| {
                                put32(b, &[1]);
                                write_full_box(b, b"url ", 0, 1, |_| {});
                            });
                        });
                        write_box(b, b"stbl", |b| self.stbl(b, large));
                    });
                });
            });
        });
        Some(out)
    }

    fn stbl(&self, b: &mut Vec<u8>, large: bool) {
        let n = self.sizes.len() as u32;
        write_full_box(b, b"stsd", 0, 0, |b| {
            put32(b, &[1]);
            write_box(b, b"avc1", |b| {
                b.extend_from_slice(&[0; 6]);
                b.extend_from_slice(&1u16.to_be_bytes()); // data reference index
                b.extend_from_slice(&[0; 16]);
                b.extend_from_slice(&(self.width as u16).to_be_bytes());
                b.extend_from_slice(&(self.height as u16).to_be_bytes());
                put32(b, &[0x0048_0000, 0x0048_0000, 0]);
                b.extend_from_slice(&1u16.to_be_bytes()); // frame count
                let mut name = [0u8; 32];
                let label = b"flowrt OpenH264";
                name[0] = label.len() as u8;
                name[1..=label.len()].copy_from_slice(label);
                b.extend_from_slice(&name);
                b.extend_from_slice(&0x0018u16.to_be_bytes());
                b.extend_from_slice(&0xffffu16.to_be_bytes());
                write_box(b, b"avcC", |b| {
                    b.extend_from_slice(&[1, self.sps[1], self.sps[2], self.sps[3], 0xff, 0xe1]);
                    b.extend_from_slice(&(self.sps.len() as u16).to_be_bytes());
                    b.extend_from_slice(&self.sps);
                    b.push(1);
                    b.extend_from_slice(&(self.pps.len() as u16).to_be_bytes());
                    b.extend_from_slice(&self.pps);
                });
            });
        });
        write_full_box(b, b"stts", 0, 0, |b| put32(b, &[1, n, TICKS_PER_FRAME]));
        write_full_box(b, b"stss", 0, 0, |b| {
            put32(b, &[self.sync.len() as u32]);
            put32(b, &self.sync);
        });
        write_full_box(b, b"stsc", 0, 0, |b| put32(b, &[1, 1, 1, 1]));
        write_full_box(b, b"stsz", 0, 0, |b| {
            put32(b, &[0, n]);
            put32(b, &self.sizes);
        });
        if large {
            write_full_box(b, b"co64", 0, 0, |b| {
                put32(b, &[n]);
                for o in &self.offsets {
                    b.extend_from_slice(&o.to_be_bytes());
                }
            });
        } else {
            write_full_box(b, b"stco", 0, 0, |b| {
                put32(b, &[n]);
                for &o in &self.offsets {
                    b.extend_from_slice(&(o as u32).to_be_bytes());
                }
            });
        }
    }
}

fn write_box(out: &mut Vec<u8>, kind: &[u8; 4], body: impl FnOnce(&mut Vec<u8>)) {
    let start = out.len();
    out.extend_from_slice(&[0; 4]);
    out.extend_from_slice(kind);
    body(out);
    let size = (out.len() - start) as u32;
    out[start..start + 4].copy_from_slice(&size.to_be_bytes());
}

fn write_full_box(
    out: &mut Vec<u8>,
    kind: &[u8; 4],
    version: u8,
    flags: u32,
    body: impl FnOnce(&mut Vec<u8>),
) {
    write_box(out, kind, |b| {
        b.extend_from_slice(&(u32::from(version) << 24 | flags).to_be_bytes());
        body(b);
    });
}

fn put32(out: &mut Vec<u8>, values: &[u32]) {
    for v in values {
        out.extend_from_slice(&v.to_be_bytes());
    }
}

/// The identity transform of mvhd and tkhd.
fn put_matrix(out: &mut Vec<u8>) {
    put32(
        out,
        &[0x0001_0000, 0, 0, 0, 0x0001_0000, 0, 0, 0, 0x4000_0000],
    );
}

/// Reads the frames of an MP4 file's first video track.
pub struct Mp4Reader {
    path: PathBuf,
    info: VideoInfo,
    /// Presentation times of the frames in order, s from the first.
    times_s: Vec<f64>,
    /// Frames returned so far.
    returned: usize,
    source: Source,
}

enum Source {
    Native(Box<Native>),
    Ffmpeg(FfmpegPipe),
}

/// H.264 decoded here: samples to Annex B to OpenH264.
struct Native {
    file: File,
    samples: Vec<Sample>,
    next_sample: usize,
    /// avcC's NAL length field size, bytes (1, 2 or 4).
    length_size: usize,
    /// SPS and PPS from avcC in Annex B, put before every keyframe.
    parameter_sets: Vec<u8>,
    decoder: Decoder,
    read_buf: Vec<u8>,
    annexb: Vec<u8>,
    frame: RgbFrame,
    /// Frames the decoder handed back at the end of the stream.
    flushed: VecDeque<RgbFrame>,
    flushed_done: bool,
}

struct FfmpegPipe {
    child: Child,
    stdout: ChildStdout,
    codec: String,
    frame_bytes: usize,
}

impl Drop for FfmpegPipe {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

#[derive(Debug, Clone, Copy)]
struct Sample {
    offset: u64,
    size: u32,
    sync: bool,
}

impl Mp4Reader {
    /// Opens `path` and reads its index; H.264 (4:2:0, 8 bit) decodes natively, anything else
    /// through `ffmpeg` (an error naming the codec and the fix without one).
    pub fn open(path: &Path) -> Result<Self, VideoFileError> {
        let malformed = |detail: String| VideoFileError::Malformed {
            path: path.to_owned(),
            detail,
        };
        let mut file = File::open(path).map_err(io_err(path))?;
        let file_len = file.metadata().map_err(io_err(path))?.len();
        let moov = read_moov(&mut file, file_len).map_err(malformed)?;
        let track = parse_track(&moov, file_len)
            .map_err(malformed)?
            .ok_or_else(|| VideoFileError::NoVideoTrack {
                path: path.to_owned(),
            })?;
        if let Some(s) = track
            .samples
            .iter()
            .enumerate()
            .find(|(_, s)| s.offset.saturating_add(u64::from(s.size)) > file_len)
        {
            return Err(malformed(format!(
                "sample {} ends at byte {}, past the end of the file ({file_len} bytes)",
                s.0,
                s.1.offset.saturating_add(u64::from(s.1.size))
            )));
        }
        let frames = track.samples.len() as u64;
        let fps = if track.duration_ticks > 0 {
            frames as f64 * f64::from(track.timescale) / track.duration_ticks as f64
        } else {
            0.0
        };
        let mut pts = track.pts_ticks.clone();
        pts.sort_unstable();
        let first = pts.first().copied().unwrap_or(0);
        let times_s = pts
            .iter()
            .map(|&t| (t - first) as f64 / f64::from(track.timescale.max(1)))
            .collect();
        let native =
            track.codec == "h264" && track.avc.as_ref().is_some_and(|a| a.pix_fmt == "yuv420p");
        let pix_fmt = match &track.avc {
            Some(avc) => avc.pix_fmt.clone(),
            None => ffprobe_pix_fmt(path).unwrap_or_else(|| "unknown".into()),
        };
        let info = VideoInfo {
            codec: track.codec.clone(),
            width: track.width,
            height: track.height,
            fps,
            frames,
            pix_fmt,
        };
        let source = if native {
            let avc = track.avc.expect("checked above");
            let mut parameter_sets = Vec::new();
            for ps in avc.sps.iter().chain(&avc.pps) {
                parameter_sets.extend_from_slice(&[0, 0, 0, 1]);
                parameter_sets.extend_from_slice(ps);
            }
            Source::Native(Box::new(Native {
                file,
                samples: track.samples,
                next_sample: 0,
                length_size: avc.length_size,
                parameter_sets,
                decoder: Decoder::new().map_err(video_err(path))?,
                read_buf: Vec::new(),
                annexb: Vec::new(),
                frame: RgbFrame::default(),
                flushed: VecDeque::new(),
                flushed_done: false,
            }))
        } else {
            Source::Ffmpeg(spawn_ffmpeg("ffmpeg", path, &info)?)
        };
        Ok(Self {
            path: path.to_owned(),
            info,
            times_s,
            returned: 0,
            source,
        })
    }

    /// The stream's codec, size, rate, frame count and pixel format.
    pub fn info(&self) -> &VideoInfo {
        &self.info
    }

    /// Every frame in presentation order with its timestamp in seconds from the file's start;
    /// `None` after the last.
    pub fn next_frame(&mut self) -> Result<Option<(f64, RgbFrame)>, VideoFileError> {
        let frame = match &mut self.source {
            Source::Native(n) => n.next(&self.path)?,
            Source::Ffmpeg(p) => p.next(&self.path, &self.info)?,
        };
        let Some(frame) = frame else {
            return Ok(None);
        };
        // A decoder that returns more pictures than samples: time them one frame on.
        let t_s = match self.times_s.get(self.returned) {
            Some(&t) => t,
            None => self.returned as f64 / self.info.fps.max(1e-9),
        };
        self.returned += 1;
        Ok(Some((t_s, frame)))
    }
}

impl Native {
    fn next(&mut self, path: &Path) -> Result<Option<RgbFrame>, VideoFileError> {
        while self.next_sample < self.samples.len() {
            let k = self.next_sample;
            self.next_sample += 1;
            let s = self.samples[k];
            self.read_buf.resize(s.size as usize, 0);
            self.file
                .seek(SeekFrom::Start(s.offset))
                .and_then(|_| self.file.read_exact(&mut self.read_buf))
                .map_err(io_err(path))?;
            self.annexb.clear();
            if s.sync || k == 0 {
                self.annexb.extend_from_slice(&self.parameter_sets);
            }
            to_annexb(&self.read_buf, self.length_size, &mut self.annexb).map_err(|detail| {
                VideoFileError::Malformed {
                    path: path.to_owned(),
                    detail: format!("sample {k} at byte {}: {detail}", s.offset),
                }
            })?;
            if self
                .decoder
                .decode_into(&self.annexb, &mut self.frame)
                .map_err(video_err(path))?
            {
                return Ok(Some(self.frame.clone()));
            }
        }
        if !self.flushed_done {
            self.flushed_done = true;
            self.flushed = self.decoder.flush().map_err(video_err(path))?.into();
        }
        Ok(self.flushed.pop_front())
    }
}

impl FfmpegPipe {
    fn next(&mut self, path: &Path, info: &VideoInfo) -> Result<Option<RgbFrame>, VideoFileError> {
        let mut data = vec![0u8; self.frame_bytes];
        let mut got = 0;
        while got < data.len() {
            match self.stdout.read(&mut data[got..]) {
                Ok(0) => break,
                Ok(n) => got += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(io_err(path)(e)),
            }
        }
        if got == data.len() {
            return Ok(Some(RgbFrame {
                width: info.width,
                height: info.height,
                data,
            }));
        }
        let status = self.child.wait().map_err(io_err(path))?;
        let mut stderr = String::new();
        if let Some(mut e) = self.child.stderr.take() {
            let _ = e.read_to_string(&mut stderr);
        }
        if !status.success() || got != 0 {
            let detail = if stderr.trim().is_empty() {
                format!(
                    "{status}, stopped {got} bytes into a {}-byte frame",
                    data.len()
                )
            } else {
                stderr.trim().chars().take(2000).collect()
            };
            return Err(VideoFileError::Ffmpeg {
                path: path.to_owned(),
                codec: self.codec.clone(),
                detail,
            });
        }
        Ok(None)
    }
}

/// `program` is `ffmpeg` (a parameter so a test can name one that is not there).
fn spawn_ffmpeg(
    program: &str,
    path: &Path,
    info: &VideoInfo,
) -> Result<FfmpegPipe, VideoFileError> {
    let spawned = Command::new(program)
        .args(["-nostdin", "-v", "error", "-noautorotate", "-i"])
        .arg(path)
        .args([
            "-map", "0:v:0", "-vsync", "0", "-f", "rawvideo", "-pix_fmt", "rgb24",
        ])
        // The size the frames are cut at: scale to it should the stream decode to another.
        .args(["-s", &format!("{}x{}", info.width, info.height), "-"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn();
    let mut child = match spawned {
        Ok(c) => c,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(VideoFileError::NeedsFfmpeg {
                path: path.to_owned(),
                codec: info.codec.clone(),
                fix: FFMPEG_FIX,
            });
        }
        Err(e) => return Err(io_err(path)(e)),
    };
    let stdout = child.stdout.take().expect("stdout is piped");
    Ok(FfmpegPipe {
        child,
        stdout,
        codec: info.codec.clone(),
        frame_bytes: info.width as usize * info.height as usize * 3,
    })
}

/// The pixel format `ffprobe` reports for the first video stream, if it runs.
fn ffprobe_pix_fmt(path: &Path) -> Option<String> {
    let out = Command::new("ffprobe")
        .args([
            "-v",
            "error",
            "-select_streams",
            "v:0",
            "-show_entries",
            "stream=pix_fmt",
        ])
        .args(["-of", "default=noprint_wrappers=1:nokey=1"])
        .arg(path)
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .output()
        .ok()?;
    let s = String::from_utf8(out.stdout).ok()?.trim().to_owned();
    (out.status.success() && !s.is_empty()).then_some(s)
}

/// Length-prefixed NAL units to Annex B, appended to `out`.
fn to_annexb(sample: &[u8], length_size: usize, out: &mut Vec<u8>) -> Result<(), String> {
    let mut rest = sample;
    while !rest.is_empty() {
        if rest.len() < length_size {
            return Err(format!(
                "{} stray bytes after the last NAL unit",
                rest.len()
            ));
        }
        let len = rest[..length_size]
            .iter()
            .fold(0usize, |acc, &b| acc << 8 | usize::from(b));
        rest = &rest[length_size..];
        if len > rest.len() {
            return Err(format!(
                "NAL unit of {len} bytes where {} remain",
                rest.len()
            ));
        }
        out.extend_from_slice(&[0, 0, 0, 1]);
        out.extend_from_slice(&rest[..len]);
        rest = &rest[len..];
    }
    Ok(())
}

/// Finds the top-level moov box and reads it whole.
fn read_moov(file: &mut File, file_len: u64) -> Result<Vec<u8>, String> {
    let mut at = 0u64;
    let mut saw_any = false;
    while at + 8 <= file_len {
        let mut head = [0u8; 16];
        let n = if at + 16 <= file_len { 16 } else { 8 };
        file.seek(SeekFrom::Start(at))
            .and_then(|_| file.read_exact(&mut head[..n]))
            .map_err(|e| format!("reading the box header at byte {at}: {e}"))?;
        let kind: [u8; 4] = head[4..8].try_into().expect("4 bytes");
        if !saw_any
            && !matches!(
                &kind,
                b"ftyp" | b"moov" | b"mdat" | b"free" | b"skip" | b"wide"
            )
        {
            return Err(format!(
                "it starts with {:?}, not an ftyp/moov/mdat box",
                String::from_utf8_lossy(&kind)
            ));
        }
        saw_any = true;
        let (size, header) = match u32::from_be_bytes(head[..4].try_into().expect("4 bytes")) {
            0 => (file_len - at, 8),
            1 if n == 16 => (
                u64::from_be_bytes(head[8..16].try_into().expect("8 bytes")),
                16,
            ),
            1 => return Err(format!("box {:?} at byte {at} is cut off", kind_str(&kind))),
            s => (u64::from(s), 8),
        };
        if size < header || at.checked_add(size).is_none_or(|end| end > file_len) {
            return Err(format!(
                "box {} at byte {at} claims {size} bytes; the file has {file_len}",
                kind_str(&kind)
            ));
        }
        if &kind == b"moov" {
            if size > MAX_MOOV_BYTES {
                return Err(format!("moov box of {size} bytes is implausibly large"));
            }
            let mut moov = vec![0u8; (size - header) as usize];
            file.seek(SeekFrom::Start(at + header))
                .and_then(|_| file.read_exact(&mut moov))
                .map_err(|e| format!("reading the moov box: {e}"))?;
            return Ok(moov);
        }
        at += size;
    }
    Err(if saw_any {
        "no moov box (the index): the writer did not finish, or the file is cut short".into()
    } else {
        format!("{file_len} bytes are too few for an MP4 file")
    })
}

fn kind_str(kind: &[u8]) -> String {
    String::from_utf8_lossy(kind).into_owned()
}

/// Bounds-checked big-endian reads over a box body.
struct Cursor<'a> {
    data: &'a [u8],
    at: usize,
    what: &'static str,
}

impl<'a> Cursor<'a> {
    fn new(data: &'a [u8], what: &'static str) -> Self {
        Self { data, at: 0, what }
    }

    fn bytes(&mut self, n: usize) -> Result<&'a [u8], String> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.data.len());
        let Some(end) = end else {
            return Err(format!(
                "{} box is cut short ({} bytes)",
                self.what,
                self.data.len()
            ));
        };
        let b = &self.data[self.at..end];
        self.at = end;
        Ok(b)
    }

    fn u8(&mut self) -> Result<u8, String> {
        Ok(self.bytes(1)?[0])
    }

    fn u16(&mut self) -> Result<u16, String> {
        Ok(u16::from_be_bytes(
            self.bytes(2)?.try_into().expect("2 bytes"),
        ))
    }

    fn u32(&mut self) -> Result<u32, String> {
        Ok(u32::from_be_bytes(
            self.bytes(4)?.try_into().expect("4 bytes"),
        ))
    }

    fn u64(&mut self) -> Result<u64, String> {
        Ok(u64::from_be_bytes(
            self.bytes(8)?.try_into().expect("8 bytes"),
        ))
    }

    /// A table's entry count, checked against the bytes left for `entry_bytes` each.
    fn count(&mut self, entry_bytes: usize) -> Result<usize, String> {
        let n = self.u32()? as usize;
        if n.saturating_mul(entry_bytes) > self.data.len() - self.at {
            return Err(format!(
                "{} box claims {n} entries it has no room for",
                self.what
            ));
        }
        Ok(n)
    }
}

/// The child boxes of a box body: (type, body).
fn children(data: &[u8]) -> impl Iterator<Item = Result<([u8; 4], &[u8]), String>> {
    let mut rest = data;
    std::iter::from_fn(move || {
        if rest.len() < 8 {
            return None;
        }
        let size = u32::from_be_bytes(rest[..4].try_into().expect("4 bytes")) as usize;
        let kind: [u8; 4] = rest[4..8].try_into().expect("4 bytes");
        let (size, header) = match size {
            0 => (rest.len(), 8),
            1 if rest.len() >= 16 => {
                let s = u64::from_be_bytes(rest[8..16].try_into().expect("8 bytes"));
                (usize::try_from(s).unwrap_or(usize::MAX), 16)
            }
            s => (s, 8),
        };
        if size < header || size > rest.len() {
            rest = &[];
            return Some(Err(format!(
                "box {} claims {size} bytes where {} remain",
                kind_str(&kind),
                rest.len()
            )));
        }
        let body = &rest[header..size];
        rest = &rest[size..];
        Some(Ok((kind, body)))
    })
}

fn child<'a>(data: &'a [u8], kind: &[u8; 4]) -> Result<Option<&'a [u8]>, String> {
    for c in children(data) {
        let (k, body) = c?;
        if &k == kind {
            return Ok(Some(body));
        }
    }
    Ok(None)
}

fn need<'a>(data: &'a [u8], kind: &'static [u8; 4], parent: &str) -> Result<&'a [u8], String> {
    child(data, kind)?.ok_or_else(|| format!("{parent} has no {} box", kind_str(kind)))
}

/// The video track's description and sample table.
struct Track {
    codec: String,
    width: u32,
    height: u32,
    timescale: u32,
    duration_ticks: u64,
    samples: Vec<Sample>,
    /// Per sample in decode order.
    pts_ticks: Vec<i64>,
    avc: Option<AvcConfig>,
}

struct AvcConfig {
    length_size: usize,
    sps: Vec<Vec<u8>>,
    pps: Vec<Vec<u8>>,
    pix_fmt: String,
}

/// The first video track of a moov body; `None` when there is none.
fn parse_track(moov: &[u8], file_len: u64) -> Result<Option<Track>, String> {
    if child(moov, b"mvex")?.is_some() {
        return Err(
            "a fragmented MP4 (moof boxes), which this reader does not read; `ffmpeg -i IN -c copy OUT.mp4` makes a plain one"
                .into(),
        );
    }
    for c in children(moov) {
        let (kind, trak) = c?;
        if &kind != b"trak" {
            continue;
        }
        let mdia = need(trak, b"mdia", "trak")?;
        let hdlr = need(mdia, b"hdlr", "mdia")?;
        let mut h = Cursor::new(hdlr, "hdlr");
        h.bytes(8)?;
        if h.bytes(4)? != b"vide" {
            continue;
        }
        return parse_video_trak(mdia, file_len).map(Some);
    }
    Ok(None)
}

fn parse_video_trak(mdia: &[u8], file_len: u64) -> Result<Track, String> {
    let mut m = Cursor::new(need(mdia, b"mdhd", "mdia")?, "mdhd");
    let version = m.u8()?;
    m.bytes(3)?;
    let timescale = if version == 1 {
        m.bytes(16)?;
        m.u32()?
    } else {
        m.bytes(8)?;
        m.u32()?
    };
    if timescale == 0 {
        return Err("mdhd timescale is 0".into());
    }
    let stbl = need(need(mdia, b"minf", "mdia")?, b"stbl", "minf")?;

    // Sample description: codec, coded size, avcC.
    let mut d = Cursor::new(need(stbl, b"stsd", "stbl")?, "stsd");
    d.bytes(4)?;
    if d.u32()? == 0 {
        return Err("stsd has no sample description".into());
    }
    let entry = children(&d.data[d.at..])
        .next()
        .ok_or("stsd has no sample description")??;
    let fourcc = entry.0;
    let mut e = Cursor::new(entry.1, "visual sample entry");
    e.bytes(24)?;
    let width = u32::from(e.u16()?);
    let height = u32::from(e.u16()?);
    e.bytes(50)?;
    let extensions = &e.data[e.at..];
    if width == 0 || height == 0 || width > 8192 || height > 8192 {
        return Err(format!(
            "sample entry size {width}x{height} px is implausible"
        ));
    }
    let codec = match &fourcc {
        b"avc1" | b"avc3" => "h264",
        b"hvc1" | b"hev1" => "hevc",
        b"av01" => "av1",
        b"vp09" => "vp9",
        b"vp08" => "vp8",
        b"mp4v" => "mpeg4",
        b"mjpa" | b"mjpb" | b"jpeg" => "mjpeg",
        other => return unknown_codec_track(other, width, height, timescale, stbl, file_len),
    }
    .to_owned();
    let avc = match &fourcc {
        b"avc1" | b"avc3" => child(extensions, b"avcC")?.map(parse_avcc).transpose()?,
        _ => None,
    };

    let (samples, pts_ticks, duration_ticks) = sample_table(stbl, file_len)?;
    Ok(Track {
        codec,
        width,
        height,
        timescale,
        duration_ticks,
        samples,
        pts_ticks,
        avc,
    })
}

/// A codec we have no name for: ffmpeg may still know it.
fn unknown_codec_track(
    fourcc: &[u8; 4],
    width: u32,
    height: u32,
    timescale: u32,
    stbl: &[u8],
    file_len: u64,
) -> Result<Track, String> {
    let (samples, pts_ticks, duration_ticks) = sample_table(stbl, file_len)?;
    Ok(Track {
        codec: kind_str(fourcc).trim().to_owned(),
        width,
        height,
        timescale,
        duration_ticks,
        samples,
        pts_ticks,
        avc: None,
    })
}

fn parse_avcc(body: &[u8]) -> Result<AvcConfig, String> {
    let mut c = Cursor::new(body, "avcC");
    c.bytes(4)?;
    let length_size = usize::from(c.u8()? & 3) + 1;
    if length_size == 3 {
        return Err("avcC NAL length size of 3 bytes is not allowed".into());
    }
    let mut sets = [Vec::new(), Vec::new()];
    for (i, list) in sets.iter_mut().enumerate() {
        let n = c.u8()? & if i == 0 { 0x1f } else { 0xff };
        for _ in 0..n {
            let len = usize::from(c.u16()?);
            list.push(c.bytes(len)?.to_vec());
        }
    }
    let [sps, pps] = sets;
    if sps.is_empty() || pps.is_empty() {
        return Err("avcC lacks an SPS or PPS".into());
    }
    let pix_fmt = sps_pix_fmt(&sps[0]);
    Ok(AvcConfig {
        length_size,
        sps,
        pps,
        pix_fmt,
    })
}

/// The pixel format an H.264 SPS declares (chroma format and bit depth).
fn sps_pix_fmt(sps: &[u8]) -> String {
    // Remove emulation prevention bytes (00 00 03 -> 00 00).
    let mut rbsp = Vec::with_capacity(sps.len());
    let mut zeros = 0;
    for &b in sps.iter().skip(1) {
        if zeros >= 2 && b == 3 {
            zeros = 0;
            continue;
        }
        zeros = if b == 0 { zeros + 1 } else { 0 };
        rbsp.push(b);
    }
    let Some(&profile) = rbsp.first() else {
        return "unknown".into();
    };
    if !matches!(
        profile,
        100 | 110 | 122 | 244 | 44 | 83 | 86 | 118 | 128 | 138 | 139 | 134 | 135
    ) {
        return "yuv420p".into();
    }
    let mut bits = Bits {
        data: &rbsp,
        at: 24,
    };
    let parsed = (|| {
        bits.ue()?; // seq_parameter_set_id
        let chroma = bits.ue()?;
        if chroma == 3 {
            bits.bit()?;
        }
        let depth = bits.ue()? + 8;
        Some((chroma, depth))
    })();
    match parsed {
        Some((0, 8)) => "gray".into(),
        Some((1, 8)) => "yuv420p".into(),
        Some((2, 8)) => "yuv422p".into(),
        Some((3, 8)) => "yuv444p".into(),
        Some((1, d)) => format!("yuv420p{d}le"),
        Some((2, d)) => format!("yuv422p{d}le"),
        Some((3, d)) => format!("yuv444p{d}le"),
        _ => "unknown".into(),
    }
}

/// An exp-Golomb bit reader.
struct Bits<'a> {
    data: &'a [u8],
    /// Bit offset.
    at: usize,
}

impl Bits<'_> {
    fn bit(&mut self) -> Option<u32> {
        let b = self.data.get(self.at / 8)? >> (7 - self.at % 8) & 1;
        self.at += 1;
        Some(u32::from(b))
    }

    fn ue(&mut self) -> Option<u32> {
        let mut zeros = 0;
        while self.bit()? == 0 {
            zeros += 1;
            if zeros > 31 {
                return None;
            }
        }
        let mut v = 1u64;
        for _ in 0..zeros {
            v = v << 1 | u64::from(self.bit()?);
        }
        u32::try_from(v - 1).ok()
    }
}

/// Samples (offset, size, keyframe) in decode order, their presentation times and the track
/// duration, in media ticks.
fn sample_table(stbl: &[u8], file_len: u64) -> Result<(Vec<Sample>, Vec<i64>, u64), String> {
    let mut z = Cursor::new(need(stbl, b"stsz", "stbl")?, "stsz");
    z.bytes(4)?;
    let constant = z.u32()?;
    let sizes: Vec<u32> = if constant == 0 {
        let n = z.count(4)?;
        (0..n).map(|_| z.u32()).collect::<Result<_, _>>()?
    } else {
        let n = z.u32()? as usize;
        if (n as u64).saturating_mul(u64::from(constant)) > file_len {
            return Err(format!(
                "stsz claims {n} samples of {constant} bytes, more than the file holds"
            ));
        }
        vec![constant; n]
    };
    let n = sizes.len();

    let chunk_offsets: Vec<u64> = if let Some(co) = child(stbl, b"stco")? {
        let mut c = Cursor::new(co, "stco");
        c.bytes(4)?;
        let k = c.count(4)?;
        (0..k)
            .map(|_| c.u32().map(u64::from))
            .collect::<Result<_, _>>()?
    } else if let Some(co) = child(stbl, b"co64")? {
        let mut c = Cursor::new(co, "co64");
        c.bytes(4)?;
        let k = c.count(8)?;
        (0..k).map(|_| c.u64()).collect::<Result<_, _>>()?
    } else {
        return Err("stbl has no stco or co64 box".into());
    };

    let mut c = Cursor::new(need(stbl, b"stsc", "stbl")?, "stsc");
    c.bytes(4)?;
    let k = c.count(12)?;
    let mut stsc = Vec::with_capacity(k);
    for _ in 0..k {
        let first_chunk = c.u32()?;
        let per_chunk = c.u32()?;
        c.u32()?;
        stsc.push((first_chunk, per_chunk));
    }
    let mut samples = Vec::with_capacity(n);
    'chunks: for (ci, &chunk_offset) in chunk_offsets.iter().enumerate() {
        let chunk = ci as u64 + 1;
        let per_chunk = stsc
            .iter()
            .rev()
            .find(|(first, _)| u64::from(*first) <= chunk)
            .map_or(0, |e| e.1);
        let mut offset = chunk_offset;
        for _ in 0..per_chunk {
            if samples.len() == n {
                break 'chunks;
            }
            let size = sizes[samples.len()];
            samples.push(Sample {
                offset,
                size,
                sync: true,
            });
            offset = offset.saturating_add(u64::from(size));
        }
    }
    if samples.len() < n {
        return Err(format!(
            "the chunk tables place {} of {n} samples",
            samples.len()
        ));
    }

    if let Some(ss) = child(stbl, b"stss")? {
        let mut c = Cursor::new(ss, "stss");
        c.bytes(4)?;
        let k = c.count(4)?;
        for s in &mut samples {
            s.sync = false;
        }
        for _ in 0..k {
            let i = c.u32()? as usize;
            if let Some(s) = i.checked_sub(1).and_then(|i| samples.get_mut(i)) {
                s.sync = true;
            }
        }
    }

    let mut c = Cursor::new(need(stbl, b"stts", "stbl")?, "stts");
    c.bytes(4)?;
    let k = c.count(8)?;
    let mut dts = Vec::with_capacity(n);
    let mut t = 0i64;
    for _ in 0..k {
        let count = c.u32()?;
        let delta = c.u32()?;
        for _ in 0..count {
            if dts.len() == n {
                break;
            }
            dts.push(t);
            t += i64::from(delta);
        }
    }
    if dts.len() < n {
        return Err(format!("stts times {} of {n} samples", dts.len()));
    }
    let duration_ticks = t.max(0) as u64;
    let mut pts = dts;
    if let Some(ct) = child(stbl, b"ctts")? {
        let mut c = Cursor::new(ct, "ctts");
        c.bytes(4)?;
        let k = c.count(8)?;
        let mut i = 0;
        for _ in 0..k {
            let count = c.u32()?;
            // Version 0 offsets are unsigned, version 1 signed; negative ones appear only in v1
            // and no v0 offset reaches 2^31 ticks, so reading both as i32 is right.
            let offset = i64::from(c.u32()? as i32);
            for _ in 0..count {
                let Some(p) = pts.get_mut(i) else { break };
                *p += offset;
                i += 1;
            }
        }
    }
    Ok((samples, pts, duration_ticks))
}

#[cfg(test)]
mod tests {
    use super::*;
    use flowrt_episode::h264::psnr_db;

    /// A camera-like scene: smooth shading, a textured floor and two moving objects.
    pub(crate) fn scene(w: u32, h: u32, k: u32) -> Vec<u8> {
        let mut rgb = Vec::with_capacity((w * h * 3) as usize);
        let (cx, cy) = (
            (w / 4 + k * 5 % (w / 2)) as f32,
            (h / 3) as f32 + 20.0 * (k as f32 * 0.2).sin(),
        );
        let r = h as f32 / 8.0;
        for y in 0..h {
            for x in 0..w {
                let (xf, yf) = (x as f32, y as f32);
                let mut px = if y > h * 3 / 5 {
                    // floor: a soft checker with fine texture
                    let c = ((x / 24 + y / 24) % 2) as f32;
                    let t = ((xf * 0.7).sin() * (yf * 0.9).cos()) * 12.0;
                    [
                        120.0 + 40.0 * c + t,
                        100.0 + 30.0 * c + t,
                        80.0 + 20.0 * c + t,
                    ]
                } else {
                    // wall: a gradient
                    [
                        60.0 + 120.0 * xf / w as f32,
                        90.0 + 60.0 * yf / h as f32,
                        160.0 - 50.0 * xf / w as f32,
                    ]
                };
                let d = ((xf - cx).powi(2) + (yf - cy).powi(2)).sqrt();
                if d < r {
                    let shade = 1.0 - 0.5 * d / r;
                    px = [220.0 * shade, 60.0 * shade, 40.0 * shade];
                }
                let bx = (w as f32 * 0.75 - k as f32 * 2.0, h as f32 * 0.55);
                if (xf - bx.0).abs() < w as f32 / 12.0 && (yf - bx.1).abs() < h as f32 / 10.0 {
                    px = [40.0, 170.0, 90.0];
                }
                rgb.extend(px.iter().map(|v| v.clamp(0.0, 255.0) as u8));
            }
        }
        rgb
    }

    fn write(path: &Path, w: u32, h: u32, fps: u32, n: u32) -> (VideoInfo, Vec<Vec<u8>>) {
        let frames: Vec<Vec<u8>> = (0..n).map(|k| scene(w, h, k)).collect();
        let mut wr = Mp4Writer::create(path, w, h, fps).unwrap();
        for f in &frames {
            wr.push(f).unwrap();
        }
        assert_eq!(wr.frames(), u64::from(n));
        (wr.finish().unwrap(), frames)
    }

    fn read_all(path: &Path) -> (VideoInfo, Vec<(f64, RgbFrame)>) {
        let mut r = Mp4Reader::open(path).unwrap();
        let mut out = Vec::new();
        while let Some(f) = r.next_frame().unwrap() {
            out.push(f);
        }
        (r.info().clone(), out)
    }

    #[test]
    fn writes_and_reads_back_45_frames_at_15_fps() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cam.mp4");
        let (w, h) = (320, 240);
        let (written, frames) = write(&path, w, h, 15, 45);
        let (info, read) = read_all(&path);
        assert_eq!(info, written);
        assert_eq!(
            (
                info.codec.as_str(),
                info.width,
                info.height,
                info.frames,
                info.pix_fmt.as_str()
            ),
            ("h264", w, h, 45, "yuv420p")
        );
        assert_eq!(info.fps, 15.0);
        assert_eq!(read.len(), 45);
        let mut mean = 0.0;
        for (k, ((t, f), src)) in read.iter().zip(&frames).enumerate() {
            assert!((t - k as f64 / 15.0).abs() < 1e-9, "frame {k} at {t} s");
            assert_eq!((f.width, f.height), (w, h));
            mean += psnr_db(src, &f.data) / 45.0;
        }
        eprintln!(
            "{w}x{h} 15 fps: mean PSNR {mean:.2} dB, {} bytes/frame",
            std::fs::metadata(&path).unwrap().len() / 45
        );
        assert!(mean > 35.0, "mean PSNR {mean:.2} dB");
    }

    #[test]
    fn keyframe_every_second() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cam.mp4");
        write(&path, 64, 48, 10, 25);
        let r = Mp4Reader::open(&path).unwrap();
        let Source::Native(n) = &r.source else {
            panic!("H.264 reads natively")
        };
        let sync: Vec<usize> = (0..25).filter(|&i| n.samples[i].sync).collect();
        assert_eq!(sync, [0, 10, 20]);
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        let dir = tempfile::tempdir().unwrap();
        let good = dir.path().join("good.mp4");
        write(&good, 64, 48, 15, 8);
        let bytes = std::fs::read(&good).unwrap();
        let bad = dir.path().join("bad.mp4");
        let reads = |b: &[u8]| -> bool {
            std::fs::write(&bad, b).unwrap();
            match Mp4Reader::open(&bad) {
                Err(e) => {
                    assert!(e.to_string().contains("bad.mp4"), "{e}");
                    false
                }
                Ok(mut r) => {
                    while let Ok(Some(_)) = r.next_frame() {}
                    true
                }
            }
        };
        // Every truncation: the moov is at the end, so all but the whole file are refused.
        for cut in 0..bytes.len() {
            assert!(!reads(&bytes[..cut]), "cut at {cut} opened");
        }
        assert!(reads(&bytes));
        // Flipped bytes anywhere (header, samples, index) and box sizes pointing off the end.
        let mut rng = 0x2545_f491_4f6c_dd1du64;
        for _ in 0..400 {
            let mut b = bytes.clone();
            for _ in 0..4 {
                rng ^= rng << 13;
                rng ^= rng >> 7;
                rng ^= rng << 17;
                let i = (rng % b.len() as u64) as usize;
                b[i] ^= (rng >> 40) as u8 | 1;
            }
            reads(&b);
        }
        let moov = bytes.windows(4).position(|w| w == b"moov").unwrap();
        for at in (moov - 4..bytes.len() - 4).step_by(3) {
            let mut b = bytes.clone();
            b[at..at + 4].copy_from_slice(&u32::MAX.to_be_bytes());
            reads(&b);
        }
        let e = Mp4Reader::open(&dir.path().join("missing.mp4"))
            .err()
            .unwrap();
        assert!(matches!(e, VideoFileError::Io { .. }), "{e}");
        std::fs::write(&bad, b"not a video at all, just some text").unwrap();
        let e = Mp4Reader::open(&bad).err().unwrap();
        assert!(e.to_string().contains("not a readable MP4"), "{e}");
    }

    #[test]
    fn writer_refuses_bad_settings_and_frames() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.mp4");
        assert!(Mp4Writer::create(&p, 64, 48, 0).is_err());
        assert!(Mp4Writer::create(&p, 63, 48, 15).is_err());
        let mut w = Mp4Writer::create(&p, 64, 48, 15).unwrap();
        let e = w.push(&[0; 10]).err().unwrap();
        assert!(e.to_string().contains("x.mp4"), "{e}");
        assert_eq!(w.frames(), 0);
        assert!(w.finish().is_err());
        assert!(!p.exists(), "an empty writer removes its file");
    }

    #[test]
    fn parses_sps_pixel_formats() {
        // Baseline (66) is always 4:2:0; High (100) with chroma_format_idc 1, 8 bit.
        assert_eq!(sps_pix_fmt(&[0x67, 66, 0xc0, 30, 0xff]), "yuv420p");
        // High: sps_id ue(0)='1', chroma ue(1)='010', depth ue(0)='1' -> 1010 1...
        assert_eq!(sps_pix_fmt(&[0x67, 100, 0, 30, 0b1010_1100]), "yuv420p");
        // High 4:4:4: chroma ue(3)='00100', separate plane '0', depth ue(0)='1'
        assert_eq!(sps_pix_fmt(&[0x67, 244, 0, 30, 0b1001_0001, 0]), "yuv444p");
        assert_eq!(sps_pix_fmt(&[0x67]), "unknown");
    }

    /// A file from ffmpeg (when installed): H.264 with B-frames natively, AV1 through ffmpeg.
    #[test]
    fn reads_files_from_ffmpeg() {
        if Command::new("ffmpeg").arg("-version").output().is_err() {
            eprintln!("no ffmpeg on PATH: skipped");
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        let (w, h, n) = (160u32, 96u32, 30u32);
        let raw = dir.path().join("in.rgb");
        let frames: Vec<Vec<u8>> = (0..n).map(|k| scene(w, h, k)).collect();
        std::fs::write(&raw, frames.concat()).unwrap();
        for (codec, args) in [
            ("h264", &["-c:v", "libx264", "-crf", "18", "-g", "10"][..]),
            ("av1", &["-c:v", "libsvtav1", "-crf", "30", "-g", "2"][..]),
            (
                "hevc",
                &[
                    "-c:v",
                    "libx265",
                    "-crf",
                    "18",
                    "-x265-params",
                    "log-level=none",
                ][..],
            ),
        ] {
            let out = dir.path().join(format!("{codec}.mp4"));
            let ok = Command::new("ffmpeg")
                .args(["-v", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24"])
                .args(["-s", &format!("{w}x{h}"), "-r", "15", "-i"])
                .arg(&raw)
                .args(args)
                .args(["-pix_fmt", "yuv420p"])
                .arg(&out)
                .status()
                .unwrap();
            if !ok.success() {
                eprintln!("ffmpeg has no encoder for {codec}: skipped");
                continue;
            }
            let (info, read) = read_all(&out);
            assert_eq!(info.codec, codec);
            assert_eq!((info.width, info.height, info.frames), (w, h, u64::from(n)));
            assert_eq!(info.pix_fmt, "yuv420p");
            assert!((info.fps - 15.0).abs() < 1e-6, "{codec}: {} fps", info.fps);
            assert_eq!(read.len(), n as usize, "{codec}");
            let mut mean = 0.0;
            for (k, ((t, f), src)) in read.iter().zip(&frames).enumerate() {
                assert!(
                    (t - k as f64 / 15.0).abs() < 1e-6,
                    "{codec} frame {k} at {t} s"
                );
                mean += psnr_db(src, &f.data) / f64::from(n);
            }
            eprintln!("{codec} from ffmpeg: mean PSNR {mean:.1} dB");
            assert!(
                mean > 30.0,
                "{codec}: mean PSNR {mean:.1} dB (frames out of order?)"
            );
        }
    }

    /// With no ffmpeg on PATH, a non-H.264 file is refused with the codec and the fix.
    #[test]
    fn other_codecs_without_ffmpeg_name_the_fix() {
        let info = VideoInfo {
            codec: "av1".into(),
            width: 2,
            height: 2,
            fps: 1.0,
            frames: 1,
            pix_fmt: "unknown".into(),
        };
        let e = spawn_ffmpeg("flowrt-test-no-such-ffmpeg", Path::new("ep.mp4"), &info)
            .err()
            .unwrap();
        assert!(matches!(e, VideoFileError::NeedsFfmpeg { .. }), "{e}");
        let s = e.to_string();
        assert!(
            s.contains("ep.mp4") && s.contains("av1") && s.contains("apt install ffmpeg"),
            "{s}"
        );
        assert!(s.contains("libx264"), "{s}");
    }

    /// Writes `cam.mp4` (45 frames, 320x240, 15 fps) and its source frames `cam.rgb` into
    /// `$FLOWRT_MP4_OUT` for an independent reader:
    /// `python/tests/check_mp4.py DIR/cam.mp4 320 240 15 45 DIR/cam.rgb`.
    #[test]
    #[ignore = "writes files for python/tests/check_mp4.py"]
    fn writes_a_file_for_pyav() {
        let Some(dir) = std::env::var_os("FLOWRT_MP4_OUT") else {
            eprintln!("set FLOWRT_MP4_OUT to a directory");
            return;
        };
        let dir = PathBuf::from(dir);
        let (_, frames) = write(&dir.join("cam.mp4"), 320, 240, 15, 45);
        std::fs::write(dir.join("cam.rgb"), frames.concat()).unwrap();
    }

    /// `cargo test --release -p flowrt-learn --lib video -- --ignored --nocapture`
    #[test]
    #[ignore = "quality and cost printout"]
    fn quality_640x480() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cam.mp4");
        let (w, h, n) = (640, 480, 100);
        let frames: Vec<Vec<u8>> = (0..n).map(|k| scene(w, h, k)).collect();
        let mut wr = Mp4Writer::create(&path, w, h, 30).unwrap();
        let t = std::time::Instant::now();
        for f in &frames {
            wr.push(f).unwrap();
        }
        let enc_ms = t.elapsed().as_secs_f64() * 1e3 / f64::from(n);
        wr.finish().unwrap();
        let t = std::time::Instant::now();
        let (_, read) = read_all(&path);
        let dec_ms = t.elapsed().as_secs_f64() * 1e3 / f64::from(n);
        let mean: f64 = read
            .iter()
            .zip(&frames)
            .map(|((_, f), s)| psnr_db(s, &f.data))
            .sum::<f64>()
            / f64::from(n);
        eprintln!(
            "640x480 30 fps: encode {enc_ms:.1} ms/frame, read+decode {dec_ms:.1} ms/frame, {} bytes/frame, mean PSNR {mean:.2} dB",
            std::fs::metadata(&path).unwrap().len() / u64::from(n)
        );
    }
}
