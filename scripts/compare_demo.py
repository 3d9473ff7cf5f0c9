#!/usr/bin/env python3
"""Compares two `gestadapt demo --out DIR` trees made at the same DIR (for
example by two commits, the first moved aside before the second ran).

Every file must be byte-identical, except that wall-clock fields may differ:
in JSON and JSON-lines files, keys that hold a time measurement (listed in
WALL_CLOCK below) are dropped before the comparison. Prints one line per
file that is not byte-identical and what differed; exits 1 if any file
differs beyond its wall-clock fields, or the two trees hold other files.

Usage: python3 scripts/compare_demo.py BEFORE_DIR AFTER_DIR
"""
import json
import pathlib
import sys

WALL_CLOCK = {
    "seconds", "finished_unix_s", "started_unix_s", "wall_s",
    "solve_us_mean", "solve_us_p95", "solve_us_max", "ticks_per_s",
    "generation_s", "metrics_s", "time_s", "seconds_per_window", "real_time_factor",
}


def strip(value):
    if isinstance(value, dict):
        return {k: strip(v) for k, v in value.items() if k not in WALL_CLOCK}
    if isinstance(value, list):
        return [strip(v) for v in value]
    return value


def json_values(path):
    text = path.read_text()
    if path.suffix == ".jsonl":
        return [strip(json.loads(line)) for line in text.splitlines() if line]
    return strip(json.loads(text))


def main():
    before, after = map(pathlib.Path, sys.argv[1:3])
    files = lambda root: sorted(p.relative_to(root) for p in root.rglob("*") if p.is_file())
    a, b = files(before), files(after)
    bad = 0
    if a != b:
        print("different file sets:", sorted(set(a) ^ set(b)))
        bad += 1
    same = 0
    for rel in a:
        x, y = before / rel, after / rel
        if not y.exists():
            continue
        if x.read_bytes() == y.read_bytes():
            same += 1
            continue
        if rel.suffix in (".json", ".jsonl") and json_values(x) == json_values(y):
            print(f"{rel}: equal but for wall-clock fields")
            continue
        print(f"{rel}: DIFFERS")
        bad += 1
    print(f"{same} of {len(a)} files byte-identical; {bad} differences beyond wall-clock fields")
    sys.exit(1 if bad else 0)


main()
