"""The Python side of benches/eval.rs: the evaluation metrics as a Python
script computes them, timed on N windows — librosa's onset_detect (defaults,
16 kHz) on N windows of 36,266 samples, and the sqrtm Fréchet distance
(scripts/oracle_fgd.py) between two sets of M 32-D features.

Usage: python3 scripts/bench_eval_peer.py --windows N --features M
Prints {"onsets_s": ..., "fgd_s": ..., "librosa": ..., "scipy": ...}.
"""

import argparse
import json
import os
import sys
import time

import librosa
import numpy as np
import scipy

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from oracle_fgd import frechet  # noqa: E402


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--windows", type=int, required=True)
    parser.add_argument("--features", type=int, required=True)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    n = args.windows
    # Speech-like bursts: noise under a slow envelope.
    t = np.arange(36266) / 16000.0
    envelope = (np.sin(2 * np.pi * 2.3 * t) > 0.3).astype(np.float32)
    audio = [(rng.standard_normal(36266).astype(np.float32) * 0.1 * envelope) for _ in range(n)]
    librosa.onset.onset_detect(y=audio[0], sr=16000)  # warm-up (numba, caches)
    began = time.perf_counter()
    for y in audio:
        librosa.onset.onset_detect(y=y, sr=16000)
    onsets_s = time.perf_counter() - began
    a = rng.standard_normal((args.features, 32))
    b = rng.standard_normal((args.features, 32)) + 0.2
    began = time.perf_counter()
    frechet(a, b)
    fgd_s = time.perf_counter() - began
    print(json.dumps({"onsets_s": onsets_s, "fgd_s": fgd_s, "librosa": librosa.__version__, "scipy": scipy.__version__}))


if __name__ == "__main__":
    main()
