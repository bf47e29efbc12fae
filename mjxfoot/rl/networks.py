"""Actor and critic MLPs (flax.linen)."""

from __future__ import annotations

from collections.abc import Sequence

import flax.linen as nn
import jax.numpy as jnp


class MLP(nn.Module):
    hidden: Sequence[int]
    out: int
    final_scale: float = 1.0
    final_bias: Sequence[float] | None = None
    """The output layer's initial bias (None: zeros)."""

    @nn.compact
    def __call__(self, x):
        for h in self.hidden:
            x = nn.swish(nn.Dense(h)(x))
        bias = nn.initializers.zeros if self.final_bias is None else (
            lambda key, shape, dtype=jnp.float32: jnp.asarray(self.final_bias, dtype))
        return nn.Dense(self.out, kernel_init=nn.initializers.variance_scaling(
            self.final_scale, "fan_in", "truncated_normal"), bias_init=bias)(x)


class GaussianActor(nn.Module):
    """Mean from an MLP (initially near `init_mean`), state-independent log standard deviation."""

    hidden: Sequence[int]
    actions: int
    init_log_std: float = -0.5
    init_mean: Sequence[float] | None = None

    @nn.compact
    def __call__(self, obs):
        mean = MLP(self.hidden, self.actions, final_scale=0.01, final_bias=self.init_mean)(obs)
        log_std = self.param("log_std", nn.initializers.constant(self.init_log_std),
                             (self.actions,))
        return mean, jnp.broadcast_to(log_std, mean.shape)


def gaussian_log_prob(x, mean, log_std):
    """Sum over the last axis of the diagonal Gaussian log density."""
    z = (x - mean) / jnp.exp(log_std)
    return jnp.sum(-0.5 * z**2 - log_std - 0.5 * jnp.log(2 * jnp.pi), axis=-1)


def gaussian_entropy(log_std):
    return jnp.sum(log_std + 0.5 * jnp.log(2 * jnp.pi * jnp.e), axis=-1)


class SquashedGaussianActor(nn.Module):
    """SAC's actor: a state-dependent Gaussian in the pre-tanh space; actions are tanh(u)."""

    hidden: Sequence[int]
    actions: int
    min_log_std: float = -5.0
    max_log_std: float = 2.0

    @nn.compact
    def __call__(self, obs):
        out = MLP(self.hidden, 2 * self.actions, final_scale=0.01)(obs)
        mean, raw = jnp.split(out, 2, axis=-1)
        log_std = self.min_log_std + 0.5 * (self.max_log_std - self.min_log_std) * (
            jnp.tanh(raw) + 1.0)
        return mean, log_std


def squashed_log_prob(u, mean, log_std):
    """log density of a = tanh(u), u ~ N(mean, std): Gaussian minus log|da/du| (stable form)."""
    log_det = 2.0 * (jnp.log(2.0) - u - nn.softplus(-2.0 * u))
    return gaussian_log_prob(u, mean, log_std) - jnp.sum(log_det, axis=-1)


class QNetwork(nn.Module):
    """Q(s, a) from the concatenated (normalized) observation and action."""

    hidden: Sequence[int]

    @nn.compact
    def __call__(self, obs, action):
        return MLP(self.hidden, 1)(jnp.concatenate([obs, action], axis=-1))[..., 0]
