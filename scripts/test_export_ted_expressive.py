#!/usr/bin/env python3
"""Tests for scripts/export_ted_expressive.py on a current Python + numpy.

No lmdb, pyarrow or real data: the video records are invented in code (the
deserialised form the HA2G LMDB values take), and the LMDB/pyarrow layer is
replaced by small fakes placed in sys.modules for the end-to-end tests.

    python3 scripts/test_export_ted_expressive.py

Prints one line per test and a closing "N passed, N failed" line; exits 0
when every test passed, 1 otherwise.
"""
import ast
import contextlib
import csv
import io
import json
import math
import os
import pickle
import shutil
import subprocess
import sys
import tempfile
import traceback
import types
import zipfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import export_ted_expressive as ex  # noqa: E402

SCHEMA_PATH = os.path.join(HERE, os.pardir, "schemas", "ted-export.json")
VID = "Zq3-x_9Tk0A"  # invented, YouTube-id shaped

# --------------------------------------------------------------------------
# invented records


def frame_values(t, scale=1.0):
    """A deterministic invented (43,3) pose for frame t (float64)."""
    j = np.arange(ex.N_JOINTS, dtype=np.float64)[:, None]
    c = np.arange(3, dtype=np.float64)[None, :]
    return scale * (0.01 * j - 0.2 * c + 0.05 * np.sin(0.3 * t + j + c))


def make_video(vid=VID):
    """2 clips: clip 0 = 40 frames as a list of float16 (43,3) arrays with
    frames 10..17 all zero and float16 audio; clip 1 = a float32 (25,129)
    array, no audio key."""
    frames0 = []
    for t in range(40):
        if 10 <= t < 18:
            frames0.append(np.zeros((43, 3), dtype=np.float16))
        else:
            frames0.append(frame_values(t).astype(np.float16))
    audio0 = (0.5 * np.sin(np.arange(2130) * 0.07)).astype(np.float16)
    flat1 = np.stack([frame_values(t, 0.5).reshape(-1) for t in range(25)]
                     ).astype(np.float32)
    return {
        "vid": vid,
        "framerate": 29.97,
        "clips": [
            {
                "words": [["hello", 1.0, 1.25], ["world", 1.3, 1.6]],
                "skeletons": [[0.0] * 24 for _ in range(40)],
                "skeletons_3d": frames0,
                "audio_feat": np.zeros((128, 5), dtype=np.float16),
                "audio_raw": audio0,
                "start_frame_no": 120,
                "end_frame_no": 160,
                "start_time": 4.004,
                "end_time": 5.3386,
            },
            {
                "words": [],
                "skeletons_3d": flat1,
                "start_frame_no": np.int64(300),
                "end_frame_no": 325.0,
                "start_time": np.float64(10.01),
                "end_time": 10.844,
            },
        ],
    }


def expected_skeletons(video, clip_index):
    sk = video["clips"][clip_index]["skeletons_3d"]
    return np.asarray(sk).astype(np.float32).reshape(-1, 43, 3)


@contextlib.contextmanager
def tempdir():
    d = tempfile.mkdtemp(prefix="ted-export-test-")
    try:
        yield d
    finally:
        shutil.rmtree(d)


def all_files(root):
    out = []
    for dirpath, _dirs, files in os.walk(root):
        for f in files:
            out.append(os.path.relpath(os.path.join(dirpath, f), root)
                       .replace(os.sep, "/"))
    return sorted(out)


def expect_value_error(fn, *needles):
    try:
        fn()
    except ValueError as e:
        msg = str(e)
        for n in needles:
            assert n in msg, "message {!r} lacks {!r}".format(msg, n)
        return msg
    raise AssertionError("no ValueError raised")


def read_index(path):
    with open(path, "rb") as f:
        raw = f.read()
    assert b"\r" not in raw, "index.csv has CR line ends"
    assert raw.endswith(b"\n")
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.reader(f))


# --------------------------------------------------------------------------
# tests: pure functions


def test_export_video_npz_contents():
    video = make_video()
    with tempdir() as out:
        rows = ex.export_video(video, "train", out)
        assert all_files(out) == ["train/{}/0000.npz".format(VID),
                                  "train/{}/0001.npz".format(VID)], all_files(out)
        names = [k for k, _ in ex.NPZ_KEYS]
        assert names == ["schema", "skeletons_3d", "framerate", "audio_raw",
                         "audio_rate", "vid", "clip_index", "start_time",
                         "end_time", "start_frame_no", "end_frame_no", "split"]
        clip_meta = [(120, 160, 4.004, 5.3386, 40, 2130),
                     (300, 325, 10.01, 10.844, 25, 0)]
        for ci, (sf, ef, st, et, nframes, nsamp) in enumerate(clip_meta):
            path = os.path.join(out, "train", VID, "{:04d}.npz".format(ci))
            with zipfile.ZipFile(path) as z:
                infos = z.infolist()
                assert [i.filename for i in infos] == [n + ".npy" for n in names]
                assert all(i.compress_type == zipfile.ZIP_STORED for i in infos)
            with np.load(path) as z:  # allow_pickle=False by default
                assert list(z.files) == names, z.files
                a = {k: z[k] for k in z.files}
            expect = {
                "schema": ("|S22", ()),
                "skeletons_3d": ("<f4", (nframes, 43, 3)),
                "framerate": ("<f8", ()),
                "audio_raw": ("<f4", (nsamp,)),
                "audio_rate": ("<i4", ()),
                "vid": ("|S11", ()),
                "clip_index": ("<i4", ()),
                "start_time": ("<f8", ()),
                "end_time": ("<f8", ()),
                "start_frame_no": ("<i8", ()),
                "end_frame_no": ("<i8", ()),
                "split": ("|S5", ()),
            }
            for k, (dt, shape) in expect.items():
                assert a[k].dtype.str == dt, (ci, k, a[k].dtype.str)
                assert a[k].shape == shape, (ci, k, a[k].shape)
            assert a["schema"].item() == b"gestadapt.ted-export/1"
            assert a["vid"].item() == VID.encode("ascii")
            assert a["split"].item() == b"train"
            assert int(a["clip_index"]) == ci
            assert int(a["audio_rate"]) == 16000
            assert float(a["framerate"]) == 29.97
            assert int(a["start_frame_no"]) == sf
            assert int(a["end_frame_no"]) == ef
            assert float(a["start_time"]) == st
            assert float(a["end_time"]) == et
            sk = a["skeletons_3d"]
            assert np.array_equal(sk, expected_skeletons(video, ci))
            assert sk.flags["C_CONTIGUOUS"]
            if ci == 0:
                # float16 -> float32 is exact
                for t in range(40):
                    src = video["clips"][0]["skeletons_3d"][t]
                    assert np.array_equal(sk[t], src.astype(np.float32))
                zero = np.all(sk.reshape(40, -1) == 0, axis=1)
                assert list(np.flatnonzero(zero)) == list(range(10, 18)), zero
                audio = video["clips"][0]["audio_raw"].astype(np.float32)
                assert np.array_equal(a["audio_raw"], audio)
            else:
                flat = video["clips"][1]["skeletons_3d"]
                # joint-major flattening: flat[t, 3*j + c] == sk[t, j, c]
                assert sk[7, 5, 2] == flat[7, 17]
                assert sk[24, 42, 0] == flat[24, 126]
                assert not np.any(np.all(sk.reshape(25, -1) == 0, axis=1))
        assert rows == [
            {"split": "train", "vid": VID, "clip_index": 0,
             "path": "train/{}/0000.npz".format(VID), "frames": 40,
             "framerate": 29.97, "start_time": 4.004, "end_time": 5.3386,
             "audio_samples": 2130},
            {"split": "train", "vid": VID, "clip_index": 1,
             "path": "train/{}/0001.npz".format(VID), "frames": 25,
             "framerate": 29.97, "start_time": 10.01, "end_time": 10.844,
             "audio_samples": 0},
        ], rows
        for r in rows:
            assert os.path.isfile(os.path.join(out, *r["path"].split("/")))


def test_write_index_roundtrip():
    video = make_video()
    with tempdir() as out:
        rows = ex.export_video(video, "val", out)
        rows += ex.export_video(make_video("other.vid_2"), "val", out)
        path = os.path.join(out, "index.csv")
        ex.write_index(rows, path)
        leftovers = [f for f in all_files(out) if f.endswith(".tmp")]
        assert not leftovers, leftovers
        table = read_index(path)
        assert table[0] == ["split", "vid", "clip_index", "path", "frames",
                            "framerate", "start_time", "end_time",
                            "audio_samples"], table[0]
        assert list(table[0]) == list(ex.INDEX_COLUMNS)
        assert len(table) == 5
        assert table[1] == ["val", VID, "0", "val/{}/0000.npz".format(VID), "40",
                            "29.97", "4.004", "5.3386", "2130"], table[1]
        assert table[4] == ["val", "other.vid_2", "1", "val/other.vid_2/0001.npz",
                            "25", "29.97", "10.01", "10.844", "0"], table[4]
        for line, row in zip(table[1:], rows):
            assert float(line[6]) == row["start_time"]  # exact round trip
            assert os.path.isfile(os.path.join(out, *line[3].split("/")))
        # overwriting is atomic too and leaves no temporary file
        ex.write_index(rows[:1], path)
        assert len(read_index(path)) == 2
        assert sorted(os.listdir(out)) == ["index.csv", "val"]
        if os.name == "posix":
            umask = os.umask(0)
            os.umask(umask)
            assert os.stat(path).st_mode & 0o777 == 0o666 & ~umask


def object_array(items):
    out = np.empty(len(items), dtype=object)
    for i, item in enumerate(items):
        out[i] = item
    return out


def test_skeleton_input_variants():
    base = np.stack([frame_values(t) for t in range(6)])  # (6,43,3) float64
    want = base.astype(np.float32)
    variants = {
        "array (T,43,3) float64": base,
        "array (T,43,3) float16": base.astype(np.float16),
        "array (T,129) float64": base.reshape(6, 129),
        "list of (43,3) float32": [f.astype(np.float32) for f in base],
        "list of nested lists": [f.tolist() for f in base],
        "tuple of (129,) lists": tuple(f.reshape(-1).tolist() for f in base),
        "list of (129,) float16": [f.reshape(-1).astype(np.float16) for f in base],
        "object array of frames": object_array(list(base)),
    }
    for name, sk in variants.items():
        got = ex.skeletons_to_array(sk, "test")
        assert got.dtype.str == "<f4" and got.shape == (6, 43, 3), name
        tol = 0 if "float16" not in name else 1e-3
        assert np.allclose(got, want, rtol=0, atol=tol), name
        if "float16" in name:
            assert np.array_equal(got, np.asarray(sk).astype(np.float32)
                                  .reshape(6, 43, 3)), name
    # integer zeros (a missing frame written as ints) mix with floats
    mixed = [np.zeros((43, 3), dtype=np.int64)] + [base[1].astype(np.float16)]
    got = ex.skeletons_to_array(mixed, "test")
    assert np.all(got[0] == 0) and np.array_equal(got[1], base[1].astype(np.float16)
                                                  .astype(np.float32))


def test_malformed_clip_raises_naming_vid_and_clip():
    good = make_video()["clips"][0]["skeletons_3d"]
    bad_frames = list(good)
    bad_frames[5] = np.zeros((42, 3), dtype=np.float16)
    nan_frames = [f.copy() for f in good]
    nan_frames[7][3, 1] = np.nan
    cases = {
        "empty list": ([], "empty"),
        "empty array": (np.zeros((0, 43, 3), np.float16), "empty"),
        "None": (None, "missing"),
        "42 joints": (np.zeros((4, 42, 3), np.float32), "(4, 42, 3)"),
        "2 coords": (np.zeros((4, 43, 2), np.float32), "(4, 43, 2)"),
        "flat 126": (np.zeros((4, 126), np.float32), "(4, 126)"),
        "one frame only": (np.zeros((43, 3), np.float32), "shape"),
        "ragged frame 5": (bad_frames, "frame 5"),
        "nan frame 7": (nan_frames, "frame 7"),
        "strings": (["a", "b"], "frame 0"),
        "not a sequence": (3.5, "not a frame sequence"),
        "a string": ("abc", "not a frame sequence"),
    }
    for name, (sk, needle) in cases.items():
        video = make_video()
        video["clips"][1]["skeletons_3d"] = sk
        msg = expect_value_error(lambda: ex.clip_to_arrays(video, 1, "test"),
                                 repr(VID), "clip 1", needle)
        assert msg, name
        # export_video raises and writes nothing of the video
        with tempdir() as out:
            expect_value_error(lambda: ex.export_video(video, "test", out),
                               repr(VID), "clip 1")
            assert all_files(out) == [], (name, all_files(out))
    video = make_video()
    del video["clips"][0]["skeletons_3d"]
    expect_value_error(lambda: ex.clip_to_arrays(video, 0, "train"),
                       repr(VID), "clip 0", "skeletons_3d")
    video = make_video()
    del video["clips"][0]["start_time"]
    expect_value_error(lambda: ex.clip_to_arrays(video, 0, "train"),
                       repr(VID), "clip 0", "start_time")
    expect_value_error(lambda: ex.clip_to_arrays(make_video(), 2, "train"),
                       repr(VID), "clip 2", "no such clip")


def test_skip_bad_clip_with_callback():
    video = make_video()
    video["clips"][0]["skeletons_3d"] = []
    seen = []
    with tempdir() as out:
        rows = ex.export_video(video, "train", out,
                               on_bad_clip=lambda v, i, e: seen.append((v, i, str(e))))
        assert [r["clip_index"] for r in rows] == [1]
        assert all_files(out) == ["train/{}/0001.npz".format(VID)]
        assert len(seen) == 1 and seen[0][:2] == (VID, 0) and VID in seen[0][2]
    video["clips"][1]["skeletons_3d"] = None  # now every clip is bad
    seen = []
    with tempdir() as out:
        rows = ex.export_video(video, "train", out,
                               on_bad_clip=lambda v, i, e: seen.append(i))
        assert rows == [] and seen == [0, 1] and all_files(out) == []
        assert os.listdir(out) == []  # no empty video directory either


def test_audio_variants():
    f = ex.audio_to_array
    assert f(None).dtype.str == "<f4" and f(None).shape == (0,)
    assert f([]).shape == (0,) and f(np.zeros(0, np.float16)).shape == (0,)
    assert np.array_equal(f([0.25, -0.5]), np.array([0.25, -0.5], np.float32))
    col = (np.arange(6) / 8.0).astype(np.float16).reshape(6, 1)
    assert f(col).shape == (6,) and np.array_equal(f(col), col[:, 0].astype(np.float32))
    assert f(col.T).shape == (6,)
    expect_value_error(lambda: f(np.zeros((2, 5), np.float16), ), "(2, 5)")
    expect_value_error(lambda: f(np.array([0.1, np.inf], np.float16)), "non-finite")
    video = make_video()
    video["clips"][0]["audio_raw"] = None
    a = ex.clip_to_arrays(video, 0, "train")
    assert a["audio_raw"].shape == (0,) and a["audio_raw"].dtype.str == "<f4"
    video["clips"][0]["audio_raw"] = np.zeros((3, 3), np.float16)
    expect_value_error(lambda: ex.clip_to_arrays(video, 0, "train"),
                       repr(VID), "clip 0", "audio_raw")


def test_vid_encoding_and_path_safety():
    video = make_video(VID.encode("utf-8"))  # bytes vid -> str
    a = ex.clip_to_arrays(video, 0, "train")
    assert a["vid"].item() == VID.encode("ascii") and a["vid"].dtype.str == "|S11"
    assert ex.normalise_vid(np.str_("abc")) == "abc"
    assert ex.normalise_vid(np.bytes_(b"-abc_D.1")) == "-abc_D.1"
    for bad in ["../x", "a/b", ".hidden", "", "..", "a b", "a\\b", "a\x00b", 17, None]:
        expect_value_error(lambda: ex.normalise_vid(bad))
    expect_value_error(lambda: ex.clip_to_arrays(make_video("x/../y"), 0, "train"),
                       "x/../y")
    expect_value_error(lambda: ex.normalise_vid(b"\xff\xfe"), "UTF-8")
    expect_value_error(lambda: ex.clip_to_arrays(make_video(), 0, "a/b"), "split")
    expect_value_error(lambda: ex.clip_to_arrays({"framerate": 25.0, "clips": []}, 0,
                                                 "train"), "vid")
    expect_value_error(lambda: ex.clip_to_arrays([], 0, "train"), "dict")


def test_metadata_validation():
    video = make_video()
    video["framerate"] = 0
    expect_value_error(lambda: ex.clip_to_arrays(video, 0, "train"),
                       repr(VID), "framerate")
    video = make_video()
    video["framerate"] = float("nan")
    expect_value_error(lambda: ex.clip_to_arrays(video, 0, "train"), "framerate")
    video = make_video()
    video["framerate"] = np.float32(25.0)
    assert ex.clip_to_arrays(video, 0, "train")["framerate"].dtype.str == "<f8"
    video = make_video()
    video["clips"][0]["start_frame_no"] = 3.5
    expect_value_error(lambda: ex.clip_to_arrays(video, 0, "train"),
                       repr(VID), "clip 0", "start_frame_no")
    video["clips"][0]["start_frame_no"] = True
    expect_value_error(lambda: ex.clip_to_arrays(video, 0, "train"), "start_frame_no")
    video["clips"][0]["start_frame_no"] = np.float64(12.0)
    assert int(ex.clip_to_arrays(video, 0, "train")["start_frame_no"]) == 12
    video["clips"][0]["end_time"] = "soon"
    expect_value_error(lambda: ex.clip_to_arrays(video, 0, "train"), "end_time")
    video = make_video()
    video["clips"] = {"0": {}}
    expect_value_error(lambda: ex.export_video(video, "train", "/nonexistent"),
                       repr(VID), "clips")


def test_schema_file_matches_export():
    with open(SCHEMA_PATH, encoding="utf-8") as f:
        schema = json.load(f)
    assert schema["schema"] == ex.SCHEMA_ID == "gestadapt.ted-export/1"
    assert schema["layout"]["index"] == "index.csv"
    assert schema["layout"]["clip"] == "<split>/<vid>/<clip_index:04d>.npz"
    keys = schema["npz"]["keys"]
    assert [k["name"] for k in keys] == [k for k, _ in ex.NPZ_KEYS]
    joints = schema["joints"]
    assert [j["index"] for j in joints] == list(range(43))
    assert [j["name"] for j in joints] == list(ex.JOINT_NAMES)
    names = [j["name"] for j in joints]
    assert names[:8] == ["spine3", "neck", "left_shoulder", "right_shoulder",
                         "left_elbow", "right_elbow", "left_wrist", "right_wrist"]
    fingers = ["index", "middle", "pinky", "ring", "thumb"]
    for side, start in (("left", 8), ("right", 23)):
        want = ["{}_{}{}".format(side, f, k) for f in fingers for k in (1, 2, 3)]
        assert names[start:start + 15] == want, (side, names[start:start + 15])
    assert names[38:] == ["nose", "right_eye", "left_eye", "right_ear", "left_ear"]
    assert [c["name"] for c in schema["index_csv"]["columns"]] == list(ex.INDEX_COLUMNS)
    assert schema["audio"]["rate_hz"] == ex.AUDIO_RATE == 16000
    with tempdir() as out:
        ex.export_video(make_video(), "test", out)
        with np.load(os.path.join(out, "test", VID, "0000.npz")) as z:
            for k in keys:
                arr = z[k["name"]]
                if k["dtype"].startswith("|S"):
                    assert arr.dtype.kind == "S", k
                    if k["dtype"] != "|S<n>":
                        assert arr.dtype.str == k["dtype"], k
                else:
                    assert arr.dtype.name == k["dtype"], (k, arr.dtype)
                    assert arr.dtype.str == k["descr"], (k, arr.dtype)
                assert len(k["shape"]) == arr.ndim, k
                for want, got in zip(k["shape"], arr.shape):
                    if isinstance(want, int):
                        assert want == got, (k, arr.shape)
    for section in ("coordinate_frame", "missing_frames", "audio", "layout"):
        assert section in schema, section
    assert "down" in schema["coordinate_frame"]["y"].lower()
    assert "+x" in schema["coordinate_frame"]["x"]


# --------------------------------------------------------------------------
# tests: the CLI driver, with fake lmdb/pyarrow modules


class FakeTxn(object):
    def __init__(self, items):
        self.items = items

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def stat(self):
        return {"entries": len(self.items)}

    def cursor(self):
        return iter(self.items)


class FakeEnv(object):
    opened = []

    def __init__(self, path, **kwargs):
        with open(os.path.join(path, "data.mdb"), "rb") as f:
            self.items = pickle.load(f)
        self.kwargs = kwargs
        self.closed = False
        FakeEnv.opened.append(self)

    def begin(self, write=False):
        assert not write
        return FakeTxn(self.items)

    def close(self):
        self.closed = True


def fake_deserialize(value):
    if value == b"garbage":
        raise RuntimeError("bad buffer")
    return pickle.loads(value)


@contextlib.contextmanager
def fake_modules(lmdb=True, pyarrow=True):
    saved = {k: sys.modules.get(k, "absent") for k in ("lmdb", "pyarrow")}
    mod_l = types.ModuleType("lmdb")
    mod_l.open = FakeEnv
    mod_p = types.ModuleType("pyarrow")
    mod_p.__version__ = "0.14.1"
    mod_p.deserialize = fake_deserialize
    sys.modules["lmdb"] = mod_l if lmdb else None  # None: import fails
    sys.modules["pyarrow"] = mod_p if pyarrow else None
    try:
        yield
    finally:
        for k, v in saved.items():
            if v == "absent":
                sys.modules.pop(k, None)
            else:
                sys.modules[k] = v


def make_lmdb_root(root, splits):
    """splits: {name: [value bytes or video dict, ...]}"""
    for split, values in splits.items():
        os.makedirs(os.path.join(root, split))
        items = []
        for i, v in enumerate(values):
            if not isinstance(v, bytes):
                v = pickle.dumps(v)
            items.append(("{:010}".format(i).encode("ascii"), v))
        with open(os.path.join(root, split, "data.mdb"), "wb") as f:
            pickle.dump(items, f)


def run_main(argv):
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = ex.main(argv)
    return code, err.getvalue()


def test_main_end_to_end():
    with tempdir() as tmp:
        root = os.path.join(tmp, "ted_expressive_dataset")
        make_lmdb_root(root, {
            "train": [make_video("vidA"), make_video("vidB")],
            "val": [make_video("vidA")],
            "test": [make_video("vidC")],
        })
        out = os.path.join(tmp, "export")
        FakeEnv.opened = []
        with fake_modules():
            code, err = run_main(["--lmdb", root, "--out", out,
                                  "--splits", "val", "train", "val"])
        assert code == 0, err
        assert all(e.closed and e.kwargs.get("readonly") for e in FakeEnv.opened)
        assert "[train] 2/2 vidB: 2 clips, 65 frames" in err, err
        assert "index.csv" in err
        table = read_index(os.path.join(out, "index.csv"))
        assert [(r[0], r[1], r[2]) for r in table[1:]] == [
            ("val", "vidA", "0"), ("val", "vidA", "1"),
            ("train", "vidA", "0"), ("train", "vidA", "1"),
            ("train", "vidB", "0"), ("train", "vidB", "1")], table
        assert all_files(out) == sorted(
            ["index.csv"] + [r[3] for r in table[1:]]), all_files(out)
        with np.load(os.path.join(out, "val", "vidA", "0001.npz")) as z:
            assert z["split"].item() == b"val" and z["vid"].item() == b"vidA"
            assert z["skeletons_3d"].shape == (25, 43, 3)

        out2 = os.path.join(tmp, "export2")
        with fake_modules():
            code, err = run_main(["--lmdb", root, "--out", out2, "--limit", "1"])
        assert code == 0, err
        table = read_index(os.path.join(out2, "index.csv"))
        assert sorted(set((r[0], r[1]) for r in table[1:])) == [
            ("test", "vidC"), ("train", "vidA"), ("val", "vidA")], table


def test_main_bad_data():
    with tempdir() as tmp:
        root = os.path.join(tmp, "lmdb")
        bad = make_video("vidBad")
        bad["clips"][1]["skeletons_3d"] = np.zeros((3, 23, 3), np.float32)
        make_lmdb_root(root, {"train": [make_video("vidA"), bad, b"garbage",
                                        make_video("vidA"), make_video("vidD")]})
        out = os.path.join(tmp, "out")
        with fake_modules():
            code, err = run_main(["--lmdb", root, "--out", out, "--splits", "train"])
        assert code == 1, (code, err)
        assert "vidBad" in err and "clip 1" in err and "--skip-bad" in err, err
        assert not os.path.exists(os.path.join(out, "index.csv"))
        assert not os.path.exists(os.path.join(out, "train", "vidBad"))
        with fake_modules():
            code, err = run_main(["--lmdb", root, "--out", out, "--splits", "train",
                                  "--skip-bad"])
        assert code == 0, err
        assert "cannot deserialise" in err and "occurs twice" in err, err
        assert "skipped 1 clips, 2 videos" in err, err
        table = read_index(os.path.join(out, "index.csv"))
        assert [(r[1], r[2]) for r in table[1:]] == [
            ("vidA", "0"), ("vidA", "1"), ("vidBad", "0"), ("vidD", "0"),
            ("vidD", "1")], table


def test_main_usage_and_environment_errors():
    code, err = run_main([])
    assert code == 2, (code, err)
    code, err = run_main(["--lmdb", "x", "--out", "y", "--limit", "0"])
    assert code == 2, (code, err)
    code, err = run_main(["--lmdb", "x", "--out", "y", "--splits", "bogus"])
    assert code == 2, (code, err)
    code, err = run_main(["--lmdb", "x", "--out", "y", "--frobnicate"])
    assert code == 2, (code, err)
    with tempdir() as tmp:
        code, err = run_main(["--lmdb", os.path.join(tmp, "nope"), "--out",
                              os.path.join(tmp, "out")])
        assert code == 1 and "not a directory" in err, (code, err)
        make_lmdb_root(tmp, {"train": [make_video()]})
        code, err = run_main(["--lmdb", tmp, "--out", os.path.join(tmp, "out")])
        assert code == 1 and "data.mdb" in err, (code, err)  # no val/ test/
        assert not os.path.exists(os.path.join(tmp, "out"))
        with fake_modules(lmdb=False):
            code, err = run_main(["--lmdb", tmp, "--out", os.path.join(tmp, "out"),
                                  "--splits", "train"])
        assert code == 1 and "HA2G environment" in err, (code, err)
        with fake_modules():
            del sys.modules["pyarrow"].deserialize
            code, err = run_main(["--lmdb", tmp, "--out", os.path.join(tmp, "out"),
                                  "--splits", "train"])
        assert code == 1 and "0.14.1" in err, (code, err)


# --------------------------------------------------------------------------
# tests: the script stays importable and Python 3.6 compatible


def test_imports_without_lmdb_or_pyarrow():
    code = ("import sys; sys.path.insert(0, {!r}); import export_ted_expressive; "
            "print('lmdb' in sys.modules, 'pyarrow' in sys.modules)").format(HERE)
    out = subprocess.check_output([sys.executable, "-c", code])
    assert out.split() == [b"False", b"False"], out


def test_python36_syntax():
    with open(os.path.join(HERE, "export_ted_expressive.py"), encoding="utf-8") as f:
        src = f.read()
    if sys.version_info >= (3, 8):
        ast.parse(src, feature_version=(3, 6))  # no walrus, f"{x=}", "/" params
    tree = ast.parse(src)
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module == "__future__":
            assert all(a.name != "annotations" for a in node.names)
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.BitOr):
            raise AssertionError("'|' at line {} (dict | dict?)".format(node.lineno))
    top_imports = set()
    for node in tree.body:
        if isinstance(node, ast.Import):
            top_imports.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            top_imports.add(node.module.split(".")[0])
    allowed = {"argparse", "csv", "math", "os", "re", "sys", "tempfile",
               "collections", "numpy"}
    assert top_imports <= allowed, top_imports - allowed


# --------------------------------------------------------------------------


def main():
    tests = [(name, fn) for name, fn in globals().items()
             if name.startswith("test_") and callable(fn)]
    passed = failed = 0
    for name, fn in tests:
        try:
            fn()
        except Exception:
            failed += 1
            print("FAIL {}".format(name))
            traceback.print_exc(file=sys.stdout)
        else:
            passed += 1
            print("ok   {}".format(name))
    print("{} passed, {} failed".format(passed, failed))
    return 0 if failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
