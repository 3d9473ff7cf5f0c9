#!/usr/bin/env python3
"""Tests for scripts/torch_dataset.py against a real gestadapt build.

    python3 scripts/test_torch_dataset.py BUILD_DIR

Needs pyarrow and numpy only (torch absent is the case these are written
for; with torch present they still run, on numpy output). Every expectation
is built from a direct pyarrow read of the shards build.json lists, never
from the dataset class. Broken builds (missing shard, wrong row count, wrong
sha256) and a multi-shard build with small row groups (so that sharding over
6 readers is not trivial) are made in a temporary directory from copies of
BUILD_DIR's shards; BUILD_DIR itself is only read.

Prints one line per test and a closing "N passed, N failed" line; exits 0
when every test passed, 1 otherwise.
"""
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import traceback
from collections import Counter

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import torch_dataset as td  # noqa: E402

BUILD = None    # BUILD_DIR from the command line
TMP = None      # a temporary directory for the constructed builds
MULTI = None    # the multi-shard build made from BUILD's train shard
KEY_COLUMNS = ("recording", "start_frame", "corpus")
WORLD, WORKERS = 2, 3

# --------------------------------------------------------------------------
# expectations, straight from pyarrow


def manifest(build):
    with open(os.path.join(build, "build.json"), encoding="utf-8") as f:
        return json.load(f)


def shard_paths(build, split):
    """build.json's shards of a split (folder name), in its order."""
    return [os.path.join(build, e["path"]) for e in manifest(build)["shards"]
            if split is None or e["path"].split("/")[0] == split]


def expected_table(build, split, columns):
    tables = [pq.read_table(p, columns=list(columns)) for p in shard_paths(build, split)]
    return pa.concat_tables(tables)


def expected_keys(build, split):
    """[(recording, start_frame)] and [corpus] in file order."""
    t = expected_table(build, split, KEY_COLUMNS)
    keys = list(zip(t["recording"].to_pylist(), t["start_frame"].to_pylist()))
    return keys, t["corpus"].to_pylist()


def keys_of(samples):
    return [(s["recording"], s["start_frame"]) for s in samples]


def read_keys(build, **kw):
    kw.setdefault("columns", KEY_COLUMNS)
    return keys_of(td.GestureShards(build, as_torch=False, **kw))


def per_reader_keys(build, world=WORLD, workers=WORKERS, **kw):
    """Keys each simulated (rank, worker) reader yields, reader-major."""
    out = []
    for rank in range(world):
        for worker in range(workers):
            out.append(read_keys(build, rank=rank, world_size=world,
                                 worker_id=worker, num_workers=workers, **kw))
    return out


def assert_disjoint_complete(readers, expected, what):
    seen = Counter()
    for r, keys in enumerate(readers):
        assert len(set(keys)) == len(keys), "{}: reader {} yields a row twice".format(what, r)
        for other in readers[r + 1:]:
            both = set(keys) & set(other)
            assert not both, "{}: rows read by two readers, e.g. {}".format(what, sorted(both)[:2])
        seen.update(keys)
    assert seen == Counter(expected), "{}: {} rows yielded, {} expected; missing {}, extra {}".format(
        what, sum(seen.values()), len(expected),
        list((Counter(expected) - seen).elements())[:3],
        list((seen - Counter(expected)).elements())[:3])


def sha256(path):
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def copy_build(name, edit=None):
    """Copy BUILD's build.json and listed shards to TMP/name, apply edit to
    the manifest there, return the copy's path."""
    dst = os.path.join(TMP, name)
    m = manifest(BUILD)
    for e in m["shards"]:
        os.makedirs(os.path.dirname(os.path.join(dst, e["path"])), exist_ok=True)
        shutil.copyfile(os.path.join(BUILD, e["path"]), os.path.join(dst, e["path"]))
    if edit is not None:
        edit(m)
    with open(os.path.join(dst, "build.json"), "w", encoding="utf-8") as f:
        json.dump(m, f, indent=2)
    return dst


def make_multi_shard_build():
    """BUILD's train rows re-cut into 5 shards with 16-row row groups (schema
    metadata kept), BUILD's test shard copied; build.json rewritten with the
    new rows and sha256. 5 shards < 6 readers, 14 row groups > 6 readers."""
    def edit(m):
        m["shards"] = [e for e in m["shards"] if not e["path"].startswith("train/")]
    dst = copy_build("multi", edit)
    train = expected_table(BUILD, "train", td.ALL_COLUMNS)
    # keep the file schema (its metadata) exactly
    train = train.replace_schema_metadata(pq.read_schema(shard_paths(BUILD, "train")[0]).metadata)
    m = manifest(dst)
    bounds = np.linspace(0, train.num_rows, 6).round().astype(int)
    os.makedirs(os.path.join(dst, "train"), exist_ok=True)
    for k, (a, b) in enumerate(zip(bounds[:-1], bounds[1:])):
        rel = "train/shard-{:05d}.parquet".format(k)
        path = os.path.join(dst, rel)
        pq.write_table(train.slice(a, b - a), path, row_group_size=16, compression="zstd")
        m["shards"].append({"path": rel, "rows": int(b - a), "sha256": sha256(path)})
    with open(os.path.join(dst, "build.json"), "w", encoding="utf-8") as f:
        json.dump(m, f, indent=2)
    return dst


def raises(fn, *needles):
    """Call fn, require an exception whose message holds every needle."""
    try:
        fn()
    except Exception as e:  # noqa: BLE001 -- the message is what is tested
        msg = str(e)
        for needle in needles:
            assert needle in msg, "error {!r} does not mention {!r}".format(msg, needle)
        return e
    raise AssertionError("no error raised; expected one mentioning {}".format(needles))


# --------------------------------------------------------------------------
# tests


def test_num_rows_matches_pyarrow():
    for split in ("train", "test", None):
        n = expected_table(BUILD, split, ["start_frame"]).num_rows
        got = td.GestureShards(BUILD, split=split).num_rows()
        assert got == n, "split {}: num_rows {} != {} rows read".format(split, got, n)
        assert len(td.GestureShards(BUILD, split=split).shards) == len(shard_paths(BUILD, split))


def test_file_order_single_reader():
    for split in ("train", "test"):
        keys, _ = expected_keys(BUILD, split)
        assert keys, "split {} of {} is empty: nothing to test".format(split, BUILD)
        for unit in td.UNITS:
            got = read_keys(BUILD, split=split, unit=unit)
            assert got == keys, "split {} unit {}: not file order".format(split, unit)


def test_sharding_world2_workers3_every_row_once():
    for build in (BUILD, MULTI):
        for split in ("train", "test"):
            keys, _ = expected_keys(build, split)
            for unit in td.UNITS:
                for shuffle in (0, 16):
                    for epoch in (0, 1):
                        readers = []
                        for rank in range(WORLD):
                            for worker in range(WORKERS):
                                ds = td.GestureShards(build, split=split, columns=KEY_COLUMNS,
                                                      unit=unit, shuffle_buffer=shuffle, seed=3,
                                                      rank=rank, world_size=WORLD,
                                                      worker_id=worker, num_workers=WORKERS,
                                                      as_torch=False)
                                ds.set_epoch(epoch)
                                readers.append(keys_of(ds))
                        assert_disjoint_complete(readers, keys, "{} {} unit={} shuffle={} epoch={}"
                                                 .format(build, split, unit, shuffle, epoch))


def test_sharding_spreads_units_on_multi_shard_build():
    # 5 train shards over 6 readers: exactly one reader idle, the others read
    # whole shards; 14 row groups over 6 readers: nobody idle.
    keys, _ = expected_keys(MULTI, "train")
    shard_keys = [set(expected_keys_of_file(p)) for p in shard_paths(MULTI, "train")]
    readers = per_reader_keys(MULTI, split="train", unit="shard")
    assert sum(1 for r in readers if not r) == 1, [len(r) for r in readers]
    for r in readers:
        if r:
            assert set(r) in shard_keys, "a shard-unit reader read a partial shard"
    readers = per_reader_keys(MULTI, split="train", unit="row_group")
    assert all(readers), [len(r) for r in readers]
    assert max(map(len, readers)) <= 3 * 16, [len(r) for r in readers]
    assert_disjoint_complete(readers, keys, "multi row_group")


def expected_keys_of_file(path):
    t = pq.read_table(path, columns=["recording", "start_frame"])
    return list(zip(t["recording"].to_pylist(), t["start_frame"].to_pylist()))


def test_rank_world_from_env():
    keys, _ = expected_keys(BUILD, "train")
    saved = {k: os.environ.get(k) for k in ("RANK", "WORLD_SIZE")}
    try:
        got = []
        for rank in range(2):
            os.environ["RANK"], os.environ["WORLD_SIZE"] = str(rank), "2"
            ds = td.GestureShards(BUILD, split="train", columns=KEY_COLUMNS,
                                  unit="row_group", as_torch=False)
            assert ds.reader()[:2] == (rank, 2), ds.reader()
            got.append(keys_of(ds))
            explicit = read_keys(BUILD, split="train", unit="row_group", rank=rank, world_size=2)
            assert got[-1] == explicit, "env RANK/WORLD_SIZE differ from the same args"
        assert_disjoint_complete(got, keys, "env world 2")
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def test_values_bit_equal_pyarrow():
    arrays = ("motion", "wrists", "envelope", "body_envelope")
    shapes = {"motion": (34, 123), "wrists": (34, 2, 3), "envelope": (6,),
              "body_envelope": (6,), "audio": (36266,)}
    for split in ("train", "test"):
        t = expected_table(BUILD, split, ("recording", "start_frame") + arrays + ("audio",))
        n = t.num_rows
        rows = sorted({0, 1, n // 2, n - 1})
        want = {}
        for i in rows:
            key = (t["recording"][i].as_py(), t["start_frame"][i].as_py())
            # per-row scalar .values: a different path from the dataset's
            # batch flatten(), so a reshape/offset bug shows up here
            want[key] = {c: t[c][i].values.to_numpy() for c in arrays + ("audio",)}
        columns = ("recording", "start_frame") + arrays
        for unit, batch_rows in (("shard", 128), ("row_group", 7)):
            got = {k: s for s in td.GestureShards(BUILD, split=split, columns=columns, unit=unit,
                                                   batch_rows=batch_rows, as_torch=False)
                   for k in [(s["recording"], s["start_frame"])] if k in want}
            assert set(got) == set(want), "rows missing: {}".format(set(want) - set(got))
            for key, cols in want.items():
                for c in arrays:
                    v = got[key][c]
                    assert isinstance(v, np.ndarray) and v.dtype == np.float32, (c, type(v))
                    assert v.shape == shapes[c], (c, v.shape)
                    assert np.array_equal(v.reshape(-1).view(np.uint32), cols[c].view(np.uint32)), \
                        "{} of {} (unit {}, batch {}) not bit-equal".format(c, key, unit, batch_rows)
        # audio, for the first and last of those rows only (it is large)
        sel = [r for r in td.GestureShards(BUILD, split=split, columns=("recording", "start_frame",
                                                                       "audio"), as_torch=False)
               if (r["recording"], r["start_frame"]) in want]
        assert len(sel) == len(want)
        for s in sel:
            a = s["audio"]
            assert a.dtype == np.int16 and a.shape == shapes["audio"], (a.dtype, a.shape)
            assert np.array_equal(a, want[(s["recording"], s["start_frame"])]["audio"])


def test_shuffle_buffer_order_and_determinism():
    keys, _ = expected_keys(BUILD, "train")

    def run(seed, epoch, buffer=32, unit="shard"):
        ds = td.GestureShards(BUILD, split="train", columns=KEY_COLUMNS, shuffle_buffer=buffer,
                              seed=seed, unit=unit, as_torch=False)
        ds.set_epoch(epoch)
        return keys_of(ds)

    for unit in td.UNITS:
        a = run(7, 0, unit=unit)
        assert a != keys, "shuffle_buffer=32 left file order"
        assert Counter(a) == Counter(keys), "shuffle changed the multiset of rows"
        assert run(7, 0, unit=unit) == a, "same seed and epoch, different order"
        b = run(7, 1, unit=unit)
        assert b != a and Counter(b) == Counter(keys), "epoch 1 repeats epoch 0's order"
        assert run(8, 0, unit=unit) != a, "seed 8 repeats seed 7's order"
    big = run(7, 0, buffer=10 * len(keys))  # buffer larger than the split
    assert big != keys and Counter(big) == Counter(keys)
    # a buffer of 1 cannot reorder anything
    assert run(7, 0, buffer=1) == keys


def test_corpora_filter():
    for split in ("train", "test"):
        keys, corpora = expected_keys(BUILD, split)
        counts = Counter(corpora)
        name, n = counts.most_common(1)[0]
        assert len(counts) > 1, "need two corpora in {} to test a filter".format(split)
        want = [k for k, c in zip(keys, corpora) if c == name]
        ds = td.GestureShards(BUILD, split=split, columns=KEY_COLUMNS, corpora=[name],
                              as_torch=False)
        samples = list(ds)
        assert keys_of(samples) == want, "corpus {}: rows differ from pyarrow's".format(name)
        assert {s["corpus"] for s in samples} == {name}
        assert ds.num_rows() == n, (ds.num_rows(), n)
        # filtering without yielding the corpus column
        samples = list(td.GestureShards(BUILD, split=split, columns=("recording", "start_frame"),
                                        corpora=name, as_torch=False))
        assert keys_of(samples) == want and all("corpus" not in s for s in samples)
        # two corpora, sharded
        two = [c for c, _ in counts.most_common(2)]
        want2 = [k for k, c in zip(keys, corpora) if c in two]
        readers = per_reader_keys(BUILD, split=split, corpora=two, unit="row_group")
        assert_disjoint_complete(readers, want2, "corpora {}".format(two))
    raises(lambda: td.GestureShards(BUILD, corpora=["no_such_corpus"]), "no_such_corpus")


class ReadRecorder:
    """Wraps pyarrow's read entry points, recording the columns asked for."""
    METHODS = ("iter_batches", "read", "read_row_group", "read_row_groups")

    def __enter__(self):
        self.calls = []
        self.saved = {m: getattr(pq.ParquetFile, m) for m in self.METHODS}
        self.saved_read_table = pq.read_table
        for m, orig in self.saved.items():
            setattr(pq.ParquetFile, m, self._wrap(m, orig))
        pq.read_table = self._wrap("read_table", self.saved_read_table)
        return self

    def _wrap(self, name, orig):
        calls = self.calls

        def wrapper(*args, **kwargs):
            calls.append((name, kwargs.get("columns")))
            return orig(*args, **kwargs)
        return wrapper

    def __exit__(self, *exc):
        for m, orig in self.saved.items():
            setattr(pq.ParquetFile, m, orig)
        pq.read_table = self.saved_read_table
        return False


def test_audio_never_read_unless_asked():
    cases = [dict(drop_audio=True), dict(columns=("motion", "envelope", "corpus")),
             dict(drop_audio=True, unit="row_group"), dict(drop_audio=True, corpora=["beat"]),
             dict(columns=("motion",), corpora=["beat"], shuffle_buffer=8)]
    for kw in cases:
        with ReadRecorder() as rec:
            ds = td.GestureShards(BUILD, split="train", as_torch=False, **kw)
            samples = list(ds)
            ds.num_rows()
        assert samples and all("audio" not in s for s in samples), kw
        assert rec.calls, "no pyarrow read recorded: the probe misses the reader ({})".format(kw)
        for name, cols in rec.calls:
            assert cols is not None, "{} read every column ({})".format(name, kw)
            assert "audio" not in cols, "{} read audio ({})".format(name, kw)
    # the probe itself must see audio when it is asked for
    with ReadRecorder() as rec:
        next(iter(td.GestureShards(BUILD, split="test", as_torch=False)))
    assert any(cols and "audio" in cols for _, cols in rec.calls), rec.calls


def test_missing_shard_names_the_file():
    def add_missing(m):
        m["shards"].append({"path": "train/shard-00007.parquet", "rows": 10, "sha256": "0" * 64})
    build = copy_build("missing", add_missing)
    raises(lambda: td.GestureShards(build, split="train"), "shard-00007.parquet", "missing")
    assert td.GestureShards(build, split="test").num_rows() > 0  # other split unaffected
    os.remove(os.path.join(build, "test", "shard-00000.parquet"))
    raises(lambda: td.GestureShards(build, split="test"),
           os.path.join("test", "shard-00000.parquet"), "missing")


def test_wrong_rows_names_the_file():
    def off_by_one(m):
        for e in m["shards"]:
            if e["path"] == "train/shard-00000.parquet":
                e["true_rows"], e["rows"] = e["rows"], e["rows"] + 1
    build = copy_build("rows", off_by_one)
    entry = [e for e in manifest(build)["shards"] if e["path"] == "train/shard-00000.parquet"][0]
    name = os.path.join("train", "shard-00000.parquet")
    true_rows, rows = str(entry["true_rows"]), str(entry["rows"])
    raises(lambda: td.GestureShards(build, split="train", verify=True), name, true_rows, rows)
    for unit in td.UNITS:
        ds = td.GestureShards(build, split="train", unit=unit, columns=KEY_COLUMNS)
        raises(lambda: list(ds), name, true_rows, rows)
    assert len(list(td.GestureShards(build, split="test", verify=True, columns=KEY_COLUMNS))) > 0


def test_wrong_sha256_names_the_file():
    def corrupt_hash(m):
        m["shards"][0]["sha256"] = "0" * 64
    build = copy_build("sha", corrupt_hash)
    first = manifest(build)["shards"][0]
    split = first["path"].split("/")[0]
    raises(lambda: td.GestureShards(build, split=split, verify=True),
           os.path.join(*first["path"].split("/")), "sha256")
    # verify=False does not hash: it builds and reads
    assert list(td.GestureShards(build, split=split, columns=KEY_COLUMNS))


def test_bad_arguments():
    raises(lambda: td.GestureShards(BUILD, columns=("motion", "nope")), "nope")
    raises(lambda: td.GestureShards(BUILD, unit="file"), "unit")
    ds = td.GestureShards(BUILD, rank=2, world_size=2)
    raises(lambda: iter(ds), "rank 2 of 2")


def test_without_torch_fallback():
    try:
        import torch  # noqa: F401
    except ImportError:
        pass
    else:
        print("     (torch is installed: fallback not exercised)")
        return
    assert td.torch is None
    assert td.GestureShards.__mro__[1] is td._DatasetBase
    assert td._get_worker_info() is None
    s = next(iter(td.GestureShards(BUILD, split="test", as_torch=True, drop_audio=True)))
    assert isinstance(s["motion"], np.ndarray) and s["motion"].flags.writeable
    assert isinstance(s["corpus"], str) and isinstance(s["start_frame"], int)


def test_cli_prints_counts_and_shapes():
    n = len(expected_keys(BUILD, "test")[0])
    args = [sys.executable] + ["-W" + w for w in sys.warnoptions] + [
        os.path.join(HERE, "torch_dataset.py"), BUILD, "--split", "test", "--limit", "3"]
    p = subprocess.run(args, capture_output=True, text=True, check=False)
    assert p.returncode == 0, p.stderr
    assert "{} row(s) in build.json".format(n) in p.stdout, p.stdout
    assert "read 3 sample(s)" in p.stdout, p.stdout
    for pat in (r"motion\s+float32 \(34, 123\)", r"wrists\s+float32 \(34, 2, 3\)",
                r"envelope\s+float32 \(6,\)", r"audio\s+int16 \(36266,\)"):
        assert re.search(pat, p.stdout), (pat, p.stdout)


# --------------------------------------------------------------------------


def main(argv):
    global BUILD, TMP, MULTI
    if len(argv) != 2 or not os.path.isfile(os.path.join(argv[1], "build.json")):
        print("usage: {} BUILD_DIR   (a directory holding build.json)".format(argv[0]))
        return 2
    BUILD = os.path.abspath(argv[1])
    tests = [(name, fn) for name, fn in globals().items()
             if name.startswith("test_") and callable(fn)]
    passed = failed = 0
    with tempfile.TemporaryDirectory(prefix="torch_dataset_test_") as tmp:
        TMP = tmp
        MULTI = make_multi_shard_build()
        for name, fn in tests:
            try:
                fn()
            except Exception:  # noqa: BLE001 -- report every failing test
                failed += 1
                print("FAIL {}".format(name))
                traceback.print_exc()
            else:
                passed += 1
                print("ok   {}".format(name))
    print("{} passed, {} failed".format(passed, failed))
    return 0 if failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))
