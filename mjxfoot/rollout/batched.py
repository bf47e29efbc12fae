"""A policy's episodes batched in MJX (MuJoCo Warp or MJX's JAX backend): deterministic, no
auto-reset, no learning, one jitted function. Training's evaluation, `mjxfoot eval` and the gait
analysis's MJX rollouts all run here."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from mjxfoot import constants as c
from mjxfoot.envs import wrappers
from mjxfoot.envs.imitation import STANCE_VARIANTS, ImitationEnv, excitation
from mjxfoot.envs.wrappers import _finite
from mjxfoot.jax_setup import compile_fn
from mjxfoot.rollout.stats import survival_interval

CAUSES = (*ImitationEnv.FALL_CAUSES, "nonfinite")


def _count_causes(counts: dict, causes: dict, alive, nxt, finite) -> dict:
    """Add 1 to each fall test a world trips at the step it falls (several may trip at once;
    "nonfinite": the physics blew up, its tests are not read)."""
    ends = alive & nxt.terminated & finite
    out = {k: counts[k] + (ends & causes[k]) for k in ImitationEnv.FALL_CAUSES}
    return out | {"nonfinite": counts["nonfinite"] + (alive & ~finite)}


def make_evaluator(env, policy_fn, worlds: int, steps: int | None = None, record: bool = False,
                   score_ref=None):
    """A jitted (params, key) -> (metrics, per-joint RMSE in degrees [references, tracked
    joints]); row 0 is against the env's own clip.

    With `score_ref` (a Reference: `env.load_reference`), the joint errors are also taken
    against it at the same times (`eval/score_joint_rmse_deg`, row 1 of the per-joint RMSE): a
    policy trained on one clip scored on another, say stage 2 on its own-kinematics clip against
    the clip stage 1 tracked.

    With `record`, also the trajectory: a dict of [steps, worlds, ...] arrays, the state before
    each control step (qpos, qvel, act), its excitation `ctrl` and `alive` (the gait analysis
    replays it).
    `policy_fn(params, obs [B, n]) -> action [B, nu]` acts deterministically. An episode ends at
    its first fall or non-finite state; `steps` defaults to the env's episode length. Speeds and
    joint errors are averaged over the steps before the fall. A world that has ended stays in
    its last finite state: stepping a fallen body on under a policy that no longer sees what it
    was trained on diverges, and MuJoCo would warn of its instability for every such world."""
    steps = steps or env.config.episode_steps
    step = jax.vmap(env.step)

    refs = (None,) if score_ref is None else (None, score_ref)  # None: the env's own
    errors = [jax.vmap(lambda v, i, r=r: env.tracking_error(v, i, r)) for r in refs]
    # the step's fall tests again: env.step folds them into `terminated`, and its State (saved in
    # every checkpoint) does not carry them apart
    terms, view = jax.vmap(env.terms), jax.vmap(env.view)

    def run(params, key):
        def one(carry, _):
            s, alive, ret, length, sqs, speed, causes = carry
            action = policy_fn(params, s.obs)
            nxt = step(s, action)
            frame = ({"qpos": s.data.qpos, "qvel": s.data.qvel, "act": s.data.act,
                      "ctrl": excitation(action), "alive": alive,
                      "t0": s.info["t0"]} if record else None)
            w = alive.astype(jnp.float32)
            seen = view(nxt.data)
            sqs = tuple(sq + (jnp.nan_to_num(error(seen, nxt.info)) * w[:, None])**2
                        for sq, error in zip(sqs, errors, strict=True))
            vel = jnp.nan_to_num(seen.com_vel[:, 0])
            finite = jax.vmap(_finite)(nxt)
            causes = _count_causes(causes, terms(seen, nxt.info)[1], alive, nxt, finite)
            kept = jax.vmap(_kept)(alive & finite, nxt, s)  # a world that ended is not stepped on
            alive = alive & ~nxt.terminated & finite
            return (kept, alive, ret + w * jnp.nan_to_num(nxt.reward), length + w, sqs,
                    speed + w * vel, causes), frame

        z = jnp.zeros(worlds)
        sqs = tuple(jnp.zeros((worlds, len(env.tracked))) for _ in refs)
        carry = (wrappers.reset_worlds(env, key, worlds), jnp.ones(worlds, bool), z, z, sqs, z,
                 {k: z for k in CAUSES})
        (_, alive, ret, length, sqs, speed, causes), traj = jax.lax.scan(one, carry, None,
                                                                         length=steps)
        n = jnp.maximum(jnp.sum(length), 1.0)
        per_joint, *score = [jnp.rad2deg(jnp.sqrt(jnp.sum(sq, axis=0) / n)) for sq in sqs]
        metrics = {"eval/episode_return": jnp.mean(ret), "eval/episode_length": jnp.mean(length),
                   "eval/fall_rate": 1.0 - jnp.mean(alive.astype(jnp.float32)),
                   **{f"eval/fall_cause/{k}": jnp.mean(v) for k, v in causes.items()},
                   "eval/forward_speed": jnp.sum(speed) / n,
                   "eval/joint_rmse_deg": jnp.mean(per_joint),
                   "eval/target_rmse_deg": target_rmse(env.tracked_names, per_joint)}
        if score:
            metrics["eval/score_joint_rmse_deg"] = jnp.mean(score[0])
        per_joint = jnp.stack([per_joint, *score])
        return (metrics, per_joint, traj) if record else (metrics, per_joint)

    return jax.jit(run)


def target_rmse(names, rmse):
    """The walking targets' RMSE: over their joints (hip flexion, knee, ankle:
    constants.TARGET_JOINTS), not the 17 r_q tracks (the MTP joints, held at 0 by the clip,
    would weigh in otherwise), pooled as the gait analysis pools it: the root of their mean
    square (equal sample counts), not the mean of their roots. `rmse`: per tracked joint, in
    `names`' order (numpy or jax)."""
    idx = np.array([list(names).index(n) for n in c.TARGET_JOINTS])
    return (rmse[idx]**2).mean()**0.5


def _kept(keep, new, old):
    """One world's `new` State where `keep`, else `old` (vmapped: the data's own `where`, as
    warp's contacts are the batch's, not per world)."""
    rest = jax.tree.map(lambda a, b: jnp.where(keep, a, b), new.replace(data=None),
                        old.replace(data=None))
    return rest.replace(data=new.data.where(~keep, old.data))


def evaluate_policy(policy, variant: str | None = None, worlds: int = 64,
                    steps: int | None = None, seed: int = 0, model_dir=None,
                    action: str | None = None, impl: str | None = None,
                    score_clip=None, flex_edges: str | None = None) -> dict:
    """`mjxfoot eval`: a policy export (no optimizer, no training state) in the batched env of
    its own config (`variant` overrides the model, `impl` the backend, `flex_edges` the flex
    foot's edges: `policy_env`);
    `action`: mjxfoot.policy.ACTIONS; `score_clip`: a clip to score the joints against too,
    the policy still observing its own (`make_evaluator`)."""
    import time

    env = policy_env(policy, variant, model_dir, impl=impl, flex_edges=flex_edges)
    env_cfg = env.config
    action = policy.check_action(action)
    score_ref = None if score_clip is None else env.load_reference(score_clip)[0]
    run = make_evaluator(env, lambda _, obs: policy.act(obs, xp=jnp, action=action), worlds,
                         steps, score_ref=score_ref)
    compiled, compile_s = compile_fn(run, None, jax.random.PRNGKey(seed))
    t = time.perf_counter()
    metrics, per_joint = jax.device_get(compiled(None, jax.random.PRNGKey(seed)))
    survived = int(round((1.0 - float(metrics["eval/fall_rate"])) * worlds))
    names = env.tracked_names
    own, *score = [dict(zip(names, map(float, row), strict=True)) for row in per_joint]
    extra = {} if score_ref is None else {"score_clip": str(score_clip),
                                          "score_joint_rmse_deg_per_joint": score[0]}
    return {"variant": env_cfg.variant, "impl": env_cfg.impl, "flex_edges": env_cfg.flex_edges,
            "worlds": worlds, "action": action,
            "steps": steps or env_cfg.episode_steps,
            **{k: float(v) for k, v in metrics.items()},
            "survived": survived, "survived_ci95": survival_interval(survived, worlds),
            "joint_rmse_deg_per_joint": own,
            **extra, "perf/compile_s": compile_s, "perf/run_s": time.perf_counter() - t}


def policy_env(policy, variant: str | None, model_dir=None, impl: str | None = None,
               flex_edges: str | None = None, foot: tuple[str, ...] = ()) -> ImitationEnv:
    """The env a policy export was trained in (its saved EnvConfig), `variant` swapped in, on
    `impl`: None (or "auto") is this machine's backend (`backend.default_impl`: MuJoCo C on a
    CPU, so a GPU policy is not evaluated with MuJoCo Warp or MJX's JAX backend there, which are
    10 times slower on a CPU); "trained" keeps the policy's own. The policy does not depend on
    the backend: every backend steps the model as MuJoCo C does (docs/model.md). `flex_edges`
    (None: the policy's own) builds the flex foot's edges another way (`env.flex_edges`);
    `foot` entries are added to the policy's `env.foot` (a later entry of a field wins). On a
    swapped-in variant whose feet have no contact geoms (flex-native) the stance term is off:
    it shapes training and cannot be read there, and the walk does not depend on it."""
    import dataclasses

    from mjxfoot import config_io
    from mjxfoot.envs.config import EnvConfig
    from mjxfoot.model.backend import check_impl, default_impl, warp_installed

    env_cfg = config_io.from_dict(EnvConfig, policy.meta["config"]["env"], "policy meta")
    if variant and variant != env_cfg.variant:
        env_cfg = dataclasses.replace(env_cfg, variant=variant)
        if variant not in STANCE_VARIANTS and env_cfg.weights.stance:
            env_cfg = dataclasses.replace(
                env_cfg, weights=dataclasses.replace(env_cfg.weights, stance=0.0))
    if flex_edges:
        env_cfg = dataclasses.replace(env_cfg, flex_edges=flex_edges)
    if foot:
        env_cfg = dataclasses.replace(env_cfg, foot=env_cfg.foot + tuple(foot))
    if impl in (None, "auto"):
        impl = default_impl()
    elif impl == "trained":
        impl = "jax" if env_cfg.impl == "warp" and not warp_installed() else env_cfg.impl
    check_impl(impl)
    env = ImitationEnv(dataclasses.replace(env_cfg, impl=impl), model_dir)
    if env.obs_size != policy.obs_size:
        raise ValueError(f"policy observes {policy.obs_size} values, the env {env.obs_size}")
    return env


def mjx_trajectory(policy, variant: str | None, episodes: int, steps: int | None, seed: int,
                   model_dir=None, foot: tuple[str, ...] = ()):
    """(env, trajectory [steps, episodes, ...] on the host) of the policy's batched rollout
    (`make_evaluator(record=True)`), all episodes at once."""
    env = policy_env(policy, variant, model_dir, foot=foot)
    run = make_evaluator(env, lambda _, obs: policy.act(obs, xp=jnp), episodes, steps,
                         record=True)
    key = jax.random.PRNGKey(seed)
    compiled, _ = compile_fn(run, None, key)
    _, _, traj = jax.device_get(compiled(None, key))
    return env, traj
