#!/usr/bin/env python3
"""The peer of the Rust retargeter's benchmark: GMR's approach on the same
robot and the same targets.

    python3 scripts/bench_retarget_peer.py --targets TARGETS.json
        [--repeat R] [--frames N] [--json] [--out RESULT.json]
        [--trajectory-out TRAJ.csv]

This script owns the Python side of the retargeting benchmark. GMR
(YanjieZe/GMR, general_motion_retargeting/motion_retarget.py) retargets with
mink differential IK solved by daqp; for each frame of the targets file
(written by the Rust bench, all poses in the base body's frame) this does
what GMR's `retarget` does:

  * tasks: per arm a mink.FrameTask on the elbow body (position only), one on
    the wrist body (position only) and one on the palm body (orientation
    only), position_cost 10, orientation_cost 5, lm_damping 1 (GMR's
    FrameTask settings), plus a low-weight PostureTask towards the start
    pose (cost POSTURE_COST);
  * v = mink.solve_ik(configuration, tasks, dt, solver="daqp", damping=0.5,
    limits=[ConfigurationLimit, VelocityLimit], constraints=[freeze]);
    configuration.integrate_inplace(v, dt); then, as GMR does, solve again
    while the task error drops by more than 1e-3, at most MAX_ITER more
    times (so up to 11 QPs a frame); the configuration carries over to the
    next frame (warm start);
  * the task error is GMR's error2 (norm of the frame tasks' stacked
    errors) restricted to the components the tasks weigh. GMR's targets are
    whole human body poses; here a position task has no target rotation and
    the palm task no target position. Those unweighted components are set
    each frame from the current configuration (mink's FrameTask error is an
    SE(3) log, whose translation part a rotation mismatch would skew); left
    in the error they would dominate it, and the loop would stop after one
    QP with the wrist centimetres off;
  * the joints not listed in "joints" (and any free joint) are frozen with a
    mink.DofFreezingTask passed as an equality constraint, which in mink
    1.3.0 holds them exactly (zero velocity limits are no option for a free
    joint: VelocityLimit rejects those);
  * dt = 1 / fps. It only enters through VelocityLimit (|Δq| ≤ v_max·dt per
    QP, so one frame may move up to 11·v_max·dt); GMR itself passes
    model.opt.timestep. Joints without an entry in "velocity_limits" have no
    velocity limit.

Targets are converted from the base frame to the world with the base body's
world pose at the start (frozen) configuration. BLAS runs single-threaded
unless OPENBLAS_NUM_THREADS (or OMP_/MKL_NUM_THREADS) is set. Timing:
time.perf_counter around each frame's whole loop (set targets, every
solve_ik, integrate and error evaluation), the first WARMUP frames
excluded, and around each solve_ik call. With --repeat the whole sequence
is run R times from the same start and the run with the lowest median frame
time is reported. Errors are measured after each frame's loop: wrist
position error (m) and palm orientation error (deg), over both arms and all
frames.

Bad input prints one line naming the file and the problem and exits 2.
"""

import argparse
import importlib.metadata
import json
import os
import sys
import time

# Single-threaded BLAS unless the caller says otherwise (set before numpy is
# imported). mink assembles each QP with products of small nv×nv matrices,
# which a multi-threaded OpenBLAS makes slower and, on a busy machine,
# heavy-tailed (Reachy2: p95 23 ms against a 1.3 ms median with 2 threads).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import mink  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import replay_mujoco  # noqa: E402  (load_model, write_atomic, joints_csv)
from replay_mujoco import InputError  # noqa: E402

POSITION_COST = 10.0
ORIENTATION_COST = 5.0
LM_DAMPING = 1.0
POSTURE_COST = 1e-2
SOLVE_DAMPING = 0.5
MAX_ITER = 10
MIN_IMPROVEMENT = 1e-3
WARMUP = 5
ROLES = ("elbow", "wrist", "palm")
POSITION = slice(0, 3)  # of a mink FrameTask error (body twist: v, ω)
ORIENTATION = slice(3, 6)


# ---------------------------------------------------------------------------
# targets file


def read_targets(path):
    """The parsed, checked targets file, with arrays for the frames."""
    try:
        with open(path) as f:
            doc = json.load(f)
    except (OSError, ValueError) as e:
        raise InputError(f"{path}: cannot read targets: {e}") from None
    if not isinstance(doc, dict):
        raise InputError(f"{path}: top level is not a JSON object")
    for key in ("robot", "model", "base", "fps", "joints", "arms", "frames"):
        if key not in doc:
            raise InputError(f"{path}: missing key {key!r}")
    fps = doc["fps"]
    if not isinstance(fps, (int, float)) or not np.isfinite(fps) or fps <= 0:
        raise InputError(f"{path}: fps must be a positive number, got {fps!r}")
    if not doc["joints"] or not all(isinstance(j, str) for j in doc["joints"]):
        raise InputError(f"{path}: joints must be a non-empty list of names")
    _check_velocity_limits(path, doc)
    _check_arms(path, doc["arms"])
    doc["frames"] = [_frame_arrays(path, i, f, doc["arms"])
                     for i, f in enumerate(doc["frames"])]
    if not doc["frames"]:
        raise InputError(f"{path}: no frames")
    model = doc["model"]
    if not os.path.isabs(model):
        doc["model"] = os.path.join(os.path.dirname(os.path.abspath(path)), model)
    return doc


def _check_velocity_limits(path, doc):
    limits = doc.setdefault("velocity_limits", {})
    for name, value in limits.items():
        if name not in doc["joints"]:
            raise InputError(f"{path}: velocity_limits names {name!r}, which "
                             "is not in joints")
        if not isinstance(value, (int, float)) or not np.isfinite(value) \
                or value <= 0:
            raise InputError(f"{path}: velocity limit of {name!r} must be a "
                             f"positive number, got {value!r}")


def _check_arms(path, arms):
    if not isinstance(arms, dict) or not arms:
        raise InputError(f"{path}: arms must be a non-empty object")
    for side, spec in arms.items():
        missing = [r for r in ROLES if not isinstance(spec, dict)
                   or not isinstance(spec.get(r), str)]
        if missing:
            raise InputError(f"{path}: arms.{side} lacks body names for "
                             f"{', '.join(missing)}")


def _frame_arrays(path, index, frame, arms):
    out = {}
    for side in arms:
        try:
            entry = frame[side]
            elbow = np.asarray(entry["elbow"], dtype=np.float64)
            wrist = np.asarray(entry["wrist"], dtype=np.float64)
            palm = np.asarray(entry["palm"], dtype=np.float64)
        except (KeyError, TypeError, ValueError):
            raise InputError(f"{path}: frame {index}: {side} needs elbow, "
                             "wrist [x,y,z] and palm [[3x3]]") from None
        if elbow.shape != (3,) or wrist.shape != (3,) or palm.shape != (3, 3):
            raise InputError(f"{path}: frame {index}: {side} has wrong shapes "
                             f"{elbow.shape}, {wrist.shape}, {palm.shape}")
        for name, value in (("elbow", elbow), ("wrist", wrist), ("palm", palm)):
            if not np.all(np.isfinite(value)):
                raise InputError(f"{path}: frame {index}: {side}.{name} has a "
                                 "non-finite value")
        if np.abs(palm.T @ palm - np.eye(3)).max() > 1e-6 or \
                np.linalg.det(palm) < 0:
            raise InputError(f"{path}: frame {index}: {side}.palm is not a "
                             "rotation matrix (tolerance 1e-6)")
        out[side] = {"elbow": elbow, "wrist": wrist, "palm": palm}
    return out


# ---------------------------------------------------------------------------
# the robot


def check_names(model, doc, path):
    """Raise InputError for a joint or body the model lacks."""
    for name in doc["joints"]:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0:
            raise InputError(f"{path}: joint {name!r} is not in {doc['model']}")
        if int(model.jnt_type[jid]) not in replay_mujoco.one_dof_types():
            raise InputError(f"{path}: joint {name!r} is not hinge/slide")
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, doc["base"])
    for name in doc["joints"] if base >= 0 else []:
        if moves_body(model, model.joint(name).id, base):
            raise InputError(f"{path}: joint {name!r} moves the base body "
                             f"{doc['base']!r}; targets are converted to the "
                             "world with a fixed base pose")
    bodies = [("base", doc["base"])] + [
        (f"arms.{side}.{role}", spec[role])
        for side, spec in doc["arms"].items() for role in ROLES]
    for where, name in bodies:
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name) < 0:
            raise InputError(
                f"{path}: body {name!r} ({where}) is missing from "
                f"{doc['model']}; a URDF link on a fixed joint is often fused "
                "into its parent in the MJCF: name the parent body instead")


def moves_body(model, jid, body):
    """Whether joint jid sits on body or on one of its ancestors."""
    while body > 0:
        if model.jnt_bodyid[jid] == body:
            return True
        body = int(model.body_parentid[body])
    return False


def frozen_dofs(model, joints):
    """Dof indices of every joint not in `joints` (free joints included)."""
    moving = set()
    for name in joints:
        moving.add(int(model.jnt_dofadr[model.joint(name).id]))
    return [d for d in range(model.nv) if d not in moving]


def se3(rotation, position):
    return mink.SE3.from_rotation_and_translation(
        mink.SO3.from_matrix(rotation), position)


def world_pose(model, q, body):
    """(rotation, position) of body in world at configuration q."""
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    bid = model.body(body).id
    return data.xmat[bid].reshape(3, 3).copy(), data.xpos[bid].copy()


class Peer:
    """GMR's task set and iteration loop for one robot and target file."""

    def __init__(self, model, doc):
        self.model = model
        self.doc = doc
        self.q0 = model.qpos0.copy()
        self.dt = 1.0 / float(doc["fps"])
        self.base_r, self.base_p = world_pose(model, self.q0, doc["base"])
        self.tasks = {}
        for side, spec in doc["arms"].items():
            self.tasks[side] = {
                "elbow": self._frame_task(spec["elbow"], POSITION_COST, 0.0),
                "wrist": self._frame_task(spec["wrist"], POSITION_COST, 0.0),
                "palm": self._frame_task(spec["palm"], 0.0, ORIENTATION_COST)}
        self.body_ids = {side: {r: model.body(spec[r]).id for r in ROLES}
                         for side, spec in doc["arms"].items()}
        self.frame_tasks = [t for arm in self.tasks.values()
                            for t in arm.values()]
        self.masks = [ORIENTATION if role == "palm" else POSITION
                      for arm in self.tasks.values() for role in arm]
        self.posture = mink.PostureTask(model, cost=POSTURE_COST)
        self.posture.set_target(self.q0)
        self.all_tasks = self.frame_tasks + [self.posture]
        # Limits go BY KEYWORD: GMR passes its ik_limits list positionally,
        # where solve_ik's 6th parameter is safety_break, so GMR's limits
        # land in safety_break (truthy) and only mink's default
        # ConfigurationLimit applies: its VelocityLimit never does.
        self.limits = [mink.ConfigurationLimit(model),
                       mink.VelocityLimit(model, doc["velocity_limits"])]
        dofs = frozen_dofs(model, doc["joints"])
        self.constraints = [mink.DofFreezingTask(model, dofs)] if dofs else []
        self.config = mink.Configuration(model, q=self.q0)

    def _frame_task(self, body, position_cost, orientation_cost):
        return mink.FrameTask(frame_name=body, frame_type="body",
                              position_cost=position_cost,
                              orientation_cost=orientation_cost,
                              lm_damping=LM_DAMPING)

    def reset(self):
        self.config.update(q=self.q0)

    def to_world(self, rotation, position):
        return self.base_r @ rotation, self.base_r @ position + self.base_p

    def set_targets(self, frame):
        """Set every frame task's world target. The components a task does
        not weigh are taken from the current configuration: mink's FrameTask
        error is an SE(3) log, whose translation part is skewed by a rotation
        mismatch, so a position-only task wants its body's own rotation."""
        data = self.config.data
        for side, arm in self.tasks.items():
            target = frame[side]
            for role in ("elbow", "wrist"):
                body = self.body_ids[side][role]
                rotation = data.xmat[body].reshape(3, 3)
                _, position = self.to_world(np.eye(3), target[role])
                arm[role].set_target(se3(rotation, position))
            rotation, _ = self.to_world(target["palm"], np.zeros(3))
            arm["palm"].set_target(
                se3(rotation, data.xpos[self.body_ids[side]["palm"]]))

    def error(self):
        """GMR's error2 (norm of the tasks' stacked errors), restricted to the
        weighted components (position of position tasks, orientation of the
        palm tasks): GMR's targets are whole human poses, here only those
        components are targets."""
        return np.linalg.norm(np.concatenate(
            [t.compute_error(self.config)[m]
             for t, m in zip(self.frame_tasks, self.masks)]))

    def step(self, solve_times):
        start = time.perf_counter()
        v = mink.solve_ik(self.config, self.all_tasks, self.dt, solver="daqp",
                          damping=SOLVE_DAMPING, limits=self.limits,
                          constraints=self.constraints)
        solve_times.append(time.perf_counter() - start)
        self.config.integrate_inplace(v, self.dt)

    def retarget(self, frame, solve_times):
        """GMR's loop for one frame; returns the number of QPs solved."""
        self.set_targets(frame)
        current = self.error()
        self.step(solve_times)
        following = self.error()
        iterations = 0
        while current - following > MIN_IMPROVEMENT and iterations < MAX_ITER:
            current = following
            self.step(solve_times)
            following = self.error()
            iterations += 1
        return iterations + 1

    def arm_errors(self, frame):
        """(wrist position errors in m, palm angle errors in deg)."""
        pos, ang = [], []
        data = self.config.data
        for side, ids in self.body_ids.items():
            _, want = self.to_world(np.eye(3), frame[side]["wrist"])
            pos.append(float(np.linalg.norm(data.xpos[ids["wrist"]] - want)))
            palm = data.xmat[ids["palm"]].reshape(3, 3)
            rel = (self.base_r @ frame[side]["palm"]).T @ palm
            cos = np.clip((np.trace(rel) - 1.0) / 2.0, -1.0, 1.0)
            ang.append(float(np.degrees(np.arccos(cos))))
        return pos, ang


# ---------------------------------------------------------------------------
# running and reporting


def run_sequence(peer, frames):
    """One pass over the frames; per-frame times, solve times, QPs, errors."""
    peer.reset()
    frame_times, solve_times, qps, pos_err, ang_err, qs = [], [], [], [], [], []
    for frame in frames:
        start = time.perf_counter()
        qps.append(peer.retarget(frame, solve_times))
        frame_times.append(time.perf_counter() - start)
        pos, ang = peer.arm_errors(frame)
        pos_err += pos
        ang_err += ang
        qs.append(peer.config.q.copy())
    return {"frame_s": np.array(frame_times), "solve_s": np.array(solve_times),
            "qps": np.array(qps), "pos": np.array(pos_err),
            "ang": np.array(ang_err), "q": np.array(qs)}


def timed_part(frame_s):
    skip = min(WARMUP, len(frame_s) - 1)
    return frame_s[skip:] * 1e3


def summary(doc, run):
    ms = timed_part(run["frame_s"])
    return {
        "peer": f"mink {importlib.metadata.version('mink')} + daqp "
                f"{importlib.metadata.version('daqp')} (GMR loop)",
        "robot": doc["robot"],
        "frames": int(len(run["frame_s"])),
        "timed_frames": int(len(ms)),
        "per_frame_ms": {"median": float(np.median(ms)),
                         "mean": float(np.mean(ms)),
                         "p95": float(np.percentile(ms, 95))},
        "frames_per_s": float(1000.0 / np.mean(ms)),
        "solve_ik_ms": {"median": float(np.median(run["solve_s"]) * 1e3)},
        "qp_per_frame": float(np.mean(run["qps"])),
        "position_error_m": {"mean": float(run["pos"].mean()),
                             "max": float(run["pos"].max())},
        "orientation_error_deg": {"mean": float(run["ang"].mean()),
                                  "max": float(run["ang"].max())},
    }


def trajectory_csv(model, doc, run):
    qadr = [int(model.jnt_qposadr[model.joint(j).id]) for j in doc["joints"]]
    times = np.arange(len(run["q"])) / float(doc["fps"])
    return replay_mujoco.joints_csv(times, doc["joints"], run["q"][:, qadr])


def parse_args(argv):
    p = argparse.ArgumentParser(
        description="GMR-style peer (mink + daqp differential IK, GMR's "
                    "iteration loop) for the Rust retargeter benchmark.")
    p.add_argument("--targets", required=True,
                   help="targets JSON written by the Rust bench (poses in "
                        "the base body's frame)")
    p.add_argument("--repeat", type=int, default=1,
                   help="run the whole sequence R times, report the run with "
                        "the best median frame time (default 1)")
    p.add_argument("--frames", type=int, default=None,
                   help="use only the first N frames")
    p.add_argument("--json", action="store_true",
                   help="print the result JSON on stdout")
    p.add_argument("--out", help="also write the result JSON to this file")
    p.add_argument("--trajectory-out",
                   help="write the solved joint trajectory as CSV (time_s + "
                        "one column per joint, replay_mujoco.py's input)")
    args = p.parse_args(argv)
    if args.repeat < 1:
        p.error("--repeat must be at least 1")
    if args.frames is not None and args.frames < 1:
        p.error("--frames must be at least 1")
    return args


def run(args):
    doc = read_targets(args.targets)
    frames = doc["frames"][:args.frames] if args.frames else doc["frames"]
    model = replay_mujoco.load_model(doc["model"])
    check_names(model, doc, args.targets)
    peer = Peer(model, doc)
    runs = [run_sequence(peer, frames) for _ in range(args.repeat)]
    best = min(runs, key=lambda r: np.median(timed_part(r["frame_s"])))
    result = summary(doc, best)
    text = json.dumps(result, indent=2) + "\n"
    if args.out:
        replay_mujoco.write_atomic(args.out, text)
    if args.trajectory_out:
        replay_mujoco.write_atomic(args.trajectory_out,
                                   trajectory_csv(model, doc, best))
    if args.json:
        sys.stdout.write(text)
    else:
        print(f"{result['robot']}: {result['frames']} frames, median "
              f"{result['per_frame_ms']['median']:.3f} ms/frame, "
              f"{result['qp_per_frame']:.2f} QPs/frame, wrist error mean "
              f"{result['position_error_m']['mean'] * 1e3:.2f} mm",
              file=sys.stderr)


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        run(args)
    except InputError as e:
        print(f"bench_retarget_peer: error: {e}", file=sys.stderr)
        return 2
    except mink.MinkError as e:
        print(f"bench_retarget_peer: error: {args.targets}: mink: {e}",
              file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
