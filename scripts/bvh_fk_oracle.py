#!/usr/bin/env python3
"""Independent reference (oracle) for BVH forward kinematics.

The Rust integration tests run this script on a BVH file and compare the
world-space joint positions it writes with gestadapt's own FK.

    python3 scripts/bvh_fk_oracle.py --impl {scipy,bvhio} IN.bvh OUT.txt

OUT.txt:
    line 1   joint names (joints that have a CHANNELS line, file order, no End
             Sites), space separated;
    line 2.. one line per motion data line: x y z of every joint in world space,
             in the file's units, as shortest round-trip floats (Python repr).

Convention (both impls, gestadapt's too): local = translate(OFFSET with each
axis that has a position channel replaced by that channel, as bvhio and PyMO
do natively; --position-channels add gives OFFSET + channel instead) * R, where R = R_first * R_second * R_third composes the rotation channels in the
order written on the joint's CHANNELS line as intrinsic rotations (column
vectors, degrees); world = parent_world * local.  The frame count in the header
is ignored: every non-empty line after "Frame Time:" is a frame.

--impl scipy  own minimal parser + numpy/scipy FK, vectorised over frames
              (float64).
--impl bvhio  the `bvhio` PyPI package (bvhio.readAsBvh +
              convertBvhToHierarchy + Joint.loadPose/PositionWorld).  Notes:
  * bvhio loops forever when "Frames:" is larger than the number of data
    lines, and rejects "Frames: N.0", so it reads a temporary copy whose
    Frames: line holds the real data line count.
  * bvhio treats position channels as *replacing* OFFSET (per axis), the
    default here.  For "add" we add OFFSET to bvhio's parsed position keys (only on the axes
    that have a position channel) before bvhio builds its hierarchy.
  * bvhio computes in float32 (PyGLM vec3/quat/mat4), so it agrees with the
    scipy impl only to ~1e-5 relative (a few 1e-5 cm on a human skeleton).
  * bvhio keeps End Sites only as a tip offset of their joint (no Joint
    object), so they never appear in its joint list; same as our output.
  * Output is slow-ish (pure Python per joint per frame: ~3 ms per frame
    for 75 joints).
"""
import argparse
import os
import re
import sys
import tempfile
import time

import numpy as np

AXES = {"X": 0, "Y": 1, "Z": 2}


class BvhError(Exception):
    pass


# --------------------------------------------------------------------------
# minimal parser (shared: the bvhio impl uses it only to fix the header)


def split_sections(text):
    """Return (header_lines, frames_line_index, data_lines, lines)."""
    lines = text.splitlines()  # handles \n, \r\n and \r
    motion = next((i for i, l in enumerate(lines) if l.strip() == "MOTION"), None)
    if motion is None:
        raise BvhError("no MOTION line")
    frames_i = motion + 1
    while frames_i < len(lines) and not lines[frames_i].strip():
        frames_i += 1
    if frames_i >= len(lines) or not lines[frames_i].strip().startswith("Frames:"):
        raise BvhError("expected 'Frames:' after MOTION")
    ftime_i = frames_i + 1
    while ftime_i < len(lines) and not lines[ftime_i].strip():
        ftime_i += 1
    if ftime_i >= len(lines) or not re.match(r"Frame\s+Time\s*:", lines[ftime_i].strip()):
        raise BvhError("expected 'Frame Time:' after 'Frames:'")
    data = [l for l in lines[ftime_i + 1:] if l.strip()]
    return lines[:motion], frames_i, ftime_i, data, lines


def parse_hierarchy(header_lines):
    """Return list of joints (dicts: name, parent, offset, channels), file order.

    End Sites are parsed and dropped. Works on the token stream, so layout
    (tabs, spaces, braces on their own line or not) does not matter.
    """
    toks = " ".join(header_lines).split()
    if not toks or toks[0] != "HIERARCHY":
        raise BvhError("file does not start with HIERARCHY")
    joints, stack, i = [], [], 1  # stack: index in joints, or None for End Site
    pending = None  # joint (or End Site marker) waiting for its '{'
    while i < len(toks):
        t = toks[i]
        if t in ("ROOT", "JOINT"):
            if i + 1 >= len(toks):
                raise BvhError(f"{t} without a name")
            if t == "JOINT" and (not stack or stack[-1] is None):
                raise BvhError(f"JOINT {toks[i + 1]} outside a joint")
            if t == "ROOT" and stack:
                raise BvhError("ROOT inside a joint")
            parent = stack[-1] if stack else -1
            joints.append({"name": toks[i + 1], "parent": parent, "offset": None,
                           "channels": None})
            pending = len(joints) - 1
            i += 2
        elif t == "End":
            if i + 1 >= len(toks) or toks[i + 1] != "Site":
                raise BvhError("'End' not followed by 'Site'")
            if not stack or stack[-1] is None:
                raise BvhError("End Site outside a joint")
            pending = "end"
            i += 2
        elif t == "{":
            if pending is None:
                raise BvhError("unexpected '{'")
            stack.append(None if pending == "end" else pending)
            pending = None
            i += 1
        elif t == "}":
            if not stack:
                raise BvhError("unbalanced '}'")
            stack.pop()
            i += 1
        elif t == "OFFSET":
            try:
                off = [float(v) for v in toks[i + 1:i + 4]]
            except ValueError:
                raise BvhError(f"bad OFFSET values {toks[i + 1:i + 4]}")
            if len(off) != 3:
                raise BvhError("OFFSET needs 3 values")
            if stack and stack[-1] is not None:
                joints[stack[-1]]["offset"] = np.array(off)
            i += 4
        elif t == "CHANNELS":
            if not stack or stack[-1] is None:
                raise BvhError("CHANNELS outside a joint")
            try:
                n = int(toks[i + 1])
            except (IndexError, ValueError):
                raise BvhError("CHANNELS count is not an integer")
            chans = toks[i + 2:i + 2 + n]
            for c in chans:
                if len(c) != 9 or c[0] not in AXES or c[1:] not in ("position", "rotation"):
                    raise BvhError(f"unknown channel {c!r} on joint {joints[stack[-1]]['name']}")
            if len(chans) != n:
                raise BvhError("CHANNELS count exceeds the listed channels")
            joints[stack[-1]]["channels"] = chans
            i += 2 + n
        else:
            raise BvhError(f"unexpected token {t!r} in HIERARCHY")
    if stack:
        raise BvhError("unbalanced '{' in HIERARCHY")
    if not joints:
        raise BvhError("no ROOT joint")
    for j in joints:
        if j["offset"] is None:
            raise BvhError(f"joint {j['name']} has no OFFSET")
    return joints


def read_bvh(path):
    """Return (joints, motion[F, C] float64)."""
    try:
        with open(path, "r", encoding="utf-8", errors="replace") as f:
            text = f.read()
    except OSError as e:
        raise BvhError(f"cannot read {path}: {e}")
    header, _, _, data, _ = split_sections(text)
    joints = parse_hierarchy(header)
    n_ch = sum(len(j["channels"] or ()) for j in joints)
    rows = [l.split() for l in data]
    for k, r in enumerate(rows):
        if len(r) != n_ch:
            raise BvhError(f"frame {k}: {len(r)} values, expected {n_ch}")
    try:
        motion = np.array(rows, dtype=np.float64).reshape(len(rows), n_ch)
    except ValueError as e:
        raise BvhError(f"non-numeric motion data: {e}")
    if not np.all(np.isfinite(motion)):
        raise BvhError("motion data contains inf/nan")
    return joints, motion


# --------------------------------------------------------------------------
# scipy impl


def _rotations(seq, angles_deg):
    """(F,3,3) matrices of intrinsic rotations about the axes in seq."""
    from scipy.spatial.transform import Rotation as R

    try:
        return R.from_euler(seq, angles_deg, degrees=True).as_matrix()
    except ValueError:  # e.g. repeated consecutive axes, >3 channels
        out = np.broadcast_to(np.eye(3), (angles_deg.shape[0], 3, 3))
        for k, ax in enumerate(seq):
            out = out @ R.from_euler(ax, angles_deg[:, k], degrees=True).as_matrix()
        return out


def fk_scipy(joints, motion, replace=False):
    """World positions [F, J_out, 3] and output names (joints with CHANNELS)."""
    F = motion.shape[0]
    Rw, Pw, col = [], [], 0
    for j in joints:
        chans = j["channels"] or []
        vals = motion[:, col:col + len(chans)]
        col += len(chans)
        t = np.tile(j["offset"], (F, 1))
        rseq, rcols = "", []
        for k, c in enumerate(chans):
            if c.endswith("position"):
                a = AXES[c[0]]
                t[:, a] = vals[:, k] if replace else t[:, a] + vals[:, k]
            else:
                rseq += c[0]
                rcols.append(k)
        Rl = _rotations(rseq, vals[:, rcols]) if rseq else np.broadcast_to(np.eye(3), (F, 3, 3))
        if j["parent"] < 0:
            Rw.append(np.array(Rl))
            Pw.append(t)
        else:
            Rp, Pp = Rw[j["parent"]], Pw[j["parent"]]
            Rw.append(Rp @ Rl)
            Pw.append(Pp + np.einsum("fij,fj->fi", Rp, t))
    keep = [i for i, j in enumerate(joints) if j["channels"] is not None]
    return np.stack([Pw[i] for i in keep], axis=1), [joints[i]["name"] for i in keep]


def run_scipy(path, replace=False):
    joints, motion = read_bvh(path)
    return fk_scipy(joints, motion, replace)


# --------------------------------------------------------------------------
# bvhio impl


def corrected_copy(path, tmpdir):
    """Write path with 'Frames:' = actual data line count; return (copy, F)."""
    try:
        with open(path, "r", encoding="utf-8", errors="replace") as f:
            text = f.read()
    except OSError as e:
        raise BvhError(f"cannot read {path}: {e}")
    _, frames_i, ftime_i, data, lines = split_sections(text)
    lines = lines[:ftime_i + 1] + data
    lines[frames_i] = f"Frames: {len(data)}"
    lines[ftime_i] = "Frame Time: " + lines[ftime_i].split(":", 1)[1].strip()
    out = os.path.join(tmpdir, os.path.basename(path))
    with open(out, "w", newline="\n") as f:
        f.write("\n".join(lines) + "\n")
    return out, len(data)


def run_bvhio(path, replace=False):
    import bvhio

    ref, _ = read_bvh(path)  # validate first: bvhio silently skips e.g. unknown channels
    with tempfile.TemporaryDirectory(prefix="bvhfk_") as tmp:
        fixed, F = corrected_copy(path, tmp)
        try:
            bvh = bvhio.readAsBvh(fixed)
        except (SyntaxError, ValueError, IndexError) as e:
            raise BvhError(f"bvhio could not parse the file: {e}")
    # bvhio: position channels overwrite OFFSET; "add" wants OFFSET + channels.
    for bj, _, _ in ([] if replace else bvh.Root.layout()):
        axes = [AXES[c[0]] for c in bj.Channels if c.endswith("position")]
        for key in bj.Keyframes:
            p = key.Position
            for a in axes:
                p[a] += bj.Offset[a]
            key.Position = p
    root = bvhio.convertBvhToHierarchy(bvh.Root).loadRestPose(recursive=True)
    js = [j for j, _, _ in root.layout()]
    if [j.Name for j in js] != [j["name"] for j in ref if j["channels"] is not None]:
        raise BvhError("bvhio's joint list differs from the file's joints")
    out = np.empty((F, len(js), 3))
    for f in range(F):
        root.loadPose(f, recursive=True)
        for k, j in enumerate(js):
            out[f, k] = tuple(j.PositionWorld)
    return out, [j.Name for j in js]


# --------------------------------------------------------------------------


def write_out(path, names, pos):
    flat = pos.reshape(pos.shape[0], 3 * pos.shape[1])
    with open(path, "w") as f:
        f.write(" ".join(names) + "\n")
        for row in flat.tolist():
            f.write(" ".join(map(repr, row)) + "\n")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--impl", choices=["scipy", "bvhio"], required=True)
    ap.add_argument("--position-channels", choices=["add", "replace"], default="replace",
                    help="replace (default): a position channel overrides that axis of OFFSET; "
                         "add: translation = OFFSET + position channels")
    ap.add_argument("input", help="BVH file")
    ap.add_argument("output", help="text file to write")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    try:
        run = run_scipy if a.impl == "scipy" else run_bvhio
        pos, names = run(a.input, a.position_channels == "replace")
    except BvhError as e:
        print(f"bvh_fk_oracle: {a.input}: {e}", file=sys.stderr)
        return 2
    bad = [n for n in names if not n or any(ch.isspace() for ch in n)]
    if bad:
        print(f"bvh_fk_oracle: joint names with whitespace: {bad}", file=sys.stderr)
        return 2
    write_out(a.output, names, pos)
    print(f"bvh_fk_oracle[{a.impl}]: {pos.shape[0]} frames x {pos.shape[1]} joints "
          f"in {time.perf_counter() - t0:.2f} s -> {a.output}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
