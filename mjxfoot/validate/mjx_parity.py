"""MJX against MuJoCo C on the same compiled model: tendon lengths over poses, and rollouts.

MS-Human-700's 100 muscle paths wrap around spheres and cylinders with side sites; MJX must
agree with the matching MuJoCo C library on their lengths, or every muscle force is off.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjxfoot.mjx_import import mjx
from mjxfoot.model import backend


def random_poses(model: mujoco.MjModel, n: int, seed: int = 0, scale: float = 0.6) -> np.ndarray:
    """[n, nq] poses around `init`: limited joints uniform over `scale` of their range."""
    rng = np.random.default_rng(seed)
    q = np.repeat(model.key_qpos[:1], n, axis=0) if model.nkey else np.zeros((n, model.nq))
    for j in range(model.njnt):
        if model.jnt_limited[j] and model.jnt_type[j] in (2, 3):
            lo, hi = model.jnt_range[j]
            mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo) * scale
            q[:, model.jnt_qposadr[j]] = rng.uniform(mid - half, mid + half, n)
    return q


def tendon_lengths_c(model: mujoco.MjModel, poses: np.ndarray) -> np.ndarray:
    data = mujoco.MjData(model)
    out = []
    for q in poses:
        data.qpos[:] = q
        mujoco.mj_fwdPosition(model, data)
        out.append(data.ten_length.copy())
    return np.array(out)


def tendon_lengths_mjx(model: mujoco.MjModel, poses: np.ndarray, impl: str = "jax") -> np.ndarray:
    model = backend.physics_model(model, impl)
    mx = backend.put_model(model, impl, "validate-mjx")
    template = backend.make_data(model, impl, worlds=len(poses))

    @jax.jit
    @jax.vmap
    def lengths(q):
        d = template.replace(qpos=q)
        if impl != "jax":  # the warp backend runs whole pipeline stages only
            return mjx.forward(mx, d).ten_length
        d = mjx.kinematics(mx, d)
        d = mjx.com_pos(mx, d)
        return mjx.tendon(mx, d).ten_length

    return np.asarray(lengths(jnp.asarray(poses, dtype=jnp.float32)))


def tendon_report(model: mujoco.MjModel, n_poses: int = 32, seed: int = 0,
                  impl: str = "jax") -> dict:
    """Worst absolute and relative tendon-length difference MJX vs C over random poses."""
    poses = random_poses(model, n_poses, seed)
    ref, got = tendon_lengths_c(model, poses), tendon_lengths_mjx(model, poses, impl)
    err = np.abs(got - ref)
    worst = int(np.argmax(err.max(axis=0)))
    return {
        "poses": n_poses,
        "max_abs_m": float(err.max()),
        "max_rel": float((err / np.maximum(np.abs(ref), 1e-6)).max()),
        "worst_tendon": model.tendon(worst).name,
        "worst_tendon_abs_m": float(err[:, worst].max()),
        "length_range_m": [float(ref.min()), float(ref.max())],
    }


def rollout_c(model: mujoco.MjModel, qpos0: np.ndarray, ctrls: np.ndarray) -> np.ndarray:
    data = mujoco.MjData(model)
    data.qpos[:] = qpos0
    out = []
    for u in ctrls:
        data.ctrl[:] = u
        mujoco.mj_step(model, data)
        out.append(data.qpos.copy())
    return np.array(out)


def rollout_mjx(model: mujoco.MjModel, qpos0: np.ndarray, ctrls: np.ndarray,
                impl: str = "jax") -> np.ndarray:
    model = backend.physics_model(model, impl)
    mx = backend.put_model(model, impl, "validate-mjx")
    template = backend.make_data(model, impl)

    @jax.jit
    @jax.vmap  # a batch of one: the warp backend's calls are batched
    def run(q0, us):
        def body(d, u):
            d = mjx.step(mx, d.replace(ctrl=u))
            return d, d.qpos

        return jax.lax.scan(body, template.replace(qpos=q0), us)[1]

    q0, us = jnp.asarray(qpos0, jnp.float32)[None], jnp.asarray(ctrls, jnp.float32)[None]
    return np.asarray(run(q0, us)[0])


def rollout_report(model: mujoco.MjModel, steps: int = 50, seed: int = 0,
                   qpos0: np.ndarray | None = None, impl: str = "jax") -> dict:
    """MJX and C from the same state under the same random activations: qpos deviation over time."""
    rng = np.random.default_rng(seed)
    ctrls = rng.uniform(0.0, 1.0, (steps, model.nu)) if model.nu else np.zeros((steps, 0))
    q0 = model.key_qpos[0] if qpos0 is None else qpos0
    ref, got = rollout_c(model, q0, ctrls), rollout_mjx(model, q0, ctrls, impl)
    dev = np.abs(got - ref).max(axis=1)
    return {"steps": steps, "max_qpos_dev": float(dev.max()), "final_qpos_dev": float(dev[-1]),
            "finite": bool(np.all(np.isfinite(got)))}
