"""Batching: vmapped reset/step with per-world auto-reset and non-finite recovery.

A world that terminates (falls), truncates (episode limit) or goes non-finite is reset in the same
step to a fresh random reference phase; the returned state keeps that step's reward and flags, and
`info['final_obs']` holds the observation before the reset (for bootstrapping a truncated
episode). A non-finite world gets reward 0, counts as terminated, and is counted in
`metrics['perf/nonfinite_resets']`; it never touches the other worlds.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mjxfoot.envs.imitation import ImitationEnv, State


def _finite(state: State) -> jnp.ndarray:
    d = state.data
    return jnp.all(jnp.isfinite(d.qpos)) & jnp.all(jnp.isfinite(d.qvel)) & jnp.all(
        jnp.isfinite(state.obs))


def auto_reset_step(env: ImitationEnv, state: State, action: jnp.ndarray) -> State:
    """One control step of one world, reset in place when its episode ends."""
    nxt = env.step(state, action)
    nonfinite = ~_finite(nxt)
    key, k_reset = jax.random.split(state.info["key"])
    fresh = env.reset(k_reset, nxt.data)
    done = nxt.terminated | nxt.truncated | nonfinite

    def pick(a, b):
        return jnp.where(done, a, b)

    data = nxt.data.where(done, fresh.data)  # per-world fields (warp's contacts are the batch's)
    info = {"step": pick(fresh.info["step"], nxt.info["step"]),
            "t0": pick(fresh.info["t0"], nxt.info["t0"]), "key": key,
            "final_obs": jnp.where(nonfinite, fresh.obs, nxt.obs)}
    metrics = {k: jnp.where(nonfinite, 0.0, v) for k, v in nxt.metrics.items()}
    metrics["perf/nonfinite_resets"] = nonfinite.astype(jnp.float32)
    return State(data, pick(fresh.obs, nxt.obs), jnp.where(nonfinite, 0.0, nxt.reward),
                 nxt.terminated | nonfinite, nxt.truncated & ~nonfinite, metrics, info)


def reset_worlds(env: ImitationEnv, key: jax.Array, worlds: int) -> State:
    """[worlds] fresh env states in the batch's buffers (warp: one contact buffer for all worlds;
    a vmapped one-world reset would give them the room of one)."""
    base = env.initial_data(worlds)
    return jax.vmap(lambda k: env.reset(k, base))(jax.random.split(key, worlds))


def batch_reset(env: ImitationEnv, key: jax.Array, worlds: int) -> State:
    """[worlds] states; info carries `final_obs` so reset and step states share one structure."""
    states = reset_worlds(env, key, worlds)
    info = {**states.info, "final_obs": states.obs}
    metrics = {**states.metrics, "perf/nonfinite_resets": jnp.zeros(worlds)}
    return states.replace(info=info, metrics=metrics)


def batch_step(env: ImitationEnv):
    """vmapped auto-reset step: (states [B], actions [B, nu]) -> states [B]. Jit it once."""
    return jax.vmap(lambda s, a: auto_reset_step(env, s, a))
