#!/usr/bin/env python3
"""Training and sampling on a shared machine: each bench quiet, beside a
busy loop, and beside a second copy of itself, under each thread setting.

    python3 scripts/bench_contention.py --train BIN --sample BIN [--preset tiny]

BIN are the release bench binaries (`cargo bench --no-run --bench train`
and `--bench sample` print their paths). Reports each run's time and its
ratio to the quiet time under the same setting; on a 2-core machine two
runs sharing it should each cost about 2x.
"""

import argparse
import os
import re
import subprocess
import sys

CORES = str(os.cpu_count() or 1)
SETTINGS = {
    # candle 0.11's default: rayon for the products plus its own spinning pool.
    "two pools": {"CANDLE_NUM_THREADS": CORES, "RAYON_NUM_THREADS": CORES},
    # gestadapt's default: one rayon pool of one thread per core.
    "one pool": {"RAYON_NUM_THREADS": CORES},
    # --threads 1 (each of two runs on its own core).
    "--threads 1": {"RAYON_NUM_THREADS": "1"},
}


def seconds(kind, preset, output):
    """The step time from the train bench, or the DDIM-10 window time."""
    if kind == "train":
        m = re.search(rf"^{preset}\s+\d+ \|\s+\S+\s+\S+\s+\S+\s+(\S+)", output, re.M)
    else:
        m = re.search(r"DDIM 10:\s+(\S+) s per window", output)
    if not m:
        sys.exit(f"no time in the {kind} bench's output:\n{output}")
    return float(m.group(1))


def run(kind, binary, preset, repeats, env, beside):
    env = {**os.environ, "GESTADAPT_TORCH_PYTHON": "/nonexistent", **env}
    others = []
    if beside == "busy loop":
        others.append(subprocess.Popen([sys.executable, "-c", "while True: pass"]))
    procs = [subprocess.Popen([binary, str(repeats), preset], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)]
    if beside == "itself":
        procs.append(subprocess.Popen([binary, str(repeats), preset], env=env,
                                      stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True))
    times = [seconds(kind, preset, p.communicate()[0]) for p in procs]
    for o in others:
        o.kill()
        o.wait()
    return times


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--train")
    ap.add_argument("--sample")
    ap.add_argument("--preset", default="tiny")
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--only", choices=["train", "sample"], help="run one of the two benches")
    args = ap.parse_args()
    print("| bench | threads | quiet s | beside a busy loop | beside itself (each) |")
    print("|---|---|--:|--:|--:|")
    for kind, binary in (("train", args.train), ("sample", args.sample)):
        if args.only and kind != args.only:
            continue
        if binary is None:
            ap.error(f"--{kind} BIN is needed (or --only the other bench)")
        for name, env in SETTINGS.items():
            quiet = run(kind, binary, args.preset, args.repeats, env, None)[0]
            busy = run(kind, binary, args.preset, args.repeats, env, "busy loop")[0]
            pair = run(kind, binary, args.preset, args.repeats, env, "itself")
            each = " / ".join(f"{t:.3f} ({t / quiet:.1f}x)" for t in pair)
            print(f"| {kind} {args.preset} | {name} | {quiet:.3f} | {busy:.3f} ({busy / quiet:.1f}x) | {each} |",
                  flush=True)


if __name__ == "__main__":
    main()
