#!/usr/bin/env python3
"""Benchmark of `gestadapt build` (README "Measured"): synthesises corpora of
at least --gb GB of native files, scans and splits them, then times the
build with 1 and 2 worker threads from a warm page cache.

Reports input MB/s (motion + audio bytes of the built recordings, MB = 1e6
bytes), windows/s and the peak RSS of the build process (wait4's ru_maxrss).
Each build starts from an empty output directory, after one untimed read of
every input file (the warm cache).

    cargo build --release
    python3 scripts/bench_build.py --bin target/release/gestadapt --work /tmp/bench-build
"""

import argparse
import csv
import glob
import json
import os
import shutil
import subprocess
import sys
import time

CORPORA = ["beat", "beat2", "show", "streamer", "ted_expressive", "trinity", "zeggs"]


def run(cmd):
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)


def timed(cmd):
    """Wall seconds and peak RSS (bytes) of one child process."""
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    seconds = time.perf_counter() - start
    if status != 0:
        sys.exit("failed: {}".format(" ".join(cmd)))
    return seconds, usage.ru_maxrss * 1024


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bin", default="target/release/gestadapt")
    ap.add_argument("--work", default="/tmp/gestadapt-bench-build")
    ap.add_argument("--gb", type=float, default=2.0, help="native input to synthesise, GB")
    ap.add_argument("--jobs", default="1,2")
    args = ap.parse_args()

    corpora = os.path.join(args.work, "corpora")
    if not os.path.exists(os.path.join(args.work, "split.csv")):
        shutil.rmtree(args.work, ignore_errors=True)
        # synth writes about 23 MB of native files per minute of BVH motion
        # (measured at --minutes 30); aim a little over.
        minutes = args.gb * 1000 / 22.0
        run([args.bin, "-q", "synth", "--out", corpora, "--minutes", str(minutes)])
        scans = []
        for corpus in CORPORA:
            table = os.path.join(args.work, corpus + ".csv")
            run([args.bin, "-q", "scan", "--corpus", corpus, "--root", os.path.join(corpora, corpus), "--out", table])
            scans.append(table)
        run([args.bin, "-q", "split", "--out", os.path.join(args.work, "split.csv"), "--scan"] + scans)
    scans = [os.path.join(args.work, c + ".csv") for c in CORPORA]
    input_bytes = 0
    for table in scans:
        for row in csv.DictReader(open(table)):
            if row["status"] == "ok":
                input_bytes += int(row["motion_bytes"] or 0)
                if row["audio"] != row["motion"]:
                    input_bytes += int(row["audio_bytes"] or 0)
                for path in {row["motion"], row["audio"]}:
                    with open(path, "rb") as f:  # warm the page cache
                        while f.read(1 << 24):
                            pass
    model = os.path.join(corpora, "models/smplx/SMPLX_SYNTHETIC.npz")
    results = []
    for jobs in [int(j) for j in args.jobs.split(",")]:
        out = os.path.join(args.work, "build-jobs{}".format(jobs))
        shutil.rmtree(out, ignore_errors=True)
        seconds, rss = timed([args.bin, "-q", "build", "--split", os.path.join(args.work, "split.csv"),
                              "--out", out, "--smplx-model", model, "--jobs", str(jobs), "--scan"] + scans)
        build = json.load(open(os.path.join(out, "build.json")))
        windows = build["total"]["windows"]
        results.append({"jobs": jobs, "seconds": seconds, "input_mb": input_bytes / 1e6,
                        "mb_per_s": input_bytes / 1e6 / seconds, "windows": windows,
                        "windows_per_s": windows / seconds, "peak_rss_mib": rss / 2**20,
                        "shard_mb": sum(os.path.getsize(p) for p in glob.glob(out + "/*/shard-*.parquet")) / 1e6,
                        "build_json_sha": subprocess.run(["sha256sum", os.path.join(out, "build.json")],
                                                         capture_output=True, text=True).stdout.split()[0]})
    print(json.dumps(results, indent=2))
    if len(results) >= 2:
        print("speed-up {} -> {} threads: {:.2f}x".format(results[0]["jobs"], results[1]["jobs"],
                                                          results[0]["seconds"] / results[1]["seconds"]))


if __name__ == "__main__":
    main()
