"""Tendon paths: do MS-Human-700's muscle lengths change smoothly with the joints?

A muscle path that wraps a sphere or cylinder can switch between wrapping and not wrapping, or
between the two ways round the obstacle. Where the switch is right, the length is continuous and
only its slope (the moment arm) changes; where it is not, the length jumps, and with it the
muscle's force. MuJoCo 3.17 wraps the hip flexors over the pelvic-brim cylinders the long way
round in some off-gait poses (docs/model.md, "Tendon paths"); this check finds such jumps.

A jump is measured against the moment arms: between two nearby poses q0 and q1 a smooth length
changes by about (J(q0) + J(q1)) / 2 . (q1 - q0), J the tendon Jacobian. What the length changes
beyond that is the jump. Two places are checked:
- the gait: consecutive frames of a reference clip (each a pose the env tracks); and
- one-joint sweeps: each limited skeletal joint swept over its range from the gait's frames and
  from random in-range poses, with the knee and patella couplings applied at every sample.
"""

from __future__ import annotations

import mujoco
import numpy as np

JUMP_TOL_M = 1e-3
"""A length step this far (1 mm) beyond the moment arms' prediction counts as a jump."""


def couplings(model: mujoco.MjModel) -> list[tuple[int, int, np.ndarray]]:
    """(qpos of the driven joint, qpos of the driver, polynomial coefficients) of every active
    joint equality with a second joint (MS-Human-700's knee and patella couplings)."""
    out = []
    for i in range(model.neq):
        if model.eq_type[i] == mujoco.mjtEq.mjEQ_JOINT and model.eq_obj2id[i] >= 0:
            out.append((int(model.jnt_qposadr[model.eq_obj1id[i]]),
                        int(model.jnt_qposadr[model.eq_obj2id[i]]), model.eq_data[i, :5].copy()))
    return out


def couple(q: np.ndarray, coupled: list) -> np.ndarray:
    """The pose with each driven joint where its equality holds it: q1 = sum_k c_k q2^k."""
    q = q.copy()
    for q1, q2, c in coupled:
        x = q[..., q2]
        q[..., q1] = c[0] + x * (c[1] + x * (c[2] + x * (c[3] + x * c[4])))
    return q


def lengths_and_arms(model: mujoco.MjModel, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """[n, ntendon] lengths and [n, ntendon, nv] tendon Jacobians at each pose (MuJoCo C)."""
    d = mujoco.MjData(model)
    lengths, arms = [], []
    jac = np.zeros((model.ntendon, model.nv))
    for q in poses:
        d.qpos[:] = q
        mujoco.mj_kinematics(model, d)
        mujoco.mj_comPos(model, d)
        mujoco.mj_tendon(model, d)
        if hasattr(model, "ten_J_rownnz"):  # MuJoCo 4 keeps ten_J sparse, its pattern here
            mujoco.mju_sparse2dense(jac, d.ten_J, model.ten_J_rownnz, model.ten_J_rowadr,
                                    model.ten_J_colind)
        else:  # MuJoCo 3: dense
            jac[:] = d.ten_J.reshape(model.ntendon, model.nv)
        lengths.append(d.ten_length.copy())
        arms.append(jac.copy())
    return np.array(lengths), np.array(arms)


def path_jumps(model: mujoco.MjModel, poses: np.ndarray) -> np.ndarray:
    """[n - 1, ntendon] length change between consecutive poses beyond the moment arms'
    prediction (hinge and slide joints: qpos and qvel line up one to one in this model)."""
    lengths, arms = lengths_and_arms(model, poses)
    dq = np.zeros((len(poses) - 1, model.nv))
    for j in range(model.njnt):
        if int(model.jnt_type[j]) in (int(mujoco.mjtJoint.mjJNT_HINGE),
                                      int(mujoco.mjtJoint.mjJNT_SLIDE)):
            a, v = model.jnt_qposadr[j], model.jnt_dofadr[j]
            dq[:, v] = np.diff(poses[:, a])
    predicted = np.einsum("ntv,nv->nt", 0.5 * (arms[1:] + arms[:-1]), dq)
    return np.diff(lengths, axis=0) - predicted


def swept_joints(model: mujoco.MjModel, coupled: list) -> list[int]:
    """Limited hinge joints that no equality drives (the driven ones follow their driver)."""
    driven = {q1 for q1, _, _ in coupled}
    return [j for j in range(model.njnt) if model.jnt_limited[j]
            and model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
            and model.jnt_qposadr[j] not in driven]


def sweep(model: mujoco.MjModel, base: np.ndarray, joint: int, samples: int,
          coupled: list, span=None) -> np.ndarray:
    """[samples, nq] the base pose with `joint` swept over `span` (default its whole range)."""
    lo, hi = model.jnt_range[joint] if span is None else span
    q = np.repeat(base[None], samples, axis=0)
    q[:, model.jnt_qposadr[joint]] = np.linspace(lo, hi, samples)
    return couple(q, coupled)


def random_in_range(model: mujoco.MjModel, n: int, seed: int, coupled: list) -> np.ndarray:
    """[n, nq] poses around the `init` key, every limited hinge uniform over its whole range."""
    rng = np.random.default_rng(seed)
    q = np.repeat(model.key_qpos[:1], n, axis=0)
    for j in range(model.njnt):
        if model.jnt_limited[j] and model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE:
            q[:, model.jnt_qposadr[j]] = rng.uniform(*model.jnt_range[j], n)
    return couple(q, coupled)


def _worst(jumps: np.ndarray, model: mujoco.MjModel, where) -> list[dict]:
    """One row per tendon with a jump: its largest, and where (`where(i)` describes step i)."""
    rows = []
    big = np.abs(jumps)
    for t in np.flatnonzero(big.max(axis=0) > JUMP_TOL_M):
        i = int(np.argmax(big[:, t]))
        rows.append({"tendon": model.tendon(int(t)).name, "jump_m": float(jumps[i, t]),
                     "steps_over_tol": int((big[:, t] > JUMP_TOL_M).sum()), **where(i)})
    return sorted(rows, key=lambda r: -abs(r["jump_m"]))


NEAR_GAIT_DEG = 10.0
"""The near-gait sweeps cover each joint's gait range widened by this much on either side."""


def _sweeps(model, runs, samples, coupled) -> tuple[np.ndarray, callable]:
    """Jumps along each run (kind, index, base pose, joint, span) and where step i lies."""
    jumps = np.concatenate([path_jumps(model, sweep(model, base, j, samples, coupled, span))
                            for _, _, base, j, span in runs])

    def where(i):
        kind, index, _, j, span = runs[i // (samples - 1)]
        angle = np.degrees(np.linspace(*span, samples))
        s = i % (samples - 1)
        return {"base": kind, "base_index": index, "joint": model.joint(j).name,
                "from_deg": float(angle[s]), "to_deg": float(angle[s + 1])}

    return jumps, where


def tendon_path_report(model: mujoco.MjModel, gait_qpos: np.ndarray, random_poses: int = 64,
                       samples: int = 181, seed: int = 0, gait_bases: int = 8) -> dict:
    """Jumps along the gait, along one-joint sweeps near it (from `gait_bases` of its frames,
    each joint over its gait range widened by NEAR_GAIT_DEG) and along whole-range sweeps (from
    those frames and from `random_poses` random in-range poses). `gait_qpos`: [T, nq] poses of
    the gait, in order."""
    coupled = couplings(model)
    gait = couple(np.asarray(gait_qpos, float), coupled)
    on_gait = path_jumps(model, gait)
    joints = swept_joints(model, coupled)
    bases = [("gait", int(i), gait[i]) for i in
             np.linspace(0, len(gait) - 1, gait_bases).astype(int)]
    randoms = [("random", k, q) for k, q in
               enumerate(random_in_range(model, random_poses, seed, coupled))]
    wide = np.radians(NEAR_GAIT_DEG)

    def near(j):
        a = gait[:, model.jnt_qposadr[j]]
        lo, hi = model.jnt_range[j]
        return max(lo, a.min() - wide), min(hi, a.max() + wide)

    near_gait, near_where = _sweeps(model, [(k, i, b, j, near(j)) for k, i, b in bases
                                            for j in joints], samples, coupled)
    whole, whole_where = _sweeps(model, [(k, i, b, j, tuple(model.jnt_range[j]))
                                         for k, i, b in bases + randoms for j in joints],
                                 samples, coupled)
    return {
        "tol_m": JUMP_TOL_M, "gait_frames": len(gait),
        "gait_max_jump_m": float(np.abs(on_gait).max()),
        "gait_jumps": _worst(on_gait, model, lambda i: {"frame": i}),
        "near_gait_deg": NEAR_GAIT_DEG, "near_gait_sweeps": len(bases) * len(joints),
        "near_gait_max_jump_m": float(np.abs(near_gait).max()),
        "near_gait_jumps": _worst(near_gait, model, near_where),
        "sweeps": (len(bases) + len(randoms)) * len(joints), "samples": samples,
        "random_poses": random_poses, "sweep_max_jump_m": float(np.abs(whole).max()),
        "sweep_jumps": _worst(whole, model, whole_where),
        "pass": bool(max(np.abs(on_gait).max(), np.abs(near_gait).max()) <= JUMP_TOL_M),
    }
