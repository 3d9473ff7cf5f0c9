#!/usr/bin/env python3
"""A PyTorch ``IterableDataset`` over a gestadapt build's Parquet shards.

This file owns the *reading* side of the shard contract (schemas/shard.json,
schema id "gestadapt.shard/1"): it lists shards from the build's build.json,
shards them across distributed ranks and DataLoader workers, reads only the
requested columns with pyarrow, and yields one dict per window. It needs only
pyarrow and numpy; torch is used when importable. It does not depend on the
gestadapt crate or anything else in this repository, so it can be copied next
to a training script.

Usage::

    import torch
    from torch_dataset import GestureShards

    ds = GestureShards("out/build", split="train", shuffle_buffer=2048, seed=0)
    dl = torch.utils.data.DataLoader(ds, batch_size=16, num_workers=4)
    for epoch in range(10):
        ds.set_epoch(epoch)  # before iter(): workers copy the dataset then
        for batch in dl:
            motion = batch["motion"]      # float32 (16, 34, 123)
            wrists = batch["wrists"]      # float32 (16, 34, 2, 3), metres
            envelope = batch["envelope"]  # float32 (16, 6), arm lengths
            audio = batch["audio"]        # int16 (16, 36266), 16 kHz
            corpus = batch["corpus"]      # list of 16 str

Each sample is a dict: the array columns as numpy arrays (torch tensors when
torch is importable and ``as_torch=True``), in the shapes the shard metadata
gives -- motion (34, 123) f32, wrists (34, 2, 3) f32, envelope (6,) f32,
body_envelope (6,) f32, audio (36266,) int16 -- and the label columns corpus,
recording, speaker, split (str) and start_frame (int).

Sharding. Readers are the (rank, worker) pairs: reader index
``rank * num_workers + worker_id`` of ``world_size * num_workers``. The read
units -- whole shards (``unit="shard"``, the default) or Parquet row groups
(``unit="row_group"``) -- are listed in build.json order (per-epoch shuffled
with a seed that depends only on ``seed`` and the epoch, so every reader
agrees on it) and dealt round-robin: reader r reads units r, r + R, r + 2R...
Together the readers read every unit exactly once and no unit twice. With
fewer units than readers some readers get nothing (and with uneven unit sizes
readers yield different numbers of rows): a DDP job that needs equal step
counts per rank must handle that itself, e.g. by using
``unit="row_group"`` on small builds, or by capping steps. Rank and world
size come from ``torch.distributed`` when it is initialised, else from the
RANK / WORLD_SIZE environment variables, else 0 / 1; constructor arguments
override both. Worker id and count come from
``torch.utils.data.get_worker_info()``.

Shuffling. ``shuffle_buffer=N > 0`` shuffles the unit order per epoch and
passes samples through an N-sample reservoir driven by a
``numpy.random.Generator`` seeded from (seed, epoch, rank, worker): the order
is deterministic for a given (seed, epoch, rank, worker, world size, worker
count). ``shuffle_buffer=0`` yields file order.

Without torch. The module still imports: ``GestureShards`` then derives from
a small fallback base class, ``get_worker_info()`` is treated as "a single
worker" (id 0 of 1), ``as_torch`` is ignored and samples are numpy arrays.

Command line (prints counts and shapes)::

    python3 scripts/torch_dataset.py BUILD_DIR [--split test] [--limit N]
"""
import argparse
import hashlib
import json
import os
import posixpath
import sys
from collections import Counter

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

try:  # torch is optional: see "Without torch" in the module docstring.
    import torch
    from torch.utils.data import IterableDataset as _DatasetBase
    from torch.utils.data import get_worker_info as _get_worker_info
except ImportError:
    torch = None

    class _DatasetBase:
        """Fallback base used when torch is absent: plain iterable, no torch
        machinery. GestureShards only needs ``__iter__`` from its base."""

    def _get_worker_info():
        """Without torch there are no DataLoader workers: one reader."""
        return None


SHARD_SCHEMA = "gestadapt.shard/1"

LABEL_COLUMNS = ("corpus", "recording", "speaker", "split", "start_frame")
# Array (FixedSizeList) columns and the numpy dtype the contract gives them.
ARRAY_DTYPES = {
    "motion": np.dtype(np.float32),
    "wrists": np.dtype(np.float32),
    "envelope": np.dtype(np.float32),
    "body_envelope": np.dtype(np.float32),
    "audio": np.dtype(np.int16),
}
ALL_COLUMNS = LABEL_COLUMNS + tuple(ARRAY_DTYPES)
DEFAULT_COLUMNS = ("motion", "wrists", "envelope", "audio") + LABEL_COLUMNS
UNITS = ("shard", "row_group")


class ShardError(ValueError):
    """A shard disagrees with build.json (missing, wrong rows, wrong sha256,
    wrong split or schema). ``path`` is the offending file."""

    def __init__(self, path, message):
        super().__init__("{}: {}".format(path, message))
        self.path = path


def _sha256(path, chunk=1 << 20):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(chunk), b""):
            h.update(block)
    return h.hexdigest()


def _distributed_rank_world():
    """(rank, world) from torch.distributed if initialised, else env, else
    (0, 1)."""
    if torch is not None and torch.distributed.is_available() \
            and torch.distributed.is_initialized():
        return torch.distributed.get_rank(), torch.distributed.get_world_size()
    return int(os.environ.get("RANK", "0")), int(os.environ.get("WORLD_SIZE", "1"))


def _array_shapes(schema):
    """Per-sample shape of every array column, from the ``<name>_shape``
    metadata (body_envelope has none: it falls back to the list size), each
    checked against the schema's list size and value type."""
    meta = {k.decode(): v.decode() for k, v in (schema.metadata or {}).items()}
    shapes = {}
    for name, dtype in ARRAY_DTYPES.items():
        if name not in schema.names:
            continue
        typ = schema.field(name).type
        if not pa.types.is_fixed_size_list(typ):
            raise ValueError("column {} is {}, expected a fixed-size list".format(name, typ))
        if typ.value_type.to_pandas_dtype() != dtype:
            raise ValueError("column {} holds {}, expected {}".format(name, typ.value_type, dtype))
        shape = tuple(json.loads(meta["{}_shape".format(name)])) \
            if "{}_shape".format(name) in meta else (typ.list_size,)
        if int(np.prod(shape)) != typ.list_size:
            raise ValueError("column {}: shape {} does not match list size {}".format(
                name, list(shape), typ.list_size))
        shapes[name] = shape
    return shapes


class GestureShards(_DatasetBase):
    """Iterable dataset over the shards build.json lists for one split.

    Args:
        build_dir: the build directory (holds build.json).
        split: "train", "test", or None for every shard build.json lists.
            A shard's split is its path's folder (``train/shard-00000.parquet``).
        columns: columns to read and yield; default DEFAULT_COLUMNS (motion,
            wrists, envelope, audio and the labels). Only these are read.
        corpora: if given, an iterable of corpus names: only their rows are
            yielded. Filtering reads the ``corpus`` column even when it is not
            in ``columns`` (it is then not yielded).
        shuffle_buffer: reservoir size in samples; 0 = file order.
        seed: shuffle seed (mixed with epoch, rank and worker).
        drop_audio: remove ``audio`` from ``columns`` (it is then never read).
        as_torch: yield torch tensors instead of numpy arrays (if torch is
            importable).
        verify: at construction, hash every selected shard and compare with
            build.json's sha256 (and its footer's row count with ``rows``).
        unit: "shard" or "row_group": the unit dealt to readers.
        rank, world_size: override torch.distributed / RANK / WORLD_SIZE.
        worker_id, num_workers: override get_worker_info(). Meant for tests
            and hand-rolled multiprocessing: a DataLoader gives every worker
            a copy of the same dataset, so leave these None under one.
        batch_rows: rows per pyarrow read batch (memory vs. call overhead).

    Every selected shard must exist (checked at construction); a shard whose
    footer row count differs from build.json raises ShardError when opened.
    """

    def __init__(self, build_dir, split="train", columns=DEFAULT_COLUMNS,
                 corpora=None, shuffle_buffer=0, seed=0, drop_audio=False,
                 as_torch=True, verify=False, unit="shard", rank=None,
                 world_size=None, worker_id=None, num_workers=None,
                 batch_rows=128):
        super().__init__()
        self.build_dir = os.fspath(build_dir)
        manifest_path = os.path.join(self.build_dir, "build.json")
        with open(manifest_path, encoding="utf-8") as f:
            self._manifest = json.load(f)

        columns = list(dict.fromkeys(columns))  # dedupe, keep order
        unknown = [c for c in columns if c not in ALL_COLUMNS]
        if unknown:
            raise ValueError("unknown column(s) {}; known: {}".format(unknown, list(ALL_COLUMNS)))
        if drop_audio:
            columns = [c for c in columns if c != "audio"]
        if not columns:
            raise ValueError("no columns to read")
        self.columns = tuple(columns)

        self.corpora = None
        if corpora is not None:
            if isinstance(corpora, str):
                corpora = [corpora]
            self.corpora = tuple(dict.fromkeys(corpora))
            known = self._manifest.get("corpora")
            if known is not None:
                missing = [c for c in self.corpora if c not in known]
                if missing:
                    # An unknown name is almost certainly a typo; silently
                    # yielding nothing would be worse than failing here.
                    raise ValueError("corpus/corpora {} not in {}; known: {}".format(
                        missing, manifest_path, sorted(known)))

        if unit not in UNITS:
            raise ValueError("unit must be one of {}, got {!r}".format(UNITS, unit))
        if shuffle_buffer < 0 or batch_rows < 1:
            raise ValueError("shuffle_buffer must be >= 0 and batch_rows >= 1")
        self.split = split
        self.unit = unit
        self.shuffle_buffer = int(shuffle_buffer)
        self.seed = int(seed)
        self.epoch = 0
        self.as_torch = bool(as_torch) and torch is not None
        self.batch_rows = int(batch_rows)
        self._rank, self._world_size = rank, world_size
        self._worker_id, self._num_workers = worker_id, num_workers
        self._row_groups = None  # per-shard row-group counts, read lazily

        # The shard list: build.json's, in its order, filtered by split.
        self.shards = []
        for entry in self._manifest.get("shards", []):
            rel = entry["path"]
            # build.json paths are relative and stay inside the build dir.
            if posixpath.isabs(rel) or ".." in rel.split("/"):
                raise ShardError(rel, "shard path in {} must be relative to the build dir"
                                 .format(manifest_path))
            shard_split = posixpath.basename(posixpath.dirname(rel))
            if split is not None and shard_split != split:
                continue
            path = os.path.join(self.build_dir, *rel.split("/"))
            if not os.path.isfile(path):
                raise ShardError(path, "listed in {} but missing".format(manifest_path))
            self.shards.append({"path": path, "split": shard_split,
                                "rows": int(entry["rows"]), "sha256": entry.get("sha256")})
        if verify:
            for shard in self.shards:
                digest = _sha256(shard["path"])
                if digest != shard["sha256"]:
                    raise ShardError(shard["path"], "sha256 {} but build.json says {}"
                                     .format(digest, shard["sha256"]))
                with pq.ParquetFile(shard["path"]) as pf:
                    self._check_footer(shard, pf)

    # -- public API ---------------------------------------------------------

    def set_epoch(self, epoch):
        """Set the epoch mixed into the shuffle seeds. Call it before
        ``iter()``: DataLoader workers copy the dataset when an iteration
        starts, so with ``persistent_workers=True`` a later call does not
        reach them."""
        self.epoch = int(epoch)

    def num_rows(self):
        """Rows this dataset yields over all readers in one epoch, from
        build.json: the shards' ``rows`` for the split and, with a corpora
        filter, build.json's per-corpus ``<split>_windows`` counts (falling
        back to reading the corpus column when build.json lacks them)."""
        if self.corpora is None:
            return sum(s["rows"] for s in self.shards)
        key = "windows" if self.split is None else "{}_windows".format(self.split)
        stats = self._manifest.get("corpora") or {}
        try:
            return sum(int(stats[c][key]) for c in self.corpora)
        except (KeyError, TypeError):
            wanted = pa.array(self.corpora, pa.string())
            total = 0
            for shard in self.shards:
                corpus = pq.read_table(shard["path"], columns=["corpus"])["corpus"]
                total += pc.sum(pc.is_in(corpus, value_set=wanted)).as_py() or 0
            return total

    def reader(self):
        """(reader index, reader count, rank, worker id) for the calling
        process: resolved at iteration time, in the worker."""
        rank, world = _distributed_rank_world()
        if self._rank is not None:
            rank = self._rank
        if self._world_size is not None:
            world = self._world_size
        info = _get_worker_info()
        worker, workers = (0, 1) if info is None else (info.id, info.num_workers)
        if self._worker_id is not None:
            worker = self._worker_id
        if self._num_workers is not None:
            workers = self._num_workers
        if not (world >= 1 and 0 <= rank < world and workers >= 1 and 0 <= worker < workers):
            raise ValueError("bad reader: rank {} of {}, worker {} of {}".format(
                rank, world, worker, workers))
        return rank * workers + worker, world * workers, rank, worker

    def units(self):
        """This reader's read units for the current epoch, in read order:
        (shard index, row-group index or None for the whole shard)."""
        index, count, _, _ = self.reader()
        if self.unit == "shard":
            units = [(i, None) for i in range(len(self.shards))]
        else:
            units = [(i, g) for i, n in enumerate(self._row_group_counts()) for g in range(n)]
        if self.shuffle_buffer > 0:
            # Seeded by (seed, epoch) only, never rank/worker: every reader
            # must see the same permutation for the round-robin deal to stay
            # disjoint and complete.
            order = np.random.default_rng(
                np.random.SeedSequence([self.seed, self.epoch, 0x5A4D])).permutation(len(units))
            units = [units[k] for k in order]
        return units[index::count]

    def __iter__(self):
        _, _, rank, worker = self.reader()
        samples = self._samples(self.units())
        if self.shuffle_buffer == 0:
            return samples
        rng = np.random.default_rng(
            np.random.SeedSequence([self.seed, self.epoch, rank, worker]))
        return self._reservoir(samples, rng)

    # -- reading ------------------------------------------------------------

    def _check_footer(self, shard, pf):
        """Compare an opened shard's footer with build.json and the contract."""
        if pf.metadata.num_rows != shard["rows"]:
            raise ShardError(shard["path"], "has {} rows but build.json says {}".format(
                pf.metadata.num_rows, shard["rows"]))
        meta = pf.schema_arrow.metadata or {}
        schema = meta.get(b"gestadapt.schema", b"").decode()
        if schema != SHARD_SCHEMA:
            raise ShardError(shard["path"], "schema {!r}, expected {!r}".format(schema, SHARD_SCHEMA))
        file_split = meta.get(b"split", b"").decode()
        if file_split and file_split != shard["split"]:
            raise ShardError(shard["path"], "metadata says split {!r} but it is in folder {!r}"
                             .format(file_split, shard["split"]))

    def _row_group_counts(self):
        # Opening footers costs one small read per shard per reader process;
        # cached for later epochs.
        if self._row_groups is None:
            counts = []
            for shard in self.shards:
                with pq.ParquetFile(shard["path"]) as pf:
                    self._check_footer(shard, pf)
                    counts.append(pf.num_row_groups)
            self._row_groups = counts
        return self._row_groups

    def _samples(self, units):
        """Read the units in order and yield one sample dict per kept row."""
        read_columns = list(self.columns)
        if self.corpora is not None and "corpus" not in read_columns:
            read_columns.append("corpus")  # needed to filter, not yielded
        wanted = None if self.corpora is None else pa.array(self.corpora, pa.string())
        k = 0
        while k < len(units):
            # Consecutive units of one shard are read from one open file.
            shard_index = units[k][0]
            groups = []
            while k < len(units) and units[k][0] == shard_index:
                groups.append(units[k][1])
                k += 1
            shard = self.shards[shard_index]
            with pq.ParquetFile(shard["path"]) as pf:
                self._check_footer(shard, pf)
                shapes = _array_shapes(pf.schema_arrow)
                row_groups = None if groups[0] is None else groups
                for batch in pf.iter_batches(batch_size=self.batch_rows, row_groups=row_groups,
                                             columns=read_columns, use_threads=False):
                    if wanted is not None:
                        batch = batch.filter(pc.is_in(batch.column("corpus"), value_set=wanted))
                    if batch.num_rows:
                        yield from self._batch_samples(batch, shapes)

    def _batch_samples(self, batch, shapes):
        n = batch.num_rows
        cols = {}
        for name in self.columns:
            arr = batch.column(name)
            if name in ARRAY_DTYPES:
                # One vectorised conversion per column and batch: flatten()
                # (unlike .values) honours a sliced array's offset.
                cols[name] = arr.flatten().to_numpy().reshape((n,) + shapes[name])
            elif name == "start_frame":
                cols[name] = arr.to_numpy().tolist()
            else:
                cols[name] = arr.to_pylist()
        for i in range(n):
            sample = {}
            for name, values in cols.items():
                if name in ARRAY_DTYPES:
                    # Copy: the batch's buffers are read-only (torch warns on
                    # those), and a per-row view would keep the whole batch
                    # alive while the row sits in the shuffle buffer.
                    value = values[i].copy()
                    sample[name] = torch.from_numpy(value) if self.as_torch else value
                else:
                    sample[name] = values[i]
            yield sample

    def _reservoir(self, samples, rng):
        """Fill a buffer of shuffle_buffer samples; then each new sample
        replaces a uniformly chosen one, which is yielded; drain the rest in
        random order at the end."""
        buf = []
        for sample in samples:
            if len(buf) < self.shuffle_buffer:
                buf.append(sample)
                continue
            j = int(rng.integers(len(buf)))
            yield buf[j]
            buf[j] = sample
        for j in rng.permutation(len(buf)):
            yield buf[j]


def _describe(value):
    shape = getattr(value, "shape", None)
    if shape is None:
        return "{} {!r}".format(type(value).__name__, value)
    return "{} {}".format(str(value.dtype).replace("torch.", ""), tuple(shape))


def main(argv=None):
    ap = argparse.ArgumentParser(description="Iterate a gestadapt build's shards and print "
                                             "counts and shapes.")
    ap.add_argument("build_dir")
    ap.add_argument("--split", default="train", help="train or test (default train)")
    ap.add_argument("--limit", type=int, default=None, help="stop after N samples")
    ap.add_argument("--corpus", action="append", help="keep only this corpus (repeatable)")
    ap.add_argument("--no-audio", action="store_true", help="do not read the audio column")
    ap.add_argument("--verify", action="store_true", help="check sha256 against build.json")
    args = ap.parse_args(argv)

    ds = GestureShards(args.build_dir, split=args.split, corpora=args.corpus,
                       drop_audio=args.no_audio, verify=args.verify)
    print("{} split {}: {} shard(s), {} row(s) in build.json".format(
        args.build_dir, args.split, len(ds.shards), ds.num_rows()))
    counts = Counter()
    first = None
    for n, sample in enumerate(ds):
        if args.limit is not None and n >= args.limit:
            break
        first = first or sample
        counts[sample["corpus"]] += 1
    print("read {} sample(s){}".format(sum(counts.values()),
                                       "" if args.limit is None else " (limit {})".format(args.limit)))
    for corpus, n in sorted(counts.items()):
        print("  {:<16} {}".format(corpus, n))
    if first is not None:
        for name, value in first.items():
            print("  {:<14} {}".format(name, _describe(value)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
