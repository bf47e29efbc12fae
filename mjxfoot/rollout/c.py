"""A policy export's episodes in plain MuJoCo C on the CPU, one after another (`mjxfoot play`:
the sim-to-sim check; the gait analysis records through `run_episode`'s `on_substep`).

The MJX-trained policy drives MuJoCo C's own integrator, and for `flex-native` the native flex
foot. Observation, reward and fall test are the env's own code (`ImitationEnv.observe`,
`terms`), fed with MuJoCo C data through its `SimView`, so they mean exactly what they mean in
training. Reports the metrics of `mjxfoot eval`.
"""

from __future__ import annotations

import dataclasses
import functools
import time

import mujoco
import numpy as np

from mjxfoot.envs.imitation import ImitationEnv, SimView, any_fall, excitation
from mjxfoot.envs.reference import lookup
from mjxfoot.rollout.batched import CAUSES, policy_env, target_rmse
from mjxfoot.rollout.stats import survival_interval


def view(m: mujoco.MjModel, d: mujoco.MjData, body: int) -> SimView:
    """The env's view of a plain MjData (MuJoCo's own subtree velocity of `body`, the pelvis)."""
    mujoco.mj_subtreeVel(m, d)
    return SimView(d.qpos.copy(), d.qvel.copy(), d.qacc.copy(), d.act.copy(),
                   d.actuator_force.copy(), d.subtree_com.copy(), d.xpos.copy(),
                   d.xmat.reshape(-1, 3, 3).copy(), d.subtree_linvel[body].copy(),
                   d.cvel.copy())


def c_env(config, model_dir=None) -> ImitationEnv:
    """The env of `config` on MuJoCo C: what episodes run here read its model, reference,
    observation and reward code from."""
    return ImitationEnv(dataclasses.replace(config, impl="c"), model_dir)


def play(policy, variant: str = "flex-native", episodes: int = 4, steps: int | None = None,
         seed: int = 0, model_dir=None, action: str | None = None) -> dict:
    """The policy export in MuJoCo C; `action`: mjxfoot.policy.ACTIONS (None: its default)."""
    action = policy.check_action(action)
    act = functools.partial(policy, action=action)
    env = policy_env(policy, variant, model_dir, impl="c")
    m, d = env.built.model, mujoco.MjData(env.built.model)
    steps = steps or env.config.episode_steps
    rng = np.random.default_rng(seed)
    names = env.tracked_names
    rows, t_start = [], time.perf_counter()
    for _ in range(episodes):
        rows.append(run_episode(env, act, m, d, float(rng.uniform(0, env.ref.period)), steps))
    length = np.array([r["length"] for r in rows])
    sq = np.sum([r["sq"] for r in rows], axis=0) / max(length.sum(), 1)
    per_joint = np.rad2deg(np.sqrt(sq))
    survived = sum(not r["fell"] for r in rows)
    return {"variant": variant, "episodes": episodes, "steps": steps, "action": action,
            "eval/episode_return": float(np.mean([r["ret"] for r in rows])),
            "eval/episode_length": float(length.mean()),
            "eval/fall_rate": float(np.mean([r["fell"] for r in rows])),
            "survived": survived, "survived_ci95": survival_interval(survived, episodes),
            **fall_cause_rates([r["causes"] for r in rows]),
            "eval/forward_speed": float(np.sum([r["speed"] for r in rows]) / max(length.sum(), 1)),
            "eval/joint_rmse_deg": float(per_joint.mean()),
            "eval/target_rmse_deg": float(target_rmse(names, per_joint)),
            "joint_rmse_deg_per_joint": dict(zip(names, map(float, per_joint), strict=True)),
            "perf/run_s": time.perf_counter() - t_start}


def fall_cause_rates(causes: list[tuple[str, ...]]) -> dict[str, float]:
    """`eval/fall_cause/<test>`: the share of episodes whose fall tripped that test (one fall may
    trip several; "nonfinite": the physics blew up)."""
    return {f"eval/fall_cause/{n}": float(np.mean([n in c for c in causes])) if causes else 0.0
            for n in CAUSES}


def reference_state(env, m, d, t0: float) -> None:
    """Reset `d` to the reference pose and velocity at time t0 (the env's reset, in C)."""
    mujoco.mj_resetData(m, d)
    q_ref, v_ref = map(np.asarray, lookup(env.ref, t0))
    d.qpos[env.built.skeletal_qpos] = q_ref
    d.qvel[env.built.skeletal_qvel] = v_ref
    mujoco.mj_forward(m, d)


def run_episode(env, policy, m, d, t0: float, steps: int, on_substep=None) -> dict:
    """One episode from the reference state at t0; `on_substep(m, d)` after every physics step
    (the gait analysis records there)."""
    reference_state(env, m, d, t0)
    info = {"t0": t0, "step": 0}
    seen = view(m, d, env.pelvis)
    obs = np.asarray(env.observe(seen, info))
    out = {"ret": 0.0, "length": 0, "sq": np.zeros(len(env.tracked)), "speed": 0.0, "fell": False,
           "causes": ()}
    w = env.config.weights
    vz = float(seen.com_vel[2])
    for k in range(steps):
        d.ctrl[:] = excitation(policy(obs), np)
        for _ in range(env.config.substeps):
            mujoco.mj_step(m, d)
            if on_substep is not None:
                on_substep(m, d)
        info = {"t0": t0, "step": k + 1}
        seen = view(m, d, env.pelvis)
        if not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
            out["fell"], out["causes"] = True, ("nonfinite",)
            break
        terms, causes = env.terms(seen, info, vz)
        vz = float(seen.com_vel[2])
        err = np.asarray(env.tracking_error(seen, info))
        out["ret"] += float(sum(getattr(w, n) * float(v) for n, v in terms.items()))
        out["length"] += 1
        out["sq"] += err**2
        out["speed"] += float(seen.com_vel[0])
        if bool(any_fall(causes)):
            out["fell"] = True
            out["causes"] = tuple(k for k, v in causes.items() if bool(v))
            break
        obs = np.asarray(env.observe(seen, info))
    return out
