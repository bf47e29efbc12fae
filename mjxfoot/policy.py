"""A trained policy without the training code: NumPy and SciPy (no JAX, flax or MuJoCo).

`export.npz` holds the observation normalizer, the actor's dense layers, the output kind
(`gaussian`: the mean is the action latent, PPO; `squashed`: tanh of the first half, SAC), the
policy's noise (PPO's `log_std`; SAC's log-std bounds, its std being the actor's second half),
the DynSyn action map (group of each muscle and the weight amplitude at export) and a JSON `meta`
string (config, sizes, code version); a PPO export also carries its critic and adapted learning
rate, which only a warm start (`mjxfoot train --init-from`) reads.
`NumpyPolicy(obs) -> action in [-1, 1]`, deterministic.

The deterministic action is, by default, the **expected** action: the mean over the policy's
noise of the excitation the env receives (`expected_action`), not the action of the mean latent
(`mean-latent`). The map from latent to excitation clips at 0, so where a muscle's latent sits
near its lower bound the noise raises the mean excitation the policy trained with; a stage-1
PPO policy (36.7 M steps, latents 29 % below the bound) survived 111 control steps under the
mean latent, 264 under its own noise and 251 under the expected action (docs/training_log.md,
2026-12-16).
"""

from __future__ import annotations

import json
import math
import os
import warnings
import zipfile

import numpy as np

from mjxfoot.errors import MjxfootError
from mjxfoot.paths import in_checkout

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


ACTIONS = ("expected", "mean-latent")
QUADRATURE_NODES = 12  # Gauss-Hermite nodes per latent dimension (2 per muscle with DynSyn)


def expected_action(mean, std, group_of, groups: int, amplitude, squashed: bool = False,
                    xp=np, nodes: int = QUADRATURE_NODES):
    """E[action] over latent ~ N(mean, std^2) (independent dimensions; `squashed`: the latent is
    tanh of it, SAC), through the DynSyn map, in numpy or (traceable) jax.numpy. A muscle's
    excitation depends on two latent dimensions, its group's g and its weight logit z:
    u = min(w (clip(g, -1, 1) + 1) / 2, 1) with w = 1 + A tanh(z). Over the Gaussian g that is
    the exact mean of a clipped Gaussian (`_mean_clip`); over z, whose map is smooth, a
    Gauss-Hermite rule. SAC's tanh has no closed form: Gauss-Hermite over both."""
    x, w = np.polynomial.hermite_e.hermegauss(nodes)
    x, w = x.astype(np.float32), (w / w.sum()).astype(np.float32)
    if group_of is None:
        if squashed:
            return xp.sum(xp.tanh(mean[..., None] + std[..., None] * x) * w, axis=-1)
        return _mean_clip(mean, std, -1.0, 1.0, xp)
    z = mean[..., groups:, None] + std[..., groups:, None] * x
    weights = 1.0 + amplitude * xp.tanh(xp.tanh(z) if squashed else z)
    g_mean, g_std = mean[..., :groups][..., group_of], std[..., :groups][..., group_of]
    if squashed:  # [..., nu, K (g), K (z)]
        g = xp.tanh(g_mean[..., None] + g_std[..., None] * x)
        u = xp.clip(0.5 * (g[..., :, None] + 1.0) * weights[..., None, :], 0.0, 1.0)
        return 2.0 * xp.einsum("...kj,k,j->...", u, w, w) - 1.0
    # w (g + 1) / 2 reaches 1 at g = 2 / w - 1; a weight <= 0 (A >= 1) gives no excitation
    safe = xp.maximum(weights, 1e-6)
    top = xp.minimum(1.0, 2.0 / safe - 1.0)
    u = 0.5 * safe * (_mean_clip(g_mean[..., None], g_std[..., None], -1.0, top, xp) + 1.0)
    u = xp.where(weights > 0.0, u, 0.0)
    return 2.0 * xp.sum(u * w, axis=-1) - 1.0


def deterministic_action(mean, std, group_of, groups: int, amplitude, action: str = "expected",
                         squashed: bool = False, xp=np):
    """The evaluation action of a latent N(mean, std^2) (`squashed`: tanh of it, SAC), one of
    `ACTIONS`: its expectation through the DynSyn map, or the mean latent's action. One branch
    for the trainer (jax.numpy) and the export (numpy)."""
    if action == "mean-latent":
        latent = xp.tanh(mean) if squashed else mean
        return grouped_action(latent, group_of, groups, amplitude, xp)
    if action != "expected":
        raise ValueError(f"action {action!r}: one of {ACTIONS}")
    return expected_action(mean, std, group_of, groups, amplitude, squashed, xp)


def _mean_clip(mu, sigma, lo, hi, xp):
    """E[clip(g, lo, hi)] for g ~ N(mu, sigma^2), exact (lo <= hi)."""
    erf = _erf(xp)
    a, b = (lo - mu) / sigma, (hi - mu) / sigma
    cdf_a, cdf_b = 0.5 * (1.0 + erf(a / math.sqrt(2.0))), 0.5 * (1.0 + erf(b / math.sqrt(2.0)))
    pdf_a, pdf_b = (xp.exp(-0.5 * t * t) / math.sqrt(2.0 * math.pi) for t in (a, b))
    return lo * cdf_a + hi * (1.0 - cdf_b) + mu * (cdf_b - cdf_a) + sigma * (pdf_a - pdf_b)


def _erf(xp):
    if xp is np:
        from scipy.special import erf
    else:
        from jax.scipy.special import erf
    return erf


def dense_arrays(arrays: dict, prefix: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """An export's MLP: (`PREFIXkernel_i`, `PREFIXbias_i`) for i < `PREFIXlayers`."""
    n = int(arrays[f"{prefix}layers"])
    return [(arrays[f"{prefix}kernel_{i}"], arrays[f"{prefix}bias_{i}"]) for i in range(n)]


class PolicyFormatError(MjxfootError, ValueError):
    """Not a policy export, or one from an incompatible version."""


class NumpyPolicy:
    def __init__(self, arrays: dict, meta: dict):
        self.meta = meta
        self.mean, self.var = arrays["norm_mean"], arrays["norm_var"]
        self.layers = dense_arrays(arrays, "")
        self.kind = str(arrays["kind"])
        # PPO's critic (exports since 2026-12-18): only a warm start reads it
        self.critic_layers = (dense_arrays(arrays, "critic_") if "critic_layers" in arrays
                              else None)
        self.lr_scale = float(arrays["lr_scale"]) if "lr_scale" in arrays else None
        self.group_of = arrays["group_of"] if arrays["group_of"].size else None
        self.groups = int(arrays["groups"])
        self.amplitude = float(arrays["amplitude"])
        self.log_std = arrays.get("log_std")  # PPO: [latent]
        self.log_std_bounds = arrays.get("log_std_bounds")  # SAC: (min, max)
        noise = self.log_std_bounds if self.kind == "squashed" else self.log_std
        self.default_action = "expected" if noise is not None else "mean-latent"
        if noise is None:
            warnings.warn("this policy export has no noise parameters (written before "
                          "2026-12-16): it acts by its mean latent, not by the expected action; "
                          "the next checkpoint of its run (mjxfoot train --resume) rewrites "
                          "policy.npz", stacklevel=3)

    @property
    def obs_size(self) -> int:
        return len(self.mean)

    @classmethod
    def load(cls, path: str | os.PathLike) -> NumpyPolicy:
        """A policy export or a run folder. A relative path not found from the working directory
        is looked up in the checkout, so the shipped policies (`models/policies/...`) load from
        anywhere (a notebook, another folder)."""
        path = in_checkout(path)
        if path.is_dir():
            from mjxfoot.rl.recipe import RECIPE_FILE

            if (path / RECIPE_FILE).is_file() and not (path / "policy.npz").is_file():
                raise PolicyFormatError(
                    f"{path}: a recipe's folder gets its policy.npz once its last phase is done "
                    "(the same `mjxfoot train --recipe` command with --resume finishes it); "
                    f"each phase's export so far is {path}/<phase>/policy.npz")
            path = path / "policy.npz"
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
        except (OSError, ValueError, zipfile.BadZipFile) as e:
            raise PolicyFormatError(f"{path}: not a readable policy export ({e}); every "
                                    "checkpoint of `mjxfoot train` writes RUN_DIR/policy.npz"
                                    ) from e
        if "format" not in arrays and {"qpos", "joint_names"} <= set(arrays):
            raise PolicyFormatError(f"{path}: a reference clip, not a policy export: give a "
                                    "policy.npz or a run folder (a clip goes to --set env.clip=... "
                                    "or --score-clip)")
        if str(arrays.get("format", "")) != FORMAT:
            raise PolicyFormatError(f"{path}: format {arrays.get('format')!r}, expected {FORMAT!r}"
                                    "; resume its run with this mjxfoot to rewrite it")
        return cls(arrays, json.loads(str(arrays["meta"])))

    def _head(self, obs, xp):
        x = xp.clip((obs - self.mean) / xp.sqrt(self.var + NORM_EPS), -NORM_CLIP, NORM_CLIP)
        for kernel, bias in self.layers[:-1]:
            x = x @ kernel + bias
            x = x / (1.0 + xp.exp(-x))  # swish
        return x @ self.layers[-1][0] + self.layers[-1][1]

    def latent(self, obs, xp=np):
        """The actor's mean latent; `xp` is numpy or jax.numpy (same arithmetic)."""
        out = self._head(obs, xp)
        if self.kind == "squashed":
            return xp.tanh(out[..., : out.shape[-1] // 2])
        return out

    def noise(self, obs, xp=np):
        """(mean, std) of the latent's Gaussian (SAC: before its tanh)."""
        out = self._head(obs, xp)
        if self.kind == "squashed":
            mean, raw = out[..., : out.shape[-1] // 2], out[..., out.shape[-1] // 2:]
            lo, hi = (float(b) for b in self.log_std_bounds)
            return mean, xp.exp(lo + 0.5 * (hi - lo) * (xp.tanh(raw) + 1.0))
        return out, xp.broadcast_to(xp.exp(self.log_std), out.shape)

    def check_action(self, action: str | None) -> str:
        """`action`, or the export's default for None; refuses what this export cannot do."""
        action = action or self.default_action
        if action not in ACTIONS:
            raise ValueError(f"action {action!r}: one of {ACTIONS}")
        if action == "expected" and self.default_action != "expected":
            raise PolicyFormatError(
                "this policy export has no noise parameters (written before 2026-12-16), so "
                "its expected action is unknown: use --action mean-latent, or let the next "
                "checkpoint of its run (mjxfoot train --resume) rewrite policy.npz")
        return action

    def act(self, obs, xp=np, action: str | None = None):
        """Env action in [-1, 1] through the DynSyn map, in numpy or (traceable) jax.numpy:
        the expected action under the policy's noise, or the mean latent's (`ACTIONS`; None:
        expected where the export has the noise)."""
        action = self.check_action(action)
        if self.default_action != "expected":  # an old export: no noise, mean latent only
            return grouped_action(self.latent(obs, xp), self.group_of, self.groups,
                                  self.amplitude, xp)
        mean, std = self.noise(obs, xp)
        return deterministic_action(mean, std, self.group_of, self.groups, self.amplitude,
                                    action, self.kind == "squashed", xp)

    def __call__(self, obs: np.ndarray, action: str | None = None) -> np.ndarray:
        obs = np.asarray(obs, np.float32)
        if obs.shape[-1] != self.obs_size:
            raise ValueError(f"policy expects observations of size {self.obs_size}, got "
                             f"{obs.shape[-1]}")
        return self.act(obs, action=action)
