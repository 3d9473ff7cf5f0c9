#!/usr/bin/env python3
"""Learning benchmark (docs/learning.md): does the model learn gestures that
keep to the box, and does the workspace input earn its place?

Synthesises corpora (--minutes of BVH motion and as many again of SMPL-X and
TED motion), scans, splits (30 % of the recordings held out, as the demo
does, so that every corpus has test windows) and builds them, trains an FGD
extractor, then trains the workspace-conditioned `tiny` model and its
`--no-workspace` ablation for the same wall time (--budget-minutes each: a
short calibration run measures each one's seconds per update), and
evaluates both on the test split with DDPM and DDIM 20 at G = 0 and 96 over
--runs runs. Prints the table in the shape of the paper's Tables I and III
(Markdown) with the real motion's row, and writes everything it measured to
WORK/learn.json.

    cargo build --release
    python3 scripts/bench_learn.py --bin target/release/gestadapt --work /tmp/bench-learn

Stages whose output exists are reused (delete WORK to start over).
"""

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import time

CORPORA = ["beat", "beat2", "show", "streamer", "ted_expressive", "trinity", "zeggs"]


def run(cmd, quiet=True):
    print("+ " + " ".join(cmd), file=sys.stderr, flush=True)
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL if quiet else None)


def timed(cmd):
    start = time.perf_counter()
    run(cmd)
    return time.perf_counter() - start


def seconds_per_update(run_dir):
    """Median seconds of the updates a run logged (the probe lines carry
    no timing of their own)."""
    seconds = []
    with open(os.path.join(run_dir, "loss.jsonl")) as f:
        for line in f:
            entry = json.loads(line)
            if "seconds" in entry:
                seconds.append(entry["seconds"])
    return statistics.median(seconds[2:] or seconds)


def last_loss(run_dir):
    with open(os.path.join(run_dir, "loss.jsonl")) as f:
        lines = [json.loads(line) for line in f]
    return [e for e in lines if "loss" in e][-1]["loss"]


def prepare(args, binary):
    corpora = os.path.join(args.work, "corpora")
    split = os.path.join(args.work, "split.csv")
    if not os.path.exists(split):
        shutil.rmtree(corpora, ignore_errors=True)
        run([binary, "-q", "synth", "--out", corpora, "--minutes", str(args.minutes), "--seed", str(args.seed)])
        scans = []
        for corpus in CORPORA:
            table = os.path.join(args.work, corpus + ".csv")
            run([binary, "-q", "scan", "--corpus", corpus, "--root", os.path.join(corpora, corpus), "--out", table])
            scans.append(table)
        run([binary, "-q", "split", "--out", split, "--test-fraction", "0.3", "--scan"] + scans)
    build = os.path.join(args.work, "build")
    if not os.path.exists(os.path.join(build, "build.json")):
        scans = [os.path.join(args.work, c + ".csv") for c in CORPORA]
        model = os.path.join(corpora, "models/smplx/SMPLX_SYNTHETIC.npz")
        run([binary, "-q", "build", "--split", split, "--out", build, "--smplx-model", model, "--scan"] + scans)
    fgd = os.path.join(args.work, "fgd")
    if not os.path.exists(os.path.join(fgd, "fgd.safetensors")):
        run([binary, "-q", "train-fgd", "--shards", build, "--out", fgd, "--steps", str(args.fgd_steps),
             "--batch", str(args.fgd_batch)])
    return build, fgd


def train(args, binary, build, name, extra):
    out = os.path.join(args.work, name)
    done = os.path.join(out, "learn-train.json")
    if os.path.exists(done):
        return json.load(open(done))
    calibration = os.path.join(args.work, name + "-calibration")
    shutil.rmtree(calibration, ignore_errors=True)
    base = [binary, "-q", "train", "--shards", build, "--preset", "tiny", "--seed", str(args.seed)] + extra
    run(base + ["--steps", str(args.calibration_steps), "--out", calibration])
    rate = seconds_per_update(calibration)
    steps = max(1, int(args.budget_minutes * 60 / rate))
    shutil.rmtree(out, ignore_errors=True)
    wall = timed(base + ["--steps", str(steps), "--out", out])
    result = {"name": name, "updates": steps, "calibrated_s_per_update": rate, "wall_s": wall,
              "final_loss": last_loss(out)}
    json.dump(result, open(done, "w"), indent=2)
    return result


def evaluate(args, binary, build, fgd, checkpoints, sampler, limit):
    out = os.path.join(args.work, "eval-" + sampler.replace(" ", ""))
    report = os.path.join(out, "eval.json")
    if not os.path.exists(report):
        cmd = [binary, "-q", "eval", "--shards", build, "--fgd", fgd, "--runs", str(args.runs),
               "--guidance", "0", "96", "--seed", str(args.seed), "--out", out, "--checkpoint"]
        cmd += [c for c, _ in checkpoints] + ["--label"] + [label for _, label in checkpoints]
        kind, *steps = sampler.split()
        cmd += ["--sampler", kind] + (["--steps"] + steps if steps else [])
        if limit:
            cmd += ["--limit", str(limit)]
        start = time.perf_counter()
        run(cmd)
        json.dump({"wall_s": time.perf_counter() - start}, open(os.path.join(out, "wall.json"), "w"))
    return json.load(open(report)), json.load(open(os.path.join(out, "wall.json")))["wall_s"]


def cell(summary, key, digits):
    s = summary.get(key)
    if not s or s.get("mean") is None:
        return "—"
    return "{:.{d}f} ± {:.{d}f}".format(s["mean"], s.get("std") or 0.0, d=digits)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bin", default="target/release/gestadapt")
    ap.add_argument("--work", default="/tmp/gestadapt-bench-learn")
    ap.add_argument("--minutes", type=float, default=30.0,
                    help="synth --minutes: BVH motion, and as many again of SMPL-X and TED (default 30, an hour in all)")
    ap.add_argument("--budget-minutes", type=float, default=30.0, help="training wall time per model")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--limit", type=int, default=0,
                    help="evaluate only this many test windows with DDIM 20 (0: all)")
    ap.add_argument("--ddpm-limit", type=int, default=96,
                    help="test windows evaluated with the 500-step DDPM (0: all; 25x DDIM 20's cost)")
    ap.add_argument("--fgd-steps", type=int, default=1000, help="updates of the FGD extractor")
    ap.add_argument("--fgd-batch", type=int, default=32)
    ap.add_argument("--calibration-steps", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--prepare-only", action="store_true",
                    help="stop after the corpora, the build and the FGD extractor (timing-insensitive), to train later on a quiet machine")
    args = ap.parse_args()
    os.makedirs(args.work, exist_ok=True)
    binary = os.path.abspath(args.bin)

    build, fgd = prepare(args, binary)
    if args.prepare_only:
        return
    trained = [
        train(args, binary, build, "workspace", []),
        train(args, binary, build, "no-workspace", ["--no-workspace"]),
    ]
    checkpoints = [(os.path.join(args.work, "workspace"), "Ours"),
                   (os.path.join(args.work, "no-workspace"), "Ours w/o Workspace")]
    build_json = json.load(open(os.path.join(build, "build.json")))
    results = {"minutes": args.minutes, "budget_minutes": args.budget_minutes, "runs": args.runs,
               "windows": build_json["total"]["windows"], "training": trained, "evaluations": []}
    lines = []
    for sampler, limit in [("ddim 20", args.limit), ("ddpm", args.ddpm_limit)]:
        report, wall = evaluate(args, binary, build, fgd, checkpoints, sampler, limit)
        results["evaluations"].append({"sampler": sampler, "wall_s": wall, "report": report})
        ref = report["reference"]
        lines.append("\n{}: {} test windows, {} runs, eval {:.0f} s\n".format(
            report["sampler"], report["windows"], args.runs, wall))
        lines.append("| Method | G | FGD ↓ | BC ↑ | Jerk ↓ (cm/s³) | Jerk / real | Violation ↓ (cm) | diverged |")
        lines.append("|---|---|---|---|---|---|---|---|")
        lines.append("| Reference motion | — | — | {:.4f} | {:.0f} | 1.00 | {:.3f} | — |".format(
            ref["bc"], ref["jerk_cm_s3"], ref["violation_cm"]))
        for row in report["rows"]:
            label = row["label"].split(", G = ")[0]
            jerk = statistics.mean(r["jerk_cm_s3"] for r in row["runs"])
            diverged = sum(r["diverged_windows"] for r in row["runs"])
            lines.append("| {} | {:g} | {} | {} | {} | {:.2f} | {} | {} |".format(
                label, row["guidance"], cell(row["summary"], "fgd", 3), cell(row["summary"], "bc", 4),
                cell(row["summary"], "jerk_cm_s3", 0), jerk / ref["jerk_cm_s3"],
                cell(row["summary"], "violation_cm", 3), diverged))
    json.dump(results, open(os.path.join(args.work, "learn.json"), "w"), indent=2)
    print("Learning benchmark: {} windows built from synth --minutes {:g}; each model trained for {:g} minutes.".format(
        results["windows"], args.minutes, args.budget_minutes))
    for t in trained:
        print("  {}: {} updates, {:.3f} s/update, {:.0f} s wall, final loss {:.4f}".format(
            t["name"], t["updates"], t["calibrated_s_per_update"], t["wall_s"], t["final_loss"]))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
