"""Generalized advantage estimation with truncation bootstrapping.

For step t: delta_t = r_t + gamma * V_next_t - V(s_t), where V_next_t is 0 if the step
terminated, V(final observation) if it was truncated (the episode was cut, not ended), and
V(s_{t+1}) otherwise; the recursion A_t = delta_t + gamma * lambda * A_{t+1} stops where an
episode ended (terminated or truncated).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def gae(rewards, values, next_values, terminated, ended, gamma: float, lam: float):
    """Advantages and value targets, [T, B] each. next_values: V of the next observation as
    stored (the pre-reset one for ended episodes); terminated/ended: [T, B] booleans."""
    not_term = 1.0 - terminated.astype(jnp.float32)
    cont = 1.0 - ended.astype(jnp.float32)
    deltas = rewards + gamma * not_term * next_values - values

    def back(adv_next, x):
        delta, c = x
        adv = delta + gamma * lam * c * adv_next
        return adv, adv

    _, adv = jax.lax.scan(back, jnp.zeros_like(values[0]), (deltas, cont), reverse=True)
    return adv, adv + values
