"""Stance contact of a clip: each foot on the floor while the person's was.

Joint angles carried from another body (a subject's inverse kinematics on MS-Human-700's
segments and foot) put the model's feet down and lift them off at other times than the person's:
on the Gait2354 trial's own inverse kinematics the rigid foot rests on its toe capsule through
stance, its heel 10-25 mm up, so each heel strike comes 0.10-0.17 s after the force plate's and
the clip has both feet down (within 1 mm of each other) in 2 % of the cycle (the plates: 25 %).
Its stance foot also floats 1-22 mm over the floor at the subject's pelvis height, so the env's
frame-by-frame grounding moves the body up and down by as much within a step, and the vertical
force that asks of the floor (`implied_grf`) is not the plates'. `touch` puts each foot on the
floor at the clip's own root height wherever a stance mask (the trial's force plates on the
clip's frames, or `kinematic_stance`) says it is there, by the least smooth change of that
leg's hip flexion, knee and ankle, as `clearance.lift` does for the swing (docs/retargeting.md,
"Stance contact")."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from mjxfoot import constants as c
from mjxfoot.retarget import signal as sig
from mjxfoot.retarget.clearance import (
    LIFT_EDGE,
    SWING_MM,
    _foot_bottoms,
    _least_change,
    _ranges,
    floor_heights,
    foot_geoms,
    over_lower,
    swing_heights,
)
from mjxfoot.retarget.clip import Clip

TOUCH_MM = 0.5
"""A held foot's lowest point ends at most this far from the floor."""
CONTEXT_S = 0.1
"""Either side of the frames held down, the change may spread over this much of the clip."""
TOUCH_HINT = ("check that the stance mask belongs to this clip (--start-s: the trial time of "
              "its first frame), or lower the root a few mm further (--root-offset-mm): "
              "bending a leg reaches the floor more easily than straightening it")


def contact_shares(model: mujoco.MjModel, clip: Clip, contact: bool = False) -> dict:
    """Share of the clip's frames with the right foot, the left foot and both on the floor (the
    lowest point within `SWING_MM` of the other foot's: the foot a grounded reference stands on,
    or level with it)."""
    return mask_shares(swing_heights(model, clip, contact) <= SWING_MM / 1000.0)


def mask_shares(stance: np.ndarray) -> dict:
    """The same shares of a stance mask [T, 2] (right, left; e.g. the force plates')."""
    stance = np.asarray(stance, bool)
    return {"r": round(float(stance[:, 0].mean()), 3), "l": round(float(stance[:, 1].mean()), 3),
            "double": round(float(stance.all(axis=1).mean()), 3)}


def swing_floor_mm(heights: np.ndarray, stance: np.ndarray, loop: bool,
                   edge: float = LIFT_EDGE) -> dict:
    """Per side: the foot's lowest height (mm) over the other foot (`swing_heights` [T, 2], m)
    in the mask's swings, from `edge` of each to `edge` before its end (where `touch` holds
    `clear_mm`)."""
    out = {}
    for j, side in enumerate(c.SIDES):
        mid = mid_swings(np.asarray(stance)[:, j], edge, loop)
        out[side] = round(float((heights[mid, j] * 1000.0).min()), 1) if mid.any() else None
    return out


def touch_report(model: mujoco.MjModel, clip: Clip, touched: Clip, stance: np.ndarray,
                 loop: bool, contact: bool = False, edge: float = LIFT_EDGE,
                 plates_bw: np.ndarray | None = None) -> dict:
    """The shares of frames on the floor of the stance mask, the clip and the touched clip;
    the lowest height in the mask's swings; the most a frame-by-frame grounding moves the root
    (mm); the least and most of `implied_grf` (BW); with `plates_bw` [T] (the plates' total
    vertical force on the clip's frames, body weights) the correlation of `implied_grf` with
    it. Each before and after."""
    clips = {"_before": clip, "": touched}
    heights = {key: floor_heights(model, x, contact) for key, x in clips.items()}
    above = {key: over_lower(h) for key, h in heights.items()}
    down = SWING_MM / 1000.0
    out = {"on_floor_mask": mask_shares(stance),
           "on_floor_before": mask_shares(above["_before"] <= down),
           "on_floor": mask_shares(above[""] <= down),
           "mask_swing_min_mm_before": swing_floor_mm(above["_before"], stance, loop, edge),
           "mask_swing_min_mm": swing_floor_mm(above[""], stance, loop, edge)}
    for key, x in clips.items():
        lowest = heights[key].min(axis=1)
        out["grounding_mm" + key] = round(float(np.abs(lowest).max() * 1000.0), 1)
        grf = implied_grf(model, x, loop, contact, heights=heights[key])
        out["implied_grf_bw" + key] = [round(float(grf.min()), 2), round(float(grf.max()), 2)]
        if plates_bw is not None:
            out["implied_grf_corr" + key] = round(float(np.corrcoef(grf, plates_bw)[0, 1]), 3)
    return out


def segments(need: np.ndarray, pad: int, loop: bool) -> list[np.ndarray]:
    """Frame indices of each stretch to change: runs of `need` [T] widened by `pad` frames each
    side (a loop wraps; an open clip stops at its ends), runs closer than that merged."""
    n = len(need)
    wide = np.zeros(n, bool)
    for i in np.flatnonzero(need):
        at = np.arange(i - pad, i + pad + 1)
        wide[at % n if loop else at[(at >= 0) & (at < n)]] = True
    return sig.runs(wide, loop)


def mid_swings(stance: np.ndarray, edge: float, loop: bool) -> np.ndarray:
    """[T] bool: the frames of each swing of one foot's stance mask [T] from `edge` of its length
    to `edge` before its end (the lift-off and the landing left free, as `clearance.lift`)."""
    air = ~np.asarray(stance, bool)
    out = np.zeros(len(air), bool)
    for run in sig.runs(air, loop) if not air.all() else []:
        n = len(run)
        out[run[int(edge * n): n - int(edge * n)]] = True
    return out


def _posed(model: mujoco.MjModel, clip: Clip):
    """Yields the MjData of each clip frame: the clip's joints set by name on the model's `init`
    pose, kinematics and centres of mass computed (one MjData, reused)."""
    data = mujoco.MjData(model)
    key = model.key(c.INIT_KEY).id
    adr = [model.jnt_qposadr[model.joint(n).id] for n in clip.joint_names]
    for q in np.asarray(clip.qpos, np.float64):
        mujoco.mj_resetDataKeyframe(model, data, key)
        data.qpos[adr] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        yield data


def implied_grf(model: mujoco.MjModel, clip: Clip, loop: bool, contact: bool = False,
                cutoff_hz: float = 6.0, heights: np.ndarray | None = None) -> np.ndarray:
    """[T] the total vertical ground force (body weights) the clip asks of the floor once each
    frame's lowest foot point is put on it, as the env grounds its reference: 1 + z''/g of the
    centre of mass (low-passed at `cutoff_hz`). A policy that tracks the joints within a few
    degrees stands its body at those heights, so this is the force curve it can at best make;
    the subject's force plates are its check. `heights`: the clip's `floor_heights`, where the
    caller has them."""
    if heights is None:
        heights = floor_heights(model, clip, contact)
    com = np.array([data.subtree_com[0, 2] for data in _posed(model, clip)])
    z = com - heights.min(axis=1)
    return sig.implied_force(z, clip.fps, -model.opt.gravity[2], cutoff_hz, loop)


def root_offset(model: mujoco.MjModel, clip: Clip, stance: np.ndarray,
                contact: bool = False) -> float:
    """The constant root-height change (m) that puts the feet on the floor on average over the
    mask's stance frames: `touch` then raises and lowers them about equally. A clip grounded by
    its lowest frames (`Processing.ground`) floats its feet by up to 2 cm elsewhere, where the
    subject's legs are longer or shorter than the model's."""
    return -float(floor_heights(model, clip, contact)[np.asarray(stance, bool)].mean())


def touch(model: mujoco.MjModel, clip: Clip, stance: np.ndarray, loop: bool,
          smooth: float = 300.0, contact: bool = False, clear_mm: float | None = None,
          edge: float = LIFT_EDGE, offset: float = 0.0) -> tuple[Clip, np.ndarray]:
    """The clip with its root height moved by `offset` (m) and each foot's lowest point on the
    floor (within `TOUCH_MM`) at every frame `stance` [T, 2] (right, left) has it there, no geom
    of either foot below the floor, and with `clear_mm` each geom of it at least that far over
    the floor in the mask's swings (from `edge` of each to `edge` before its end), by the least
    change of that leg's hip flexion, knee and ankle (`constants.GAIT_JOINTS`) within their
    ranges, spread over `CONTEXT_S` either side (`smooth`: as in `clearance.lift`); every other
    joint as it was, velocities following. The root height stays the clip's (the subject's
    pelvis), so a reference grounded frame by frame (`envs.reference.ground`) keeps it and the
    body's centre of mass rises and falls as the subject's did. Heights of `foot_geoms(model,
    contact)`. Returns the clip and the change [T, 6] (rad; right leg's three, then the left's)."""
    names = list(clip.joint_names)
    stance = np.asarray(stance, bool)
    if stance.shape != (len(clip.qpos), 2):
        raise ValueError(f"stance mask {stance.shape}: one (right, left) row per clip frame, "
                         f"({len(clip.qpos)}, 2)")
    bottoms = _foot_bottoms(model, names, foot_geoms(model, contact))
    qpos = np.array(clip.qpos, np.float64)
    qpos[:, names.index(c.HEIGHT_JOINT)] += offset
    k = len(c.GAIT_JOINTS)
    change = np.zeros((len(qpos), 2 * k))
    moved = [names.index(f"{g}_{s}") for s in c.SIDES for g in c.GAIT_JOINTS]
    pad = max(1, round(CONTEXT_S * clip.fps))
    tol, clear = TOUCH_MM / 1000.0, (clear_mm or 0.0) / 1000.0
    for j, side in enumerate(c.SIDES):
        cols = moved[j * k: (j + 1) * k]
        ranges = _ranges(model, names, cols)
        low = floor_heights(model, dataclasses.replace(clip, qpos=qpos), contact)[:, j]
        up_all = mid_swings(stance[:, j], edge, loop) if clear_mm else np.zeros(len(low), bool)
        need = (stance[:, j] & (low > tol)) | (up_all & (low < clear)) | (low < 0)
        for seg in segments(need, pad, loop):
            down, up = stance[seg, j], up_all[seg]

            def gap(q, t, j=j, down=down, up=up):
                """[1 + 2G] on the floor where held down; each geom not below it; each geom
                `clear_mm` over it in mid-swing."""
                rise = bottoms(q)[j]
                return np.concatenate([[tol - rise.min() if down[t] else 1.0], rise,
                                       rise - clear if up[t] else np.ones_like(rise)])
            x = _least_change(gap, qpos[seg], cols, np.arange(len(seg)), smooth, ranges,
                              f"touch: the {side} foot from frame {seg[np.argmax(need[seg])]}",
                              "the floor over the mask's stance", TOUCH_HINT)
            qpos[np.ix_(seg, cols)] += x
            change[seg, j * k: (j + 1) * k] += x
    qvel = np.array(clip.qvel, np.float64)
    qvel[:, moved] += sig.velocities(change, clip.fps, loop)
    return dataclasses.replace(clip, qpos=qpos, qvel=qvel), change


def plate_stance(time: np.ndarray, stance: dict, start_s: float, frames: int,
                 fps: float) -> np.ndarray:
    """[frames, 2] the plates' stance (per side, bool on the plates' `time` [S]) at each clip
    frame, frame 0 at trial time `start_s`: the nearest plate sample."""
    t = start_s + np.arange(frames) / fps
    if t[0] < time[0] or t[-1] > time[-1]:
        raise ValueError(f"the clip's frames span {t[0]:.3f}-{t[-1]:.3f} s of the trial, the "
                         f"force plates {time[0]:.3f}-{time[-1]:.3f} s")
    idx = np.clip(np.searchsorted(time, t), 1, len(time) - 1)
    idx -= (t - time[idx - 1]) < (time[idx] - t)
    return np.stack([np.asarray(stance[s], bool)[idx] for s in c.SIDES], axis=1)


def plate_force(time: np.ndarray, vertical: dict, weight: float, start_s: float, frames: int,
                fps: float) -> np.ndarray:
    """[frames] the plates' total vertical force (both feet's, `vertical` per side on `time`,
    in body weights of `weight` N) at each clip frame, frame 0 at trial time `start_s`."""
    t = start_s + np.arange(frames) / fps
    return sum(np.interp(t, time, np.asarray(f, np.float64)) for f in vertical.values()) / weight


def kinematic_stance(model: mujoco.MjModel, clip: Clip, loop: bool,
                     min_stride_s: float = 0.6) -> np.ndarray:
    """[T, 2] each foot's stance (right, left) from the clip's kinematics alone, for a trial
    without force plates: Zeni, Richards and Higginson's coordinate method (Gait Posture 2008,
    27:710), heel strike where the heel is farthest ahead of the pelvis and toe-off where the
    toes are farthest behind it (world x, the walking direction). Heel and toes: the rigid
    foot's `constants.LANDING_GEOMS` (its heel and toe-tip capsules). Events closer than
    `min_stride_s` to one of their kind are one event; an open clip's frames before its first
    event take the state the next event ends."""
    pelvis = model.body(c.ROOT_BODY).id
    geoms = [model.geom(g).id for g in c.LANDING_GEOMS]  # r heel, r toes, l heel, l toes
    x = np.array([data.geom_xpos[geoms, 0] - data.xpos[pelvis, 0]
                  for data in _posed(model, clip)])
    gap = max(1, round(min_stride_s * clip.fps))
    out = np.zeros((len(x), 2), bool)
    for j in range(2):
        strikes = _peaks(x[:, 2 * j], gap, loop)
        offs = _peaks(-x[:, 2 * j + 1], gap, loop)
        events = sorted([(i, True) for i in strikes] + [(i, False) for i in offs])
        if not events:
            raise ValueError("no heel strike or toe-off in the clip: give one with a whole "
                             "stride, or the trial's force plates (--mot)")
        state = not events[0][1] if not loop else events[-1][1]  # the state before the first
        at = 0
        for i, on in events:
            out[at:i, j] = state
            at, state = i, on
        out[at:, j] = state
    return out


def _peaks(x: np.ndarray, gap: int, loop: bool) -> list[int]:
    """Frames of x's local maxima at least `gap` apart (a loop's wrap included)."""
    from scipy.signal import find_peaks

    if loop:
        n = len(x)
        found, _ = find_peaks(np.concatenate([x, x, x]), distance=gap)
        return sorted({int(i) % n for i in found if n <= i < 2 * n})
    return [int(i) for i in find_peaks(x, distance=gap)[0]]
