"""Checks a LeRobotDataset v3.0 that `flowrt export lerobot` wrote, field by field, with the
readers lerobot itself uses: pyarrow for the parquet files, pandas for tasks.parquet, PyAV for the
videos, and (when importable) `lerobot.datasets.lerobot_dataset.LeRobotDataset` loading it from
its local root.

    python check_lerobot.py ROOT [--repo-id flowrt/demos] [--no-lerobot]

Prints one JSON object (what was checked and measured) and exits 1 on the first mismatch, with
the field named.
"""

import argparse
import json
import math
import sys
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

# The keys of lerobot 0.6's DatasetInfo (0.4 writes the same ones); `flowrt` is ours.
INFO_KEYS = {
    "codebase_version", "robot_type", "total_episodes", "total_frames", "total_tasks",
    "chunks_size", "data_files_size_in_mb", "video_files_size_in_mb", "fps", "splits",
    "data_path", "video_path", "features",
}
VIDEO_INFO_KEYS = {
    "video.height", "video.width", "video.codec", "video.pix_fmt", "video.is_depth_map",
    "video.fps", "video.channels", "has_audio",
}
DEFAULTS = {"timestamp": "float32", "frame_index": "int64", "episode_index": "int64",
            "index": "int64", "task_index": "int64"}
STATS = ["min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99"]

report = {"checks": 0}


def check(cond, what):
    report["checks"] += 1
    if not cond:
        report["failed"] = what
        print(json.dumps(report, indent=2))
        sys.exit(1)


def arrow_type(ft):
    base = {"float32": pa.float32(), "float64": pa.float64(), "int64": pa.int64()}[ft["dtype"]]
    if list(ft["shape"]) == [1]:
        return base
    return pa.list_(pa.field("element", base), ft["shape"][0])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("root")
    ap.add_argument("--repo-id", default="flowrt/demos")
    ap.add_argument("--no-lerobot", action="store_true")
    args = ap.parse_args()
    root = Path(args.root)

    info = json.loads((root / "meta/info.json").read_text())
    missing = INFO_KEYS - set(info)
    check(not missing, f"info.json lacks {sorted(missing)}")
    check(info["codebase_version"] == "v3.0", "codebase_version")
    check(isinstance(info["fps"], int) and info["fps"] > 0, "fps is a positive int")
    check(info["chunks_size"] == 1000, "chunks_size")
    check(info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet", "data_path")
    check(info["video_path"] == "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
          "video_path")
    check(info["splits"] == {"train": f"0:{info['total_episodes']}"}, "splits")
    feats = info["features"]
    for k, dtype in DEFAULTS.items():
        check(feats.get(k, {}).get("dtype") == dtype and feats[k]["shape"] == [1], f"feature {k}")
    videos = [k for k, f in feats.items() if f["dtype"] == "video"]
    check(len(videos) >= 1, "a video feature")
    for k in videos:
        f = feats[k]
        check(f["names"] == ["height", "width", "channels"] and len(f["shape"]) == 3, f"{k} shape/names")
        check(set(f["info"]) == VIDEO_INFO_KEYS, f"{k} info keys {sorted(f['info'])}")
        check(f["info"]["video.fps"] == info["fps"], f"{k} video.fps")
    for k in ("observation.state", "action"):
        f = feats[k]
        check(f["dtype"] == "float32" and len(f["shape"]) == 1, f"{k} dtype/shape")
        check(isinstance(f["names"], list) and len(f["names"]) == f["shape"][0], f"{k} names")
    fps = info["fps"]
    fl = info.get("flowrt", {})
    report["action_convention"] = fl.get("action_convention")

    # data: the schema HF datasets writes for these features, exactly.
    data_files = sorted((root / "data").glob("*/*.parquet"))
    check(len(data_files) >= 1, "data files")
    table = pa.concat_tables([pq.read_table(p) for p in data_files])
    want = {k: arrow_type(f) for k, f in feats.items() if f["dtype"] not in ("video", "image")}
    got = {f.name: f.type for f in table.schema}
    check(set(got) == set(want), f"data columns {sorted(got)} vs {sorted(want)}")
    for k, t in want.items():
        check(got[k] == t, f"data column {k}: {got[k]} is not {t}")
    hf = json.loads(pq.read_schema(data_files[0]).metadata[b"huggingface"])
    check(set(hf["info"]["features"]) == set(want), "huggingface metadata features")
    n = table.num_rows
    check(n == info["total_frames"], f"rows {n} vs total_frames {info['total_frames']}")
    cols = table.to_pydict()
    check(cols["index"] == list(range(n)), "index is 0..N-1")
    for ts, fi in zip(cols["timestamp"], cols["frame_index"]):
        check(abs(ts - fi / fps) < 1e-5, f"timestamp {ts} of frame {fi} at {fps} fps")
    for k in ("observation.state", "action"):
        check(all(all(math.isfinite(v) for v in row) for row in cols[k]), f"{k} finite")

    # tasks, as lerobot reads them: pandas with the task string as the index.
    import pandas as pd
    tasks = pd.read_parquet(root / "meta/tasks.parquet")
    check(list(tasks.columns) == ["task_index"], f"tasks columns {list(tasks.columns)}")
    check(len(tasks) == info["total_tasks"], "total_tasks")
    for task, row in tasks.iterrows():
        check(isinstance(task, str) and int(tasks.loc[task].task_index) == row.task_index, "tasks index")

    # episodes
    ep_files = sorted((root / "meta/episodes").glob("*/*.parquet"))
    eps = pa.concat_tables([pq.read_table(p) for p in ep_files])
    ecols = set(eps.column_names)
    need = {"episode_index", "tasks", "length", "data/chunk_index", "data/file_index",
            "dataset_from_index", "dataset_to_index", "meta/episodes/chunk_index",
            "meta/episodes/file_index"}
    for k in videos:
        need |= {f"videos/{k}/{c}" for c in ("chunk_index", "file_index", "from_timestamp", "to_timestamp")}
    for k in feats:
        need |= {f"stats/{k}/{s}" for s in STATS}
    check(not (need - ecols), f"episodes lacks {sorted(need - ecols)}")
    check(eps.schema.field("tasks").type == pa.list_(pa.string()), "episodes tasks type")
    check(eps.schema.field("videos/" + videos[0] + "/from_timestamp").type == pa.float64(),
          "from_timestamp is double")
    e = eps.to_pydict()
    check(len(e["episode_index"]) == info["total_episodes"], "total_episodes")
    at = 0
    for i in range(len(e["episode_index"])):
        check(e["dataset_from_index"][i] == at, f"episode {i} dataset_from_index")
        at += e["length"][i]
        check(e["dataset_to_index"][i] == at, f"episode {i} dataset_to_index")
        for k in videos:
            span = (e[f"videos/{k}/to_timestamp"][i] - e[f"videos/{k}/from_timestamp"][i]) * fps
            check(abs(span - e["length"][i]) < 1e-6, f"episode {i} {k} span")
        task_of_rows = set(cols["task_index"][e["dataset_from_index"][i]:e["dataset_to_index"][i]])
        check({tasks.index[j] for j in task_of_rows} == set(e["tasks"][i]), f"episode {i} tasks")
    stats = json.loads((root / "meta/stats.json").read_text())
    for k, f in feats.items():
        check(set(stats.get(k, {})) == set(STATS), f"stats.json {k}")
        if f["dtype"] == "video":
            check(len(stats[k]["mean"]) == 3 and stats[k]["mean"][0][0][0] <= 1.0, f"stats {k} (3,1,1)")

    # videos: decodable, frame count, fps and size as the metadata says, one frame per 1/fps.
    import av
    report["videos"] = {}
    for k in videos:
        paths = sorted((root / "videos" / k).glob("*/*.mp4"))
        check(len(paths) >= 1, f"{k} video file")
        frames, pts = 0, []
        for p in paths:
            with av.open(str(p)) as c:
                s = c.streams.video[0]
                check(s.codec_context.name == feats[k]["info"]["video.codec"], f"{k} codec")
                check(int(s.base_rate) == fps, f"{k} base_rate {s.base_rate} vs fps {fps}")
                check((s.width, s.height) == (feats[k]["shape"][1], feats[k]["shape"][0]), f"{k} size")
                for fr in c.decode(s):
                    check(fr.width == feats[k]["shape"][1], f"{k} frame width")
                    pts.append(float(fr.pts * s.time_base))
                    frames += 1
        check(frames == info["total_frames"], f"{k}: {frames} frames decoded, total_frames {info['total_frames']}")
        worst = max(abs(t - i / fps) for i, t in enumerate(pts))
        check(worst < 1e-4, f"{k} frame times off the 1/fps grid by {worst} s")
        report["videos"][k] = {"frames": frames, "bytes": sum(p.stat().st_size for p in paths),
                               "pts_error_s": worst}

    if not args.no_lerobot:
        import lerobot
        from lerobot.datasets.lerobot_dataset import LeRobotDataset
        report["lerobot"] = lerobot.__version__
        ds = LeRobotDataset(args.repo_id, root=root)
        check(len(ds) == info["total_frames"], f"len(LeRobotDataset) {len(ds)}")
        check(ds.num_episodes == info["total_episodes"], "num_episodes")
        check(ds.fps == fps, "ds.fps")
        # The first, a middle and the last frame: every video is decoded at its timestamp.
        last_ep_start = e["dataset_from_index"][-1]
        for i in sorted({0, last_ep_start, n // 2, n - 1}):
            item = ds[i]
            for k in feats:
                check(k in item, f"frame {i} lacks {k}")
            for k in videos:
                h, w = feats[k]["shape"][0], feats[k]["shape"][1]
                check(tuple(item[k].shape) == (3, h, w), f"frame {i} {k} shape {tuple(item[k].shape)}")
            for k in ("observation.state", "action"):
                check(tuple(item[k].shape) == (feats[k]["shape"][0],), f"frame {i} {k} shape")
                row = cols[k][i]
                check(max(abs(a - b) for a, b in zip(item[k].tolist(), row)) < 1e-6, f"frame {i} {k} values")
            check(item["task"] == tasks.index[cols["task_index"][i]], f"frame {i} task")
        report["item_keys"] = sorted(ds[0].keys())
        report["lerobot_frames"] = len(ds)
    report["ok"] = True
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
