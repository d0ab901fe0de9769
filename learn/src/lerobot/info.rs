//! `meta/info.json` of a LeRobot v3.0 dataset: the format's constants and path templates
//! (lerobot's `datasets/utils.py`), the features, and flowrt's own block of conventions.
//!
//! The keys are those lerobot 0.4's `create_empty_dataset_info` writes and 0.6's `DatasetInfo`
//! declares; 0.6 ignores (with a warning) keys it does not know, 0.4 keeps them, so flowrt's
//! conventions ride along under `"flowrt"`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::ser::SerializeMap;
use serde::{Deserialize, Serialize, Serializer};
use serde_json::Value;

use super::LeRobotError;

/// The format version lerobot checks before reading anything else.
pub const CODEBASE_VERSION: &str = "v3.0";
/// Files per `chunk-XXX` directory.
pub const CHUNKS_SIZE: u64 = 1000;
/// A data parquet file's size at which lerobot starts the next one, MB.
pub const DATA_FILES_SIZE_IN_MB: u64 = 100;
/// A video file's size at which lerobot starts the next one, MB.
pub const VIDEO_FILES_SIZE_IN_MB: u64 = 200;
/// `info.json`'s `data_path`.
pub const DATA_PATH: &str = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet";
/// `info.json`'s `video_path`.
pub const VIDEO_PATH: &str = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4";
pub const INFO_PATH: &str = "meta/info.json";
pub const STATS_PATH: &str = "meta/stats.json";
pub const TASKS_PATH: &str = "meta/tasks.parquet";

/// `chunk-XXX/file-XXX`, lerobot's `CHUNK_FILE_PATTERN`.
pub fn chunk_file(chunk: u64, file: u64) -> String {
    format!("chunk-{chunk:03}/file-{file:03}")
}

/// A data file, relative to the root.
pub fn data_file(chunk: u64, file: u64) -> PathBuf {
    PathBuf::from(format!("data/{}.parquet", chunk_file(chunk, file)))
}

/// An episodes-metadata file, relative to the root.
pub fn episodes_file(chunk: u64, file: u64) -> PathBuf {
    PathBuf::from(format!("meta/episodes/{}.parquet", chunk_file(chunk, file)))
}

/// A video file of `key`, relative to the root.
pub fn video_file(key: &str, chunk: u64, file: u64) -> PathBuf {
    PathBuf::from(format!("videos/{key}/{}.mp4", chunk_file(chunk, file)))
}

/// Fills lerobot's `{name:03d}`-style template (`data_path`, `video_path`) with `values`.
pub fn fill_template(template: &str, values: &[(&str, &str, u64)]) -> String {
    let mut out = template.to_owned();
    for (name, text, number) in values {
        out = out.replace(&format!("{{{name}}}"), text);
        out = out.replace(&format!("{{{name}:03d}}"), &format!("{number:03}"));
    }
    out
}

/// One feature: dtype (`float32`, `int64`, `video`, ...), shape and names.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Feature {
    pub dtype: String,
    pub shape: Vec<usize>,
    /// A list of names, a dict of them (older datasets), or null.
    #[serde(default)]
    pub names: Value,
    /// A video's stream (`video.height`, `video.codec`, ...).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub info: Option<Value>,
}

impl Feature {
    /// A scalar column (`timestamp`, the indices).
    pub fn scalar(dtype: &str) -> Self {
        Self {
            dtype: dtype.to_owned(),
            shape: vec![1],
            names: Value::Null,
            info: None,
        }
    }

    /// A float32 vector with a name per element.
    pub fn vector(names: &[&str]) -> Self {
        Self {
            dtype: "float32".to_owned(),
            shape: vec![names.len()],
            names: Value::from(names.to_vec()),
            info: None,
        }
    }

    /// A camera stream, (height, width, 3), with its video's description.
    pub fn video(height: u32, width: u32, stream: &VideoStream) -> Self {
        Self {
            dtype: "video".to_owned(),
            shape: vec![height as usize, width as usize, 3],
            names: Value::from(vec!["height", "width", "channels"]),
            info: Some(stream.to_json()),
        }
    }

    /// `dtype [shape]`, for messages.
    pub fn describe(&self) -> String {
        let dims: Vec<String> = self.shape.iter().map(usize::to_string).collect();
        format!("{} [{}]", self.dtype, dims.join(", "))
    }

    /// The element names of a vector feature, where they are a plain list.
    pub fn name_list(&self) -> Option<Vec<String>> {
        let list = match &self.names {
            Value::Array(a) => a,
            // {"motors": [...]}, as v2 datasets have them.
            Value::Object(o) if o.len() == 1 => o.values().next()?.as_array()?,
            _ => return None,
        };
        list.iter().map(|v| v.as_str().map(str::to_owned)).collect()
    }
}

/// A video stream as lerobot's `get_video_info` describes it.
#[derive(Debug, Clone, PartialEq)]
pub struct VideoStream {
    pub height: u32,
    pub width: u32,
    /// ffmpeg's canonical name (`h264`, `av1`).
    pub codec: String,
    pub pix_fmt: String,
    pub fps: u32,
}

impl VideoStream {
    fn to_json(&self) -> Value {
        serde_json::json!({
            "video.height": self.height,
            "video.width": self.width,
            "video.codec": self.codec,
            "video.pix_fmt": self.pix_fmt,
            "video.is_depth_map": false,
            "video.fps": self.fps,
            "video.channels": 3,
            "has_audio": false,
        })
    }
}

/// Features in the order they were added (lerobot writes them so; readers do not care).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Features(pub Vec<(String, Feature)>);

impl Features {
    /// The feature `key`.
    pub fn get(&self, key: &str) -> Option<&Feature> {
        self.0.iter().find(|(k, _)| k == key).map(|(_, f)| f)
    }

    /// Adds (or replaces) `key`.
    pub fn insert(&mut self, key: &str, feature: Feature) {
        match self.0.iter_mut().find(|(k, _)| k == key) {
            Some(slot) => slot.1 = feature,
            None => self.0.push((key.to_owned(), feature)),
        }
    }

    /// The video features' keys.
    pub fn video_keys(&self) -> Vec<&str> {
        self.0
            .iter()
            .filter(|(_, f)| f.dtype == "video")
            .map(|(k, _)| k.as_str())
            .collect()
    }

    /// One line per feature, `  key: dtype [shape]`, for error messages.
    pub fn listing(&self) -> String {
        let lines: Vec<String> = self
            .0
            .iter()
            .map(|(k, f)| format!("  {k}: {}", f.describe()))
            .collect();
        lines.join("\n")
    }

    /// The five columns every dataset has (lerobot's `DEFAULT_FEATURES`), appended.
    pub fn with_defaults(mut self) -> Self {
        self.insert("timestamp", Feature::scalar("float32"));
        for key in ["frame_index", "episode_index", "index", "task_index"] {
            self.insert(key, Feature::scalar("int64"));
        }
        self
    }
}

impl Serialize for Features {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(self.0.len()))?;
        for (k, f) in &self.0 {
            map.serialize_entry(k, f)?;
        }
        map.end()
    }
}

impl<'de> Deserialize<'de> for Features {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        // serde_json's map is sorted: the file's order is not kept (nothing depends on it).
        let map = BTreeMap::<String, Feature>::deserialize(d)?;
        Ok(Features(map.into_iter().collect()))
    }
}

/// `meta/info.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Info {
    pub codebase_version: String,
    #[serde(default)]
    pub robot_type: Option<String>,
    pub total_episodes: u64,
    pub total_frames: u64,
    pub total_tasks: u64,
    #[serde(default = "chunks_size")]
    pub chunks_size: u64,
    #[serde(default = "data_mb")]
    pub data_files_size_in_mb: u64,
    #[serde(default = "video_mb")]
    pub video_files_size_in_mb: u64,
    /// lerobot's fps is an integer; a float in a file is read and rounded.
    #[serde(deserialize_with = "fps_of")]
    pub fps: u32,
    #[serde(default)]
    pub splits: BTreeMap<String, String>,
    #[serde(default = "data_path")]
    pub data_path: String,
    #[serde(default)]
    pub video_path: Option<String>,
    pub features: Features,
    /// flowrt's conventions ([`FlowrtBlock`]); absent in other datasets.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flowrt: Option<FlowrtBlock>,
}

fn chunks_size() -> u64 {
    CHUNKS_SIZE
}
fn data_mb() -> u64 {
    DATA_FILES_SIZE_IN_MB
}
fn video_mb() -> u64 {
    VIDEO_FILES_SIZE_IN_MB
}
fn data_path() -> String {
    DATA_PATH.to_owned()
}
fn fps_of<'de, D: serde::Deserializer<'de>>(d: D) -> Result<u32, D::Error> {
    let v = f64::deserialize(d)?;
    if !(v.is_finite() && v >= 1.0) {
        return Err(serde::de::Error::custom(format!(
            "fps {v} must be a positive number"
        )));
    }
    Ok(v.round() as u32)
}

/// How the actions are expressed, as written into (and read from) `info.json`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ActionConvention {
    /// `delta` (each action moves the tool from where it is) or `absolute` (a target pose).
    pub kind: String,
    /// `base` or `tool` (rt_config's `robot.action_frame`).
    pub frame: String,
    /// `euler_xyz` or `rotvec` (rt_config's `robot.rotation`).
    pub rotation: String,
}

/// What flowrt knew about one exported episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FlowrtEpisode {
    pub episode_index: u64,
    /// The recording's file name.
    pub source: String,
    pub task: u32,
    pub scenario: String,
    pub seed: u64,
    pub behavior: String,
    pub success: bool,
    /// The action period the demo was recorded at, ms.
    pub action_dt_ms: f64,
    /// The recording's time (its frames' Unix ns) of the episode's frame 0: frame k is the
    /// recorded frame nearest `start_unix_ns + k / fps`.
    #[serde(default)]
    pub start_unix_ns: u64,
}

/// `info.json`'s `"flowrt"`: the conventions of the exported columns, so an import needs no map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FlowrtBlock {
    /// flowrt's version that wrote the dataset.
    pub version: String,
    pub action_convention: ActionConvention,
    /// What `action` is, in words.
    pub action: String,
    /// The state's rotation form (`euler_xyz_intrinsic`: glam's XYZ, as flowrt's proprio).
    pub state_rotation: String,
    pub agent: String,
    #[serde(default)]
    pub hand: Option<String>,
    /// The task objects' mask video (`--with-flow`), white on the objects.
    #[serde(default)]
    pub mask: Option<String>,
    /// Actions executed per chunk in the deployment that recorded the demos.
    pub h_e: u32,
    #[serde(default)]
    pub episodes: Vec<FlowrtEpisode>,
}

impl Info {
    /// An info of `features` (the defaults appended) with nothing counted yet.
    pub fn new(fps: u32, features: Features, robot_type: Option<String>) -> Self {
        let has_video = !features.video_keys().is_empty();
        Self {
            codebase_version: CODEBASE_VERSION.to_owned(),
            robot_type,
            total_episodes: 0,
            total_frames: 0,
            total_tasks: 0,
            chunks_size: CHUNKS_SIZE,
            data_files_size_in_mb: DATA_FILES_SIZE_IN_MB,
            video_files_size_in_mb: VIDEO_FILES_SIZE_IN_MB,
            fps,
            splits: BTreeMap::new(),
            data_path: DATA_PATH.to_owned(),
            video_path: has_video.then(|| VIDEO_PATH.to_owned()),
            features: features.with_defaults(),
            flowrt: None,
        }
    }

    /// Reads `ROOT/meta/info.json`; an error names the file and what is wrong.
    pub fn read(root: &Path) -> Result<Self, LeRobotError> {
        let path = root.join(INFO_PATH);
        let text = std::fs::read_to_string(&path).map_err(|source| LeRobotError::Io {
            path: path.clone(),
            source,
        })?;
        let raw: Value = serde_json::from_str(&text).map_err(|e| LeRobotError::Json {
            path: path.clone(),
            detail: e.to_string(),
        })?;
        let version = raw["codebase_version"].as_str().unwrap_or("(none)");
        if !version.starts_with("v3.") {
            return Err(LeRobotError::Json {
                path,
                detail: format!(
                    "codebase_version {version:?}: only LeRobot v3.x datasets are read; convert a v2.1 one with `python -m lerobot.datasets.v30.convert_dataset_v21_to_v30 --repo-id=...`"
                ),
            });
        }
        serde_json::from_value(raw).map_err(|e| LeRobotError::Json {
            path,
            detail: e.to_string(),
        })
    }

    /// Writes `ROOT/meta/info.json` (4-space indent, as lerobot's `write_json`).
    pub fn write(&self, root: &Path) -> Result<(), LeRobotError> {
        write_json(&root.join(INFO_PATH), self)
    }
}

/// Writes `value` as JSON with lerobot's 4-space indent.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), LeRobotError> {
    let mut out = Vec::new();
    let fmt = serde_json::ser::PrettyFormatter::with_indent(b"    ");
    let mut ser = serde_json::Serializer::with_formatter(&mut out, fmt);
    value.serialize(&mut ser).map_err(|e| LeRobotError::Json {
        path: path.to_owned(),
        detail: e.to_string(),
    })?;
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(LeRobotError::io(dir))?;
    }
    std::fs::write(path, out).map_err(LeRobotError::io(path))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn info() -> Info {
        let mut f = Features::default();
        f.insert("observation.state", Feature::vector(&["x", "y"]));
        let stream = VideoStream {
            height: 4,
            width: 6,
            codec: "h264".into(),
            pix_fmt: "yuv420p".into(),
            fps: 10,
        };
        f.insert("observation.images.agent", Feature::video(4, 6, &stream));
        Info::new(10, f, Some("ur5e".into()))
    }

    #[test]
    fn info_json_has_lerobots_keys_and_the_default_features_last() {
        let v = serde_json::to_value(info()).unwrap();
        for key in [
            "codebase_version",
            "robot_type",
            "total_episodes",
            "total_frames",
            "total_tasks",
            "chunks_size",
            "data_files_size_in_mb",
            "video_files_size_in_mb",
            "fps",
            "splits",
            "data_path",
            "video_path",
            "features",
        ] {
            assert!(v.get(key).is_some(), "{key} missing in {v}");
        }
        assert_eq!(v["codebase_version"], "v3.0");
        assert_eq!(v["chunks_size"], 1000);
        assert_eq!(v["video_path"], VIDEO_PATH);
        let video = &v["features"]["observation.images.agent"];
        assert_eq!(video["shape"], serde_json::json!([4, 6, 3]));
        assert_eq!(video["info"]["video.codec"], "h264");
        assert_eq!(video["info"]["has_audio"], false);
        assert_eq!(v["features"]["timestamp"]["names"], Value::Null);
        let i = info();
        let keys: Vec<&str> = i.features.0.iter().map(|(k, _)| k.as_str()).collect();
        assert_eq!(
            keys,
            [
                "observation.state",
                "observation.images.agent",
                "timestamp",
                "frame_index",
                "episode_index",
                "index",
                "task_index"
            ]
        );
        // No flowrt block unless set.
        assert!(v.get("flowrt").is_none());
    }

    #[test]
    fn info_json_reads_back_and_a_v2_dataset_is_refused_with_the_converter_named() {
        let dir = tempfile::tempdir().unwrap();
        let i = info();
        i.write(dir.path()).unwrap();
        let back = Info::read(dir.path()).unwrap();
        assert_eq!(back.fps, 10);
        assert_eq!(
            back.features.get("observation.state"),
            i.features.get("observation.state")
        );
        let mut raw: Value = serde_json::to_value(&i).unwrap();
        raw["codebase_version"] = "v2.1".into();
        write_json(&dir.path().join(INFO_PATH), &raw).unwrap();
        let e = Info::read(dir.path()).unwrap_err().to_string();
        assert!(
            e.contains("v2.1") && e.contains("convert_dataset_v21_to_v30"),
            "{e}"
        );
    }

    #[test]
    fn templates_fill_as_pythons_format() {
        let p = fill_template(
            VIDEO_PATH,
            &[
                ("video_key", "cam", 0),
                ("chunk_index", "", 0),
                ("file_index", "", 12),
            ],
        );
        assert_eq!(p, "videos/cam/chunk-000/file-012.mp4");
        assert_eq!(video_file("cam", 0, 12), PathBuf::from(p));
        assert_eq!(
            data_file(1, 2),
            PathBuf::from("data/chunk-001/file-002.parquet")
        );
    }
}
