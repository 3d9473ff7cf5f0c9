#!/usr/bin/env python3
"""Tests for scripts/replay_mujoco.py and scripts/bench_retarget_peer.py.

    python3 scripts/test_replay_mujoco.py            # run the tests
    python3 scripts/test_replay_mujoco.py make-targets ROBOT FRAMES OUT.json \
        [FPS [SEED]]                                  # write an FK targets file

The tests call both scripts as a user would (subprocess) and check their
output against expectations computed here from MuJoCo itself at the zero
pose (joint anchors and axes), finite differences, and each other. Two
groups:

  * ToyTests use a small invented arm (MJCF text below, with a missing mesh
    asset, a mesh default class and a free joint) and always run;
  * RobotTests use the real robots in $GESTADAPT_SHARED/robots (default: the
    repo's ../shared/robots): Unitree G1, Fourier GR3, Pollen Reachy2. When
    that directory is absent they skip with a printed message, unless
    GESTADAPT_REQUIRE_SHARED=1, which makes them fail.

No number is read off a robot model into this file: ranges, anchors, axes,
velocity limits and poses are all taken from the model files at run time.

make-targets writes a targets file in the Rust bench's format from MuJoCo
FK of a smooth random arm trajectory (ROBOT: g1, gr3, reachy2; default 15
fps, seed 0), e.g. for a ~300-frame peer measurement.

Exits 0 when every test passed (skips allowed), 1 otherwise.
"""

import json
import os
import subprocess
import sys
import tempfile
import unittest
import xml.etree.ElementTree as ET

import mujoco
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import replay_mujoco  # noqa: E402

REPLAY = os.path.join(HERE, "replay_mujoco.py")
PEER = os.path.join(HERE, "bench_retarget_peer.py")
SHARED = os.environ.get("GESTADAPT_SHARED") or os.path.join(HERE, os.pardir,
                                                             os.pardir, "shared")
ROBOTS_DIR = os.path.join(SHARED, "robots")
REQUIRE_SHARED = os.environ.get("GESTADAPT_REQUIRE_SHARED") == "1"
DEFAULT_VELOCITY = 3 * np.pi  # GMR's velocity limit, when a URDF gives none

# Names only (the robots' public joint/body names); every number comes from
# the model files at run time.
ROBOTS = {
    "g1": {
        "mjcf": "unitree_g1/g1_29dof_rev_1_0.xml",
        "urdf": "unitree_g1/g1_29dof_rev_1_0.urdf",
        "base": "torso_link",
        "elbow_joint": "left_elbow_joint",
        "waist_joint": "waist_yaw_joint",
        "arms": {
            "left": {"elbow": "left_elbow_link", "wrist": "left_wrist_yaw_link",
                     "palm": "left_wrist_yaw_link"},
            "right": {"elbow": "right_elbow_link",
                      "wrist": "right_wrist_yaw_link",
                      "palm": "right_wrist_yaw_link"}},
        "fused_link": "left_rubber_hand",  # a URDF link the MJCF lacks
    },
    "gr3": {
        "mjcf": "fourier_gr3/gr3v2_1_1_dummy_hand.xml",
        "urdf": "fourier_gr3/gr3v2_1_1_dummy_hand.urdf",
        "base": "torso_link",
        "elbow_joint": "left_elbow_pitch_joint",
        "waist_joint": "waist_yaw_joint",
        "arms": {
            "left": {"elbow": "left_lower_arm_pitch_link",
                     "wrist": "left_hand_pitch_link",
                     "palm": "left_hand_roll_link"},
            "right": {"elbow": "right_lower_arm_pitch_link",
                      "wrist": "right_hand_pitch_link",
                      "palm": "right_hand_roll_link"}},
    },
    "reachy2": {
        "mjcf": "reachy2/reachy2.xml",
        "urdf": "reachy2/reachy2.urdf",
        "base": "torso",
        "elbow_joint": "l_elbow_pitch",
        "waist_joint": "tripod_joint",  # a slide joint below the torso
        "arms": {
            "left": {"elbow": "l_elbow_ball_link", "wrist": "l_wrist_link",
                     "palm": "l_hand_palm_link"},
            "right": {"elbow": "r_elbow_ball_link", "wrist": "r_wrist_link",
                      "palm": "r_hand_palm_link"}},
    },
}

# An invented arm: free-floating base, shoulder (y), elbow (x) + a slide,
# unlimited wrist (z); a missing mesh file, used explicitly and through a
# default class, which the loader must strip.
TOY_MJCF = """<mujoco model="toy_arm">
  <compiler angle="radian" meshdir="no_such_dir"/>
  <asset>
    <mesh name="shell" file="shell.stl"/>
    <texture name="skin" type="2d" file="skin.png"/>
    <material name="painted" texture="skin"/>
  </asset>
  <default>
    <default class="visual"><geom type="mesh" mesh="shell" contype="0"/></default>
  </default>
  <worldbody>
    <body name="base" pos="0.1 -0.2 1.0" euler="0.1 0.2 0.3">
      <freejoint name="root"/>
      <geom type="box" size="0.1 0.1 0.1"/>
      <geom name="base_shell" class="visual"/>
      <body name="upper" pos="0 0.2 0">
        <joint name="shoulder" axis="0 1 0" range="-1.5 1.5"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.03"/>
        <geom type="mesh" mesh="shell" material="painted"/>
        <body name="lower" pos="0 0 -0.3">
          <joint name="elbow" axis="1 0 0" range="-2.0 0.3"/>
          <joint name="slide" type="slide" axis="0 0 1" range="-0.05 0.05"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.25" size="0.025"/>
          <body name="hand" pos="0 0.02 -0.25" euler="0.3 0 0.2">
            <joint name="wrist" axis="0 0 1"/>
            <geom type="sphere" size="0.03"/>
            <geom name="hand_shell" class="visual"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <contact><pair geom1="base_shell" geom2="hand_shell"/></contact>
</mujoco>
"""
TOY = {"base": "base", "elbow_joint": "elbow", "waist_joint": "shoulder",
       "arms": {"left": {"elbow": "lower", "wrist": "hand", "palm": "hand"}}}


# ---------------------------------------------------------------------------
# helpers


def run_script(script, *args):
    proc = subprocess.run([sys.executable, script, *map(str, args)],
                          capture_output=True, text=True, timeout=600)
    return proc.returncode, proc.stdout, proc.stderr


def write_csv(path, names, times, values):
    with open(path, "w") as f:
        f.write(replay_mujoco.joints_csv(times, names, values))


def write_parquet(path, names, times, values):
    import pyarrow as pa
    import pyarrow.parquet as pq

    columns = {"time_s": np.asarray(times, dtype=np.float64)}
    for i, name in enumerate(names):
        columns[name] = np.asarray(values[:, i], dtype=np.float64)
    pq.write_table(pa.table(columns), path)


def rotation(axis, angle):
    """Rodrigues: rotation by angle about the unit vector axis."""
    axis = np.asarray(axis) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]],
                  [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def vee(m):
    return np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]]) / 2


def chain_joints(model, base, tip):
    """Hinge/slide joints between body base (excluded) and body tip, root
    first."""
    base_id, body, out = model.body(base).id, model.body(tip).id, []
    while body not in (base_id, 0):
        jids = [j for j in range(model.njnt) if model.jnt_bodyid[j] == body]
        out = [model.joint(j).name for j in jids
               if int(model.jnt_type[j]) in replay_mujoco.one_dof_types()] + out
        body = int(model.body_parentid[body])
    return out


def joint_range(model, name):
    jid = model.joint(name).id
    if model.jnt_limited[jid]:
        return tuple(float(v) for v in model.jnt_range[jid])
    return (-np.pi, np.pi)


def smooth_trajectory(model, joints, n, fps, seed):
    """(times, values): a few sinusoids per joint within its range, eased in
    from qpos0 over the first second."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fps
    ease = np.clip(t / 1.0, 0.0, 1.0)
    ease = ease * ease * (3 - 2 * ease)
    values = np.zeros((n, len(joints)))
    for i, name in enumerate(joints):
        lo, hi = joint_range(model, name)
        q0 = float(model.qpos0[model.jnt_qposadr[model.joint(name).id]])
        margin = 0.1 * (hi - lo)
        lo, hi = lo + margin, hi - margin
        width = min(0.25 * (hi - lo), 0.6)
        centre = rng.uniform(lo + width, hi - width)
        wave = sum(a * np.sin(2 * np.pi * rng.uniform(0.08, 0.3) * t
                              + rng.uniform(0, 2 * np.pi))
                   for a in (0.7, 0.3))
        values[:, i] = q0 + ease * (centre + width * wave - q0)
    return t, values


def urdf_velocity_limits(urdf_path, joints):
    """Velocity limits read from a URDF at run time (GMR's 3π if none)."""
    found = {}
    if urdf_path and os.path.exists(urdf_path):
        for joint in ET.parse(urdf_path).getroot().iter("joint"):
            limit = joint.find("limit")
            if limit is not None and float(limit.get("velocity", 0)) > 0:
                found[joint.get("name")] = float(limit.get("velocity"))
    return {j: found.get(j, DEFAULT_VELOCITY) for j in joints}


def fk_targets(model_path, robot, spec, n, fps, seed, urdf_path=None):
    """A targets document (the Rust bench's format) from MuJoCo FK, and the
    joint trajectory that produced it."""
    model = replay_mujoco.load_model(model_path)
    joints = [j for arm in spec["arms"].values()
              for j in chain_joints(model, spec["base"], arm["palm"])]
    joints = list(dict.fromkeys(joints))
    t, values = smooth_trajectory(model, joints, n, fps, seed)
    qadr, _ = replay_mujoco.joint_addresses(model, joints, model_path)
    data, base = mujoco.MjData(model), model.body(spec["base"]).id
    frames = []
    for q in replay_mujoco.qpos_rows(model, qadr, values):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        frame = {}
        for side, arm in spec["arms"].items():
            pose = {r: replay_mujoco.base_frame_pose(data, base,
                                                     model.body(arm[r]).id)
                    for r in ("elbow", "wrist", "palm")}
            frame[side] = {"elbow": pose["elbow"][0].tolist(),
                           "wrist": pose["wrist"][0].tolist(),
                           "palm": pose["palm"][1].tolist()}
        frames.append(frame)
    doc = {"robot": robot, "model": os.path.abspath(model_path),
           "base": spec["base"], "fps": fps, "joints": joints,
           "velocity_limits": urdf_velocity_limits(urdf_path, joints),
           "arms": json.loads(json.dumps(spec["arms"])), "frames": frames}
    return doc, t, values


# ---------------------------------------------------------------------------
# checks shared by the toy arm and the robots


class Checks:
    """Mixed into the test cases; self.tmp is a fresh directory."""

    def replay_json(self, model, names, t, values, base, bodies, *extra):
        traj = os.path.join(self.tmp, "traj.csv")
        out = os.path.join(self.tmp, "out.json")
        write_csv(traj, names, t, values)
        rc, stdout, stderr = run_script(REPLAY, "--model", model,
                                        "--trajectory", traj, "--base", base,
                                        "--bodies", ",".join(bodies),
                                        "--out", out, *extra)
        self.assertEqual(rc, 0, stderr)
        with open(out) as f:
            return json.load(f), stderr

    def check_elbow_rotation(self, model_path, spec):
        """Moving the elbow by θ moves the wrist as a rotation of its zero
        pose position about the elbow's zero-pose anchor and axis."""
        model = replay_mujoco.load_model(model_path)
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        elbow = model.joint(spec["elbow_joint"]).id
        lo, hi = joint_range(model, spec["elbow_joint"])
        theta = 0.6 * hi if hi > 0.3 else 0.6 * lo
        q0 = float(model.qpos0[model.jnt_qposadr[elbow]])
        wrist_name = spec["arms"]["left"]["wrist"]
        wrist, base = model.body(wrist_name).id, model.body(spec["base"]).id
        turn = rotation(data.xaxis[elbow], theta)
        anchor = data.xanchor[elbow]
        r_b, o_b = data.xmat[base].reshape(3, 3), data.xpos[base]
        p0 = data.xpos[wrist]
        p1 = anchor + turn @ (p0 - anchor)
        want_p = [r_b.T @ (p0 - o_b), r_b.T @ (p1 - o_b)]
        r0 = data.xmat[wrist].reshape(3, 3)
        want_r = [r_b.T @ r0, r_b.T @ turn @ r0]
        self.assertGreater(np.linalg.norm(p1 - p0), 0.01)
        doc, _ = self.replay_json(model_path, [spec["elbow_joint"]],
                                  [0.0, 0.1], np.array([[q0], [q0 + theta]]),
                                  spec["base"], [wrist_name])
        for frame, p, r in zip(doc["frames"], want_p, want_r):
            got = frame["bodies"][wrist_name]
            np.testing.assert_allclose(got["position"], p, atol=1e-9)
            np.testing.assert_allclose(got["rotation"], r, atol=1e-9)

    def check_jacobian(self, model_path, spec, seed=1):
        """--jacobians agrees with central differences of the replayed
        positions and rotations; the base is a body the joints move."""
        model = replay_mujoco.load_model(model_path)
        arms = spec["arms"]
        sides = list(arms)
        base = arms[sides[0]]["elbow"]
        if len(sides) == 1:  # a body the arm's own joints move
            base = model.body(int(model.body_parentid[model.body(base).id])).name
        bodies = [arms[s]["wrist"] for s in sides] + [arms[s]["palm"]
                                                       for s in sides]
        bodies = list(dict.fromkeys(bodies))
        root = spec["base"] if len(sides) > 1 else None
        joints = [spec["waist_joint"]] if spec["waist_joint"] else []
        for s in sides:
            joints += chain_joints(model, root or "world", arms[s]["palm"])
        joints = list(dict.fromkeys(joints))
        _, centre = smooth_trajectory(model, joints, 40, 15.0, seed)
        h, rows = 1e-3, [centre[-1]]
        for i in range(len(joints)):
            for sign in (1, -1):
                row = centre[-1].copy()
                row[i] += sign * h
                rows.append(row)
        doc, _ = self.replay_json(model_path, joints, np.arange(len(rows)),
                                  np.array(rows), base, bodies, "--jacobians",
                                  "--json")
        frames = doc["frames"]
        moved = 0.0
        for name in bodies:
            lin = np.array(frames[0]["jacobians"][name]["linear"])
            ang = np.array(frames[0]["jacobians"][name]["angular"])
            self.assertEqual(lin.shape, (3, len(joints)))
            for i in range(len(joints)):
                plus = frames[1 + 2 * i]["bodies"][name]
                minus = frames[2 + 2 * i]["bodies"][name]
                dp = np.subtract(plus["position"], minus["position"])
                dr = vee(np.array(plus["rotation"]) @ np.array(minus["rotation"]).T)
                np.testing.assert_allclose(lin[:, i] * 2 * h, dp, atol=1e-6,
                                           err_msg=f"{name} d/d{joints[i]}")
                np.testing.assert_allclose(ang[:, i] * 2 * h, dr, atol=1e-6,
                                           err_msg=f"{name} d/d{joints[i]}")
                moved = max(moved, np.linalg.norm(dp))
        self.assertGreater(moved, 1e-4)  # the check is not vacuous

    def check_limits(self, model_path, spec):
        """Frames beyond a joint's range are counted; at the limit (or within
        1e-9 of it) they are not."""
        model = replay_mujoco.load_model(model_path)
        name = spec["elbow_joint"]
        lo, hi = joint_range(model, name)
        elbow = [0.0, hi + 0.1, hi, hi + 5e-10, lo - 0.05, 0.0]
        other = spec["waist_joint"]
        olo, ohi = joint_range(model, other)
        values = np.array([elbow, [0.0, 0, ohi, olo, 0, 0]]).T
        t = np.arange(len(elbow)) * 0.5
        doc, stderr = self.replay_json(model_path, [name, other], t, values,
                                       spec["base"],
                                       [spec["arms"]["left"]["wrist"]])
        self.assertIn(name, doc["limit_violations"])
        self.assertNotIn(other, doc["limit_violations"])
        got = doc["limit_violations"][name]
        self.assertEqual(got["frames"], 2)
        self.assertAlmostEqual(got["worst_excess"], 0.1, delta=1e-12)
        self.assertIn(name, stderr)
        speed = np.abs(np.diff(elbow)).max() / 0.5
        self.assertAlmostEqual(doc["max_joint_speed"][name], speed, delta=1e-9)

    def check_csv_parquet(self, model_path, spec):
        """The same trajectory as CSV and as Parquet gives identical output."""
        model = replay_mujoco.load_model(model_path)
        joints = chain_joints(model, spec["base"], spec["arms"]["left"]["palm"])
        t, values = smooth_trajectory(model, joints, 30, 15.0, 7)
        bodies = ",".join(dict.fromkeys(spec["arms"]["left"].values()))
        outputs = {}
        for ext, writer in ((".csv", write_csv), (".parquet", write_parquet)):
            traj = os.path.join(self.tmp, "traj" + ext)
            writer(traj, joints, t, values)
            for out_ext in (".csv", ".json"):
                out = os.path.join(self.tmp, f"out_{ext[1:]}{out_ext}")
                rc, _, stderr = run_script(
                    REPLAY, "--model", model_path, "--trajectory", traj,
                    "--base", spec["base"], "--bodies", bodies, "--out", out,
                    *(["--jacobians"] if out_ext == ".json" else []))
                self.assertEqual(rc, 0, stderr)
                with open(out) as f:
                    text = f.read()
                if out_ext == ".json":
                    doc = json.loads(text)
                    doc.pop("trajectory")
                    text = json.dumps(doc)
                outputs.setdefault(out_ext, []).append(text)
        for texts in outputs.values():
            self.assertEqual(texts[0], texts[1])

    def check_unknown_joint(self, model_path, spec):
        traj = os.path.join(self.tmp, "bad.csv")
        write_csv(traj, [spec["elbow_joint"], "no_such_joint_x7"], [0.0],
                  np.zeros((1, 2)))
        rc, stdout, stderr = run_script(
            REPLAY, "--model", model_path, "--trajectory", traj, "--base",
            spec["base"], "--bodies", spec["arms"]["left"]["wrist"], "--out",
            os.path.join(self.tmp, "o.csv"))
        self.assertEqual(rc, 2)
        self.assertIn("no_such_joint_x7", stderr)
        self.assertIn(traj, stderr)
        self.assertNotIn("Traceback", stderr)
        self.assertFalse(os.path.exists(os.path.join(self.tmp, "o.csv")))

    def run_peer(self, model_path, robot, spec, frames, urdf=None):
        doc, _, _ = fk_targets(model_path, robot, spec, frames, 15.0, 3, urdf)
        targets = os.path.join(self.tmp, "targets.json")
        with open(targets, "w") as f:
            json.dump(doc, f)
        traj = os.path.join(self.tmp, "peer_traj.csv")
        rc, stdout, stderr = run_script(PEER, "--targets", targets, "--json",
                                        "--trajectory-out", traj)
        self.assertEqual(rc, 0, stderr)
        return doc, json.loads(stdout), traj

    def check_peer(self, model_path, robot, spec, frames, urdf=None):
        """Reachable (FK-made) targets: the GMR-loop peer gets the wrist
        within 1 cm; replaying its trajectory reproduces its wrists."""
        doc, result, traj = self.run_peer(model_path, robot, spec, frames, urdf)
        self.assertEqual(result["frames"], frames)
        self.assertTrue(result["peer"].startswith("mink "))
        self.assertLess(result["position_error_m"]["max"], 0.01, result)
        self.assertGreaterEqual(result["qp_per_frame"], 1.0)
        self.assertGreater(result["per_frame_ms"]["median"], 0.0)
        wrists = [arm["wrist"] for arm in spec["arms"].values()]
        out = os.path.join(self.tmp, "peer_replay.json")
        rc, _, stderr = run_script(REPLAY, "--model", model_path, "--trajectory",
                                   traj, "--base", spec["base"], "--bodies",
                                   ",".join(wrists), "--out", out)
        self.assertEqual(rc, 0, stderr)
        with open(out) as f:
            replayed = json.load(f)["frames"]
        self.assertEqual(len(replayed), frames)
        errors = [np.linalg.norm(np.subtract(
            got["bodies"][arm["wrist"]]["position"], target[side]["wrist"]))
            for got, target in zip(replayed, doc["frames"])
            for side, arm in spec["arms"].items()]
        self.assertLess(max(errors), 0.01)
        self.assertAlmostEqual(max(errors), result["position_error_m"]["max"],
                               delta=1e-9)


class TempDirCase(unittest.TestCase):
    def setUp(self):
        self._tmp = tempfile.TemporaryDirectory(prefix="replay_mujoco_test_")
        self.tmp = self._tmp.name

    def tearDown(self):
        self._tmp.cleanup()


# ---------------------------------------------------------------------------
# the invented arm (always runs)


class ToyTests(TempDirCase, Checks):
    def setUp(self):
        super().setUp()
        self.model_path = os.path.join(self.tmp, "toy_arm.xml")
        with open(self.model_path, "w") as f:
            f.write(TOY_MJCF)

    def test_mesh_geoms_stripped(self):
        model = replay_mujoco.load_model(self.model_path)
        self.assertEqual(model.nmesh, 0)
        self.assertEqual(model.ngeom, 4)  # box, 2 capsules, sphere
        self.assertEqual(model.nbody, 5)
        self.assertEqual(model.njnt, 5)
        self.assertEqual(model.npair, 0)

    def test_elbow_rotation(self):
        self.check_elbow_rotation(self.model_path, TOY)

    def test_jacobian_matches_finite_differences(self):
        self.check_jacobian(self.model_path, TOY)

    def test_limit_violations_counted(self):
        self.check_limits(self.model_path, TOY)

    def test_csv_and_parquet_agree(self):
        self.check_csv_parquet(self.model_path, TOY)

    def test_unknown_joint_exits_2(self):
        self.check_unknown_joint(self.model_path, TOY)

    def bad_input(self, *, columns=("time_s", "elbow"), rows=((0.0, 0.1),),
                  model=None, bodies="hand", ext=".csv", needle=None):
        traj = os.path.join(self.tmp, "bad" + ext)
        with open(traj, "w") as f:
            f.write(",".join(columns) + "\n")
            f.writelines(",".join(map(str, r)) + "\n" for r in rows)
        rc, _, stderr = run_script(
            REPLAY, "--model", model or self.model_path, "--trajectory", traj,
            "--base", "base", "--bodies", bodies, "--out",
            os.path.join(self.tmp, "o.json"))
        self.assertEqual(rc, 2, stderr)
        self.assertNotIn("Traceback", stderr)
        self.assertIn(needle or traj, stderr)
        self.assertEqual(len(stderr.strip().splitlines()), 1, stderr)
        return stderr

    def test_bad_inputs_exit_2(self):
        self.assertIn("time_s", self.bad_input(columns=("t", "elbow")))
        self.assertIn("non-finite", self.bad_input(rows=((0.0, "nan"),)))
        self.assertIn("non-finite", self.bad_input(rows=((0.0, 0.1),
                                                         (0.1, "inf"))))
        self.assertIn("increasing", self.bad_input(rows=((0.0, 0), (0.0, 1))))
        self.assertIn("not_a_body", self.bad_input(bodies="hand,not_a_body",
                                                   needle=self.model_path))
        self.assertIn("hinge", self.bad_input(columns=("time_s", "root")))
        garbage = os.path.join(self.tmp, "garbage.xml")
        with open(garbage, "w") as f:
            f.write("<mujoco><worldbody><body name='a'>")
        self.bad_input(model=garbage, needle=garbage)
        missing = os.path.join(self.tmp, "absent.urdf")
        self.bad_input(model=missing, needle=missing)
        self.bad_input(ext=".txt")

    def test_peer_reaches_fk_targets(self):
        self.check_peer(self.model_path, "toy", TOY, 30)

    def test_peer_missing_body_exits_2(self):
        doc, _, _ = fk_targets(self.model_path, "toy", TOY, 5, 15.0, 0)
        doc["arms"]["left"]["palm"] = "fused_away_link"
        targets = os.path.join(self.tmp, "targets.json")
        with open(targets, "w") as f:
            json.dump(doc, f)
        rc, _, stderr = run_script(PEER, "--targets", targets)
        self.assertEqual(rc, 2)
        self.assertIn("fused_away_link", stderr)
        self.assertIn(targets, stderr)
        self.assertNotIn("Traceback", stderr)


# ---------------------------------------------------------------------------
# the real robots (need ../shared/robots)


class RobotTests(TempDirCase, Checks):
    def setUp(self):
        super().setUp()
        if not os.path.isdir(ROBOTS_DIR):
            message = (f"robot models not found at {ROBOTS_DIR} (set "
                       "GESTADAPT_SHARED)")
            if REQUIRE_SHARED:
                self.fail(message + " and GESTADAPT_REQUIRE_SHARED=1")
            print(f"\nSKIP RobotTests: {message}", file=sys.stderr)
            self.skipTest(message)

    def path(self, robot, kind="mjcf"):
        return os.path.join(ROBOTS_DIR, ROBOTS[robot][kind])

    def each_robot(self, check):
        for robot, spec in ROBOTS.items():
            with self.subTest(robot=robot):
                check(self.path(robot), spec)

    def test_elbow_rotation(self):
        self.each_robot(self.check_elbow_rotation)

    def test_jacobian_matches_finite_differences(self):
        self.each_robot(self.check_jacobian)

    def test_limit_violations_counted(self):
        self.each_robot(self.check_limits)

    def test_unknown_joint_exits_2(self):
        self.each_robot(self.check_unknown_joint)

    def test_csv_and_parquet_agree(self):
        self.check_csv_parquet(self.path("g1"), ROBOTS["g1"])

    def test_urdf_matches_mjcf(self):
        """The same trajectory through URDF and MJCF of one robot: wrists
        and elbows agree within 1e-4 m in the base frame."""
        for robot in ROBOTS:
            with self.subTest(robot=robot):
                spec = ROBOTS[robot]
                model = replay_mujoco.load_model(self.path(robot))
                urdf = replay_mujoco.load_model(self.path(robot, "urdf"))
                in_urdf = {urdf.joint(j).name for j in range(urdf.njnt)}
                joints = [model.joint(j).name for j in range(model.njnt)
                          if int(model.jnt_type[j])
                          in replay_mujoco.one_dof_types()
                          and model.joint(j).name in in_urdf]
                t, values = smooth_trajectory(model, joints, 20, 15.0, 11)
                bodies = sorted({b for arm in spec["arms"].values()
                                 for b in arm.values()})
                got = [self.replay_json(self.path(robot, kind), joints, t,
                                        values, spec["base"], bodies)[0]
                       for kind in ("mjcf", "urdf")]
                for a, b in zip(got[0]["frames"], got[1]["frames"]):
                    for name in bodies:
                        np.testing.assert_allclose(
                            a["bodies"][name]["position"],
                            b["bodies"][name]["position"], atol=1e-4,
                            err_msg=f"{robot} {name} t={a['time_s']}")

    def test_urdf_keeps_fixed_links(self):
        """Fixed-joint URDF links survive as bodies (fusestatic off)."""
        model = replay_mujoco.load_model(self.path("g1", "urdf"))
        links = [l.get("name") for l in
                 ET.parse(self.path("g1", "urdf")).getroot().iter("link")]
        bodies = {model.body(i).name for i in range(model.nbody)}
        self.assertEqual([l for l in links if l not in bodies], [])
        self.assertIn(ROBOTS["g1"]["fused_link"], bodies)

    def test_peer_g1_40_frames(self):
        self.check_peer(self.path("g1"), "g1", ROBOTS["g1"], 40,
                        self.path("g1", "urdf"))

    def test_peer_fused_link_exits_2(self):
        spec = json.loads(json.dumps(ROBOTS["g1"]))
        doc, _, _ = fk_targets(self.path("g1"), "g1", spec, 6, 15.0, 0)
        doc["arms"]["left"]["palm"] = spec["fused_link"]
        targets = os.path.join(self.tmp, "targets.json")
        with open(targets, "w") as f:
            json.dump(doc, f)
        rc, _, stderr = run_script(PEER, "--targets", targets)
        self.assertEqual(rc, 2)
        self.assertIn(spec["fused_link"], stderr)
        self.assertNotIn("Traceback", stderr)


# ---------------------------------------------------------------------------


def make_targets(argv):
    robot, frames, out = argv[0], int(argv[1]), argv[2]
    fps = float(argv[3]) if len(argv) > 3 else 15.0
    seed = int(argv[4]) if len(argv) > 4 else 0
    spec = ROBOTS[robot]
    doc, _, _ = fk_targets(os.path.join(ROBOTS_DIR, spec["mjcf"]), robot, spec,
                           frames, fps, seed,
                           os.path.join(ROBOTS_DIR, spec["urdf"]))
    replay_mujoco.write_atomic(out, json.dumps(doc) + "\n")
    print(f"{out}: {frames} frames for {robot} at {fps} fps", file=sys.stderr)


if __name__ == "__main__":
    if sys.argv[1:2] == ["make-targets"]:
        make_targets(sys.argv[2:])
    else:
        unittest.main(verbosity=2)
