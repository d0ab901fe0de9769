#!/usr/bin/env python3
"""Checks an MP4 written by flowrt's Mp4Writer with an independent reader, PyAV (ffmpeg).

Usage: check_mp4.py FILE W H FPS FRAMES [RAW_RGB_FILE]

Asserts the first video stream is H.264, yuv420p, W x H, average_rate FPS, FRAMES frames decoded
with timestamps k/FPS; with RAW_RGB_FILE (the source frames, packed RGB8, W*H*3 bytes each,
concatenated) also that the decoded pixels are near-identical: mean PSNR over MIN_PSNR_DB (ffmpeg's
swscale converts yuv420p to RGB a little differently from OpenH264, about 0.8 dB lower). Exits 0 on
success, 1 on a mismatch (each printed), 2 when PyAV or numpy is missing.
"""

import sys
from fractions import Fraction

MIN_PSNR_DB = 32.0


def main(argv):
    if len(argv) not in (6, 7):
        print(__doc__.strip(), file=sys.stderr)
        return 2
    try:
        import av
        import numpy as np
    except ImportError as e:
        print(f"check_mp4: {e}; install with `pip install av numpy`", file=sys.stderr)
        return 2
    path, w, h, fps, frames = argv[1], int(argv[2]), int(argv[3]), Fraction(argv[4]), int(argv[5])
    raw = argv[6] if len(argv) == 7 else None
    errors = []

    def expect(what, got, want):
        if got != want:
            errors.append(f"{what}: got {got!r}, want {want!r}")

    with av.open(path) as container:
        stream = container.streams.video[0]
        ctx = stream.codec_context
        expect("codec", ctx.name, "h264")
        expect("pix_fmt", ctx.pix_fmt, "yuv420p")
        expect("size", (ctx.width, ctx.height), (w, h))
        expect("average_rate", stream.average_rate, fps)
        expect("stream.frames", stream.frames, frames)
        source = None
        if raw is not None:
            source = np.fromfile(raw, dtype=np.uint8)
            frame_bytes = w * h * 3
            if source.size != frame_bytes * frames:
                errors.append(f"{raw}: {source.size} bytes, want {frames} frames of {frame_bytes}")
                source = None
            else:
                source = source.reshape(frames, h, w, 3)
        decoded, psnrs = 0, []
        for frame in container.decode(stream):
            t = float(frame.pts * stream.time_base)
            if abs(t - decoded / float(fps)) > 1e-6 and len(errors) < 20:
                errors.append(f"frame {decoded}: at {t} s, want {decoded / float(fps)} s")
            if source is not None and decoded < frames:
                img = frame.to_ndarray(format="rgb24").astype(np.float64)
                mse = np.mean((img - source[decoded].astype(np.float64)) ** 2)
                psnrs.append(float("inf") if mse == 0 else 10 * np.log10(255.0**2 / mse))
            decoded += 1
        expect("decoded frames", decoded, frames)
        if psnrs:
            mean = float(np.mean(psnrs))
            print(f"check_mp4: {path}: mean PSNR {mean:.2f} dB against {raw} (min {min(psnrs):.2f})")
            if mean < MIN_PSNR_DB:
                errors.append(f"mean PSNR {mean:.2f} dB, want over {MIN_PSNR_DB} dB")

    for e in errors:
        print(f"check_mp4: {path}: {e}", file=sys.stderr)
    if not errors:
        print(f"check_mp4: {path}: h264 yuv420p {w}x{h} at {fps} fps, {frames} frames: ok")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
