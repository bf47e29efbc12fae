"""Swing-foot clearance of a clip: how high each foot lifts off the floor while it swings.

A reference is played kinematically (reset states, and the pose the tracking reward pulls
towards), so nothing stops its swing foot from grazing the floor; a simulated foot that grazes
it catches on it, and a policy that must not trip lifts its foot higher than the clip, at a cost
in hip, knee and ankle tracking (`lift` finds the least it can be). Healthy adults' toes clear
the floor by about 1-2 cm at their lowest point in mid-swing (the minimum toe clearance; Winter
1992).

Heights are those of the rigid foot's skin capsules (`constants.RIGID_FOOT_GEOMS`: present in
every variant, and the foot clips are made on) or, with `contact`, of the geoms of the model's
own foot that touch the floor (the flex foot's vertex spheres), above the lower foot of the same
frame, so a clip's grounding (one shift per clip in `mjxfoot retarget`, one per frame in the
env) does not change them. Swings are always found on the rigid capsules: the clip's own.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
from scipy.linalg import solve_triangular
from scipy.optimize import nnls

from mjxfoot import constants as c
from mjxfoot.errors import MjxfootError
from mjxfoot.model.build import foot_floor_geoms, geom_bottom
from mjxfoot.retarget import signal as sig
from mjxfoot.retarget.clip import Clip

SWING_MM = 1.0
"""A foot more than this above the other one is in the air."""
MIN_SWING_S = 0.1
"""Shorter runs in the air are flickers of a foot rolling over its capsules, not swings."""
MID = (0.25, 0.75)
"""The part of each swing its minimum is taken over: after lift-off, before the foot comes down
to land (near the floor at both ends by design)."""
LIFT_EDGE = 0.1
"""`lift` holds the foot up from this share of each swing to the same share before its end."""
LIFT_ITERATIONS = 200
"""Linearizations `lift` takes at most: without the heights' curvature in its steps it converges
linearly, in 5-80 on the shipped clips."""
LIFT_TOL = 1e-6
"""`lift` stops when its step is under this (rad) and every height is reached."""
NEAR_M = 0.03
"""A foot geom this far over its height to clear, or less, is a constraint of `lift`'s step."""
LIFT_HINT = "ask for less, or leave more of the swing's ends out (a larger edge)"
SCUFF_MM = 10.0
"""A mid-swing minimum below this is flagged: under the low end of healthy toe clearance."""


def floor_heights(model: mujoco.MjModel, clip: Clip, contact: bool = False) -> np.ndarray:
    """[T, 2] height (m) of the right and left foot's lowest point above the floor at the clip's
    own root heights, each frame (`foot_geoms(model, contact)`); the clip's joints are set by
    name on the model's `init` pose."""
    bottoms = _foot_bottoms(model, list(clip.joint_names), foot_geoms(model, contact))
    return np.array([[b.min() for b in bottoms(q)] for q in np.asarray(clip.qpos, np.float64)])


def swing_heights(model: mujoco.MjModel, clip: Clip, contact: bool = False) -> np.ndarray:
    """[T, 2] `floor_heights` above the lower foot's, each frame."""
    return over_lower(floor_heights(model, clip, contact))


def over_lower(heights: np.ndarray) -> np.ndarray:
    """[T, 2] each foot's height (`floor_heights`) above the lower foot's."""
    return heights - heights.min(axis=1, keepdims=True)


def foot_geoms(model: mujoco.MjModel, contact: bool = False) -> list[list[int]]:
    """Per side ('r', 'l'): the rigid foot's skin capsules, or with `contact` the model's own
    foot geoms that touch the floor (the flex foot's vertex spheres on `flex`)."""
    if not contact:
        return [[model.geom(n).id for n in c.RIGID_FOOT_GEOMS[s]] for s in c.SIDES]
    if model.nflex:
        raise MjxfootError("swing clearance on the foot's own contact geometry: this model's "
                           "foot is a native flex, whose vertices are not geoms; use the 'flex' "
                           "variant (the same mesh as vertex spheres)")
    return foot_floor_geoms(model)


def _foot_bottoms(model: mujoco.MjModel, names: list[str], feet: list[list[int]]):
    """bottoms(q) -> per side, [G] world height (m) of the lowest point of each geom in `feet`,
    at the pose with joints `names` at q and the rest at the model's `init` pose."""
    data = mujoco.MjData(model)
    key = model.key(c.INIT_KEY).id
    adr = [model.jnt_qposadr[model.joint(n).id] for n in names]

    def bottoms(q):
        mujoco.mj_resetDataKeyframe(model, data, key)
        data.qpos[adr] = q
        mujoco.mj_kinematics(model, data)
        return [np.array([geom_bottom(model, data, g) for g in side]) for side in feet]
    return bottoms


def swings(height: np.ndarray, fps: float, loop: bool) -> list[np.ndarray]:
    """Frame indices of each swing of one foot: runs above `SWING_MM` of at least
    `MIN_SWING_S`; a loop wraps, an open clip drops runs cut by its ends."""
    air = height > SWING_MM / 1000.0
    if air.all() or not air.any():
        return []
    return [r for r in sig.runs(air, loop) if len(r) / fps >= MIN_SWING_S
            and (loop or (r[0] > 0 and r[-1] < len(air) - 1))]


def clearance(model: mujoco.MjModel, clip: Clip, loop: bool, contact: bool = False) -> dict:
    """Per side ('r', 'l'): swings found (on the rigid capsules); the share of frames in swing;
    the foot's peak height (mean over swings), median height in swing, and mid-swing minimum
    (its lowest point over the middle of each swing, `MID`, lowest over swings), all in mm, of
    `foot_geoms(model, contact)`."""
    h = swing_heights(model, clip, contact)
    mm = h * 1000.0
    found = swing_heights(model, clip) if contact else h
    out = {}
    for j, side in enumerate(c.SIDES):
        runs = swings(found[:, j], clip.fps, loop)
        if not runs:
            out[side] = {"swings": 0}
            continue
        mid = [r[int(MID[0] * len(r)): max(int(MID[1] * len(r)), int(MID[0] * len(r)) + 1)]
               for r in runs]
        frames = np.concatenate(runs)
        out[side] = {"swings": len(runs), "swing_share": round(len(frames) / len(h), 3),
                     "peak_mm": round(float(np.mean([mm[r, j].max() for r in runs])), 1),
                     "median_mm": round(float(np.median(mm[frames, j])), 1),
                     "mid_swing_min_mm": round(float(min(mm[m, j].min() for m in mid)), 1)}
    return out


def lift(model: mujoco.MjModel, clip: Clip, min_mm: float, loop: bool,
         edge: float = LIFT_EDGE, smooth: float = 0.0,
         contact: bool = False) -> tuple[Clip, np.ndarray]:
    """The clip with each swing foot at least `min_mm` over the other foot from `edge` of its
    swing to `edge` before its end, by the smallest change of that leg's hip flexion, knee and
    ankle (`constants.GAIT_JOINTS`) within their ranges, every other joint as it was; velocities
    follow the change.

    The change minimizes |x|^2 + smooth |D2 x|^2 over each swing (D2: second differences from
    frame to frame, zero outside the swing), so `smooth` = 0 is frame by frame (a kinematic lower
    bound on what clearing the floor costs a gait that otherwise follows the clip) and a larger
    one spreads it into a motion without kinks (a few hundred: a clip to train on). Heights of
    `foot_geoms(model, contact)`. Returns the clip and the change [T, 6] (rad; right leg's
    three, then the left's)."""
    names = list(clip.joint_names)
    bottoms = _foot_bottoms(model, names, foot_geoms(model, contact))
    qpos = np.array(clip.qpos, np.float64)
    k = len(c.GAIT_JOINTS)
    change = np.zeros((len(qpos), 2 * k))
    h = swing_heights(model, clip)
    moved = [names.index(f"{g}_{s}") for s in c.SIDES for g in c.GAIT_JOINTS]
    for j, side in enumerate(c.SIDES):
        cols = moved[j * k: (j + 1) * k]
        ranges = _ranges(model, names, cols)

        def gap(q, t, j=j):  # [G] each geom of the swing foot over the other foot's lowest
            feet = bottoms(q)
            return feet[j] - feet[1 - j].min() - min_mm / 1000.0
        for run in swings(h[:, j], clip.fps, loop):
            n = len(run)
            held = np.arange(int(edge * n), n - int(edge * n))
            x = _least_change(gap, qpos[run], cols, held, smooth, ranges,
                              f"lift: the {side} foot's swing from frame {run[0]}",
                              f"{min_mm} mm", LIFT_HINT)
            qpos[np.ix_(run, cols)] += x
            change[run, j * k: (j + 1) * k] = x
    qvel = np.array(clip.qvel, np.float64)
    qvel[:, moved] += sig.velocities(change, clip.fps, loop)
    return dataclasses.replace(clip, qpos=qpos, qvel=qvel), change


def _ranges(model: mujoco.MjModel, names: list[str], cols: list[int]) -> np.ndarray:
    """[k, 2] the range of each joint `names[col]` (+-inf where it has none)."""
    ids = [model.joint(names[i]).id for i in cols]
    return np.where(model.jnt_limited[ids, None], model.jnt_range[ids], [-np.inf, np.inf])


def _least_change(gap, base: np.ndarray, cols: list[int], held: np.ndarray, smooth: float,
                  ranges: np.ndarray, where: str, goal: str, hint: str) -> np.ndarray:
    """[n, k] least change x (in `lift`'s norm) of columns `cols` of the poses `base` [n, J] with
    gap(pose, frame) >= 0 (each entry: for `lift` each of the swing foot's geoms) at the frames
    `held` and the joints in `ranges` [k, 2]; zeros where every gap already is. Each geom is
    its own constraint, so the linearization stays smooth where the lowest point moves from heel
    to toes. Errors name `where`, the `goal` not reached and the `hint` to try."""
    n, k = len(base), len(cols)
    limits, limit_b = _range_rows(ranges[:, 0] - base[:, cols], ranges[:, 1] - base[:, cols])

    def pose(t, xt):
        q = base[t].copy()
        q[cols] += xt
        return q

    def linearized(x, step=1e-6):
        """gaps [H, G] and their derivatives [H, G, k] (frame t's gaps move with its x alone)."""
        xs = x.reshape(n, k)
        g = np.array([gap(pose(t, xs[t]), t) for t in held])
        d = np.stack([np.stack([(gap(pose(t, xs[t] + step * e), t) - g[i]) / step
                                for e in np.eye(k)], axis=-1) for i, t in enumerate(held)])
        return g, d

    x = np.zeros(n * k)
    g, d = linearized(x)
    if (g >= 0).all():
        return x.reshape(n, k)
    d2 = np.diag(np.full(n, -2.0)) + np.diag(np.ones(n - 1), 1) + np.diag(np.ones(n - 1), -1)
    chol = np.linalg.cholesky(np.kron(np.eye(n) + smooth * d2.T @ d2, np.eye(k)))
    for _ in range(LIFT_ITERATIONS):  # sequential least-distance programs on linearized gaps
        a, b = _gap_rows(g, d, held, x)
        y = _least_distance(chol, np.vstack([a, limits]), np.concatenate([b, limit_b]))
        if y is None:
            raise MjxfootError(f"{where} cannot reach {goal} with hip, knee and ankle in "
                               f"their ranges; {hint}")
        step, x = y - x, y
        g, d = linearized(x)
        if np.abs(step).max() < LIFT_TOL and g.min() > -1e-5:
            return x.reshape(n, k)
    raise MjxfootError(f"{where} does not reach {goal} by hip, knee and ankle within "
                       f"{LIFT_ITERATIONS} linearizations; {hint}")


def _gap_rows(g: np.ndarray, d: np.ndarray, held: np.ndarray,
              x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(a, b) with a y >= b the gaps g [H, G] linearized at x (derivatives d [H, G, k]) for the
    change y; only the gaps under `NEAR_M`, which may bind."""
    near = np.argwhere(g < NEAR_M)
    k = d.shape[-1]
    a = np.zeros((len(near), len(x)))
    for r, (i, m) in enumerate(near):
        a[r, held[i] * k: held[i] * k + k] = d[i, m]
    return a, a @ x - g[near[:, 0], near[:, 1]]


def _range_rows(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(a, b) with a x >= b saying lo <= x <= hi for the finite bounds of x = [n, k] flattened."""
    lo, hi = lo.ravel(), hi.ravel()
    rows = [(i, 1.0, lo[i]) for i in np.flatnonzero(np.isfinite(lo))]
    rows += [(i, -1.0, -hi[i]) for i in np.flatnonzero(np.isfinite(hi))]
    a = np.zeros((len(rows), len(lo)))
    for r, (i, sign, _) in enumerate(rows):
        a[r, i] = sign
    return a, np.array([b for *_, b in rows])


def _least_distance(chol: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """The y of least y^T C y (C = chol chol^T) with a y >= b, by Lawson and Hanson's
    least-distance program (one non-negative least squares on its dual); None if there is none."""
    g = solve_triangular(chol, a.T, lower=True).T  # z = chol^T y: least |z| with g z >= b
    e = np.vstack([g.T, b[None, :]])
    f = np.zeros(len(e))
    f[-1] = 1.0
    r = e @ nnls(e, f, maxiter=50 * e.shape[1])[0] - f
    if abs(r[-1]) < 1e-12:
        return None
    return solve_triangular(chol.T, -r[:-1] / r[-1], lower=False)


def change_summary(change: np.ndarray, loop: bool) -> dict:
    """Size of a `lift` change [T, 6] (deg): RMS over the frames and six joints, largest, and
    largest from one frame to the next (across a loop's seam too)."""
    deg = np.degrees(change)
    steps = np.diff(np.concatenate([deg, deg[:1]]) if loop else deg, axis=0)
    return {"change_rms_deg": round(float(np.sqrt(np.mean(deg ** 2))), 3),
            "change_max_deg": round(float(np.abs(deg).max()), 3),
            "largest_step_deg": round(float(np.abs(steps).max()), 3)}


def scuff_warnings(report: dict, name: str) -> list[str]:
    """One line per foot whose mid-swing minimum is under `SCUFF_MM`."""
    return [f"{name}: the {'right' if side == 'r' else 'left'} swing foot passes "
            f"{r['mid_swing_min_mm']:.1f} mm above the floor in mid-swing (healthy toe "
            "clearance: about 10-20 mm); a simulated foot scuffs there, so a policy walks off the "
            "clip to clear it (`mjxfoot lift-clip` makes a clip that clears it by the least "
            "change; docs/retargeting.md, 'Swing clearance')"
            for side, r in report.items() if r.get("swings") and r["mid_swing_min_mm"] < SCUFF_MM]
