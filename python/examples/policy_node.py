#!/usr/bin/env python3
"""A Python policy node that replaces flowrt-policy: one chunk per InferRequest.

On each request it reads the observation window (the newest h_o agent frames as numpy views of
shared memory, the newest hand frame and robot state) and publishes a chunk of h_a small TCP
deltas that move the tool toward `--target` (a scripted policy; with `--torch` the deltas go
through a tiny torch module, to show where a model plugs in). Run it with `[policy] backend =
"external"` so `flowrt up` does not start flowrt-policy:

    target/py-venv/bin/python python/examples/policy_node.py --namespace flowrt

`--cadence` values must equal the deployment's `[cadence]` (the servo rejects another `dt` as
WrongPeriod and fewer than h_e actions as BadLength). `--nan-chunk N` puts a NaN in chunk N, to see
the servo reject it (NonFinite). Prints one JSON line per chunk to stdout.
"""

import argparse
import json
import signal
import sys
import time

import numpy as np

from flowrt import PolicyNode, now_ns

STEP_M = 0.002  # largest translation per action: well inside the servo's step limit


def scripted_deltas(tcp_pose, target, h_a, gripper_m):
    """h_a actions that walk the tool toward `target` by at most STEP_M each, holding rotation."""
    out = np.zeros((h_a, 7))
    pos = np.array(tcp_pose[:3])
    for k in range(h_a):
        step = np.clip(np.asarray(target) - pos, -STEP_M, STEP_M)
        out[k, :3] = step
        pos = pos + step
    out[:, 6] = gripper_m
    return out


def torch_deltas(model, deltas):
    """Passes the scripted deltas through `model` (identity-initialised), as a learned policy would."""
    import torch

    with torch.no_grad():
        return model(torch.from_numpy(deltas)).numpy()


def main(argv):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--namespace", default="flowrt", help="bus.namespace of the deployment")
    p.add_argument("--h-o", type=int, default=3, help="[cadence] h_o: agent frames per observation")
    p.add_argument("--h-a", type=int, default=16, help="[cadence] h_a: actions per chunk")
    p.add_argument("--dt-ms", type=float, default=100.0, help="[cadence] action_dt_ms")
    p.add_argument("--target", type=float, nargs=3, default=[0.1, -0.5, 0.3], help="TCP target, m, base frame")
    p.add_argument("--gripper-m", type=float, default=0.04, help="gripper width to hold, m")
    p.add_argument("--nan-chunk", type=int, default=0, help="put a NaN into this chunk (1-based; 0 = never)")
    p.add_argument("--duration-s", type=float, default=0.0, help="stop after this long (0 = until SIGTERM)")
    p.add_argument("--torch", action="store_true", help="run the deltas through a tiny torch module")
    args = p.parse_args(argv)

    model = None
    if args.torch:
        import torch

        model = torch.nn.Linear(7, 7, dtype=torch.float64)
        torch.nn.init.eye_(model.weight)
        torch.nn.init.zeros_(model.bias)

    node = PolicyNode(args.namespace, "python_policy", args.h_o, int(args.dt_ms * 1e6))
    running = [True]
    signal.signal(signal.SIGTERM, lambda *_: running.__setitem__(0, False))
    end = time.monotonic() + args.duration_s if args.duration_s > 0 else None
    print(json.dumps({"ready": True, "namespace": args.namespace}), flush=True)
    while running[0] and (end is None or time.monotonic() < end):
        request = node.wait_request(timeout_s=0.1)
        if request is None:
            continue
        obs = node.observe()
        if obs.state is None:
            continue  # no robot state yet: nothing to anchor the chunk at
        deltas = scripted_deltas(obs.state.tcp_pose, args.target, args.h_a, args.gripper_m)
        if model is not None:
            deltas = torch_deltas(model, deltas)
        if node.chunk_id + 1 == args.nan_chunk:
            deltas[0, 0] = float("nan")
        chunk = node.publish_chunk(deltas, obs, request)
        print(
            json.dumps(
                {
                    "chunk_id": chunk.chunk_id,
                    "request_seq": request.seq,
                    "obs_seq": obs.obs_seq,
                    "frames": len(obs.agent),
                    "infer_ms": (now_ns() - obs.start_ns) / 1e6,
                    "nan": node.chunk_id == args.nan_chunk,
                }
            ),
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
