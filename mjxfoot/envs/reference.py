"""The reference clip as a pytree, and phase lookup with interpolation on a looping clip."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct

from mjxfoot import constants as c
from mjxfoot.model.build import bodies_below, foot_floor_geoms, touches_floor
from mjxfoot.retarget import signal as sig
from mjxfoot.retarget.clip import Clip


@struct.dataclass
class Reference:
    """A looping reference. qpos/qvel [T, n] for the model's skeletal joints, in its order."""

    qpos: jnp.ndarray
    qvel: jnp.ndarray
    advance: jnp.ndarray  # [n] what one loop adds (forward travel), else 0
    dt: float = struct.field(pytree_node=False, default=0.01)

    @property
    def period(self) -> float:
        return self.qpos.shape[0] * self.dt


def from_clip(clip: Clip, joint_names: list[str]) -> Reference:
    """Reorder a clip's columns to `joint_names`; one loop's advance from its end-to-start step."""
    idx = [clip.joint_names.index(n) for n in joint_names]
    q, v = np.asarray(clip.qpos)[:, idx], np.asarray(clip.qvel)[:, idx]
    advance = np.zeros(len(joint_names))
    f = joint_names.index(c.FORWARD_JOINT)
    advance[f] = q[-1, f] - q[0, f] + (q[-1, f] - q[-2, f])
    return Reference(jnp.asarray(q, jnp.float32), jnp.asarray(v, jnp.float32),
                     jnp.asarray(advance, jnp.float32), 1.0 / clip.fps)


def lowest_point(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    """Height above the floor of the lowest point that can touch it (m, negative: inside):
    every geom that collides with the floor, and native flex vertices (not geoms)."""
    floor = model.geom(c.FLOOR_GEOM).id
    heights = [mujoco.mj_geomDistance(model, data, g, floor, 10.0, None)
               for g in range(model.ngeom) if g != floor and touches_floor(model, g, floor)]
    if model.nflex:
        heights.append(float(np.min(data.flexvert_xpos[:, 2] - np.repeat(
            model.flex_radius, model.flex_vertnum)) - data.geom_xpos[floor, 2]))
    if not heights:
        raise ValueError("no geom or flex vertex of the model can touch the floor")
    return float(min(heights))


def posed_frames(ref: Reference, model: mujoco.MjModel, skeletal_qpos: np.ndarray):
    """Each reference frame posed in MuJoCo C (positions computed; every other DoF at the init
    key: the feet at rest), as one MjData reused: read it before the next."""
    data = mujoco.MjData(model)
    for frame in np.asarray(ref.qpos, np.float64):
        mujoco.mj_resetDataKeyframe(model, data, model.key(c.INIT_KEY).id)
        data.qpos[skeletal_qpos] = frame
        mujoco.mj_fwdPosition(model, data)
        yield data


def ground(ref: Reference, model: mujoco.MjModel, skeletal_qpos: np.ndarray,
           joint_names: list[str]) -> tuple[Reference, np.ndarray]:
    """The reference with each frame's root height shifted so the model's lowest contact point
    touches the floor, and the height velocity by the shift's rate; returns the shifts [T] (m).

    A clip's heights come from another body (the subject's, or the rigid foot for the flex
    one): MS-Human-700 on the OpenSim walk floats up to 27 mm in mid-stance and its flex foot sinks
    31 mm into the floor at heel strike, so a reset there starts in the air or inside the ground.
    Walking keeps a foot on the ground in every frame, which is what this assumes (a running
    clip, with flight, keeps its own heights: `EnvConfig.ground_reference=False`)."""
    h = joint_names.index(c.HEIGHT_JOINT)
    q = np.asarray(ref.qpos, np.float64)
    shift = np.array([-lowest_point(model, data)
                      for data in posed_frames(ref, model, skeletal_qpos)])
    rate = (np.roll(shift, -1) - np.roll(shift, 1)) / (2 * ref.dt)  # the clip loops
    q[:, h] += shift
    v = np.asarray(ref.qvel, np.float64)
    v[:, h] += rate
    return ref.replace(qpos=jnp.asarray(q, jnp.float32), qvel=jnp.asarray(v, jnp.float32)), shift


def foot_heights(ref: Reference, model: mujoco.MjModel, skeletal_qpos: np.ndarray) -> np.ndarray:
    """[T, 2]: each reference frame's lowest point of the right and the left foot above the
    floor (m): the geoms under each calcaneus that touch the floor, and native flex vertices.

    Where one foot's kinematics leave the ground (its swing) differs between foot models: the
    deformable foot is one piece on the calcaneus, toes included, so on the same kinematics it
    leaves the ground later than the rigid foot, whose toes bend (docs/results.md)."""
    floor = model.geom(c.FLOOR_GEOM).id
    sides = [bodies_below(model, model.body(c.CALCANEUS_BODY[s]).id) for s in "rl"]
    geoms = foot_floor_geoms(model)
    verts = [side[model.flex_vertbodyid] for side in sides]
    radius = np.repeat(model.flex_radius, model.flex_vertnum)
    out = np.full((ref.qpos.shape[0], 2), np.inf)
    for i, data in enumerate(posed_frames(ref, model, skeletal_qpos)):
        for j in range(2):
            h = [mujoco.mj_geomDistance(model, data, g, floor, 10.0, None) for g in geoms[j]]
            if verts[j].any():
                z = data.flexvert_xpos[verts[j], 2] - radius[verts[j]]
                h.append(float(z.min() - data.geom_xpos[floor, 2]))
            out[i, j] = min(h)
    return out


def com_heights(ref: Reference, model: mujoco.MjModel, skeletal_qpos: np.ndarray,
                body: int) -> np.ndarray:
    """[T]: each reference frame's height of `body`'s subtree centre of mass (the pelvis: the
    whole body) over the floor, m, the feet at rest."""
    floor = model.geom(c.FLOOR_GEOM).id
    return np.array([data.subtree_com[body, 2] - data.geom_xpos[floor, 2]
                     for data in posed_frames(ref, model, skeletal_qpos)])


def com_forward_speeds(ref: Reference, model: mujoco.MjModel, skeletal_qpos: np.ndarray,
                       body: int) -> np.ndarray:
    """[T]: each reference frame's forward (world x) speed of `body`'s subtree centre of mass
    (the pelvis: the whole body), m/s: central differences round the loop, the next loop one
    advance further on (the advance's one nonzero entry is the forward joint's)."""
    x = np.array([data.subtree_com[body, 0]
                  for data in posed_frames(ref, model, skeletal_qpos)])
    advance = float(np.asarray(ref.advance).sum())
    after = np.append(x[1:], x[0] + advance)
    before = np.insert(x[:-1], 0, x[-1] - advance)
    return (after - before) / (2 * ref.dt)


def implied_forces(ref: Reference, com_z: np.ndarray, gravity: float,
                   cutoff_hz: float = 6.0) -> np.ndarray:
    """[T] the total vertical ground force (body weights) the reference's centre of mass asks of
    the floor, 1 + z''/g of its height `com_z` [T] (m; `com_heights`), twice differenced round
    the loop and low-passed at `cutoff_hz` (what `retarget.stance.implied_grf` reports of a
    clip): the vertical-force term's target."""
    return sig.implied_force(com_z, 1.0 / ref.dt, gravity, cutoff_hz, loop=True)


def _between(ref: Reference, t: jnp.ndarray):
    """(frame before, frame after, weight of the after, whole loops) of time t (s), looping."""
    n = ref.qpos.shape[0]
    frames = t / ref.dt
    loops = jnp.floor(frames / n)
    x = frames - loops * n
    i0 = jnp.floor(x).astype(jnp.int32)
    return i0, (i0 + 1) % n, x - i0, loops


def interpolate(ref: Reference, values: jnp.ndarray, t: jnp.ndarray) -> jnp.ndarray:
    """A per-frame table [T, ...] of the reference at time t (s), linear between frames,
    looping (`lookup` for the clip's own qpos and qvel)."""
    i0, i1, w, _ = _between(ref, t)
    return (1 - w) * values[i0] + w * values[i1]


def frame_at(ref: Reference, t: jnp.ndarray) -> jnp.ndarray:
    """The reference frame (index, looping) a time t (s) falls in."""
    return jnp.floor(t / ref.dt).astype(jnp.int32) % ref.qpos.shape[0]


def lookup(ref: Reference, t: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """(qpos [n], qvel [n]) at time t (s), linear between frames, looping with forward advance."""
    i0, i1, w, loops = _between(ref, t)
    wrap = (i1 == 0).astype(jnp.float32)  # the step from the last frame into the next loop
    q = (1 - w) * ref.qpos[i0] + w * (ref.qpos[i1] + wrap * ref.advance) + loops * ref.advance
    return q, (1 - w) * ref.qvel[i0] + w * ref.qvel[i1]


def lookup_many(ref: Reference, times) -> tuple[np.ndarray, np.ndarray]:
    """(qpos [T, n], qvel [T, n]) at each of `times` [T], as NumPy arrays (host-side use)."""
    q, v = jax.vmap(lambda t: lookup(ref, t))(jnp.asarray(times))
    return np.asarray(q), np.asarray(v)


def phase(ref: Reference, t: jnp.ndarray) -> jnp.ndarray:
    """[2] (sin, cos) of the gait phase."""
    angle = 2 * jnp.pi * t / ref.period
    return jnp.stack([jnp.sin(angle), jnp.cos(angle)])
