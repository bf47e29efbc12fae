"""Swing-foot clearance of a clip: how high each foot lifts off the floor while it swings.

A reference is played kinematically (reset states, and the pose the tracking reward pulls
towards), so nothing stops its swing foot from grazing the floor; a simulated foot that grazes
it catches on it, and a policy that must not trip lifts its foot higher than the clip, at a cost
in hip, knee and ankle tracking. Healthy adults' toes clear the floor by about 1-2 cm at their
lowest point in mid-swing (the minimum toe clearance; Winter 1992).

Heights are those of the rigid foot's skin capsules (`constants.RIGID_FOOT_GEOMS`, present in
every variant) above the lower foot of the same frame, so a clip's grounding (one shift per clip
in `mjxfoot retarget`, one per frame in the env) does not change them.
"""

from __future__ import annotations

import mujoco
import numpy as np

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
SCUFF_MM = 10.0
"""A mid-swing minimum below this is flagged: under the low end of healthy toe clearance."""


def foot_heights(model: mujoco.MjModel, clip: Clip) -> np.ndarray:
    """[T, 2] height (m) of the right and left foot's lowest capsule point above the lower
    foot's, each frame; the clip's joints are set by name on the model's `init` pose."""
    data = mujoco.MjData(model)
    key = model.key(c.INIT_KEY).id
    adr = [model.jnt_qposadr[model.joint(n).id] for n in clip.joint_names]
    feet = [[model.geom(n).id for n in c.RIGID_FOOT_GEOMS[s]] for s in c.SIDES]
    out = np.empty((len(clip.qpos), 2))
    for t, q in enumerate(np.asarray(clip.qpos, np.float64)):
        mujoco.mj_resetDataKeyframe(model, data, key)
        data.qpos[adr] = q
        mujoco.mj_kinematics(model, data)
        out[t] = [min(capsule_bottom(model, data, g) for g in side) for side in feet]
    return out - out.min(axis=1, keepdims=True)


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
    h = foot_heights(model, clip) * 1000.0
    out = {}
    for j, side in enumerate(c.SIDES):
        runs = swings(h[:, j] / 1000.0, clip.fps, loop)
        if not runs:
            out[side] = {"swings": 0}
            continue
        mid = [r[int(MID[0] * len(r)): max(int(MID[1] * len(r)), int(MID[0] * len(r)) + 1)]
               for r in runs]
        frames = np.concatenate(runs)
        out[side] = {"swings": len(runs), "swing_share": round(len(frames) / len(h), 3),
                     "peak_mm": round(float(np.mean([h[r, j].max() for r in runs])), 1),
                     "median_mm": round(float(np.median(h[frames, j])), 1),
                     "mid_swing_min_mm": round(float(min(h[m, j].min() for m in mid)), 1)}
    return out


def scuff_warnings(report: dict, name: str) -> list[str]:
    """One line per foot whose mid-swing minimum is under `SCUFF_MM`."""
    return [f"{name}: the {'right' if side == 'r' else 'left'} swing foot passes "
            f"{r['mid_swing_min_mm']:.1f} mm above the floor in mid-swing (healthy toe "
            "clearance: about 10-20 mm); a simulated foot scuffs there, and a policy that lifts "
            "it higher pays tracking error for it (docs/retargeting.md, 'Swing clearance')"
            for side, r in report.items() if r.get("swings") and r["mid_swing_min_mm"] < SCUFF_MM]
