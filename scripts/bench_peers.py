#!/usr/bin/env python3
"""Python peers for the Rust benchmark (benches/bvh_to_features.rs).

Times, for each available peer, "parse the BVH file + compute the world
position of every joint on every frame", and prints the result as JSON on
stdout (logs go to stderr):

    python3 scripts/bench_peers.py IN.bvh [--repeat N] --json

    {"file": ..., "bytes": N, "frames": F,
     "peers": {"bvhio": {"available": true, "seconds_min": s, "mb_per_s": x,
                         "frames_per_s": y, "version": "..."},
               "pymo":  {"available": false, "reason": "..."}}}

Peers (each run in this process, imports done before timing, min over
--repeat runs; MB = 10**6 bytes of IN.bvh):
  bvhio  PyPI `bvhio`: readAsHierarchy(path), then per frame
         root.loadPose(f) and PositionWorld of every joint.
  pymo   github omimo/PyMO (not on PyPI), imported from $PYMO_PATH (a
         checkout of the repo, the folder that holds pymo/):
         BVHParser().parse(path), then
         MocapParameterizer('position').fit_transform([data]).
         Needs pandas and scikit-learn.
Each peer uses its own conventions (both let a root position channel replace
the root OFFSET; PyMO also emits End Sites); this is about speed, not
agreement - see bvh_fk_oracle.py for the reference FK.

bvhio hangs and PyMO fails when the header's "Frames:" disagrees with the data
lines, so in that case both are timed on a temporary copy with a corrected
Frames: line (reported as "header_corrected": true).
"""
import argparse
import contextlib
import json
import os
import re
import sys
import tempfile
import time
import warnings

sys.dont_write_bytecode = True  # no __pycache__ in scripts/
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bvh_fk_oracle import BvhError, corrected_copy, split_sections  # noqa: E402


def log(*a):
    print("bench_peers:", *a, file=sys.stderr)


def prepare_bvhio():
    import importlib.metadata

    import bvhio

    def run(path):
        root = bvhio.readAsHierarchy(path)
        joints = [j for j, _, _ in root.layout()]
        frames = root.getKeyframeRange()[1] + 1
        out = []
        for f in range(frames):
            root.loadPose(f, recursive=True)
            out.append([tuple(j.PositionWorld) for j in joints])
        return len(out)

    return run, importlib.metadata.version("bvhio")


def prepare_pymo():
    path = os.environ.get("PYMO_PATH")
    if not path:
        raise RuntimeError("PYMO_PATH is not set (PyMO is not on PyPI: check out "
                           "github omimo/PyMO and point PYMO_PATH at the checkout)")
    if not os.path.isdir(os.path.join(path, "pymo")):
        raise RuntimeError(f"PYMO_PATH={path} has no pymo/ package folder")
    sys.path.insert(0, path)
    from pymo.parsers import BVHParser
    from pymo.preprocessing import MocapParameterizer

    def run(p):
        data = BVHParser().parse(p)
        pos = MocapParameterizer("position").fit_transform([data])
        return pos[0].values.shape[0]

    version = "unknown"
    try:
        with open(os.path.join(path, "setup.py")) as f:
            m = re.search(r"version\s*=\s*['\"]([^'\"]+)", f.read())
        version = f"{m.group(1)} (setup.py) at {path}" if m else f"unknown, at {path}"
    except OSError:
        pass
    return run, version


PEERS = {"bvhio": prepare_bvhio, "pymo": prepare_pymo}


def bench(name, path, frames, nbytes, repeat):
    try:
        run, version = PEERS[name]()
    except Exception as e:  # import problems: report, don't fail
        return {"available": False, "reason": f"{type(e).__name__}: {e}"}
    times = []
    for i in range(repeat):
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings(), contextlib.redirect_stdout(sys.stderr):
                warnings.simplefilter("ignore")
                got = run(path)
        except Exception as e:
            return {"available": False, "reason": f"run failed: {type(e).__name__}: {e}"}
        times.append(time.perf_counter() - t0)
        log(f"{name} run {i + 1}/{repeat}: {times[-1]:.3f} s")
        if got != frames:
            return {"available": False,
                    "reason": f"returned {got} frames, expected {frames}"}
    s = min(times)
    return {"available": True, "seconds_min": s, "mb_per_s": nbytes / 1e6 / s,
            "frames_per_s": frames / s, "version": version, "repeat": repeat}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("input", help="BVH file")
    ap.add_argument("--repeat", type=int, default=1, help="runs per peer (min is kept)")
    ap.add_argument("--json", action="store_true", help="print JSON (else a short table)")
    ap.add_argument("--peers", default=",".join(PEERS),
                    help="comma-separated subset of: " + ", ".join(PEERS))
    a = ap.parse_args(argv)
    if a.repeat < 1:
        ap.error("--repeat must be >= 1")
    peers = [p for p in a.peers.split(",") if p]
    for p in peers:
        if p not in PEERS:
            ap.error(f"unknown peer {p!r}")

    try:
        nbytes = os.path.getsize(a.input)
        with open(a.input, "r", encoding="utf-8", errors="replace") as f:
            _, frames_i, _, data, lines = split_sections(f.read())
    except (OSError, BvhError) as e:
        print(f"bench_peers: {a.input}: {e}", file=sys.stderr)
        return 2
    frames = len(data)
    m = re.match(r"Frames:\s*(\S+)\s*$", lines[frames_i].strip())
    corrected = not (m and m.group(1) == str(frames))

    result = {"file": a.input, "bytes": nbytes, "frames": frames, "peers": {}}
    with tempfile.TemporaryDirectory(prefix="bench_peers_") as tmp:
        path = a.input
        if corrected:
            path, _ = corrected_copy(a.input, tmp)
            log(f"header says {lines[frames_i].strip()!r}, file has {frames} data lines: "
                f"timing peers on a corrected copy")
            result["header_corrected"] = True
        for p in peers:
            log(f"timing {p} ...")
            result["peers"][p] = r = bench(p, path, frames, nbytes, a.repeat)
            log(p, r if not r["available"] else f"{r['seconds_min']:.3f} s, "
                f"{r['mb_per_s']:.3f} MB/s, {r['frames_per_s']:.0f} frames/s")

    if a.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"{a.input}: {nbytes} bytes, {frames} frames")
        for p, r in result["peers"].items():
            if r["available"]:
                print(f"  {p:6s} {r['seconds_min']:8.3f} s {r['mb_per_s']:8.3f} MB/s "
                      f"{r['frames_per_s']:9.0f} frames/s  ({r['version']})")
            else:
                print(f"  {p:6s} unavailable: {r['reason']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
