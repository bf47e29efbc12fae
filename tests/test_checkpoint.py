"""Checkpoints written on another device topology (a GPU stage 1, a multi-device run) still give
their learner state for a warm start here."""

import os
import subprocess
import sys

import numpy as np

from mjxfoot.rl.checkpoint import Checkpointer

# Two host devices stand in for another machine: the learner's params are sharded over both, so
# the checkpoint records a topology this one-device test process does not have.
WRITER = r"""
import sys
from typing import Any
import flax.struct
import jax, jax.numpy as jnp, numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P
from mjxfoot.rl.checkpoint import DATA_FIELDS, Checkpointer

Data = flax.struct.dataclass(type("Data", (), {"__annotations__": {f: Any for f in DATA_FIELDS},
                                                **{f: None for f in DATA_FIELDS}}))

@flax.struct.dataclass
class EnvState:
    data: Any
    obs: Any

assert len(jax.devices()) == 2
mesh = Mesh(np.array(jax.devices()), ("worlds",))
spread = NamedSharding(mesh, P("worlds"))
kernel = jax.device_put(jnp.arange(8.0).reshape(4, 2), spread)
learner = {"actor": {"params": {"kernel": kernel, "log_std": jnp.full((3,), -1.0)}},
           "lr_scale": jnp.ones(())}
env = EnvState(data=Data(qpos=jax.device_put(jnp.zeros((4, 5)), spread)), obs=jnp.zeros((4, 2)))
Checkpointer(sys.argv[1]).save(7, learner, env, {"env_steps": 7}, {"learner": "ppo"})
print("saved")
"""


def test_raw_learner_reads_a_checkpoint_of_another_topology(tmp_path):
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2",
           "JAX_PLATFORMS": "cpu"}
    out = subprocess.run([sys.executable, "-c", WRITER, str(tmp_path / "ckpt")], env=env,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and "saved" in out.stdout, out.stderr[-3000:]
    raw = Checkpointer(tmp_path / "ckpt").raw_learner()
    np.testing.assert_array_equal(raw["actor"]["params"]["kernel"],
                                  np.arange(8.0).reshape(4, 2))
    np.testing.assert_array_equal(raw["actor"]["params"]["log_std"], np.full(3, -1.0))
    assert float(raw["lr_scale"]) == 1.0


def test_a_warm_start_reads_a_checkpoint_without_a_false_warning(tmp_path, caplog):
    """orbax's item reader looks for the step's metadata in the item folder and warns that it is
    missing on every warm start and resume, about a checkpoint that is whole."""
    from typing import Any

    import flax.struct
    import jax.numpy as jnp

    from mjxfoot.rl.checkpoint import DATA_FIELDS

    Data = flax.struct.dataclass(type("Data", (), {
        "__annotations__": {f: Any for f in DATA_FIELDS}, **{f: None for f in DATA_FIELDS}}))
    EnvState = flax.struct.dataclass(type("EnvState", (), {"__annotations__": {"data": Any}}))
    env = EnvState(data=Data(qpos=jnp.zeros((2, 5))))
    learner = {"actor": {"params": {"kernel": jnp.ones((2, 2))}}, "lr_scale": jnp.ones(())}
    Checkpointer(tmp_path / "ckpt").save(3, learner, env, {"env_steps": 3}, {"learner": "ppo"})
    with caplog.at_level("WARNING"):
        raw = Checkpointer(tmp_path / "ckpt").raw_learner()
    np.testing.assert_array_equal(raw["actor"]["params"]["kernel"], np.ones((2, 2)))
    assert not [r for r in caplog.records if "Metadata file" in r.getMessage()], caplog.text
