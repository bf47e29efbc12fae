"""The walking-imitation environment: pure `reset(key)` and `step(state, action)` on MJX.

Action: 100 values in [-1, 1], one per muscle, mapped to the excitation u = (a + 1) / 2 in [0, 1]
(MS-Human-700's muscles have ctrlrange [0, 1] and first-order activation dynamics).
Control at 1 / ctrl_dt (50 Hz), `substeps` physics steps each (500 Hz).
Observation layout: `ImitationEnv.obs_layout` (name -> slice), documented in docs/environment.md.
"""

from __future__ import annotations

import dataclasses
import functools
import operator

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct

from mjxfoot import constants as c
from mjxfoot.config_io import ConfigError
from mjxfoot.envs import rewards
from mjxfoot.envs.config import FLEX_EDGES, EnvConfig
from mjxfoot.envs.reference import (
    com_heights,
    foot_heights,
    frame_at,
    from_clip,
    ground,
    implied_forces,
    interpolate,
    lookup,
    phase,
)
from mjxfoot.mjx_import import mjx
from mjxfoot.model.build import build, check_variant_impl, foot_floor_geoms
from mjxfoot.model.foot_params import FlexMjxParams, FootParams
from mjxfoot.model.physics import physics_for
from mjxfoot.retarget.clip import load_clip

QACC_SCALE = 0.01  # joint accelerations reach 1e2-1e3 rad/s^2; scaled into the others' range
STANCE_VARIANTS = ("rigid", "flex")  # whose feet have the contact geoms the stance term reads


def stance_refusal(cfg: EnvConfig) -> ConfigError:
    """The error of a stance weight on feet without contact geoms: `rl.loop.check_inputs` raises
    it by variant before anything is built, the env by the built model's geoms."""
    return ConfigError(f"env.weights.stance={cfg.weights.stance}: the stance term reads the "
                       f"feet's contact geoms, and {cfg.variant} has none on one foot: set it to "
                       "0 or train with it on rigid or flex")


@struct.dataclass
class SimView:
    """What the observation, reward and fall tests read of a simulation state, filled the same
    way from every backend (`ImitationEnv.view` for MJX and the MuJoCo C callback's data,
    `mjxfoot.rollout.c.view` for a plain MjData): so the env's code means one thing on all."""

    qpos: jnp.ndarray
    qvel: jnp.ndarray
    qacc: jnp.ndarray
    act: jnp.ndarray
    actuator_force: jnp.ndarray
    subtree_com: jnp.ndarray  # [nbody, 3]
    xpos: jnp.ndarray  # [nbody, 3]
    xmat: jnp.ndarray  # [nbody, 3, 3]
    com_vel: jnp.ndarray  # [3]: the pelvis subtree's centre-of-mass velocity
    cvel: jnp.ndarray  # [nbody, 6]: com-based spatial velocities (rotation, translation)


@struct.dataclass
class State:
    data: mjx.Data
    obs: jnp.ndarray
    reward: jnp.ndarray
    terminated: jnp.ndarray
    truncated: jnp.ndarray
    metrics: dict
    info: dict  # step, t0 (reference time at reset), key


def _subtree_mask(m, root: int):
    """[nbody] 1 for `root` and its descendants."""
    mask = [0.0] * m.nbody
    for b in range(m.nbody):
        a = b
        while a > 0 and a != root:
            a = int(m.body_parentid[a])
        mask[b] = float(a == root)
    return mask


def any_fall(causes: dict) -> jnp.ndarray:
    """Fallen: any of ImitationEnv.fall_causes."""
    return functools.reduce(operator.or_, causes.values())


def _settable(default) -> bool:
    """A field `env.foot` can write: a number, or a flat tuple of numbers. Not `edges` (that is
    `env.flex_edges`) nor `tie_landmarks` (points, a tuple of tuples)."""
    if isinstance(default, tuple):
        return all(isinstance(x, float | int) for x in default)
    return default is None or isinstance(default, float | int)


def _foot_entries(config: EnvConfig) -> dict[str, str]:
    """`env.foot` as {FIELD: text}: a settable `FootParams` or `FlexMjxParams` field, the last
    entry of a field winning."""
    known = {f.name for params in (FootParams(), FlexMjxParams())
             for f in dataclasses.fields(params) if _settable(getattr(params, f.name))}
    out = {}
    for entry in config.foot:
        name, _, text = entry.partition("=")
        if name not in known or not text:
            raise ConfigError(f"env.foot entry {entry!r}: write FIELD=VALUE with FIELD one of "
                              f"{sorted(known)}")
        out[name] = text
    return out


def _apply(params, entries: dict[str, str]):
    """`params` (a frozen dataclass) with those of `entries` that are its fields parsed."""
    changes = {}
    for f in dataclasses.fields(params):
        if f.name not in entries:
            continue
        default, text = getattr(params, f.name), entries[f.name]
        try:
            if text == "none" and "None" in str(f.type):  # an optional field turned off
                value = None
            elif isinstance(default, tuple):
                value = tuple(float(x) for x in text.split(":"))
            else:
                value = float(text)
        except ValueError:
            raise ConfigError(f"env.foot entry {f.name}={text!r}: not a number (tuples: "
                              "numbers joined by ':')") from None
        if isinstance(default, tuple) and len(value) != len(default):
            raise ConfigError(f"env.foot entry {f.name}={text!r}: {f.name} takes "
                              f"{len(default)} numbers joined by ':'")
        changes[f.name] = value
    return dataclasses.replace(params, **changes)


def flex_params(config: EnvConfig) -> FlexMjxParams:
    """The `flex` foot's construction that `config` names (`env.flex_edges`, and `env.foot`
    entries of `FlexMjxParams` fields such as `contact_height`)."""
    if config.flex_edges not in FLEX_EDGES:
        raise ConfigError(f"env.flex_edges={config.flex_edges!r}: use one of {FLEX_EDGES} "
                          "(the others fail validate-flex; docs/flex_approximation.md)")
    return _apply(FlexMjxParams(edges=config.flex_edges), _foot_entries(config))


def foot_params(config: EnvConfig) -> FootParams:
    """`FootParams` with `env.foot`'s entries of its fields applied."""
    return _apply(FootParams(), _foot_entries(config))


def excitation(action, xp=jnp):
    """Env action in [-1, 1] -> muscle excitation (ctrl) in [0, 1]."""
    return xp.clip((action + 1.0) * 0.5, 0.0, 1.0)


class ImitationEnv:
    """Holds the compiled model, the reference and the index arrays (resolved once)."""

    def __init__(self, config: EnvConfig = EnvConfig(), model_dir=None):
        """The physics is `config.impl`'s (`mjxfoot.model.physics`: MJX's JAX backend, MuJoCo
        Warp or MuJoCo C), behind one protocol."""
        self.config = config
        check_variant_impl(config.variant, config.impl, ConfigError)
        self.built = build(config.variant, model_dir=model_dir, foot=foot_params(config),
                           flex=flex_params(config))
        self.physics = physics_for(self.built, config.impl, config.substeps)
        m = self.built.model
        self.skeletal_names = self.built.skeletal_joint_names
        self.ref, self.ground_shift = self.load_reference(config.clip)
        self.skel_q = jnp.asarray(self.built.skeletal_qpos)
        self.skel_v = jnp.asarray(self.built.skeletal_qvel)
        coupled = {m.joint(m.eq_obj1id[i]).name for i in range(m.neq)
                   if m.eq_type[i] == 2 and m.eq_obj2id[i] >= 0}
        self.tracked = jnp.asarray([i for i, n in enumerate(self.skeletal_names)
                                    if n not in coupled and n not in c.ROOT_TRANSLATIONS])
        self.tracked_names = [self.skeletal_names[i] for i in np.asarray(self.tracked)]
        self.joint_pos_w = joint_weights(config.joint_pos_weights, self.tracked_names)
        self.forward = self.skeletal_names.index(c.FORWARD_JOINT)
        self.not_forward = jnp.asarray([i for i in range(len(self.skeletal_names))
                                        if i != self.forward])
        self.pelvis = m.body(c.ROOT_BODY).id
        self._subtree = jnp.asarray(_subtree_mask(m, self.pelvis))
        self._body_mass = jnp.asarray(m.body_mass, jnp.float32)
        self._body_root = jnp.asarray(m.body_rootid)
        self.peak_force = jnp.asarray(m.actuator_gainprm[:, 2], jnp.float32)
        self.floor_height = float(m.geom_pos[m.geom(c.FLOOR_GEOM).id, 2])
        geoms = [m.geom(n).id for n in c.LANDING_GEOMS]
        # (bodies, centres in their frames, the centres' height when resting on the floor)
        self._landing = (jnp.asarray(m.geom_bodyid[geoms]),
                         jnp.asarray(m.geom_pos[geoms], jnp.float32),
                         jnp.asarray(m.geom_size[geoms, 0] + self.floor_height, jnp.float32))
        self._stance = self._stance_setup(m)
        # [T] the reference's centre-of-mass height over the floor: the com_height term's target
        self.com_height_ref = jnp.asarray(
            com_heights(self.ref, m, self.built.skeletal_qpos, self.pelvis), jnp.float32)
        self.gravity = float(-m.opt.gravity[2])
        # [T] the total vertical ground force its centre of mass asks (BW): the grf term's target
        self.grf_ref = jnp.asarray(
            implied_forces(self.ref, np.asarray(self.com_height_ref), self.gravity), jnp.float32)
        self.obs_layout = self._layout()
        self.obs_size = max(s.stop for s in self.obs_layout.values())

    def _stance_setup(self, m):
        """The stance term's constants: the reference's feet down [T, 2] (within
        `stance_height` of the floor), and per foot its floor geoms' bodies, centres and axes
        in the body frames, radii and half-lengths [2, G]; None where the feet have no geoms
        (flex-native's vertices), which then score 0 and refuse a weight."""
        geoms = foot_floor_geoms(m)
        if not all(geoms) or len(geoms[0]) != len(geoms[1]):
            if self.config.weights.stance:
                raise stance_refusal(self.config)
            return None
        down = foot_heights(self.ref, m, self.built.skeletal_qpos) < self.config.stance_height
        g = np.asarray(geoms)
        axes = np.zeros((g.size, 9))
        for row, i in zip(axes, g.ravel(), strict=True):
            mujoco.mju_quat2Mat(row, m.geom_quat[i])
        half = np.where(m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE, m.geom_size[g, 1], 0.0)
        return tuple(jnp.asarray(x) for x in (
            down.astype(np.float32), m.geom_bodyid[g], m.geom_pos[g].astype(np.float32),
            axes.reshape(*g.shape, 3, 3)[..., 2].astype(np.float32),
            m.geom_size[g, 0].astype(np.float32), half.astype(np.float32)))

    def foot_bottoms(self, view: SimView) -> jnp.ndarray:
        """[2] the lowest point of the right and the left foot's floor geoms over the floor, m
        (spheres and capsules: the centre's height less the radius and the half-length's drop);
        in the traced step what `reference.foot_heights` measures with MuJoCo C on a clip."""
        _, body, pos, axis, radius, half = self._stance
        up = view.xmat[body][..., 2, :]  # the world z row of each geom's body rotation
        centre = view.xpos[body][..., 2] + jnp.sum(up * pos, axis=-1)
        drop = half * jnp.abs(jnp.sum(up * axis, axis=-1))
        return jnp.min(centre - radius - drop, axis=-1) - self.floor_height

    @property
    def action_size(self) -> int:
        return int(self.built.model.nu)

    def _layout(self) -> dict[str, slice]:
        n, nu = len(self.skeletal_names), self.action_size
        sizes = [("joint_pos", n - 1), ("joint_vel", n), ("joint_acc", n), ("activation", nu),
                 ("actuator_force", nu), ("com_pos", 3), ("com_vel", 3)]
        for k in self.config.lookahead:
            sizes += [(f"ref_joint_pos_error_{k}", n), (f"ref_joint_vel_{k}", n)]
        sizes += [("phase", 2)]
        out, start = {}, 0
        for name, size in sizes:
            out[name] = slice(start, start + size)
            start += size
        return out

    def load_reference(self, clip) -> tuple:
        """(Reference, per-frame ground shift [frames]) of a clip file on this model, grounded
        as the config says: the env's own reference, or another one to score against."""
        ref = from_clip(load_clip(clip, self.skeletal_names), self.skeletal_names)
        if not self.config.ground_reference:
            return ref, np.zeros(ref.qpos.shape[0])
        return ground(ref, self.built.model, self.built.skeletal_qpos, self.skeletal_names)

    def _time(self, info) -> jnp.ndarray:
        return info["t0"] + info["step"] * self.config.ctrl_dt

    def initial_data(self, worlds: int = 1):
        """A world's initial data, with backend buffers for `worlds` worlds (warp's contacts)."""
        return self.physics.initial(worlds)

    def reset(self, key: jax.Array, base: mjx.Data | None = None) -> State:
        """A fresh world at a random reference phase. `base`: a Data whose backend buffers the
        new world uses (a batch's, from `initial_data(worlds)` or the running state); its
        per-world fields are all replaced. Without it, one world's buffers: for a batch call
        `wrappers.reset_worlds`, not a vmap of this (warp would give all worlds one world's
        contact room)."""
        key, k_phase = jax.random.split(key)
        t0 = jax.random.uniform(k_phase, (), minval=0.0, maxval=self.ref.period)
        q_ref, v_ref = lookup(self.ref, t0)
        data = self.physics.reset(base, lambda q, v: (q.at[self.skel_q].set(q_ref),
                                                      v.at[self.skel_v].set(v_ref)))
        info = {"step": jnp.zeros((), jnp.int32), "t0": t0, "key": key}
        zero = jnp.zeros(())
        metrics = {f"reward/{k}": zero for k in self._term_names()}
        return State(data, self.observe(self.view(data), info), zero, jnp.zeros((), bool),
                     jnp.zeros((), bool), metrics, info)

    def step(self, state: State, action: jnp.ndarray) -> State:
        data = self.physics.step(state.data, excitation(action))
        info = {**state.info, "step": state.info["step"] + 1}
        view = self.view(data)
        terms, causes = self.terms(view, info, self._com_vel(state.data)[2])
        fallen = any_fall(causes)
        w = self.config.weights
        reward = sum(getattr(w, k) * v for k, v in terms.items())
        truncated = (info["step"] >= self.config.episode_steps) & ~fallen
        metrics = {f"reward/{k}": v for k, v in terms.items()}
        return State(data, self.observe(view, info), reward, fallen, truncated, metrics, info)

    def view(self, data) -> SimView:
        """The env's view of a backend's data (MJX's Data, the MuJoCo C callback's CData)."""
        return SimView(data.qpos, data.qvel, data.qacc, data.act, data.actuator_force,
                       data.subtree_com, data.xpos, data.xmat, self._com_vel(data), data.cvel)

    @staticmethod
    def _term_names():
        return ("joint_pos", "joint_vel", "activation", "forward_vel", "healthy", "landing",
                "stance", "com_height", "grf")

    def terms(self, view: SimView, info, com_vz_before=None):
        """(reward terms, fall causes) of a state at the time `info` gives; `com_vz_before`:
        the centre of mass's vertical velocity a control step earlier (m/s), which the grf term
        needs (without it the step's force reads as 1 BW)."""
        cfg = self.config
        q, v = view.qpos[self.skel_q], view.qvel[self.skel_v]
        t = self._time(info)
        q_ref, v_ref = lookup(self.ref, t)
        err = (q - q_ref)[self.tracked]
        com_vel = view.com_vel
        causes = self.fall_causes(view, err, q_ref[self.forward] - q[self.forward])
        fallen = any_fall(causes)
        terms = {
            "joint_pos": rewards.joint_pos(q[self.tracked], q_ref[self.tracked],
                                           cfg.joint_pos_scale, self.joint_pos_w),
            "joint_vel": rewards.joint_vel(v[self.tracked], v_ref[self.tracked],
                                           cfg.joint_vel_scale),
            "activation": rewards.activation(view.act),
            "forward_vel": rewards.forward_vel(com_vel[0], cfg.target_speed, cfg.forward_vel_scale),
            "healthy": rewards.healthy(fallen),
            "landing": rewards.landing(*self.landing_points(view), cfg.landing_height),
            "stance": self.stance_term(view, t),
            "com_height": rewards.com_height(
                view.subtree_com[self.pelvis, 2] - self.floor_height,
                interpolate(self.ref, self.com_height_ref, t), cfg.com_height_scale),
            "grf": self.grf_term(com_vel[2], com_vz_before, t),
        }
        return terms, causes

    def grf_term(self, vz, vz_before, t: jnp.ndarray) -> jnp.ndarray:
        """The grf term of the control step ending at reference time t (s): the step's mean
        vertical ground force against the reference's at the step's middle."""
        dt = self.config.ctrl_dt
        f = rewards.vertical_force(vz if vz_before is None else vz_before, vz, dt, self.gravity)
        f_ref = interpolate(self.ref, self.grf_ref, t - 0.5 * dt)
        return rewards.grf(f, f_ref, self.config.grf_scale)

    def stance_term(self, view: SimView, t: jnp.ndarray) -> jnp.ndarray:
        """The stance term at reference time t (s): the feet down when the clip's are."""
        if self._stance is None:
            return jnp.zeros(())
        down = self._stance[0][frame_at(self.ref, t)]
        return rewards.stance(self.foot_bottoms(view), down, self.config.stance_height)

    def landing_points(self, view: SimView) -> tuple[jnp.ndarray, jnp.ndarray]:
        """(vertical speed [P] m/s, height over the floor [P] m) of the landing term's points:
        each capsule's centre on its bone, its height less the radius (and the floor's)."""
        body, local, resting = self._landing
        p = view.xpos[body] + jnp.einsum("pij,pj->pi", view.xmat[body], local)
        offset = p - view.subtree_com[self._body_root[body]]
        v = view.cvel[body, 3:] + jnp.cross(view.cvel[body, :3], offset)
        return v[:, 2], p[:, 2] - resting

    def tracking_error(self, view: SimView, info, ref=None) -> jnp.ndarray:
        """Tracked-joint error against the reference (or `ref`) at the state's time, rad."""
        q_ref = lookup(self.ref if ref is None else ref, self._time(info))[0]
        return (view.qpos[self.skel_q] - q_ref)[self.tracked]

    FALL_CAUSES = ("pelvis_height", "trunk_tilt", "tracking", "root_lag")

    def fall_causes(self, view: SimView, tracking_error, root_lag) -> dict[str, jnp.ndarray]:
        """Each fall test on its own (FALL_CAUSES; documented bounds): pelvis too low, trunk
        tilted too far, tracking lost, or (with `max_root_lag`) left behind by the reference.
        Kept apart so an evaluation can say which one ends its episodes."""
        cfg = self.config
        up = view.xmat[self.pelvis][:, 1]  # MS-Human-700 body frames are y-up
        tilt = jnp.arccos(jnp.clip(up[2], -1.0, 1.0))
        rms = jnp.sqrt(jnp.mean(tracking_error**2))
        lagging = (root_lag > cfg.max_root_lag) if cfg.max_root_lag > 0 else \
            jnp.zeros_like(root_lag, dtype=bool)
        return {"pelvis_height": view.xpos[self.pelvis, 2] < cfg.min_pelvis_height,
                "trunk_tilt": tilt > cfg.max_trunk_tilt,
                "tracking": rms > cfg.max_tracking_rms,
                "root_lag": lagging}

    def _com_vel(self, data) -> jnp.ndarray:
        """Linear velocity of the pelvis subtree's centre of mass (MuJoCo's subtree_linvel),
        from public Data fields so every backend gives it: each body's COM velocity from its
        com-based spatial velocity `cvel` (rotation; translation at its tree's subtree_com)."""
        offset = data.xipos - data.subtree_com[self._body_root]
        v = data.cvel[:, 3:] + jnp.cross(data.cvel[:, :3], offset)
        w = self._body_mass * self._subtree
        return jnp.sum(w[:, None] * v, axis=0) / jnp.sum(w)

    def observe(self, view: SimView, info) -> jnp.ndarray:
        """The policy's observation (`obs_layout`) of a state at the time `info` gives."""
        q, v = view.qpos[self.skel_q], view.qvel[self.skel_v]
        com = view.subtree_com[self.pelvis] - view.xpos[self.pelvis]
        parts = [q[self.not_forward], v, QACC_SCALE * view.qacc[self.skel_v], view.act,
                 view.actuator_force / self.peak_force, com, view.com_vel]
        t = self._time(info)
        for k in self.config.lookahead:
            q_ref, v_ref = lookup(self.ref, t + k * self.config.ctrl_dt)
            parts += [q_ref - q, v_ref]
        parts.append(phase(self.ref, t))
        return jnp.concatenate(parts)


def joint_weights(entries: tuple[str, ...], tracked: list[str]) -> jnp.ndarray | None:
    """`EnvConfig.joint_pos_weights` as one weight per tracked joint, or None (all 1: the
    reward's program is then the paper's, unchanged)."""
    if not entries:
        return None
    w = np.ones(len(tracked), np.float32)
    for entry in entries:
        name, _, value = str(entry).partition("=")
        hits = [i for i, n in enumerate(tracked)
                if n == name or (n[-2:] in ("_r", "_l") and n[:-2] == name)]
        try:
            weight = float(value)
        except ValueError:
            weight = -1.0
        if not hits or not weight >= 0:
            raise ConfigError(
                f"env.joint_pos_weights entry {entry!r}: expected NAME=W with W >= 0 and NAME a "
                f"tracked joint, with or without its side suffix: {', '.join(tracked)}")
        w[hits] = weight
    return jnp.asarray(w)
