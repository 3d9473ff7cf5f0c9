#!/usr/bin/env python3
"""Independent reference (oracle) for SMPL-X forward kinematics of the joints.

A NumPy port of the joint part of smplx's `lbs()` (vchoutas/smplx
`smplx/lbs.py`): `blend_shapes`, `vertices2joints`, `batch_rodrigues` and
`batch_rigid_transform`, batched over frames with 4x4 matrices, in float64.
The Rust tests compare gestadapt's `smplx` module against it.

    python3 scripts/smplx_lbs_oracle.py --model MODEL.npz --poses POSES.npy \
        --betas BETAS.npy [--expression EXPR.npy] [--transl TRANSL.npy] \
        [--rodrigues-eps 1e-8] --out JOINTS.npy

MODEL.npz   an SMPL-X model in the official npz layout (v_template,
            shapedirs, J_regressor, kintree_table; the rest is ignored).
POSES.npy   (T, 55, 3) axis-angle in SMPL-X joint order (global, body 1-21,
            jaw, leye, reye, left hand 25-39, right hand 40-54), radians,
            hand means already applied (smplx adds `pose_mean` to full_pose).
BETAS.npy   (S,) or (1, S) shape coefficients; the first min(S, num_betas)
            are used, num_betas = 300 for a model with >= 400 shapedirs
            components (SMPL-X 2020: 300 shape + 100 expression), else 10.
EXPR.npy    optional (E,), (1, E) or (T, E) expression coefficients (columns
            300..400 of shapedirs for a 2020 model, 10..20 otherwise).
TRANSL.npy  optional (3,) or (T, 3) translation in metres, added last as
            smplx does (`joints += transl.unsqueeze(1)`).
JOINTS.npy  (T, 55, 3) float64 world joint positions: smplx's J_transformed
            plus transl (the first 55 rows of smplx's `output.joints`).

--rodrigues-eps reproduces smplx's `batch_rodrigues`, which takes the angle
as `norm(rot_vecs + 1e-8)`, i.e. it adds 1e-8 to every component before the
norm; that perturbs each rotation by up to ~1.7e-8 rad. Pass 0 for the exact
Rodrigues formula (a zero rotation vector then gives the identity).
"""
import argparse
import sys

import numpy as np

NUM_JOINTS = 55
SHAPE_SPACE_DIM = 300
EXPRESSION_SPACE_DIM = 100


def shape_and_expression_dirs(shapedirs):
    """Splits shapedirs (V, 3, C) as smplx's SMPL/SMPLX __init__ do."""
    if shapedirs.ndim == 2:
        shapedirs = shapedirs[:, :, None]
    total = shapedirs.shape[-1]
    if total >= SHAPE_SPACE_DIM + EXPRESSION_SPACE_DIM:
        num_betas, expr_start, expr_end = SHAPE_SPACE_DIM, SHAPE_SPACE_DIM, SHAPE_SPACE_DIM + EXPRESSION_SPACE_DIM
    else:
        # Older models: 10 shape and 10 expression components.
        num_betas, expr_start, expr_end = min(total, 10), 10, 20
    return shapedirs[:, :, :num_betas], shapedirs[:, :, expr_start:expr_end]


def blend_shapes(coefficients, dirs):
    """(B, L) x (V, 3, L) -> (B, V, 3), as smplx's blend_shapes einsum."""
    return np.einsum("bl,mkl->bmk", coefficients, dirs)


def vertices2joints(j_regressor, vertices):
    """(J, V) x (B, V, 3) -> (B, J, 3)."""
    return np.einsum("bik,ji->bjk", vertices, j_regressor)


def batch_rodrigues(rot_vecs, eps):
    """(N, 3) axis-angle -> (N, 3, 3) rotation matrices."""
    n = rot_vecs.shape[0]
    angle = np.linalg.norm(rot_vecs + eps, axis=1, keepdims=True)  # (N, 1)
    safe = np.where(angle > 0, angle, 1.0)
    rot_dir = np.where(angle > 0, rot_vecs / safe, 0.0)
    cos = np.cos(angle)[:, :, None]
    sin = np.sin(angle)[:, :, None]
    rx, ry, rz = rot_dir[:, 0], rot_dir[:, 1], rot_dir[:, 2]
    zeros = np.zeros(n)
    k = np.stack([zeros, -rz, ry, rz, zeros, -rx, -ry, rx, zeros], axis=1).reshape(n, 3, 3)
    ident = np.eye(3)[None]
    return ident + sin * k + (1.0 - cos) * np.matmul(k, k)


def transform_mat(rotations, translations):
    """(N, 3, 3), (N, 3, 1) -> (N, 4, 4) homogeneous transforms."""
    n = rotations.shape[0]
    out = np.zeros((n, 4, 4))
    out[:, :3, :3] = rotations
    out[:, :3, 3:] = translations
    out[:, 3, 3] = 1.0
    return out


def batch_rigid_transform(rot_mats, joints, parents):
    """(B, J, 3, 3), (B, J, 3), (J,) -> posed joints (B, J, 3)."""
    b, j = joints.shape[:2]
    rel_joints = joints.copy()
    rel_joints[:, 1:] -= joints[:, parents[1:]]
    transforms_mat = transform_mat(
        rot_mats.reshape(-1, 3, 3), rel_joints.reshape(-1, 3, 1)
    ).reshape(b, j, 4, 4)
    chain = [transforms_mat[:, 0]]
    for i in range(1, j):
        chain.append(np.matmul(chain[parents[i]], transforms_mat[:, i]))
    transforms = np.stack(chain, axis=1)
    return transforms[:, :, :3, 3]


def load_parents(kintree_table):
    parents = np.asarray(kintree_table[0]).astype(np.int64)
    # The official files store the root's parent as uint32(-1) = 2**32 - 1.
    parents[0] = -1
    return parents


def as_rows(array, frames, width, name):
    array = np.asarray(array, dtype=np.float64)
    if array.ndim == 1:
        array = array[None]
    if array.ndim != 2 or array.shape[0] not in (1, frames):
        sys.exit(f"{name}: shape {array.shape} is neither ({width},), (1, {width}) nor ({frames}, {width})")
    return np.broadcast_to(array, (frames, array.shape[1]))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--model", required=True)
    parser.add_argument("--poses", required=True)
    parser.add_argument("--betas", required=True)
    parser.add_argument("--expression")
    parser.add_argument("--transl")
    parser.add_argument("--rodrigues-eps", type=float, default=1e-8)
    parser.add_argument("--out", required=True)
    args = parser.parse_args()

    model = np.load(args.model)
    v_template = np.asarray(model["v_template"], dtype=np.float64)
    shapedirs, exprdirs = shape_and_expression_dirs(np.asarray(model["shapedirs"], dtype=np.float64))
    j_regressor = np.asarray(model["J_regressor"], dtype=np.float64)
    parents = load_parents(model["kintree_table"])
    if j_regressor.shape[0] != NUM_JOINTS or parents.shape[0] != NUM_JOINTS:
        sys.exit(f"{args.model}: expected {NUM_JOINTS} joints, J_regressor is {j_regressor.shape}")

    poses = np.asarray(np.load(args.poses), dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (NUM_JOINTS, 3):
        sys.exit(f"{args.poses}: shape {poses.shape}, expected (T, {NUM_JOINTS}, 3)")
    frames = poses.shape[0]

    betas = as_rows(np.load(args.betas), frames, "S", "betas")
    betas = betas[:, : min(betas.shape[1], shapedirs.shape[-1])]
    v_shaped = v_template[None] + blend_shapes(betas, shapedirs[:, :, : betas.shape[1]])
    if args.expression:
        expression = as_rows(np.load(args.expression), frames, "E", "expression")
        expression = expression[:, : min(expression.shape[1], exprdirs.shape[-1])]
        v_shaped = v_shaped + blend_shapes(expression, exprdirs[:, :, : expression.shape[1]])
    joints = vertices2joints(j_regressor, v_shaped)
    joints = np.broadcast_to(joints, (frames, NUM_JOINTS, 3)).copy()

    rot_mats = batch_rodrigues(poses.reshape(-1, 3), args.rodrigues_eps).reshape(frames, NUM_JOINTS, 3, 3)
    posed = batch_rigid_transform(rot_mats, joints, parents)
    if args.transl:
        posed = posed + as_rows(np.load(args.transl), frames, "3", "transl")[:, None, :]
    np.save(args.out, np.ascontiguousarray(posed, dtype=np.float64))


if __name__ == "__main__":
    main()
