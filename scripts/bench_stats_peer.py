#!/usr/bin/env python3
"""The peer of `gestadapt stats` for the benchmark: the same core analyses
done the way a user would script them with pyarrow, numpy and scipy.

    python3 scripts/bench_stats_peer.py BUILD_DIR

For the shards listed in BUILD_DIR/build.json it: checks each shard's sha256
(hashlib), reads the label and envelope columns (pyarrow, projected),
computes the 5/25/50/75/95 % quantiles of each envelope bound per corpus
(numpy), checks every window's motion for non-finite values and non-unit
directions (pyarrow in row groups, numpy), and finds for every window the
distance to the nearest envelope of another recording, wrist and whole upper
body (scipy.spatial.cKDTree, asking for more neighbours until one of another
recording turns up). No figures, no PCA, no coverage grids: it does less
than `gestadapt stats`. Prints the wall time of each part and the total.
"""

import hashlib
import json
import sys
import time

import numpy as np
import pyarrow.parquet as pq
from scipy.spatial import cKDTree

ARM_CM = 69.0


def nearest_other(points, groups):
    """Distance from each point to the nearest point of another group."""
    tree = cKDTree(points)
    out = np.full(len(points), np.nan)
    todo = np.arange(len(points))
    k = 16
    while len(todo) and k <= len(points):
        dist, idx = tree.query(points[todo], k=k)
        other = groups[idx] != groups[todo][:, None]
        found = other.any(axis=1)
        first = other.argmax(axis=1)
        out[todo[found]] = dist[found, first[found]]
        todo = todo[~found]
        k *= 4
    return out


def main(argv):
    build = argv[1]
    listed = json.load(open(build + "/build.json"))["shards"]
    paths = [build + "/" + s["path"] for s in listed]
    times = {}

    started = time.perf_counter()
    for shard, path in zip(listed, paths):
        digest = hashlib.sha256()
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                digest.update(block)
        assert digest.hexdigest() == shard["sha256"], path
    times["checksums"] = time.perf_counter() - started

    started = time.perf_counter()
    columns = ["corpus", "recording", "envelope", "body_envelope"]
    tables = [pq.read_table(p, columns=columns) for p in paths]
    corpus = np.concatenate([t["corpus"].to_numpy(zero_copy_only=False) for t in tables])
    recording = np.concatenate([t["recording"].to_numpy(zero_copy_only=False) for t in tables])
    envelope = np.concatenate(
        [t["envelope"].combine_chunks().flatten().to_numpy().reshape(-1, 6) for t in tables])
    body = np.concatenate(
        [t["body_envelope"].combine_chunks().flatten().to_numpy().reshape(-1, 6) for t in tables])
    quantiles = {}
    for name in np.unique(corpus):
        rows = envelope[corpus == name].astype(np.float64)
        quantiles[name] = np.quantile(rows, [0.05, 0.25, 0.5, 0.75, 0.95], axis=0)
    times["labels, envelopes, quantiles"] = time.perf_counter() - started

    started = time.perf_counter()
    bad = 0
    for path in paths:
        f = pq.ParquetFile(path)
        for g in range(f.num_row_groups):
            motion = f.read_row_group(g, columns=["motion"])["motion"]
            values = motion.combine_chunks().flatten().to_numpy().reshape(len(motion), -1, 3)
            finite = np.isfinite(values).all(axis=(1, 2))
            unit = (np.abs(np.linalg.norm(values, axis=2) - 1.0) <= 1e-3).all(axis=1)
            bad += int((~(finite & unit)).sum())
    times["motion check"] = time.perf_counter() - started

    started = time.perf_counter()
    _, groups = np.unique(recording, return_inverse=True)
    wrist = nearest_other(envelope.astype(np.float64), groups) * ARM_CM
    upper = nearest_other(body.astype(np.float64), groups) * ARM_CM
    times["nearest envelopes"] = time.perf_counter() - started

    total = sum(times.values())
    for part, seconds in times.items():
        print("{:<30} {:7.1f} s".format(part, seconds))
    print("{:<30} {:7.1f} s  ({} windows, {} bad, median nearest wrist {:.2f} cm, body {:.2f} cm)"
          .format("total", total, len(corpus), bad, np.nanmedian(wrist), np.nanmedian(upper)))


if __name__ == "__main__":
    main(sys.argv)
