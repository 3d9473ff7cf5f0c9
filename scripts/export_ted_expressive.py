#!/usr/bin/env python3
"""Export TED-Expressive (HA2G) from its LMDB environments to plain .npz files.

TED-Expressive ships as LMDB environments (train/, val/, test/, each with a
data.mdb) whose values are ``pyarrow.serialize(obj).to_buffer()``: pyarrow
0.14's legacy serialisation, which only the old HA2G Python stack can read.
Run this script once INSIDE that environment (Python 3.6/3.7,
pyarrow==0.14.1, lmdb 0.96, numpy >= 1.16):

    python export_ted_expressive.py --lmdb data/ted_expressive_dataset \\
        --out EXPORT_DIR [--splits train val test] [--limit N] [--skip-bad]

It writes, per clip, EXPORT_DIR/<split>/<vid>/<clip_index:04d>.npz and, when
the whole run succeeds, EXPORT_DIR/index.csv.  The format is described
machine-readably in schemas/ted-export.json (schema id
"gestadapt.ted-export/1"); in short, each npz (uncompressed, ZIP_STORED)
holds:

    schema          |S22      ()        b"gestadapt.ted-export/1"
    skeletons_3d    float32   (T,43,3)  joint positions, all-zero = missing
    framerate       float64   ()        the video's native fps
    audio_raw       float32   (N,)      16 kHz mono (empty if absent)
    audio_rate      int32     ()        16000
    vid             |S<n>     ()        video id, ASCII bytes
    clip_index      int32     ()        index of the clip in the record
    start_time      float64   ()        seconds in the source video
    end_time        float64   ()        seconds in the source video
    start_frame_no  int64     ()        frame number in the source video
    end_frame_no    int64     ()        frame number in the source video
    split           |S<n>     ()        b"train", b"val" or b"test"

Strings are fixed-width byte strings (numpy ``|S``), never numpy unicode
(``<U``), so a reader needs no UTF-32 support and nothing is pickled.

The conversion functions (clip_to_arrays, export_video, write_index, ...)
take already-deserialised Python objects and need only numpy, so they import
and are tested on a current Python (scripts/test_export_ted_expressive.py);
lmdb and pyarrow are imported only inside iter_lmdb_videos().

Source-format leniency (the exact types in the LMDB are not documented):
  * skeletons_3d may be a numpy array (T,43,3) or (T,129), or a list/tuple of
    per-frame arrays or nested lists of shape (43,3) or (129,), in any float
    or integer dtype (float16 and float32 both occur in this family of
    datasets); it is converted to float32 (float16 -> float32 is exact).
    A flat 129-vector is read joint-major: x0 y0 z0 x1 y1 z1 ...
  * audio_raw may be missing/None (-> empty array), a list, or an array of
    shape (N,), (N,1) or (1,N), any float dtype; converted to float32.
  * vid may be str or UTF-8 bytes.
A clip whose skeletons_3d is missing, empty, of the wrong shape, ragged,
non-numeric or non-finite raises ValueError naming the vid and the clip.

Exit status: 0 success, 1 error (missing LMDB, missing pyarrow/lmdb, bad
data without --skip-bad, I/O error), 2 usage error.
Progress goes to stderr.  Python 3.6 compatible: stdlib + numpy only, apart
from lmdb/pyarrow in the I/O function.
"""
import argparse
import csv
import math
import os
import re
import sys
import tempfile
from collections import OrderedDict

import numpy as np

SCHEMA_ID = "gestadapt.ted-export/1"
N_JOINTS = 43
AUDIO_RATE = 16000
SPLITS = ("train", "val", "test")
INDEX_NAME = "index.csv"
INDEX_COLUMNS = (
    "split",
    "vid",
    "clip_index",
    "path",
    "frames",
    "framerate",
    "start_time",
    "end_time",
    "audio_samples",
)
# The order and dtype of the keys written into every npz.
NPZ_KEYS = (
    ("schema", "|S"),
    ("skeletons_3d", "<f4"),
    ("framerate", "<f8"),
    ("audio_raw", "<f4"),
    ("audio_rate", "<i4"),
    ("vid", "|S"),
    ("clip_index", "<i4"),
    ("start_time", "<f8"),
    ("end_time", "<f8"),
    ("start_frame_no", "<i8"),
    ("end_frame_no", "<i8"),
    ("split", "|S"),
)
# TED-Expressive's 43-joint order (HA2G dir_vec_pairs; ExPose keypoint names).
JOINT_NAMES = (
    "spine3", "neck", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist",
    "left_index1", "left_index2", "left_index3",
    "left_middle1", "left_middle2", "left_middle3",
    "left_pinky1", "left_pinky2", "left_pinky3",
    "left_ring1", "left_ring2", "left_ring3",
    "left_thumb1", "left_thumb2", "left_thumb3",
    "right_index1", "right_index2", "right_index3",
    "right_middle1", "right_middle2", "right_middle3",
    "right_pinky1", "right_pinky2", "right_pinky3",
    "right_ring1", "right_ring2", "right_ring3",
    "right_thumb1", "right_thumb2", "right_thumb3",
    "nose", "right_eye", "left_eye", "right_ear", "left_ear",
)
assert len(JOINT_NAMES) == N_JOINTS

# Names that become path components: no separators, no leading dot.
_SAFE_NAME = re.compile(r"^[A-Za-z0-9_-][A-Za-z0-9_.-]{0,199}$")


class ExportError(Exception):
    """A fatal problem outside the data itself (missing files or modules)."""


# --------------------------------------------------------------------------
# pure conversion functions (numpy only)


def _where(vid, clip_index):
    return "vid {!r} clip {}".format(vid, clip_index)


def normalise_vid(raw):
    """The video id as str; bytes are decoded as UTF-8.  It must be usable as
    a single path component ([A-Za-z0-9_.-], not starting with '.')."""
    if isinstance(raw, bytes):
        try:
            raw = raw.decode("utf-8")
        except UnicodeDecodeError:
            raise ValueError("vid {!r} is not valid UTF-8".format(raw))
    if not isinstance(raw, str):
        raise ValueError(
            "vid must be a str, got {} ({!r})".format(type(raw).__name__, raw))
    vid = str(raw)
    if not _SAFE_NAME.match(vid):
        raise ValueError(
            "vid {!r} cannot be used as a directory name "
            "(expected [A-Za-z0-9_.-], not starting with '.')".format(vid))
    return vid


def _check_split(split):
    if not isinstance(split, str) or not _SAFE_NAME.match(split):
        raise ValueError("bad split name {!r}".format(split))
    return split


def _bytes_scalar(text):
    """A 0-d fixed-width byte-string array (|S<n>, n >= 1)."""
    return np.array(text.encode("utf-8"), dtype="S")


def _finite_float(value, what):
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError("{}: not a number: {!r}".format(what, value))
    if not math.isfinite(x):
        raise ValueError("{}: not finite: {!r}".format(what, value))
    return x


def _integer(value, what):
    if isinstance(value, (bool, np.bool_)):
        raise ValueError("{}: not an integer: {!r}".format(what, value))
    if isinstance(value, (int, np.integer)):
        return int(value)
    x = _finite_float(value, what)
    if x != math.floor(x):
        raise ValueError("{}: not an integer: {!r}".format(what, value))
    return int(x)


def video_vid(video):
    """The (normalised) vid of a deserialised video record."""
    if not isinstance(video, dict):
        raise ValueError(
            "video record is a {}, not a dict".format(type(video).__name__))
    if "vid" not in video:
        raise ValueError("video record has no 'vid'")
    return normalise_vid(video["vid"])


def video_clips(video):
    """The list of clips of a video record (validated to be a sequence)."""
    vid = video_vid(video)
    clips = video.get("clips")
    if not isinstance(clips, (list, tuple)):
        raise ValueError("vid {!r}: 'clips' is a {}, not a list".format(
            vid, type(clips).__name__))
    return clips


def skeletons_to_array(skeletons, where="skeletons_3d"):
    """skeletons_3d (array (T,43,3)/(T,129), or a sequence of per-frame
    (43,3)/(129,) arrays or nested lists) as a C-ordered float32 (T,43,3)
    array.  All-zero frames (no detection) are kept as they are."""
    if skeletons is None:
        raise ValueError("{}: skeletons_3d is missing".format(where))
    if isinstance(skeletons, np.ndarray) and skeletons.dtype != object:
        arr = skeletons
        if arr.dtype.kind not in "fiu":
            raise ValueError("{}: skeletons_3d has non-numeric dtype {}".format(
                where, arr.dtype))
        if arr.ndim >= 1 and arr.shape[0] == 0:
            raise ValueError("{}: skeletons_3d is empty (0 frames)".format(where))
        if arr.ndim == 3 and arr.shape[1:] == (N_JOINTS, 3):
            pass
        elif arr.ndim == 2 and arr.shape[1] == N_JOINTS * 3:
            arr = arr.reshape(arr.shape[0], N_JOINTS, 3)
        else:
            raise ValueError(
                "{}: skeletons_3d has shape {}, expected (T, {}, 3) or "
                "(T, {})".format(where, arr.shape, N_JOINTS, N_JOINTS * 3))
        out = np.ascontiguousarray(arr, dtype="<f4")
    else:
        if isinstance(skeletons, (str, bytes, dict)):
            raise ValueError("{}: skeletons_3d is a {}, not a frame "
                             "sequence".format(where, type(skeletons).__name__))
        try:
            frames = list(skeletons)
        except TypeError:
            raise ValueError("{}: skeletons_3d is a {}, not a frame "
                             "sequence".format(where, type(skeletons).__name__))
        if not frames:
            raise ValueError("{}: skeletons_3d is empty (0 frames)".format(where))
        out = np.empty((len(frames), N_JOINTS, 3), dtype="<f4")
        for i, frame in enumerate(frames):
            try:
                a = np.asarray(frame)
            except (TypeError, ValueError) as e:
                raise ValueError("{} frame {}: cannot read as an array ({})".format(
                    where, i, e))
            if a.dtype.kind not in "fiu":
                raise ValueError(
                    "{} frame {}: non-numeric or ragged (dtype {})".format(
                        where, i, a.dtype))
            if a.shape != (N_JOINTS, 3) and a.shape != (N_JOINTS * 3,):
                raise ValueError(
                    "{} frame {}: shape {}, expected ({}, 3) or ({},)".format(
                        where, i, a.shape, N_JOINTS, N_JOINTS * 3))
            out[i] = a.reshape(N_JOINTS, 3)
    finite = np.isfinite(out).reshape(out.shape[0], -1).all(axis=1)
    if not finite.all():
        bad = int(np.flatnonzero(~finite)[0])
        raise ValueError("{} frame {}: non-finite joint position".format(
            where, bad))
    return out


def audio_to_array(audio, where="audio_raw"):
    """audio_raw as a 1-D float32 array; an empty one when absent."""
    if audio is None:
        return np.zeros((0,), dtype="<f4")
    try:
        a = np.asarray(audio)
    except (TypeError, ValueError) as e:
        raise ValueError("{}: audio_raw cannot be read as an array ({})".format(
            where, e))
    if a.size == 0:
        return np.zeros((0,), dtype="<f4")
    if a.dtype.kind not in "fiu":
        raise ValueError("{}: audio_raw has non-numeric dtype {}".format(
            where, a.dtype))
    if a.ndim == 2 and 1 in a.shape:
        a = a.reshape(-1)
    if a.ndim != 1:
        raise ValueError("{}: audio_raw has shape {}, expected (N,)".format(
            where, a.shape))
    out = np.ascontiguousarray(a, dtype="<f4")
    if not np.isfinite(out).all():
        raise ValueError("{}: audio_raw has non-finite samples".format(where))
    return out


def clip_to_arrays(video, clip_index, split):
    """The npz arrays (an ordered dict of key -> numpy array, in NPZ_KEYS
    order) of clip `clip_index` of a deserialised video record.  Raises
    ValueError naming the vid and the clip when the clip is malformed."""
    vid = video_vid(video)
    _check_split(split)
    clips = video_clips(video)
    where = _where(vid, clip_index)
    if isinstance(clip_index, bool) or not isinstance(clip_index, (int, np.integer)):
        raise ValueError("{}: clip index must be an int".format(where))
    clip_index = int(clip_index)
    if not 0 <= clip_index < len(clips):
        raise ValueError("{}: no such clip (the video has {})".format(
            where, len(clips)))
    clip = clips[clip_index]
    if not isinstance(clip, dict):
        raise ValueError("{}: clip is a {}, not a dict".format(
            where, type(clip).__name__))
    if "framerate" not in video:
        raise ValueError("vid {!r}: video record has no 'framerate'".format(vid))
    framerate = _finite_float(video["framerate"], "vid {!r} framerate".format(vid))
    if framerate <= 0:
        raise ValueError("vid {!r}: framerate {!r} is not positive".format(
            vid, framerate))
    for key in ("start_time", "end_time", "start_frame_no", "end_frame_no"):
        if key not in clip:
            raise ValueError("{}: clip has no {!r}".format(where, key))
    if "skeletons_3d" not in clip:
        raise ValueError("{}: clip has no 'skeletons_3d'".format(where))
    skeletons = skeletons_to_array(clip["skeletons_3d"], where)
    audio = audio_to_array(clip.get("audio_raw"), where)
    start_time = _finite_float(clip["start_time"], where + " start_time")
    end_time = _finite_float(clip["end_time"], where + " end_time")
    start_frame = _integer(clip["start_frame_no"], where + " start_frame_no")
    end_frame = _integer(clip["end_frame_no"], where + " end_frame_no")

    values = {
        "schema": _bytes_scalar(SCHEMA_ID),
        "skeletons_3d": skeletons,
        "framerate": np.array(framerate, dtype="<f8"),
        "audio_raw": audio,
        "audio_rate": np.array(AUDIO_RATE, dtype="<i4"),
        "vid": _bytes_scalar(vid),
        "clip_index": np.array(clip_index, dtype="<i4"),
        "start_time": np.array(start_time, dtype="<f8"),
        "end_time": np.array(end_time, dtype="<f8"),
        "start_frame_no": np.array(start_frame, dtype="<i8"),
        "end_frame_no": np.array(end_frame, dtype="<i8"),
        "split": _bytes_scalar(split),
    }
    # Python 3.6 dicts keep insertion order only as an implementation
    # detail; build the result explicitly in NPZ_KEYS order.
    return OrderedDict((key, values[key]) for key, _ in NPZ_KEYS)


def clip_relpath(split, vid, clip_index):
    """Path of a clip's npz relative to the export directory ('/'-separated)."""
    return "{}/{}/{:04d}.npz".format(split, vid, int(clip_index))


def index_row(arrays, relpath):
    """The index.csv row (a dict keyed by INDEX_COLUMNS) of one clip."""
    return {
        "split": arrays["split"].item().decode("utf-8"),
        "vid": arrays["vid"].item().decode("utf-8"),
        "clip_index": int(arrays["clip_index"]),
        "path": relpath,
        "frames": int(arrays["skeletons_3d"].shape[0]),
        "framerate": float(arrays["framerate"]),
        "start_time": float(arrays["start_time"]),
        "end_time": float(arrays["end_time"]),
        "audio_samples": int(arrays["audio_raw"].shape[0]),
    }


def _file_mode():
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def _atomic_write(path, write, mode="wb"):
    """Write `path` through write(fileobj) into a temporary file in the same
    directory, then rename it into place; the temporary file is removed on
    failure."""
    directory, name = os.path.split(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix="." + name + ".", suffix=".tmp",
                               dir=directory)
    try:
        kwargs = {"newline": ""} if "b" not in mode else {}
        if "b" not in mode:
            kwargs["encoding"] = "utf-8"
        with os.fdopen(fd, mode, **kwargs) as f:
            write(f)
        os.chmod(tmp, _file_mode())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def write_npz(arrays, path):
    """Write the arrays as an uncompressed .npz, atomically."""
    for key, value in arrays.items():
        if value.dtype == object:
            raise ValueError("{}: object array for key {!r}".format(path, key))
    _atomic_write(path, lambda f: np.savez(f, **arrays))


def export_video(video, split, out_dir, on_bad_clip=None):
    """Export every clip of a deserialised video record to
    out_dir/<split>/<vid>/<clip_index:04d>.npz; returns the index rows.

    By default a malformed clip raises ValueError before anything of the
    video is written.  With on_bad_clip(vid, clip_index, error) given, bad
    clips are reported through it and skipped instead."""
    _check_split(split)
    vid = video_vid(video)
    clips = video_clips(video)
    converted = []
    for i in range(len(clips)):
        try:
            converted.append((i, clip_to_arrays(video, i, split)))
        except ValueError as e:
            if on_bad_clip is None:
                raise
            on_bad_clip(vid, i, e)
    rows = []
    if not converted:
        return rows
    video_dir = os.path.join(out_dir, split, vid)
    if not os.path.isdir(video_dir):
        os.makedirs(video_dir)
    for i, arrays in converted:
        rel = clip_relpath(split, vid, i)
        write_npz(arrays, os.path.join(out_dir, *rel.split("/")))
        rows.append(index_row(arrays, rel))
    return rows


def _csv_value(value):
    if isinstance(value, float):
        return repr(value)  # shortest round-trip form
    return str(value)


def write_index(rows, path):
    """Write index.csv (header INDEX_COLUMNS, UTF-8, '\\n' line ends, floats
    in shortest round-trip form) atomically: temporary name, then rename."""
    def write(f):
        w = csv.writer(f, lineterminator="\n")
        w.writerow(INDEX_COLUMNS)
        for row in rows:
            w.writerow([_csv_value(row[c]) for c in INDEX_COLUMNS])
    _atomic_write(path, write, mode="w")


# --------------------------------------------------------------------------
# I/O: LMDB + pyarrow (HA2G environment only)


def iter_lmdb_videos(split_dir, on_bad_value=None):
    """Yield (key, n_entries, video) for every value of the LMDB environment
    in split_dir, deserialised with pyarrow.deserialize (pyarrow 0.14).

    A value that does not deserialise raises ValueError, or, with
    on_bad_value(key, error) given, is reported through it and skipped."""
    if not os.path.isfile(os.path.join(split_dir, "data.mdb")):
        raise ExportError("no LMDB environment at {} (data.mdb missing)".format(
            split_dir))
    try:
        import lmdb
        import pyarrow
    except ImportError as e:
        raise ExportError(
            "{}: run this script in the HA2G environment (Python 3.6/3.7, "
            "pyarrow==0.14.1, lmdb)".format(e))
    if not hasattr(pyarrow, "deserialize"):
        raise ExportError(
            "pyarrow {} has no deserialize(); TED-Expressive needs "
            "pyarrow==0.14.1".format(getattr(pyarrow, "__version__", "?")))
    # As HA2G's own loaders open it.
    env = lmdb.open(split_dir, readonly=True, lock=False)
    try:
        with env.begin(write=False) as txn:
            n = int(txn.stat()["entries"])
            for key, value in txn.cursor():
                try:
                    video = pyarrow.deserialize(value)
                except Exception as e:
                    error = ValueError("{} key {!r}: cannot deserialise "
                                       "({}: {})".format(split_dir, key,
                                                        type(e).__name__, e))
                    if on_bad_value is None:
                        raise error
                    on_bad_value(key, error)
                    continue
                yield key, n, video
    finally:
        env.close()


def _log(message):
    print(message, file=sys.stderr, flush=True)


def export_split(lmdb_root, split, out_dir, limit=None, skip_bad=False,
                 log=_log):
    """Export the first `limit` (default: all) videos of one split; returns
    (rows, n_skipped_clips, n_skipped_videos)."""
    split_dir = os.path.join(lmdb_root, split)
    rows = []
    seen = set()
    skipped = [0, 0]

    def on_bad_clip(vid, clip_index, error):
        skipped[0] += 1
        log("[{}] skipping {}".format(split, error))

    def on_bad_value(key, error):
        skipped[1] += 1
        log("[{}] skipping {}".format(split, error))

    videos = iter_lmdb_videos(split_dir, on_bad_value if skip_bad else None)
    done = 0
    try:
        for key, n, video in videos:
            done += 1
            try:
                vid = video_vid(video)
                if vid in seen:
                    raise ValueError("vid {!r} occurs twice in split {} "
                                     "(key {!r})".format(vid, split, key))
                seen.add(vid)
                video_rows = export_video(video, split, out_dir,
                                          on_bad_clip if skip_bad else None)
            except ValueError as e:
                if not skip_bad:
                    raise
                skipped[1] += 1
                log("[{}] skipping video at key {!r}: {}".format(split, key, e))
                video_rows = None
            if video_rows is not None:
                rows.extend(video_rows)
                log("[{}] {}/{} {}: {} clips, {} frames".format(
                    split, done, n if limit is None else min(n, limit), vid,
                    len(video_rows), sum(r["frames"] for r in video_rows)))
            if limit is not None and done >= limit:
                break
    finally:
        videos.close()
    return rows, skipped[0], skipped[1]


def _positive_int(text):
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError("not an integer: {!r}".format(text))
    if n < 1:
        raise argparse.ArgumentTypeError("must be >= 1: {}".format(n))
    return n


def build_parser():
    p = argparse.ArgumentParser(
        description="Export TED-Expressive LMDB (pyarrow 0.14) to npz files "
                    "(schema {}).".format(SCHEMA_ID))
    p.add_argument("--lmdb", required=True,
                   help="dataset root holding train/ val/ test/ LMDB "
                        "environments (e.g. data/ted_expressive_dataset)")
    p.add_argument("--out", required=True, help="export directory")
    p.add_argument("--splits", nargs="+", choices=SPLITS, default=list(SPLITS),
                   help="splits to export (default: all)")
    p.add_argument("--limit", type=_positive_int, default=None,
                   help="export only the first N videos of each split")
    p.add_argument("--skip-bad", action="store_true",
                   help="report and skip malformed clips/videos instead of "
                        "stopping")
    return p


def main(argv=None):
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as e:  # argparse: 2 for usage errors, 0 for --help
        return e.code if isinstance(e.code, int) else 2
    splits = []
    for s in args.splits:
        if s not in splits:
            splits.append(s)
    try:
        if not os.path.isdir(args.lmdb):
            raise ExportError("--lmdb {} is not a directory".format(args.lmdb))
        for s in splits:  # fail before exporting anything
            if not os.path.isfile(os.path.join(args.lmdb, s, "data.mdb")):
                raise ExportError("no LMDB environment at {} (data.mdb "
                                  "missing)".format(os.path.join(args.lmdb, s)))
        if not os.path.isdir(args.out):
            os.makedirs(args.out)
        rows = []
        skipped_clips = skipped_videos = 0
        for s in splits:
            split_rows, sc, sv = export_split(args.lmdb, s, args.out,
                                              args.limit, args.skip_bad)
            _log("[{}] done: {} clips{}".format(
                s, len(split_rows),
                "" if not (sc or sv) else
                " ({} clips and {} videos skipped)".format(sc, sv)))
            rows.extend(split_rows)
            skipped_clips += sc
            skipped_videos += sv
        index_path = os.path.join(args.out, INDEX_NAME)
        write_index(rows, index_path)
        _log("wrote {} ({} clips; schema {}){}".format(
            index_path, len(rows), SCHEMA_ID,
            "" if not (skipped_clips or skipped_videos) else
            "; skipped {} clips, {} videos".format(skipped_clips, skipped_videos)))
        return 0
    except ExportError as e:
        _log("error: {}".format(e))
        return 1
    except ValueError as e:
        _log("error: {} (use --skip-bad to skip malformed clips)".format(e))
        return 1
    except (OSError, IOError) as e:
        _log("error: {}".format(e))
        return 1
    except KeyboardInterrupt:
        _log("interrupted")
        return 1


if __name__ == "__main__":
    sys.exit(main())
