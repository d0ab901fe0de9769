//! `[rt.<service>]`: real-time scheduling of each process, and `[recorder]`, `[bus]`.

use serde::Serialize;

use crate::reader::{Reader, Section};

/// Real-time settings of one service.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RtService {
    /// SCHED_FIFO priority 1..=99; 0 keeps the normal scheduler.
    pub priority: u32,
    /// CPUs to pin the process to (empty: no pinning).
    pub cpus: Vec<u64>,
    /// Lock all memory (mlockall) so no page fault can stall the loop.
    pub mlock: bool,
    /// Refuse to start when the settings cannot be applied; false runs on with a warning (a
    /// laptop or CI without RT privileges).
    pub required: bool,
}

impl RtService {
    /// Reads one `[rt.<service>]` with that service's defaults.
    fn read(r: &mut Reader<'_>, priority: u32, mlock: bool, required: bool) -> Self {
        Self {
            priority: r.uint("priority", u64::from(priority), 0..=99) as u32,
            cpus: r.uints("cpus", 0..=1023),
            mlock: r.boolean("mlock", mlock),
            required: r.boolean("required", required),
        }
    }
}

/// `[rt]`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Rt {
    /// flowrt-servo.
    pub servo: RtService,
    /// flowrt-camera.
    pub camera: RtService,
    /// flowrt-predictor.
    pub predictor: RtService,
    /// flowrt-policy.
    pub policy: RtService,
    /// flowrt-recorder.
    pub recorder: RtService,
    /// flowrt-live.
    pub live: RtService,
    /// flowrt-ursim.
    pub ursim: RtService,
}

impl Section for Rt {
    fn read(r: &mut Reader<'_>) -> Self {
        // The servo is the one hard-real-time process: it refuses to run without its guarantees
        // unless told otherwise. The others run best-effort by default.
        Self {
            servo: r.section_with("servo", |r| RtService::read(r, 80, true, true)),
            camera: r.section_with("camera", |r| RtService::read(r, 50, false, false)),
            predictor: r.section_with("predictor", |r| RtService::read(r, 0, false, false)),
            policy: r.section_with("policy", |r| RtService::read(r, 0, false, false)),
            recorder: r.section_with("recorder", |r| RtService::read(r, 0, false, false)),
            live: r.section_with("live", |r| RtService::read(r, 0, false, false)),
            ursim: r.section_with("ursim", |r| RtService::read(r, 0, false, false)),
        }
    }
}

impl Rt {
    /// The settings of the service whose key under `[rt]` is `name`.
    pub fn service(&self, name: &str) -> Option<&RtService> {
        match name {
            "servo" => Some(&self.servo),
            _ => self
                .others()
                .into_iter()
                .find(|(n, _)| *n == name)
                .map(|(_, s)| s),
        }
    }

    /// Every service but the servo, with its name.
    pub fn others(&self) -> [(&'static str, &RtService); 6] {
        [
            ("camera", &self.camera),
            ("predictor", &self.predictor),
            ("policy", &self.policy),
            ("recorder", &self.recorder),
            ("live", &self.live),
            ("ursim", &self.ursim),
        ]
    }
}

/// `[recorder]`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Recorder {
    /// Directory of the MCAP episodes.
    pub directory: String,
    /// Whether `flowrt up` starts the recorder.
    pub enabled: bool,
    /// Record every Nth camera frame (1: all; raw 640x480 views at 30 Hz are 55 MB/s).
    pub frame_every: u32,
    /// Chunk compression of the MCAP file.
    pub compression: Compression,
    /// Uncompressed size of an MCAP chunk, KiB.
    pub chunk_kib: u32,
    /// The open chunk is closed and handed to the OS at least this often, ms: what a killed
    /// recorder can lose, whatever the chunk size.
    pub flush_ms: f64,
    /// Start a new episode file after this long, s (0: one episode per recorder run); `timed`
    /// episodes only.
    pub episode_s: f64,
    /// Who decides where episodes start and end.
    pub episodes: Episodes,
    /// How `/frames/agent` is recorded.
    pub agent: CameraEncoding,
    /// How `/frames/hand` is recorded.
    pub hand: CameraEncoding,
    /// JPEG quality of `jpeg` cameras, 1..=100.
    pub jpeg_quality: u8,
    /// Target bit rate of each `h264` camera, kbit/s.
    pub h264_kbps: u32,
    /// A keyframe (IDR with SPS/PPS) at least this often in an `h264` camera, s: how far back a
    /// seek in Foxglove (or a reader starting mid-file) decodes from.
    pub h264_keyframe_s: f64,
    /// Rate of the `/tf` FrameTransforms (TCP measured and commanded) decimated from the 500 Hz
    /// robot state, Hz (0: no `/tf`).
    pub tf_hz: f64,
}

/// How a camera's frames are recorded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum CameraEncoding {
    /// `foxglove.RawImage` rgb8: lossless, what training data wants (55 MB/s for two 640x480
    /// views at 30 Hz).
    Raw,
    /// `foxglove.CompressedImage` JPEG, every frame on its own.
    Jpeg,
    /// `foxglove.CompressedVideo` H.264 (Annex B, one frame per message, keyframes carry
    /// SPS/PPS): the smallest.
    H264,
}
impl crate::Choice for CameraEncoding {
    const CHOICES: &'static [(&'static str, Self)] = &[
        ("raw", CameraEncoding::Raw),
        ("jpeg", CameraEncoding::Jpeg),
        ("h264", CameraEncoding::H264),
    ];
}

/// Who decides where the recorder's episodes start and end.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Episodes {
    /// The recorder: one file from start to stop, or one per `episode_s`.
    Timed,
    /// Commands on `recorder/control` (`flowrt teleop`, `flowrt record`); nothing is written
    /// between a stop and the next start.
    Commanded,
}
impl crate::Choice for Episodes {
    const CHOICES: &'static [(&'static str, Self)] = &[
        ("timed", Episodes::Timed),
        ("commanded", Episodes::Commanded),
    ];
}

/// MCAP chunk compression.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Compression {
    /// lz4: fast, what a live recorder wants.
    Lz4,
    /// zstd: smaller, slower.
    Zstd,
    /// None.
    None,
}
impl crate::Choice for Compression {
    const CHOICES: &'static [(&'static str, Self)] = &[
        ("lz4", Compression::Lz4),
        ("zstd", Compression::Zstd),
        ("none", Compression::None),
    ];
}

impl Section for Recorder {
    fn read(r: &mut Reader<'_>) -> Self {
        Self {
            directory: r.string("directory", "recordings", true),
            enabled: r.boolean("enabled", true),
            frame_every: r.uint("frame_every", 3, 1..=1000) as u32,
            compression: r.choice("compression", Compression::Lz4),
            chunk_kib: r.uint("chunk_kib", 4096, 16..=1 << 20) as u32,
            flush_ms: r.float("flush_ms", 500.0, 10.0..=60_000.0),
            episode_s: r.float("episode_s", 0.0, 0.0..=86_400.0),
            episodes: r.choice("episodes", Episodes::Timed),
            agent: r.choice("agent", CameraEncoding::Raw),
            hand: r.choice("hand", CameraEncoding::Raw),
            jpeg_quality: r.uint("jpeg_quality", 90, 1..=100) as u8,
            h264_kbps: r.uint("h264_kbps", 4000, 10..=1_000_000) as u32,
            h264_keyframe_s: r.float("h264_keyframe_s", 1.0, 0.01..=600.0),
            tf_hz: r.float("tf_hz", 50.0, 0.0..=500.0),
        }
    }
}

/// `[bus]`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Bus {
    /// Prefix of every topic, so deployments (and tests) on one host stay apart.
    pub namespace: String,
}

impl Section for Bus {
    fn read(r: &mut Reader<'_>) -> Self {
        let namespace = r.string("namespace", "flowrt", true);
        if !namespace
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "_-".contains(c))
        {
            r.problem(
                "namespace",
                Some(&toml::Value::String(namespace.clone())),
                "may hold only ASCII letters, digits, '_' and '-'",
            );
        }
        Self { namespace }
    }
}

#[cfg(test)]
mod tests {
    use crate::{Config, rt::Compression};

    #[test]
    fn recorder_keys_have_defaults_and_ranges() {
        let cfg = Config::default();
        assert_eq!(
            (cfg.recorder.frame_every, cfg.recorder.compression),
            (3, Compression::Lz4)
        );
        let e = Config::from_toml_str(
            "[recorder]\nframe_every = 0\ncompression = \"gzip\"\n",
            "t.toml",
        )
        .unwrap_err();
        let keys: Vec<&str> = e.problems.iter().map(|p| p.key.as_str()).collect();
        assert_eq!(keys, ["recorder.frame_every", "recorder.compression"]);
    }

    #[test]
    fn cameras_record_raw_unless_told_and_encodings_are_checked() {
        use crate::rt::CameraEncoding;
        let cfg = Config::default();
        assert_eq!(
            (cfg.recorder.agent, cfg.recorder.hand, cfg.recorder.tf_hz),
            (CameraEncoding::Raw, CameraEncoding::Raw, 50.0)
        );
        let cfg = Config::from_toml_str(
            "[recorder]\nagent = \"h264\"\nhand = \"jpeg\"\njpeg_quality = 75\n",
            "t.toml",
        )
        .unwrap();
        assert_eq!(
            (
                cfg.recorder.agent,
                cfg.recorder.hand,
                cfg.recorder.jpeg_quality
            ),
            (CameraEncoding::H264, CameraEncoding::Jpeg, 75)
        );
        let e = Config::from_toml_str(
            "[recorder]\nagent = \"png\"\njpeg_quality = 0\ntf_hz = 501\n",
            "t.toml",
        )
        .unwrap_err();
        let keys: Vec<&str> = e.problems.iter().map(|p| p.key.as_str()).collect();
        assert_eq!(
            keys,
            ["recorder.agent", "recorder.jpeg_quality", "recorder.tf_hz"]
        );
    }

    #[test]
    fn an_h264_camera_needs_an_even_size() {
        let e = Config::from_toml_str(
            "[cameras.hand]\nwidth = 321\n[recorder]\nhand = \"h264\"\n",
            "t.toml",
        )
        .unwrap_err();
        let text = e.to_string();
        assert!(
            text.contains("cameras.hand.width") && text.contains("h264"),
            "{text}"
        );
        // The same size recorded raw or as JPEG is fine.
        Config::from_toml_str(
            "[cameras.hand]\nwidth = 321\n[recorder]\nhand = \"jpeg\"\n",
            "t.toml",
        )
        .unwrap();
    }
}
