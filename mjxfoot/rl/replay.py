"""A replay buffer on the device: fixed-size ring arrays in a pytree, so insertion and sampling
stay inside the jitted SAC iteration."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class ReplayBuffer:
    data: dict  # name -> [capacity, ...]
    position: jnp.ndarray  # next slot to write
    size: jnp.ndarray  # filled slots, <= capacity

    @classmethod
    def create(cls, capacity: int, example: dict) -> ReplayBuffer:
        """`example`: one transition (unbatched arrays) giving names, shapes and dtypes."""
        data = {k: jnp.zeros((capacity,) + jnp.shape(v), jnp.asarray(v).dtype)
                for k, v in example.items()}
        return cls(data, jnp.zeros((), jnp.int32), jnp.zeros((), jnp.int32))

    @property
    def capacity(self) -> int:
        return next(iter(self.data.values())).shape[0]

    def insert(self, batch: dict) -> ReplayBuffer:
        """Add [n, ...] transitions, overwriting the oldest once full."""
        n = next(iter(batch.values())).shape[0]
        idx = (self.position + jnp.arange(n)) % self.capacity
        data = {k: self.data[k].at[idx].set(batch[k].astype(self.data[k].dtype))
                for k in self.data}
        return ReplayBuffer(data, (self.position + n) % self.capacity,
                            jnp.minimum(self.size + n, self.capacity))

    def sample(self, key: jax.Array, batch_size: int) -> dict:
        idx = jax.random.randint(key, (batch_size,), 0, jnp.maximum(self.size, 1))
        return {k: v[idx] for k, v in self.data.items()}
