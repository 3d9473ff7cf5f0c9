#!/usr/bin/env python3
"""Oracle for src/eval/onsets.rs: librosa's default onset envelope and onsets.

Usage: python3 scripts/oracle_onsets.py FILE.wav [FILE.wav ...]

Each file is loaded at its own sample rate as mono float32
(librosa.load(path, sr=None, mono=True)); the script prints one JSON object on
stdout with the librosa version and, per file, the sample rate, the onset
frames of librosa.onset.onset_detect(y=y, sr=sr) and the envelope of
librosa.onset.onset_strength(y=y, sr=sr), both with every other argument at its
default. Needs librosa 0.11.0 (see scripts/requirements-test.txt).
"""

import json
import sys

import librosa


def analyse(path):
    """Return the oracle record of one audio file."""
    y, sr = librosa.load(path, sr=None, mono=True)
    envelope = librosa.onset.onset_strength(y=y, sr=sr)
    frames = librosa.onset.onset_detect(y=y, sr=sr)
    return {
        "path": path,
        "sample_rate": int(sr),
        "frames": [int(f) for f in frames],
        "envelope": [float(v) for v in envelope],
    }


def main(argv):
    if not argv:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    result = {
        "librosa": librosa.__version__,
        "files": [analyse(path) for path in argv],
    }
    json.dump(result, sys.stdout)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
