#!/usr/bin/env python3
"""Receiving side of `benches/src/bin/python_frames.rs`: frame latency into a numpy view.

Busy-polls `frames/agent` of `--namespace`; for each frame it builds the `(h, w, 3)` numpy view
of the shared memory (no copy) and takes CLOCK_MONOTONIC, then records that minus the header's
`publish_ns`. Prints `ready`, then, after frame `--frames` (or 2 s of silence), one JSON line:
`{"latencies_ns": [...], "lost": n}`.
"""

import argparse
import json
import sys
import time

from flowrt import Bus, now_ns, topic
from flowrt.contract import FrameHeader
from flowrt.views import frame_array


def main(argv):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--namespace", required=True)
    p.add_argument("--frames", type=int, required=True)
    args = p.parse_args(argv)
    sub = Bus(args.namespace, "python_frames").slice_subscriber(topic.FRAMES_AGENT, FrameHeader)
    print("ready", flush=True)
    latencies, seen, last_seq = [], 0, 0
    quiet_until = time.monotonic() + 30.0
    while last_seq < args.frames and time.monotonic() < quiet_until:
        r = sub.receive()
        if r is None:
            continue
        view = frame_array(r.header, r.payload)
        latencies.append(now_ns() - r.header.publish_ns)
        last_seq, seen = r.header.seq, seen + 1
        r.release()
        quiet_until = time.monotonic() + 2.0
    print(json.dumps({"latencies_ns": latencies, "lost": last_seq - seen}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
