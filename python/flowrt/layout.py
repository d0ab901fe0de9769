"""Checks the ctypes twins against the layout Rust prints (`flowrt-contract`).

`python -m flowrt.layout CONTRACT.json` (or `-` for stdin) exits 1 and lists every difference in
contract version, type name, size, alignment, field name, offset or size, enum code and topic
setting; CI runs it so a Rust message cannot change without its Python twin.
"""

import ctypes
import dataclasses
import json
import sys

from . import contract, topic


def _type_differences(rust: dict, py: type) -> list:
    name = rust["type_name"]
    out = []
    if ctypes.sizeof(py) != rust["size"]:
        out.append(f"{name}: size {ctypes.sizeof(py)} in Python, {rust['size']} in Rust")
    if ctypes.alignment(py) != rust["align"]:
        out.append(f"{name}: alignment {ctypes.alignment(py)} in Python, {rust['align']} in Rust")
    py_fields = [(f[0], getattr(py, f[0]).offset, getattr(py, f[0]).size) for f in py._fields_]
    rust_fields = [(f["name"], f["offset"], f["size"]) for f in rust["fields"]]
    if py_fields != rust_fields:
        out.append(f"{name}: fields (name, offset, size) {py_fields} in Python, {rust_fields} in Rust")
    return out


def differences(rust: dict) -> list:
    """Every way `flowrt.contract` and `flowrt.topic` differ from the Rust layout `rust`."""
    out = []
    if rust["contract_version"] != contract.CONTRACT_VERSION:
        out.append(
            f"contract version {contract.CONTRACT_VERSION} in Python, {rust['contract_version']} in Rust"
        )
    py_types = {t.type_name(): t for t in contract.TYPES}
    for r in rust["types"]:
        py = py_types.pop(r["type_name"], None)
        if py is None:
            out.append(f"{r['type_name']} has no twin in flowrt/contract.py")
        else:
            out += _type_differences(r, py)
    out += [f"{n} is in Python but not in Rust" for n in py_types]
    for name, codes in rust["enums"].items():
        py = contract.ENUMS.get(name)
        py_codes = {m.name.rstrip("_"): int(m) for m in py} if py else None
        if py_codes != codes:
            out.append(f"enum {name}: {py_codes} in Python, {codes} in Rust")
    py_topics = [dataclasses.asdict(t) for t in topic.ALL]
    if sorted(py_topics, key=lambda t: t["name"]) != sorted(rust["topics"], key=lambda t: t["name"]):
        out.append(f"topics: {py_topics} in Python, {rust['topics']} in Rust")
    return out


def main(argv: list) -> int:
    if len(argv) != 2:
        print("usage: python -m flowrt.layout CONTRACT.json (from `flowrt-contract`; - for stdin)")
        return 2
    with (sys.stdin if argv[1] == "-" else open(argv[1])) as f:
        found = differences(json.load(f))
    for d in found:
        print(f"layout mismatch: {d}; update python/flowrt to match runtime/src/msg", file=sys.stderr)
    if not found:
        print(f"flowrt contract v{contract.CONTRACT_VERSION}: Python twins match Rust")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
