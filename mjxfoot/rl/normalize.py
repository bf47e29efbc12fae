"""Running observation normalization (parallel Welford), a pytree that lives in the train state."""

from __future__ import annotations

import jax.numpy as jnp
from flax import struct


@struct.dataclass
class RunningNorm:
    mean: jnp.ndarray
    var: jnp.ndarray
    count: jnp.ndarray

    @classmethod
    def create(cls, size: int) -> RunningNorm:
        return cls(jnp.zeros(size), jnp.ones(size), jnp.zeros(()))

    def update(self, batch: jnp.ndarray) -> RunningNorm:
        """Merge a batch [..., size] of observations (Chan et al.'s parallel variance)."""
        x = batch.reshape(-1, batch.shape[-1])
        n = x.shape[0]
        b_mean, b_var = jnp.mean(x, axis=0), jnp.var(x, axis=0)
        total = self.count + n
        delta = b_mean - self.mean
        mean = self.mean + delta * n / total
        m2 = self.var * self.count + b_var * n + delta**2 * self.count * n / total
        return RunningNorm(mean, m2 / total, total)

    def __call__(self, x: jnp.ndarray, clip: float = 10.0) -> jnp.ndarray:
        return jnp.clip((x - self.mean) / jnp.sqrt(self.var + 1e-8), -clip, clip)
