"""DynSyn: muscles grouped by dynamical similarity, and the grouped action map.

Grouping (He et al., DynSyn, ICML 2024; the paper uses 20 groups): roll the model out passively
(zero excitation, no gravity, no contacts, root held) under random joint-velocity kicks in MuJoCo C,
record every muscle-tendon length, z-score each signal, and cluster the muscles by k-medoids on the
distance 1 - correlation. Agonists that span the same joints the same way land together;
antagonists (correlation near -1, distance near 2) never do. Deterministic for a seed.

Action map: the policy's latent is [group actions (G), per-muscle weight logits (nu)]. Muscle m
gets its group's excitation u_g = (a_g + 1) / 2, scaled by w_m = 1 + A tanh(z_m) and clipped to
[0, 1]; the env action is 2 u - 1. The amplitude A follows a schedule from 0 (pure synergies) to
`max_weight`. The learners treat the map as part of the environment: log-probabilities, entropy
and SAC's Q functions are over the latent, so the weights get gradients through the policy
gradient (PPO) or through Q(s, latent) (SAC), and the schedule changes nothing in the losses.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import os
from pathlib import Path

import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct

from mjxfoot.config_io import save_json
from mjxfoot.constants import ROOT_JOINTS
from mjxfoot.errors import ModelFormatError
from mjxfoot.paths import MODELS
from mjxfoot.policy import deterministic_action, grouped_action

GROUPING_FILE = "dynsyn_{variant}.json"
SHIPPED_DIR = MODELS / "dynsyn"  # the default settings' groupings, in git: read, never written
CACHE_ENV = "MJXFOOT_DYNSYN_CACHE"
DEFAULT_CACHE = Path.home() / ".cache" / "mjxfoot" / "dynsyn"


@dataclasses.dataclass(frozen=True)
class DynSynConfig:
    enabled: bool = True
    groups: int = 20
    max_weight: float = 0.5
    """A at the end of the schedule: w_m in [1 - A, 1 + A]."""
    ramp_start_steps: int = 0
    """Env control steps before the weights start to open."""
    ramp_steps: int = 20_000_000
    """Env control steps over which A grows linearly from 0 to max_weight."""
    seed: int = 0
    episodes: int = 16
    episode_s: float = 2.0
    kick_every_s: float = 0.1
    kick_scale: float = 3.0
    """Standard deviation of the joint-velocity kicks, rad/s (m/s for slide joints)."""
    restarts: int = 10


@dataclasses.dataclass(frozen=True)
class Grouping:
    group_of: np.ndarray  # [nu] group of each muscle, 0..G-1
    medoids: np.ndarray  # [G] the muscle at the centre of each group
    muscle_names: tuple[str, ...]
    variant: str
    cost: float  # sum over muscles of the distance to their medoid
    settings: dict = dataclasses.field(default_factory=dict)  # the DynSynConfig that made it

    @property
    def groups(self) -> int:
        return len(self.medoids)

    def members(self, g: int) -> list[str]:
        return [n for n, k in zip(self.muscle_names, self.group_of, strict=True) if k == g]

    def save(self, path: str | os.PathLike) -> None:
        doc = {"variant": self.variant, "cost": self.cost, "settings": self.settings,
               "muscles": list(self.muscle_names), "group_of": self.group_of.tolist(),
               "medoids": self.medoids.tolist(),
               "groups": {self.muscle_names[m]: self.members(g)
                          for g, m in enumerate(self.medoids)}}
        save_json(doc, path)

    @classmethod
    def load(cls, path: str | os.PathLike) -> Grouping:
        try:
            doc = json.loads(Path(path).read_text())
            group_of = np.asarray(doc["group_of"], np.int32)
            medoids = np.asarray(doc["medoids"], np.int32)
            names = tuple(doc["muscles"])
        except (OSError, ValueError, KeyError) as e:
            raise ModelFormatError(f"{path}: not a DynSyn grouping file ({e}); restore a shipped "
                                   "one (git checkout -- models/dynsyn) or delete a cached one "
                                   "(it is computed again)") from e
        if len(group_of) != len(names) or group_of.min() < 0 or group_of.max() >= len(medoids):
            raise ModelFormatError(f"{path}: group indices do not match its muscle list")
        return cls(group_of, medoids, names, doc.get("variant", ""), float(doc.get("cost", 0)),
                   doc.get("settings", {}))


def passive_lengths(model: mujoco.MjModel, kick_dofs, held_dofs, cfg: DynSynConfig,
                    qpos0: np.ndarray | None = None) -> np.ndarray:
    """Muscle-tendon lengths [T, nu] of passive rollouts under random velocity kicks."""
    m = _passive_copy(model)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(cfg.seed)
    qpos0 = m.qpos0 if qpos0 is None else qpos0
    held_q = _qpos_of_dofs(m, held_dofs)
    kick_every = max(1, round(cfg.kick_every_s / m.opt.timestep))
    steps = round(cfg.episode_s / m.opt.timestep)
    out = []
    for _ in range(cfg.episodes):
        mujoco.mj_resetData(m, d)
        d.qpos[:] = qpos0
        for t in range(steps):
            if t % kick_every == 0:
                d.qvel[kick_dofs] += rng.normal(0.0, cfg.kick_scale, len(kick_dofs))
            mujoco.mj_step(m, d)
            d.qpos[held_q] = qpos0[held_q]
            d.qvel[held_dofs] = 0.0
            out.append(d.actuator_length.copy())
    lengths = np.asarray(out)
    if not np.isfinite(lengths).all():
        raise FloatingPointError("passive DynSyn rollout went non-finite; lower kick_scale")
    return lengths


def _passive_copy(model: mujoco.MjModel) -> mujoco.MjModel:
    m = copy.deepcopy(model)
    m.opt.gravity[:] = 0.0
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    return m


def _qpos_of_dofs(m: mujoco.MjModel, dofs) -> np.ndarray:
    """qpos addresses of hinge/slide DoFs (one qpos each)."""
    return np.asarray([m.jnt_qposadr[m.dof_jntid[v]] for v in dofs], np.int64)


def correlation_distance(lengths: np.ndarray) -> np.ndarray:
    """1 - Pearson correlation of the z-scored length signals; a constant signal is uncorrelated."""
    x = lengths - lengths.mean(0)
    std = x.std(0)
    z = np.where(std > 1e-12, x / np.where(std > 1e-12, std, 1.0), 0.0)
    corr = z.T @ z / len(z)
    np.fill_diagonal(corr, 1.0)
    return np.clip(1.0 - corr, 0.0, 2.0)


def k_medoids(dist: np.ndarray, k: int, seed: int = 0, restarts: int = 10,
              iterations: int = 100) -> tuple[np.ndarray, np.ndarray, float]:
    """Alternating k-medoids, k-medoids++ seeding, best of `restarts`: (labels, medoids, cost)."""
    n = len(dist)
    if not 1 <= k <= n:
        raise ValueError(f"k-medoids: {k} groups for {n} muscles")
    rng = np.random.default_rng(seed)
    best = None
    for _ in range(restarts):
        medoids = _seed_medoids(dist, k, rng)
        for _ in range(iterations):
            labels = np.argmin(dist[:, medoids], axis=1)
            labels[medoids] = np.arange(k)  # ties between identical signals keep groups non-empty
            new = medoids.copy()
            for g in range(k):
                members = np.flatnonzero(labels == g)
                new[g] = members[np.argmin(dist[np.ix_(members, members)].sum(1))]
            if np.array_equal(new, medoids):
                break
            medoids = new
        cost = float(dist[np.arange(n), medoids[labels]].sum())
        if best is None or cost < best[2] - 1e-12:
            best = (labels, medoids, cost)
    return best


def _seed_medoids(dist: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    medoids = [int(rng.integers(len(dist)))]
    for _ in range(1, k):
        d = dist[:, medoids].min(1) ** 2
        d[medoids] = 0.0
        p = d / d.sum() if d.sum() > 0 else None
        choices = np.setdiff1d(np.arange(len(dist)), medoids)
        medoids.append(int(rng.choice(len(dist), p=p)) if p is not None
                       else int(rng.choice(choices)))
    return np.asarray(medoids)


def group_muscles(model: mujoco.MjModel, kick_dofs, held_dofs, cfg: DynSynConfig,
                  variant: str = "", qpos0: np.ndarray | None = None) -> Grouping:
    lengths = passive_lengths(model, kick_dofs, held_dofs, cfg, qpos0)
    labels, medoids, cost = k_medoids(correlation_distance(lengths), cfg.groups, cfg.seed,
                                      cfg.restarts)
    names = tuple(model.actuator(i).name for i in range(model.nu))
    return Grouping(labels.astype(np.int32), medoids.astype(np.int32), names, variant, cost,
                    _grouping_settings(cfg))


def _grouping_settings(cfg: DynSynConfig) -> dict:
    """The fields that decide a grouping (not the weight schedule)."""
    keep = ("groups", "seed", "episodes", "episode_s", "kick_every_s", "kick_scale", "restarts")
    return {k: getattr(cfg, k) for k in keep}


def grouping_for(built, cfg: DynSynConfig, shipped: str | os.PathLike = SHIPPED_DIR,
                 cache: str | os.PathLike | None = None) -> Grouping:
    """The variant's grouping: the shipped one where it was made with these settings, else the
    one cached for these settings and this exact model, else computed (seconds for rigid, under
    a minute for flex) and cached (`DEFAULT_CACHE`, or $MJXFOOT_DYNSYN_CACHE). The shipped files
    are never rewritten: a tiny or swept run must not change what `paper` runs use."""
    names = tuple(built.model.actuator(i).name for i in range(built.model.nu))
    settings = _grouping_settings(cfg)
    name = GROUPING_FILE.format(variant=built.variant)
    path = Path(shipped) / name
    if path.exists() and _made_with(saved := Grouping.load(path), settings, names):
        return saved
    cache = Path(cache or os.environ.get(CACHE_ENV) or DEFAULT_CACHE).expanduser()
    cached = cache / name.replace(".json", f"_{_digest(built.model, settings)}.json")
    if cached.exists() and _made_with(saved := Grouping.load(cached), settings, names):
        return saved
    grouping = _compute(built, cfg)
    try:
        cache.mkdir(parents=True, exist_ok=True)
        grouping.save(cached)
    except OSError:  # a read-only home: computed again next time
        pass
    return grouping


def _made_with(saved: Grouping, settings: dict, names: tuple[str, ...]) -> bool:
    return saved.settings == settings and saved.muscle_names == names


def _digest(model: mujoco.MjModel, settings: dict) -> str:
    """Of the compiled model and the grouping settings: a changed model is grouped again."""
    buf = np.zeros(mujoco.mj_sizeModel(model), np.uint8)
    mujoco.mj_saveModel(model, None, buf)
    h = hashlib.sha256(buf.tobytes())
    h.update(json.dumps(settings, sort_keys=True).encode())
    return h.hexdigest()[:16]


def _compute(built, cfg: DynSynConfig) -> Grouping:
    names_j = built.skeletal_joint_names
    dofs = np.asarray(built.skeletal_qvel)
    held = dofs[[i for i, n in enumerate(names_j) if n in ROOT_JOINTS]]
    m = built.model
    qpos0 = m.key_qpos[0].copy() if m.nkey else None
    return group_muscles(m, np.setdiff1d(dofs, held), held, cfg, built.variant, qpos0)


@struct.dataclass
class ActionMap:
    """Latent -> env action in [-1, 1]. Identity (clipped) without DynSyn."""

    group_of: jnp.ndarray | None  # [nu] or None
    groups: int = struct.field(pytree_node=False, default=0)
    max_weight: float = struct.field(pytree_node=False, default=0.0)
    ramp_start: int = struct.field(pytree_node=False, default=0)
    ramp: int = struct.field(pytree_node=False, default=1)

    @classmethod
    def identity(cls) -> ActionMap:
        return cls(None)

    @classmethod
    def dynsyn(cls, grouping: Grouping, cfg: DynSynConfig) -> ActionMap:
        return cls(jnp.asarray(grouping.group_of), grouping.groups, cfg.max_weight,
                   cfg.ramp_start_steps, max(1, cfg.ramp_steps))

    def latent_size(self, nu: int) -> int:
        return nu if self.group_of is None else self.groups + nu

    def latent_for(self, excitation: float, nu: int) -> list[float]:
        """The latent whose action gives every muscle `excitation` (at any amplitude: the weight
        logits are zero)."""
        a = 2.0 * float(excitation) - 1.0
        return [a] * nu if self.group_of is None else [a] * self.groups + [0.0] * nu

    def amplitude(self, env_steps) -> jnp.ndarray:
        """Weight amplitude A at a number of env control steps (an array: no recompilation)."""
        frac = jnp.clip((jnp.asarray(env_steps, jnp.float32) - self.ramp_start) / self.ramp,
                        0.0, 1.0)
        return self.max_weight * frac

    def __call__(self, latent: jnp.ndarray, amplitude) -> jnp.ndarray:
        return grouped_action(latent, self.group_of, self.groups, amplitude, jnp)

    def deterministic(self, mean, std, amplitude, action: str = "expected",
                      squashed: bool = False) -> jnp.ndarray:
        """The evaluation action of a Gaussian latent N(mean, std^2) (`squashed`: tanh of it):
        its expectation through this map, or the mean latent's action (mjxfoot.policy)."""
        return deterministic_action(mean, std, self.group_of, self.groups, amplitude, action,
                                    squashed, jnp)
