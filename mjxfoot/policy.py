"""A trained policy without the training code: NumPy only (no JAX, flax or MuJoCo).

`export.npz` holds the observation normalizer, the actor's dense layers, the output kind
(`gaussian`: the mean is the action latent, PPO; `squashed`: tanh of the first half, SAC), the
DynSyn action map (group of each muscle and the weight amplitude at export) and a JSON `meta`
string (config, sizes, code version). `NumpyPolicy(obs) -> action in [-1, 1]`, deterministic.
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path

import numpy as np

from mjxfoot.errors import MjxfootError

FORMAT = "mjxfoot-policy-1"
NORM_CLIP = 10.0  # mjxfoot.rl.normalize.RunningNorm's clip
NORM_EPS = 1e-8


def grouped_action(latent, group_of, groups: int, amplitude, xp=np):
    """The DynSyn map (mjxfoot.rl.dynsyn): latent [groups + nu] -> env action in [-1, 1].
    One formula for training (xp = jax.numpy) and the export (numpy)."""
    if group_of is None:
        return xp.clip(latent, -1.0, 1.0)
    group = xp.clip(latent[..., :groups], -1.0, 1.0)
    weights = 1.0 + amplitude * xp.tanh(latent[..., groups:])
    u = xp.clip(0.5 * (group[..., group_of] + 1.0) * weights, 0.0, 1.0)
    return 2.0 * u - 1.0


class PolicyFormatError(MjxfootError, ValueError):
    """Not a policy export, or one from an incompatible version."""


class NumpyPolicy:
    def __init__(self, arrays: dict, meta: dict):
        self.meta = meta
        self.mean, self.var = arrays["norm_mean"], arrays["norm_var"]
        n = int(arrays["layers"])
        self.layers = [(arrays[f"kernel_{i}"], arrays[f"bias_{i}"]) for i in range(n)]
        self.kind = str(arrays["kind"])
        self.group_of = arrays["group_of"] if arrays["group_of"].size else None
        self.groups = int(arrays["groups"])
        self.amplitude = float(arrays["amplitude"])

    @property
    def obs_size(self) -> int:
        return len(self.mean)

    @classmethod
    def load(cls, path: str | os.PathLike) -> NumpyPolicy:
        path = Path(path)
        if path.is_dir():
            path = path / "policy.npz"
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
        except (OSError, ValueError, zipfile.BadZipFile) as e:
            raise PolicyFormatError(f"{path}: not a readable policy export ({e}); every "
                                    "checkpoint of `mjxfoot train` writes RUN_DIR/policy.npz"
                                    ) from e
        if str(arrays.get("format", "")) != FORMAT:
            raise PolicyFormatError(f"{path}: format {arrays.get('format')!r}, expected {FORMAT!r}"
                                    "; resume its run with this mjxfoot to rewrite it")
        return cls(arrays, json.loads(str(arrays["meta"])))

    def latent(self, obs, xp=np):
        """The actor's deterministic latent; `xp` is numpy or jax.numpy (same arithmetic)."""
        x = xp.clip((obs - self.mean) / xp.sqrt(self.var + NORM_EPS), -NORM_CLIP, NORM_CLIP)
        for kernel, bias in self.layers[:-1]:
            x = x @ kernel + bias
            x = x / (1.0 + xp.exp(-x))  # swish
        out = x @ self.layers[-1][0] + self.layers[-1][1]
        if self.kind == "squashed":
            return xp.tanh(out[..., : out.shape[-1] // 2])
        return out

    def act(self, obs, xp=np):
        """Env action in [-1, 1] through the DynSyn map, in numpy or (traceable) jax.numpy."""
        return grouped_action(self.latent(obs, xp), self.group_of, self.groups, self.amplitude,
                              xp)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, np.float32)
        if obs.shape[-1] != self.obs_size:
            raise ValueError(f"policy expects observations of size {self.obs_size}, got "
                             f"{obs.shape[-1]}")
        return self.act(obs)
