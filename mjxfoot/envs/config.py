"""Typed, frozen configuration of the imitation environment, with presets."""

from __future__ import annotations

import dataclasses
from typing import ClassVar

FLEX_EDGES = ("equality", "linear")
"""The `flex` foot's edge constructions an env may build: the two that pass validate-flex
(`FlexMjxParams.edges` has two more, kept for what they measure)."""


@dataclasses.dataclass(frozen=True)
class RewardWeights:
    """r = 50 r_q + 0.1 r_qdot + 1 r_act + 5 r_vel + 100 r_healthy (the paper's weights), plus
    the optional landing, stance, centre-of-mass height and vertical-force terms beyond the paper
    (0: off; they are logged as `reward/landing`, `reward/stance`, `reward/com_height` and
    `reward/grf` at any weight)."""

    joint_pos: float = 50.0
    joint_vel: float = 0.1
    activation: float = 1.0
    forward_vel: float = 5.0
    healthy: float = 100.0
    landing: float = 0.0
    stance: float = 0.0
    com_height: float = 0.0
    grf: float = 0.0


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    variant: str = "rigid"
    """'rigid', 'flex' (the deformable foot from parts every backend simulates) or 'flex-native'
    (MuJoCo's own flexcomp foot: impl 'warp' or 'c'; MJX's JAX backend has no flex)."""
    impl: str = "jax"
    """Physics backend: 'jax' (MJX's JAX backend), 'warp' (MuJoCo Warp) or 'c' (MuJoCo C through
    a host callback; `mjxfoot.model.backend`). The presets take this machine's
    (`backend.default_impl`), as does 'auto' given to `rl.config.resolve` (`--set
    env.impl=auto`)."""
    flex_edges: str = "linear"
    """How the `flex` foot holds its edge lengths (`FlexMjxParams.edges`): 'linear' (each edge an
    equality row on a fixed tendon of its two radial DoFs, its length to first order) or
    'equality' (the same rows on spatial tendons between the vertex sites, as `build('flex')`
    and validate-flex default to). Both pass validate-flex (docs/flex_approximation.md); 'linear'
    steps `flex` 19 % faster in MuJoCo Warp on an H100 and 24-29 % faster in MuJoCo C, and a
    policy trained on either walks the other alike (docs/benchmarks.md). A config saved before
    this field existed trained on 'equality' and loads as such (`LEGACY_DEFAULTS`). `rigid`
    ignores it."""
    foot: tuple[str, ...] = ()
    """The deformable foot's parameters changed, as `FIELD=VALUE` entries, a tuple's numbers
    joined by ':' (`--set env.foot=solref=-2e4:-5e2,contact_height=0.03`): fields of
    `FootParams` (the paper's Table I) and of `FlexMjxParams` (the emulated foot's construction,
    but `edges`: `flex_edges`); () keeps the defaults. `rigid` ignores it."""
    clip: str = "models/clips/opensim_walk_cycle.npz"
    """Reference clip (the clip format of mjxfoot.retarget.clip); it loops."""
    ground_reference: bool = True
    """Shift each clip frame's root height so the variant's lowest contact point touches the
    floor (`reference.ground`): resets start on the ground, not in the air or inside it. For
    walking clips (a foot down in every frame); False keeps the clip's heights."""
    ctrl_dt: float = 0.02
    """Control period, s (50 Hz)."""
    substeps: int = 10
    """Physics steps per control step (500 Hz at the model's 2 ms)."""
    episode_steps: int = 500
    """Truncation after this many control steps (10 s)."""
    target_speed: float = 1.25
    """Forward-velocity target, m/s."""
    weights: RewardWeights = RewardWeights()
    landing_height: float = 0.01
    """h0 of the landing term (m): a point's descent speed counts with weight exp(-h / h0)."""
    stance_height: float = 0.003
    """h_s of the stance term (m): a reference foot within it of the floor is down, and a
    simulated foot h over the floor counts as down by exp(-h / h_s)."""
    com_height_scale: float = 0.01
    """s of the centre-of-mass height term (m): r_com = exp(-((z_com - z*_com) / s)^2)."""
    grf_scale: float = 0.2
    """s of the vertical-force term (body weights): r_grf = exp(-((f - f*) / s)^2), f the
    total vertical ground force over the control step from the centre of mass's momentum, f*
    the clip's (`reference.implied_forces`)."""
    joint_pos_scale: float = 2.0
    """k in r_q = exp(-k sum_j w_j (q_j - q*_j)^2), rad^-2."""
    joint_pos_weights: tuple[str, ...] = ()
    """w_j of r_q as `NAME=W` entries (`--set env.joint_pos_weights=hip_flexion=2,knee_angle=2`);
    NAME is a tracked joint, or one without its side suffix for both legs; every other tracked
    joint keeps w = 1 (the paper's equal weights). For a gait whose error sits in a few joints
    (docs/analysis.md, the tracking-error split)."""
    joint_vel_scale: float = 0.1
    """k in r_qdot = exp(-k sum_j (qd_j - qd*_j)^2), (rad/s)^-2."""
    forward_vel_scale: float = 4.0
    """k in r_vel = exp(-k (v_com,x - target)^2), (m/s)^-2."""
    min_pelvis_height: float = 0.6
    """Fall: pelvis origin below this height, m."""
    max_trunk_tilt: float = 0.8
    """Fall: pelvis up-axis more than this from vertical, rad."""
    max_tracking_rms: float = 0.6
    """Fall: RMS joint error against the reference beyond this, rad."""
    max_root_lag: float = 0.0
    """Fall: the pelvis more than this behind the reference's along the walking direction, m;
    0 = off (the paper's). Standing still passes every other test."""
    lookahead: tuple[int, ...] = (1, 2, 3)
    """Control steps ahead at which the observation shows the reference."""

    LEGACY_DEFAULTS: ClassVar[dict] = {"flex_edges": "equality"}
    """What a saved config that lacks a field ran with (`config_io.from_dict`): the field's
    value before it existed, where that differs from today's default, so a policy or a resumed
    run keeps the model it trained on."""

    @classmethod
    def tiny(cls, **kw) -> EnvConfig:
        """For tests and laptops: short episodes."""
        return cls(**{"episode_steps": 20, **kw})

    @classmethod
    def paper(cls, **kw) -> EnvConfig:
        return cls(**kw)


EnvConfig.POSITIVE = ("substeps", "episode_steps")
"""Counts `config_io` checks are at least 1."""
