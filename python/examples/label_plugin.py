#!/usr/bin/env python3
"""A `flowrt label` plugin: segmentation and mask propagation in a child process, with numpy only.

Run by `flowrt label --segmenter-cmd "python3 python/examples/label_plugin.py"` (and/or
`--tracker-cmd`). The protocol (flowrt_learn::label::plugin): each message either way is one JSON
line, then exactly `bytes` raw bytes. Frames are RGB8 (H, W, 3), masks uint8 (H, W), non-zero =
object. Answer {"ok": true, ...} or {"ok": false, "error": "..."}; log to stderr only (stdout
carries the protocol).

The algorithms here are deliberately simple but real: a colour-distance flood from the clicks,
and propagation by the translation that best matches the object's pixels from frame to frame.
The comments marked SAM 2 / Cutie / RITM show where those models' calls go instead.
"""

import json
import sys

import numpy as np

# Maximum RGB distance (0-255) from the clicked colour that the flood takes in.
COLOUR_TOLERANCE = 40.0
# Largest translation tried between two frames, pixels.
MAX_SHIFT_PX = 12


def log(*args):
    print("label_plugin:", *args, file=sys.stderr, flush=True)


def read_message(stdin):
    line = stdin.readline()
    if not line:
        return None, b""
    header = json.loads(line)
    payload = stdin.read(header.get("bytes", 0))
    return header, payload


def write_message(stdout, header, payload=b""):
    header = dict(header, bytes=len(payload))
    stdout.write(json.dumps(header).encode() + b"\n")
    stdout.write(payload)
    stdout.flush()


def grow(seed, allowed):
    """The 4-connected part of `allowed` reachable from `seed` (both bool arrays)."""
    region = seed & allowed
    while True:
        bigger = region.copy()
        bigger[1:] |= region[:-1]
        bigger[:-1] |= region[1:]
        bigger[:, 1:] |= region[:, :-1]
        bigger[:, :-1] |= region[:, 1:]
        bigger &= allowed
        if (bigger == region).all():
            return region
        region = bigger


def flood(frame, x, y):
    """Pixels connected to (x, y) whose colour is near the colour round it."""
    h, w, _ = frame.shape
    patch = frame[max(0, y - 2) : y + 3, max(0, x - 2) : x + 3].reshape(-1, 3)
    colour = patch.astype(np.float32).mean(axis=0)
    near = np.linalg.norm(frame.astype(np.float32) - colour, axis=2) <= COLOUR_TOLERANCE
    seed = np.zeros((h, w), bool)
    seed[y, x] = True
    return grow(seed, near)


def segment(header, payload):
    w, h = header["width"], header["height"]
    frame = np.frombuffer(payload[: w * h * 3], np.uint8).reshape(h, w, 3)
    if header.get("previous"):
        mask = np.frombuffer(payload[w * h * 3 :], np.uint8).reshape(h, w) != 0
    else:
        mask = np.zeros((h, w), bool)
    # SAM 2 instead (sam2.sam2_image_predictor.SAM2ImagePredictor):
    #     predictor.set_image(frame)
    #     points = np.array([[x, y] for x, y, _ in header["clicks"]])
    #     labels = np.array([p for _, _, p in header["clicks"]])
    #     masks, scores, _ = predictor.predict(point_coords=points, point_labels=labels,
    #                                          mask_input=<previous logits>, multimask_output=False)
    #     mask = masks[0] > 0
    # RITM instead (isegm.inference.predictors): predictor.set_input_image(frame), then one
    #     Click(is_positive=p, coords=(y, x)) per click into a Clicker, and
    #     mask = predictor.get_prediction(clicker, prev_mask=<previous>) > 0.5
    for x, y, positive in header["clicks"]:
        x = min(max(int(x), 0), w - 1)
        y = min(max(int(y), 0), h - 1)
        region = flood(frame, x, y)
        mask = mask | region if positive else mask & ~region
    return mask.astype(np.uint8).tobytes()


def best_shift(last, frame, mask):
    """The (dy, dx) that best moves `mask`'s pixels of `last` onto `frame` (least squares)."""
    ys, xs = np.nonzero(mask)
    if len(ys) == 0:
        return 0, 0
    h, w = mask.shape
    step = max(1, len(ys) // 2000)  # A subsample of the object's pixels is enough.
    ys, xs = ys[::step], xs[::step]
    source = last[ys, xs].astype(np.float32)
    best, best_cost = (0, 0), np.inf
    for dy in range(-MAX_SHIFT_PX, MAX_SHIFT_PX + 1):
        for dx in range(-MAX_SHIFT_PX, MAX_SHIFT_PX + 1):
            ty, tx = np.clip(ys + dy, 0, h - 1), np.clip(xs + dx, 0, w - 1)
            cost = np.square(frame[ty, tx].astype(np.float32) - source).sum()
            if cost < best_cost:
                best, best_cost = (dy, dx), cost
    return best


def shifted(mask, dy, dx):
    out = np.zeros_like(mask)
    h, w = mask.shape
    out[max(0, dy) : h + min(0, dy), max(0, dx) : w + min(0, dx)] = mask[
        max(0, -dy) : h + min(0, -dy), max(0, -dx) : w + min(0, -dx)
    ]
    return out


def propagate(header, payload):
    w, h, n, seed = header["width"], header["height"], header["frames"], header["seed"]
    size = w * h * 3
    frames = np.frombuffer(payload[: n * size], np.uint8).reshape(n, h, w, 3)
    masks = np.zeros((n, h, w), np.uint8)
    masks[seed] = np.frombuffer(payload[n * size :], np.uint8).reshape(h, w) != 0
    # Cutie instead (cutie.inference.inference_core.InferenceCore), once per direction:
    #     processor = InferenceCore(cutie, cfg=cfg)
    #     processor.step(image(frames[seed]), torch.from_numpy(masks[seed]), objects=[1])
    #     for t in targets: masks[t] = processor.step(image(frames[t])).argmax(0) == 1
    # SAM 2 video instead (sam2.build_sam.build_sam2_video_predictor): init_state on the frames,
    #     add_new_mask(state, frame_idx=seed, obj_id=1, mask=masks[seed]), then
    #     propagate_in_video(state) and propagate_in_video(state, reverse=True).
    for targets, step in ((range(seed + 1, n), -1), (range(seed - 1, -1, -1), 1)):
        for t in targets:
            last = t + step
            dy, dx = best_shift(frames[last], frames[t], masks[last] != 0)
            masks[t] = shifted(masks[last], dy, dx)
    return masks.tobytes()


def main():
    stdin, stdout = sys.stdin.buffer, sys.stdout.buffer
    handlers = {"segment": segment, "propagate": propagate}
    while True:
        header, payload = read_message(stdin)
        if header is None:
            return  # stdin closed: flowrt is done with us.
        op = header.get("op")
        if op == "hello":
            # Load the model here (SAM 2: build_sam2(...); Cutie: get_default_model()), before
            # answering: flowrt waits longer for this answer than for the others.
            write_message(stdout, {"ok": True, "name": "numpy example"})
        elif op in handlers:
            try:
                write_message(stdout, {"ok": True}, handlers[op](header, payload))
            except Exception as e:  # Report it to flowrt rather than dying.
                log(f"{op} failed: {e!r}")
                write_message(stdout, {"ok": False, "error": f"{op} failed: {e}"})
        else:
            write_message(stdout, {"ok": False, "error": f"unknown op {op!r}"})


if __name__ == "__main__":
    main()
