"""Data-parallel training over every local (and, with `jax.distributed`, every host's) device.

Worlds are split across devices along their leading axis, the learner state (networks, optimizer,
normalizer, replay buffer) is replicated, and the same jitted iteration runs on all of them: XLA's
SPMD partitioner turns the batch means of the losses into all-reduced gradients, so each device
steps its own worlds and every device applies the same update. On one device this is a no-op, so
the code is the same for a laptop and a GPU node.

Multi-host: start every process with the usual `jax.distributed` settings
(`JAX_COORDINATOR_ADDRESS`, `JAX_NUM_PROCESSES`, `JAX_PROCESS_ID`, or a cluster JAX detects) and
`initialize()` connects them before anything touches a device.
"""

from __future__ import annotations

import os

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from mjxfoot.config_io import ConfigError

AXIS = "worlds"


def initialize() -> bool:
    """Join a multi-process run when its coordinator is configured; returns whether it did."""
    if not os.environ.get("JAX_COORDINATOR_ADDRESS"):
        return False
    jax.distributed.initialize()
    return True


def world_mesh(devices: int = 0) -> Mesh:
    """A 1-D mesh over the first `devices` devices (0: all of them)."""
    available = jax.devices()
    n = devices or len(available)
    if n > len(available):
        raise ConfigError(f"devices={n} but JAX sees {len(available)} "
                          f"({jax.default_backend()}); set devices=0 for all of them")
    return Mesh(np.array(available[:n]), (AXIS,))


def check_worlds(worlds: int, mesh: Mesh) -> None:
    n = mesh.devices.size
    if worlds % n:
        raise ConfigError(f"{worlds} worlds do not split over {n} devices; choose a multiple "
                          f"of {n} (e.g. --set ppo.worlds={n * max(1, worlds // n)})")


def place(ts, env_state, mesh: Mesh, worlds: int):
    """(learner state replicated, env state split by world) on `mesh`: every env array whose
    leading axis is the world axis is split, anything else (a shared key) replicated."""
    check_worlds(worlds, mesh)
    replicated = NamedSharding(mesh, PartitionSpec())
    split = NamedSharding(mesh, PartitionSpec(AXIS))
    ts = jax.device_put(ts, replicated)
    env_state = jax.device_put(env_state, jax.tree.map(
        lambda x: split if np.ndim(x) > 0 and np.shape(x)[0] == worlds else replicated,
        env_state))
    return ts, env_state
