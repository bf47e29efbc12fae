"""Reward terms: pure, unscaled functions. The weights live in `EnvConfig.weights`.

- joint_pos   r_q    = exp(-k_q * sum_j w_j (q_j - q*_j)^2) over the tracked joints (w_j = 1
  unless `EnvConfig.joint_pos_weights` says otherwise)
- joint_vel   r_qdot = exp(-k_v * sum_j (qd_j - qd*_j)^2) over the tracked joints
- activation  r_act  = -mean_m a_m^2 over the 100 muscles (a penalty: <= 0)
- forward_vel r_vel  = exp(-k_f * (v_com,x - v_target)^2)
- healthy     r_h    = 1 while upright (not fallen), else 0
- landing     r_land = -sum_p min(v_z,p, 0)^2 exp(-max(h_p, 0) / h0) over the heel and toe
  points of both feet (`constants.LANDING_GEOMS`): how fast a foot comes down near the floor,
  a penalty beyond the paper's terms (weight 0 by default: `EnvConfig.weights.landing`)
- stance      r_st   = -mean_f (exp(-max(h_f, 0) / h_s) - c*_f)^2 over the two feet: h_f the
  lowest point of the foot's floor-contact geoms over the floor, c*_f 1 where the reference's
  foot is within h_s of it: each foot on the floor when the clip's is, from kinematics alone; a
  penalty beyond the paper (weight 0 by default: `EnvConfig.weights.stance`, h_s
  `EnvConfig.stance_height`)
- com_height  r_com  = exp(-((z_com - z*_com) / s)^2): the whole body's centre of mass at the
  reference's height (`reference.com_heights`). The vertical ground force is m (g + z''_com), so
  this shapes the loading from kinematics alone, no force plates; beyond the paper (weight 0 by
  default: `EnvConfig.weights.com_height`, s `EnvConfig.com_height_scale`)
- grf         r_grf  = exp(-((f - f*) / s)^2): f = 1 + (v_z,com(t) - v_z,com(t - dt)) / (g dt),
  the total vertical ground force over the control step in body weights (the body's vertical
  momentum changes only by gravity and the floor), f* the reference's 1 + z''*_com/g
  (`reference.implied_forces`) at the step's middle: the loading curve from the clip's
  kinematics, no force plates; beyond the paper (weight 0 by default: `EnvConfig.weights.grf`,
  s `EnvConfig.grf_scale`)
The tracked joints are the independent skeletal joints without the root translation (the root's
three rotations, hip x3, knee, ankle, subtalar, mtp per leg): no flex DoF, so the terms mean the
same for the rigid and the flex model.
"""

from __future__ import annotations

import jax.numpy as jnp


def joint_pos(q, q_ref, k, w=None):
    e2 = (q - q_ref) ** 2
    return jnp.exp(-k * jnp.sum(e2 if w is None else w * e2))


def joint_vel(qd, qd_ref, k):
    return jnp.exp(-k * jnp.sum((qd - qd_ref) ** 2))


def activation(act):
    return -jnp.mean(act**2)


def forward_vel(v, target, k):
    return jnp.exp(-k * (v - target) ** 2)


def healthy(fallen):
    return 1.0 - fallen.astype(jnp.float32)


def landing(v_z, height, h0):
    """-sum of the squared descent speeds (m/s) of points at `height` (m) over the floor, each
    weighted by exp(-height / h0): a soft touch-down scores near 0."""
    down = jnp.minimum(v_z, 0.0)
    return -jnp.sum(down**2 * jnp.exp(-jnp.maximum(height, 0.0) / h0))


def com_height(z, z_ref, s):
    return jnp.exp(-(((z - z_ref) / s) ** 2))


def stance(height, down, h_s):
    """-mean over the feet of (contact - the reference's)^2: a foot whose lowest point is
    `height` (m) over the floor counts as down by exp(-height / h_s); `down` is 0 or 1 a foot."""
    contact = jnp.exp(-jnp.maximum(height, 0.0) / h_s)
    return -jnp.mean((contact - down) ** 2)


def vertical_force(vz_before, vz_after, dt, g):
    """The mean total vertical ground force (body weights) over a control step of dt (s), from
    the centre of mass's vertical velocity before and after it (m/s); g > 0 (m/s^2)."""
    return 1.0 + (vz_after - vz_before) / (g * dt)


def grf(f, f_ref, s):
    return jnp.exp(-(((f - f_ref) / s) ** 2))
