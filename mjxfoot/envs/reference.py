"""The reference clip as a pytree, and phase lookup with interpolation on a looping clip."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from mjxfoot import constants as c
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


def lookup(ref: Reference, t: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """(qpos [n], qvel [n]) at time t (s), linear between frames, looping with forward advance."""
    n = ref.qpos.shape[0]
    frames = t / ref.dt
    loops = jnp.floor(frames / n)
    x = frames - loops * n
    i0 = jnp.floor(x).astype(jnp.int32)
    i1 = (i0 + 1) % n
    w = x - i0
    wrap = (i1 == 0).astype(jnp.float32)  # the step from the last frame into the next loop
    q = (1 - w) * ref.qpos[i0] + w * (ref.qpos[i1] + wrap * ref.advance) + loops * ref.advance
    v = (1 - w) * ref.qvel[i0] + w * ref.qvel[i1]
    return q, v


def lookup_many(ref: Reference, times) -> tuple[np.ndarray, np.ndarray]:
    """(qpos [T, n], qvel [T, n]) at each of `times` [T], as NumPy arrays (host-side use)."""
    q, v = jax.vmap(lambda t: lookup(ref, t))(jnp.asarray(times))
    return np.asarray(q), np.asarray(v)


def phase(ref: Reference, t: jnp.ndarray) -> jnp.ndarray:
    """[2] (sin, cos) of the gait phase."""
    angle = 2 * jnp.pi * t / ref.period
    return jnp.stack([jnp.sin(angle), jnp.cos(angle)])
