"""Swing-foot clearance of a clip: how high each foot lifts off the floor while it swings.

A reference is played kinematically (reset states, and the pose the tracking reward pulls
towards), so nothing stops its swing foot from grazing the floor; a simulated foot that grazes
it catches on it, and a policy that must not trip lifts its foot higher than the clip, at a cost
in hip, knee and ankle tracking (`lift` finds the least it can be). Healthy adults' toes clear
the floor by about 1-2 cm at their lowest point in mid-swing (the minimum toe clearance; Winter
1992).

Heights are those of the rigid foot's skin capsules (`constants.RIGID_FOOT_GEOMS`, present in
every variant) above the lower foot of the same frame, so a clip's grounding (one shift per clip
in `mjxfoot retarget`, one per frame in the env) does not change them.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
from scipy.optimize import minimize

from mjxfoot import constants as c
from mjxfoot.model.build import capsule_bottom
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
SCUFF_MM = 10.0
"""A mid-swing minimum below this is flagged: under the low end of healthy toe clearance."""


def swing_heights(model: mujoco.MjModel, clip: Clip) -> np.ndarray:
    """[T, 2] height (m) of the right and left foot's lowest capsule point above the lower
    foot's, each frame; the clip's joints are set by name on the model's `init` pose."""
    lows = _foot_lows(model, list(clip.joint_names))
    out = np.array([lows(q) for q in np.asarray(clip.qpos, np.float64)])
    return out - out.min(axis=1, keepdims=True)


def _foot_lows(model: mujoco.MjModel, names: list[str]):
    """lows(q) -> [2]: world height (m) of the right and left foot's lowest capsule point at the
    pose with joints `names` at q and the rest at the model's `init` pose."""
    data = mujoco.MjData(model)
    key = model.key(c.INIT_KEY).id
    adr = [model.jnt_qposadr[model.joint(n).id] for n in names]
    feet = [[model.geom(n).id for n in c.RIGID_FOOT_GEOMS[s]] for s in c.SIDES]

    def lows(q):
        mujoco.mj_resetDataKeyframe(model, data, key)
        data.qpos[adr] = q
        mujoco.mj_kinematics(model, data)
        return np.array([min(capsule_bottom(model, data, g) for g in side) for side in feet])
    return lows


def swings(height: np.ndarray, fps: float, loop: bool) -> list[np.ndarray]:
    """Frame indices of each swing of one foot: runs above `SWING_MM` of at least
    `MIN_SWING_S`; a loop wraps, an open clip drops runs cut by its ends."""
    air = height > SWING_MM / 1000.0
    if air.all() or not air.any():
        return []
    start = int(np.argmin(air)) if loop else 0  # a loop is read from a frame on the ground
    runs, run = [], []
    for i in np.roll(np.arange(len(air)), -start):
        if air[i]:
            run.append(i)
        elif run:
            runs.append(np.array(run))
            run = []
    if run:  # for a loop, the frame after the last one read is the first, on the ground
        runs.append(np.array(run))
    return [r for r in runs if len(r) / fps >= MIN_SWING_S
            and (loop or (r[0] > 0 and r[-1] < len(air) - 1))]


def clearance(model: mujoco.MjModel, clip: Clip, loop: bool) -> dict:
    """Per side ('r', 'l'): swings found; the share of frames in swing; the foot's peak height
    (mean over swings), median height in swing, and mid-swing minimum (its lowest point over
    the middle of each swing, `MID`, lowest over swings), all in mm."""
    h = swing_heights(model, clip)
    mm = h * 1000.0
    out = {}
    for j, side in enumerate(c.SIDES):
        runs = swings(h[:, j], clip.fps, loop)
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
         edge: float = LIFT_EDGE) -> tuple[Clip, np.ndarray]:
    """The clip with each swing foot at least `min_mm` over the floor (the other foot on it) from
    `edge` of its swing to `edge` before its end, by the smallest change (least squares, frame by
    frame) of that leg's hip flexion, knee and ankle (`constants.GAIT_JOINTS`), every other joint
    as it was. Returns the clip (velocities as they were) and the change [T, 6] (rad; right leg's
    three, then the left's). Frame by frame and kinematic, the change's size is a lower bound on
    what clearing the floor costs a gait that otherwise follows the clip."""
    names = list(clip.joint_names)
    gap = _gap(model, names, min_mm / 1000.0)
    qpos = np.array(clip.qpos, np.float64)
    change = np.zeros((len(qpos), 2 * len(c.GAIT_JOINTS)))
    h = swing_heights(model, clip)
    for j, side in enumerate(c.SIDES):
        cols = [names.index(f"{g}_{side}") for g in c.GAIT_JOINTS]
        for run in swings(h[:, j], clip.fps, loop):
            n = len(run)
            for t in run[int(edge * n): n - int(edge * n)]:
                x = _smallest_lift(lambda x, q=qpos[t], j=j, cols=cols: gap(_moved(q, cols, x), j),
                                   len(cols), f"frame {t}, the {side} foot", min_mm)
                qpos[t] = _moved(qpos[t], cols, x)
                change[t, j * len(cols): (j + 1) * len(cols)] = x
    return dataclasses.replace(clip, qpos=qpos), change


def _gap(model: mujoco.MjModel, names: list[str], target: float):
    """gap(q, j): foot j's lowest point over the other foot's, less `target` (m), at pose q."""
    lows = _foot_lows(model, names)

    def gap(q, j):
        low = lows(q)
        return low[j] - low[1 - j] - target
    return gap


def _moved(q: np.ndarray, cols: list[int], x: np.ndarray) -> np.ndarray:
    out = np.array(q, np.float64)
    out[cols] += x
    return out


def _smallest_lift(gap_of, n: int, where: str, min_mm: float) -> np.ndarray:
    """The least-squares x with gap_of(x) >= 0 (0 where it already is)."""
    if gap_of(np.zeros(n)) >= 0:
        return np.zeros(n)
    res = minimize(lambda x: x @ x, np.zeros(n), method="SLSQP",
                   constraints=[{"type": "ineq", "fun": gap_of}],
                   options={"ftol": 1e-12, "maxiter": 200})
    if not res.success or gap_of(res.x) < -1e-4:
        raise RuntimeError(f"lift: {where} does not reach {min_mm} mm by hip, knee and ankle "
                           f"({res.message}); ask for less, or leave more of the swing's ends out")
    return res.x


def scuff_warnings(report: dict, name: str) -> list[str]:
    """One line per foot whose mid-swing minimum is under `SCUFF_MM`."""
    return [f"{name}: the {'right' if side == 'r' else 'left'} swing foot passes "
            f"{r['mid_swing_min_mm']:.1f} mm above the floor in mid-swing (healthy toe "
            "clearance: about 10-20 mm); a simulated foot scuffs there, so a policy walks off the "
            "clip to clear it (clearance.lift gives the least change that does; "
            "docs/retargeting.md, 'Swing clearance')"
            for side, r in report.items() if r.get("swings") and r["mid_swing_min_mm"] < SCUFF_MM]
