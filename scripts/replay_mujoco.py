#!/usr/bin/env python3
"""Kinematic replay of a `gestadapt retarget` joint trajectory in MuJoCo.

    python3 scripts/replay_mujoco.py --model ROBOT.xml|ROBOT.urdf \
        --trajectory TRAJ.csv|TRAJ.parquet --base BODY --bodies B1,B2,... \
        [--jacobians] [--json] --out FILE.csv|FILE.json

This script owns an independent (MuJoCo) check of what the Rust retargeter
writes: for every trajectory row it sets the named joints, runs forward
kinematics and reports the listed bodies' poses in the base body's frame,
optionally their Jacobians, and it counts hard-limit violations and the
largest per-step joint speeds. It also owns `load_model`, the mesh-free model
loading that scripts/bench_retarget_peer.py reuses.

Model loading. The robot files under ../shared/robots reference mesh files
that are not present, and MuJoCo refuses to compile a model with a missing
file. Kinematics needs none of them, so the model text is edited in memory
(the files on disk are never touched):
  * MJCF: every asset that names a file (mesh, texture, hfield, skin, ...) is
    removed, with every geom whose effective type is "mesh" (explicitly, via
    a mesh= attribute, or inherited from a default class / childclass) or that
    uses a removed hfield, every element that refers to a removed geom
    (contact pairs, sensors) and the texture= of materials whose texture was
    removed. `<include>` is refused. Bodies, joints, inertials untouched.
  * URDF: <visual>/<collision> elements whose geometry is a mesh are removed,
    and `<mujoco><compiler fusestatic="false" discardvisual="true"/></mujoco>`
    is set (merged into an existing block) so that links hanging on fixed
    joints survive as bodies; collision geoms with a name already used get
    their name dropped (GR3's URDF repeats two).
  * Both: compiler boundmass/boundinertia are set when absent, so a moving
    body left without geometry still compiles (mass does not enter
    kinematics).

Trajectory. CSV or Parquet (by extension): `time_s` (strictly increasing)
then one float column per joint, named like the model's hinge/slide joints
(rad, m). Joints not in the file stay at the model's qpos0 (a free joint at
its default pose). Equality constraints (mimic joints) are not enforced:
this is a kinematic replay of the given joint values.

Output, in the base body's frame B (origin o_b, rotation R_b in world):
position p_B = R_bᵀ(p − o_b), rotation R_B = R_bᵀ R. With --jacobians (JSON
only) each body also gets "linear" = ∂p_B/∂q and "angular" =
R_bᵀ(J_ω − J_ω,b) (the body's angular velocity relative to B, in B), each
3×k with columns in the trajectory's joint order; both account for joints
that move the base itself. CSV: `time_s,<body>_x,<body>_y,<body>_z,...`.
JSON: {"model", "trajectory", "base", "joints", "bodies", "frames": [{"time_s",
"bodies": {name: {"position", "rotation"}}, "jacobians": {name: {"linear",
"angular"}}}], "limits_checked", "limit_violations": {joint: {"frames",
"worst_excess", "range"}}, "max_joint_speed": {joint: rad/s or m/s}}.
The limit check covers every limited hinge/slide joint of the model (not
only the trajectory's), tolerance 1e-9; a one-line summary goes to stderr.

Bad input (unreadable model or trajectory, unknown joint or body, missing
time_s, non-finite values, ...) prints one line naming the file and the
problem on stderr and exits with status 2. Outputs are written atomically.
"""

import argparse
import csv
import json
import os
import sys
import tempfile
import xml.etree.ElementTree as ET

import mujoco
import numpy as np

LIMIT_TOL = 1e-9
BOUND_MASS = "1e-6"
BOUND_INERTIA = "1e-10"
FILE_ATTR_PREFIX = "file"  # file=, fileright=, fileup=, ... (cube textures)
GEOM_REF_ATTRS = ("geom", "geom1", "geom2")


class InputError(Exception):
    """Bad input; the message names the file and the problem (exit 2)."""


# ---------------------------------------------------------------------------
# model loading


def load_model(path):
    """Compile an MJCF or URDF file without its mesh (or other) files."""
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as e:
        raise InputError(f"{path}: cannot read model: {e}") from None
    if root.tag == "robot":
        _strip_urdf(root)
    elif root.tag == "mujoco":
        _strip_mjcf(root, path)
    else:
        raise InputError(f"{path}: root element <{root.tag}> is neither "
                         "<mujoco> (MJCF) nor <robot> (URDF)")
    text = ET.tostring(root, encoding="unicode")
    try:
        return mujoco.MjModel.from_xml_string(text)
    except Exception as e:  # mujoco raises ValueError / FatalError
        raise InputError(f"{path}: MuJoCo cannot compile the model: "
                         f"{str(e).strip()}") from None


def _set_bounds(compiler):
    for key, value in (("boundmass", BOUND_MASS),
                       ("boundinertia", BOUND_INERTIA)):
        if compiler.get(key) is None:
            compiler.set(key, value)


def _strip_urdf(root):
    seen = set()
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for elem in link.findall(tag):
                if elem.find("geometry/mesh") is not None:
                    link.remove(elem)
                elif elem.get("name") is not None:
                    if elem.get("name") in seen:
                        del elem.attrib["name"]
                    else:
                        seen.add(elem.get("name"))
    block = root.find("mujoco")
    if block is None:
        block = ET.Element("mujoco")
        root.insert(0, block)
    compiler = block.find("compiler")
    if compiler is None:
        compiler = ET.SubElement(block, "compiler")
    compiler.set("fusestatic", "false")
    compiler.set("discardvisual", "true")
    _set_bounds(compiler)


def _default_geom_types(root):
    """Effective default geom type of each default class ('main' included)."""
    types = {}

    def walk(node, inherited):
        geom_type = inherited
        for geom in node.findall("geom"):
            if geom.get("mesh") is not None:
                geom_type = "mesh"
            geom_type = geom.get("type", geom_type)
        types[node.get("class", "main")] = geom_type
        for child in node.findall("default"):
            walk(child, geom_type)

    for node in root.findall("default"):
        walk(node, "sphere")
    return types


def _strip_mjcf(root, path):
    if root.find(".//include") is not None:
        raise InputError(f"{path}: <include> is not supported; "
                         "pass a single-file MJCF model")
    removed_assets = _strip_file_assets(root)
    removed_geoms = _strip_geoms(root, _default_geom_types(root),
                                 removed_assets.get("hfield", set()))
    _strip_references(root, removed_geoms, removed_assets.get("texture", set()))
    compiler = root.find("compiler")
    if compiler is None:
        compiler = ET.Element("compiler")
        root.insert(0, compiler)
    _set_bounds(compiler)


def _strip_file_assets(root):
    """Remove asset elements naming a file; return {tag: {names}}."""
    removed = {}
    for asset in root.findall("asset"):
        for elem in list(asset):
            if any(k.startswith(FILE_ATTR_PREFIX) for k in elem.keys()):
                asset.remove(elem)
                removed.setdefault(elem.tag, set()).add(elem.get("name"))
    return removed


def _strip_geoms(root, default_types, removed_hfields):
    """Remove mesh geoms (and geoms on removed hfields); return their names."""
    removed = set()

    def walk(node, cls):
        cls = node.get("childclass", cls)
        for child in list(node):
            if child.tag == "geom":
                geom_type = child.get("type")
                if geom_type is None:
                    geom_type = ("mesh" if child.get("mesh") is not None else
                                 default_types.get(child.get("class", cls),
                                                   "sphere"))
                if geom_type == "mesh" or child.get("hfield") in removed_hfields:
                    node.remove(child)
                    removed.add(child.get("name"))
                    continue
            walk(child, cls)

    for body in root.findall("worldbody"):
        walk(body, "main")
    removed.discard(None)
    return removed


def _strip_references(root, removed_geoms, removed_textures):
    parents = {child: parent for parent in root.iter() for child in parent}
    for elem in list(root.iter()):
        if any(elem.get(k) in removed_geoms for k in GEOM_REF_ATTRS):
            parents[elem].remove(elem)
        elif elem.tag == "material" and elem.get("texture") in removed_textures:
            del elem.attrib["texture"]


# ---------------------------------------------------------------------------
# trajectory


def read_trajectory(path):
    """Return (times (n,), joint names, values (n, k)) from CSV or Parquet."""
    ext = os.path.splitext(path)[1].lower()
    if ext == ".csv":
        names, columns = _read_csv(path)
    elif ext == ".parquet":
        names, columns = _read_parquet(path)
    else:
        raise InputError(f"{path}: trajectory must be .csv or .parquet")
    if "time_s" not in names:
        raise InputError(f"{path}: no time_s column (columns: "
                         f"{', '.join(names) or 'none'})")
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise InputError(f"{path}: duplicate columns: {', '.join(dupes)}")
    data = np.column_stack(columns) if columns else np.zeros((0, 0))
    if data.shape[0] == 0:
        raise InputError(f"{path}: trajectory has no rows")
    _check_finite(path, names, data)
    t = data[:, names.index("time_s")]
    if np.any(np.diff(t) <= 0):
        row = int(np.argmax(np.diff(t) <= 0)) + 2
        raise InputError(f"{path}: time_s is not strictly increasing "
                         f"(data row {row})")
    keep = [i for i, n in enumerate(names) if n != "time_s"]
    return t, [names[i] for i in keep], data[:, keep]


def _read_csv(path):
    try:
        with open(path, newline="") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: cannot read trajectory: {e}") from None
    if not rows:
        raise InputError(f"{path}: empty file")
    names = [n.strip() for n in rows[0]]
    values = []
    for lineno, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        if len(row) != len(names):
            raise InputError(f"{path}: line {lineno} has {len(row)} fields, "
                             f"header has {len(names)}")
        try:
            values.append([float(v) for v in row])
        except ValueError:
            raise InputError(f"{path}: line {lineno}: non-numeric value") from None
    array = np.array(values, dtype=np.float64).reshape(len(values), len(names))
    return names, [array[:, i] for i in range(len(names))]


def _read_parquet(path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowException) as e:
        raise InputError(f"{path}: cannot read trajectory: {e}") from None
    columns = []
    for field, column in zip(table.schema, table.columns):
        if not (pa.types.is_floating(field.type) or pa.types.is_integer(field.type)):
            raise InputError(f"{path}: column {field.name} is {field.type}, "
                             "expected float64")
        if column.null_count:
            raise InputError(f"{path}: column {field.name} has null values")
        columns.append(column.to_numpy().astype(np.float64))
    return list(table.column_names), columns


def _check_finite(path, names, data):
    bad = ~np.isfinite(data)
    if bad.any():
        row, col = (int(i) for i in np.argwhere(bad)[0])
        raise InputError(f"{path}: non-finite value {data[row, col]} in column "
                         f"{names[col]}, data row {row + 1} "
                         f"({int(bad.sum())} non-finite in all)")


def one_dof_types():
    """Hinge and slide joint types, as ints (numpy ints and mujoco enums do
    not compare reliably with `in`)."""
    return (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))


def joint_addresses(model, names, path):
    """qpos and dof address of each named hinge/slide joint."""
    qadr, dadr = [], []
    for name in names:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0:
            raise InputError(f"{path}: unknown joint {name!r} (not in the model)")
        if int(model.jnt_type[jid]) not in one_dof_types():
            raise InputError(f"{path}: joint {name!r} is not a hinge or slide "
                             "joint; only 1-DoF joints can be replayed")
        qadr.append(int(model.jnt_qposadr[jid]))
        dadr.append(int(model.jnt_dofadr[jid]))
    return np.array(qadr, dtype=int), np.array(dadr, dtype=int)


def body_id(model, name, path):
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
    if bid < 0:
        raise InputError(f"{path}: unknown body {name!r} (not in the model; "
                         "links on fixed URDF joints are often fused into "
                         "their parent in MJCF models)")
    return bid


def joint_label(model, jid):
    return model.joint(jid).name or f"#joint{jid}"


# ---------------------------------------------------------------------------
# replay


def qpos_rows(model, qadr, values):
    """Full qpos for each trajectory row (other joints at qpos0)."""
    rows = np.tile(model.qpos0, (values.shape[0], 1))
    rows[:, qadr] = values
    return rows


def base_frame_pose(data, base, bid):
    """(position, rotation) of body bid in the frame of body base."""
    r_b = data.xmat[base].reshape(3, 3)
    position = r_b.T @ (data.xpos[bid] - data.xpos[base])
    rotation = r_b.T @ data.xmat[bid].reshape(3, 3)
    return position, rotation


def base_frame_jacobian(model, data, base, bid, dadr):
    """(linear, angular) 3×k Jacobians of body bid's origin in base frame."""
    jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    jpb, jrb = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    mujoco.mj_jacBody(model, data, jp, jr, bid)
    mujoco.mj_jacBody(model, data, jpb, jrb, base)
    r_b = data.xmat[base].reshape(3, 3)
    offset = data.xpos[bid] - data.xpos[base]
    # d/dq [R_bᵀ (p − o_b)] = R_bᵀ (J_p − J_p,b − ω_b × (p − o_b))
    linear = r_b.T @ (jp - jpb - np.cross(jrb.T, offset).T)
    angular = r_b.T @ (jr - jrb)
    return linear[:, dadr], angular[:, dadr]


def replay(model, times, qpos, base, bodies, dadr=None):
    """One dict per row: time_s, bodies {name: pose}, jacobians if dadr."""
    data = mujoco.MjData(model)
    frames = []
    for t, q in zip(times, qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        frame = {"time_s": float(t), "bodies": {}}
        for name, bid in bodies.items():
            p, r = base_frame_pose(data, base, bid)
            frame["bodies"][name] = {"position": p.tolist(),
                                     "rotation": r.tolist()}
        if dadr is not None:
            mujoco.mj_comPos(model, data)
            frame["jacobians"] = {}
            for name, bid in bodies.items():
                lin, ang = base_frame_jacobian(model, data, base, bid, dadr)
                frame["jacobians"][name] = {"linear": lin.tolist(),
                                            "angular": ang.tolist()}
        frames.append(frame)
    return frames


# ---------------------------------------------------------------------------
# independent checks


def limited_joints(model):
    """Ids of the model's limited hinge/slide joints."""
    return [j for j in range(model.njnt)
            if model.jnt_limited[j] and int(model.jnt_type[j]) in one_dof_types()]


def limit_violations(model, qpos, tol=LIMIT_TOL):
    """{joint: {frames, worst_excess, range}} for joints out of range."""
    out = {}
    for jid in limited_joints(model):
        lo, hi = (float(v) for v in model.jnt_range[jid])
        q = qpos[:, model.jnt_qposadr[jid]]
        excess = np.maximum(lo - q, q - hi)
        bad = excess > tol
        if bad.any():
            out[joint_label(model, jid)] = {"frames": int(bad.sum()),
                                            "worst_excess": float(excess.max()),
                                            "range": [lo, hi]}
    return out


def max_joint_speeds(times, names, values):
    """Largest |Δq|/Δt over consecutive rows, per trajectory joint."""
    if len(times) < 2:
        return {name: 0.0 for name in names}
    speed = np.abs(np.diff(values, axis=0)) / np.diff(times)[:, None]
    return {name: float(s) for name, s in zip(names, speed.max(axis=0))}


def limit_summary(n_checked, violations, n_frames):
    if not violations:
        return (f"limits: all {n_checked} limited joints within range over "
                f"{n_frames} frames")
    worst = max(violations, key=lambda j: violations[j]["worst_excess"])
    frames = sum(v["frames"] for v in violations.values())
    return (f"limits: {len(violations)} of {n_checked} limited joints out of "
            f"range ({frames} joint-frames); worst {worst} by "
            f"{violations[worst]['worst_excess']:.6g}")


# ---------------------------------------------------------------------------
# output


def write_atomic(path, text):
    """Write text to path via a temp file in the same directory."""
    directory = os.path.dirname(os.path.abspath(path))
    try:
        fd, tmp = tempfile.mkstemp(dir=directory,
                                   prefix="." + os.path.basename(path),
                                   suffix=".tmp")
    except OSError as e:
        raise InputError(f"{path}: cannot write output: {e}") from None
    try:
        with os.fdopen(fd, "w", newline="") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def positions_csv(frames, bodies):
    header = ["time_s"] + [f"{b}_{c}" for b in bodies for c in "xyz"]
    lines = [",".join(header)]
    for frame in frames:
        cells = [repr(frame["time_s"])]
        for b in bodies:
            cells += [repr(v) for v in frame["bodies"][b]["position"]]
        lines.append(",".join(cells))
    return "\n".join(lines) + "\n"


def joints_csv(times, names, values):
    """A trajectory in the input format (time_s then one column per joint)."""
    lines = [",".join(["time_s"] + list(names))]
    for t, row in zip(times, values):
        lines.append(",".join(repr(float(v)) for v in [t, *row]))
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------
# command line


def parse_args(argv):
    p = argparse.ArgumentParser(
        description="Replay a joint trajectory kinematically in MuJoCo and "
                    "report body poses in a base body's frame, hard-limit "
                    "violations and joint speeds.")
    p.add_argument("--model", required=True,
                   help="robot model, MJCF (.xml) or URDF (.urdf); missing "
                        "mesh files are stripped in memory")
    p.add_argument("--trajectory", required=True,
                   help="joint trajectory, .csv or .parquet: time_s then one "
                        "float64 column per joint (rad, m)")
    p.add_argument("--base", required=True,
                   help="body whose frame the poses are expressed in")
    p.add_argument("--bodies", required=True,
                   help="comma-separated bodies to report")
    p.add_argument("--jacobians", action="store_true",
                   help="also write body-origin Jacobians (JSON output only)")
    p.add_argument("--json", action="store_true",
                   help="print a JSON summary on stdout")
    p.add_argument("--out", required=True,
                   help="output file, .csv (positions) or .json (everything)")
    return p.parse_args(argv)


def check_args(args):
    ext = os.path.splitext(args.out)[1].lower()
    if ext not in (".csv", ".json"):
        raise InputError(f"{args.out}: --out must end in .csv or .json")
    if args.jacobians and ext != ".json":
        raise InputError(f"{args.out}: --jacobians needs a .json output")
    bodies = [b.strip() for b in args.bodies.split(",") if b.strip()]
    if not bodies:
        raise InputError("--bodies: no body named")
    return ext, bodies


def run(args):
    ext, body_names = check_args(args)
    times, joints, values = read_trajectory(args.trajectory)
    model = load_model(args.model)
    qadr, dadr = joint_addresses(model, joints, args.trajectory)
    base = body_id(model, args.base, args.model)
    bodies = {b: body_id(model, b, args.model) for b in body_names}
    qpos = qpos_rows(model, qadr, values)
    frames = replay(model, times, qpos, base, bodies,
                    dadr if args.jacobians else None)
    violations = limit_violations(model, qpos)
    n_checked = len(limited_joints(model))
    if ext == ".csv":
        write_atomic(args.out, positions_csv(frames, body_names))
    else:
        doc = {"model": args.model, "trajectory": args.trajectory,
               "base": args.base, "joints": joints, "bodies": body_names,
               "frames": frames, "limits_checked": n_checked,
               "limit_violations": violations,
               "max_joint_speed": max_joint_speeds(times, joints, values)}
        write_atomic(args.out, json.dumps(doc) + "\n")
    print(limit_summary(n_checked, violations, len(frames)), file=sys.stderr)
    if args.json:
        print(json.dumps({"frames": len(frames), "bodies": body_names,
                          "limit_violations": {j: v["frames"]
                                               for j, v in violations.items()},
                          "out": args.out}))


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        run(args)
    except InputError as e:
        print(f"replay_mujoco: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
