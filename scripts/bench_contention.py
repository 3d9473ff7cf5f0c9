#!/usr/bin/env python3
"""Training, sampling and the build on a shared machine: each bench quiet,
beside a busy loop, beside a second copy of itself and beside the other kind
of work (a build beside training and sampling, a training beside a build),
under each thread setting.

    python3 scripts/bench_contention.py --train BIN --sample BIN [--preset tiny] \
        [--gestadapt target/release/gestadapt --build-work DIR]

BIN are the release bench binaries (`cargo bench --no-run --bench train`
and `--bench sample` print their paths). The build rows need a work
directory prepared by `scripts/bench_build.py --work DIR` (its corpora,
scans and split), and time one `gestadapt build` of it. Reports each run's
time and its ratio to the quiet time under the same setting; on a 2-core
machine two runs sharing it should each cost about 2x.
"""

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

CORES = str(os.cpu_count() or 1)
SETTINGS = {
    # candle 0.11's default: rayon for the products plus its own spinning pool.
    "two pools": {"CANDLE_NUM_THREADS": CORES, "RAYON_NUM_THREADS": CORES},
    # gestadapt's default: one rayon pool of one thread per core.
    "one pool": {"RAYON_NUM_THREADS": CORES},
    # --threads 1 (each of two runs on its own core).
    "--threads 1": {"RAYON_NUM_THREADS": "1"},
}


CORPORA = ["beat", "beat2", "show", "streamer", "ted_expressive", "trinity", "zeggs"]


def seconds(kind, preset, output):
    """The step time from the train bench, or the DDIM-10 window time."""
    if kind == "train":
        m = re.search(rf"^{preset}\s+\d+ \|\s+\S+\s+\S+\s+\S+\s+(\S+)", output, re.M)
    else:
        m = re.search(r"DDIM 10:\s+(\S+) s per window", output)
    if not m:
        sys.exit(f"no time in the {kind} bench's output:\n{output}")
    return float(m.group(1))


LOOP = """import shutil, subprocess, sys
while True:
    if sys.argv[1] != "-":
        shutil.rmtree(sys.argv[1], ignore_errors=True)
    subprocess.run(sys.argv[2:], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
"""


class Bench:
    """How to start one run of a kind of work and read its time."""

    def __init__(self, args):
        self.args = args
        self.scratch = tempfile.mkdtemp(prefix="gestadapt-contention-")

    def command(self, kind, out_name):
        a = self.args
        if kind == "build":
            work = a.build_work
            scans = [os.path.join(work, c + ".csv") for c in CORPORA]
            out = os.path.join(self.scratch, out_name)
            shutil.rmtree(out, ignore_errors=True)
            model = os.path.join(work, "corpora/models/smplx/SMPLX_SYNTHETIC.npz")
            return [a.gestadapt, "-q", "build", "--split", os.path.join(work, "split.csv"), "--out", out,
                    "--smplx-model", model, "--scan"] + scans
        return [getattr(a, kind), str(a.repeats), a.preset]

    def start(self, kind, env, out_name):
        proc = subprocess.Popen(self.command(kind, out_name), env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True)
        return proc, time.perf_counter()

    def time_of(self, kind, proc, started):
        output = proc.communicate()[0]
        if proc.returncode != 0:
            sys.exit(f"{kind} failed:\n{output}")
        # A build's time is its wall time.
        return time.perf_counter() - started if kind == "build" else seconds(kind, self.args.preset, output)

    def background(self, kind, env):
        """Runs `kind` over and over until stopped (a list holding the loop)."""
        # Each build starts from an empty directory (a finished one is only checked).
        out = os.path.join(self.scratch, "background") if kind == "build" else "-"
        loop = [sys.executable, "-c", LOOP, out] + self.command(kind, "background")
        return subprocess.Popen(loop, env=env, start_new_session=True)



def run(bench, kind, env, beside):
    env = {**os.environ, "GESTADAPT_TORCH_PYTHON": "/nonexistent", **env}
    others = []
    if beside == "busy loop":
        others.append(subprocess.Popen([sys.executable, "-c", "while True: pass"]))
    elif beside in ("build", "train"):
        others.append(bench.background(beside, env))
        time.sleep(2)  # let it get going
    runs = [bench.start(kind, env, "timed")]
    if beside == "itself":
        runs.append(bench.start(kind, env, "timed2"))
    times = [bench.time_of(kind, proc, started) for proc, started in runs]
    for o in others:
        if beside in ("build", "train"):
            os.killpg(o.pid, 9)  # the loop and the run it started
        else:
            o.kill()
        o.wait()
    return times


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--train")
    ap.add_argument("--sample")
    ap.add_argument("--gestadapt", help="the release gestadapt binary, for the build rows")
    ap.add_argument("--build-work", help="a work directory of scripts/bench_build.py")
    ap.add_argument("--preset", default="tiny")
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--only", choices=["train", "sample", "build"], help="run one kind of bench")
    args = ap.parse_args()
    kinds = [k for k in ("train", "sample", "build") if not args.only or k == args.only]
    if args.only is None and args.gestadapt is None:
        kinds.remove("build")
    for kind in kinds:
        missing = ["--gestadapt", "--build-work"] if kind == "build" else [f"--{kind}"]
        if any(getattr(args, m[2:].replace("-", "_")) is None for m in missing):
            ap.error(f"{' and '.join(missing)} needed for the {kind} rows (or --only another bench)")
    if "build" in kinds and args.train is None:
        ap.error("--train BIN is needed too: the build runs beside a training")
    bench = Bench(args)
    print("| bench | threads | quiet s | beside a busy loop | beside itself (each) | beside the other work |")
    print("|---|---|--:|--:|--:|--:|")
    try:
        for kind in kinds:
            other = "train" if kind == "build" else "build" if args.gestadapt and args.build_work else None
            for name, env in SETTINGS.items():
                if kind == "build" and name == "two pools":
                    continue  # the build does not use candle's pool
                quiet = run(bench, kind, env, None)[0]
                busy = run(bench, kind, env, "busy loop")[0]
                pair = run(bench, kind, env, "itself")
                each = " / ".join(f"{t:.3f} ({t / quiet:.1f}x)" for t in pair)
                if other:
                    t = run(bench, kind, env, other)[0]
                    beside = f"{other}: {t:.3f} ({t / quiet:.1f}x)"
                else:
                    beside = "-"
                label = "build" if kind == "build" else f"{kind} {args.preset}"
                print(f"| {label} | {name} | {quiet:.3f} | {busy:.3f} ({busy / quiet:.1f}x) | {each} | {beside} |",
                      flush=True)
    finally:
        shutil.rmtree(bench.scratch, ignore_errors=True)


if __name__ == "__main__":
    main()
