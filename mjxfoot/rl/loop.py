"""The one host loop: build, compile (timed apart), iterate, log, evaluate, checkpoint, export.

Everything that touches the simulation or the networks is inside the learner's jitted iteration;
this loop only moves scalars to the host. A run folder holds `config.json`, `meta.json`,
`dynsyn.json`, `metrics.jsonl`, `tensorboard/`, `checkpoints/` and `policy.npz`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import time
import warnings
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from mjxfoot import config_io
from mjxfoot.config_io import ConfigError
from mjxfoot.envs import wrappers
from mjxfoot.envs.imitation import ImitationEnv
from mjxfoot.errors import MjxfootError
from mjxfoot.jax_setup import compile_fn
from mjxfoot.paths import CHECKOUT, make_dir
from mjxfoot.policy import NumpyPolicy
from mjxfoot.rl import dynsyn, restore, sharding, warm_start
from mjxfoot.rl.checkpoint import Checkpointer, CheckpointError, has_checkpoint
from mjxfoot.rl.config import TrainConfig
from mjxfoot.rl.export import export_policy
from mjxfoot.rl.interrupt import stop_on_signal
from mjxfoot.rl.logger import MetricsLogger, drop_rows_after
from mjxfoot.rl.ppo import PPO
from mjxfoot.rl.sac import SAC
from mjxfoot.rollout.batched import make_evaluator

# What a resumed run may change; anything else would make it a different run.
RESUMABLE_OVERRIDES = ("total_steps", "checkpoint_every_s", "keep_checkpoints", "eval_every",
                       "eval_worlds", "log_every", "devices", "env.impl")
"""`env.impl` too: the physics backend is the machine's choice, not the run's (a GPU run goes on
with MuJoCo C on a CPU, or a CPU run with MuJoCo Warp on a GPU); the learner resumes exactly and
the worlds are reset, as their state is another backend's pytree."""


def code_version() -> str:
    try:
        out = subprocess.run(["git", "-C", str(CHECKOUT), "describe", "--always", "--dirty"],
                             capture_output=True, text=True, timeout=10)
        if out.returncode == 0:
            return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    from mjxfoot import __version__

    return __version__


def package_versions() -> dict:
    import flax
    import mujoco
    import optax
    import orbax.checkpoint

    from mjxfoot.mjx_import import mjx

    return {"jax": jax.__version__, "mujoco": mujoco.__version__,
            "mujoco_mjx": getattr(mjx, "__version__", mujoco.__version__),
            "flax": flax.__version__, "optax": optax.__version__,
            "orbax_checkpoint": orbax.checkpoint.__version__,
            "device": jax.devices()[0].device_kind, "backend": jax.default_backend()}


def make_learner(cfg: TrainConfig, obs_size: int, action_size: int, action_map):
    lc = cfg.learner_config
    cls = {"ppo": PPO, "sac": SAC}[cfg.learner]
    total_iterations = max(1, math.ceil(cfg.total_steps / (lc.worlds * lc.unroll)))
    return cls(lc, obs_size, action_size, action_map, total_iterations), total_iterations


@dataclasses.dataclass
class Run:
    """What a training run is made of, assembled once by `prepare`."""

    cfg: TrainConfig
    run_dir: Path
    env: ImitationEnv
    learner: object
    total_iterations: int
    grouping: dynsyn.Grouping | None
    checkpointer: Checkpointer
    ts: object = None
    env_state: object = None
    env_steps: int = 0
    wall_s: float = 0.0
    init_env_steps: int = 0
    stopped_by: str | None = None  # the signal that ended the last `train` early, if one did

    def meta(self) -> dict:
        return {"config": config_io.to_dict(self.cfg), "learner": self.learner.name,
                "variant": self.cfg.env.variant, "obs_size": self.env.obs_size,
                "action_size": self.env.action_size, "latent_size": self.learner.latent_size,
                "env_steps": self.env_steps, "init_env_steps": self.init_env_steps,
                "code_version": code_version(), "versions": package_versions(),
                "dynsyn_group_of": None if self.grouping is None
                else self.grouping.group_of.tolist()}


SPEED_BAND = 0.15
"""A clip whose speed is further than this from `env.target_speed` (m/s) is warned of: the
walking targets' speed band."""


def check_inputs(cfg: TrainConfig, model_dir=None) -> None:
    """What a run reads that the model build would only reach late: the model, the clip and the
    foot's entries, checked before any folder is made or anything compiles."""
    from mjxfoot.envs.imitation import STANCE_VARIANTS, flex_params, foot_params, stance_refusal
    from mjxfoot.model.musculoskeletal import find_model_dir
    from mjxfoot.retarget.clip import load_clip

    find_model_dir(model_dir)
    speed = load_clip(cfg.env.clip).forward_speed()
    if abs(speed - cfg.env.target_speed) > SPEED_BAND:  # stacklevel 1: a recipe shows it once
        warnings.warn(f"env.target_speed is {cfg.env.target_speed} m/s but {cfg.env.clip} walks "
                      f"at {speed:.2f}: r_vel pulls off the clip; set env.target_speed="
                      f"{speed:.2f} unless that is meant", stacklevel=1)
    foot_params(cfg.env)
    flex_params(cfg.env)
    if cfg.env.weights.stance and cfg.env.variant not in STANCE_VARIANTS:
        raise stance_refusal(cfg.env)


def prepare(cfg: TrainConfig, run_dir, resume: bool = False, init_from=None,
            model_dir=None) -> Run:
    """Build env and learner, then start fresh, warm-start from `init_from`, or resume."""
    run_dir = Path(run_dir)
    check_inputs(cfg, model_dir)
    if not resume:  # before anything slow: a folder that cannot be written fails now
        make_dir(run_dir, "--run-dir")
    init_from = warm_start.resolve_init(init_from)  # a recipe's folder: its last phase's run
    mesh = sharding.world_mesh(cfg.devices)
    if mesh.devices.size > 1 and cfg.env.impl != "jax":
        why = ("MuJoCo Warp's contact buffer spans the whole batch and cannot be split by world"
               if cfg.env.impl == "warp" else "MuJoCo C steps the batch on the host's threads")
        raise ConfigError(f"devices={mesh.devices.size} with env.impl={cfg.env.impl}: {why}; "
                          "train on one device (devices=1) or with env.impl=jax")
    ckpt_dir = run_dir / "checkpoints"
    has_ckpt = has_checkpoint(ckpt_dir)
    if has_ckpt and not resume:
        raise MjxfootError(f"{run_dir} already holds checkpoints: pass --resume to continue "
                           "that run, or choose a new --run-dir (nothing was overwritten)")
    if resume and not has_ckpt:
        raise CheckpointError(f"--resume: {ckpt_dir} has no checkpoint to resume from")
    if resume:  # the run's own record decides; --init-from only matters when a run starts
        init_from, init_meta, init_policy = None, None, None
        saved_meta = Checkpointer(ckpt_dir, cfg.keep_checkpoints).meta()
        init_steps = int(saved_meta.get("init_env_steps", 0))
    else:
        # a policy export is read once: its meta, grouping and weights
        init_policy = NumpyPolicy.load(init_from) if warm_start.is_export(init_from) else None
        init_meta = (init_policy.meta if init_policy else
                     warm_start.init_meta(init_from) if init_from else None)
        # all the steps the policy has trained for, its own warm starts' included: a chain
        # (stage 1 -> a stage-2 chunk -> a stage-2 continuation) keeps the DynSyn schedule
        init_steps = (int(init_meta["env_steps"]) + int(init_meta.get("init_env_steps", 0))
                      if init_meta else 0)
    env = ImitationEnv(cfg.env, model_dir=model_dir)
    # made once the env is built, so a run refused on its way there leaves no checkpoints/
    checkpointer = Checkpointer(ckpt_dir, cfg.keep_checkpoints)
    grouping = warm_start.grouping(cfg, env, run_dir, init_from, init_policy)
    action_map = warm_start.action_map(cfg, grouping, init_steps)
    learner, total = make_learner(cfg, env.obs_size, env.action_size, action_map)
    run = Run(cfg, run_dir, env, learner, total, grouping, checkpointer,
              init_env_steps=init_steps)
    key_learner, key_env = jax.random.split(jax.random.PRNGKey(cfg.seed))
    run.ts = learner.init(key_learner)
    worlds = cfg.learner_config.worlds
    if resume and restore.saved_impl(saved_meta) != cfg.env.impl:
        # another backend's env state is another pytree (MuJoCo C's CData against MJX's Data):
        # the worlds start afresh, at phases the run's first reset did not draw
        key_env = jax.random.fold_in(key_env, checkpointer.latest_step())
    # jitted: eager MJX dispatch op by op takes minutes; compiled it is seconds (and cached)
    run.env_state = jax.jit(lambda k: wrappers.batch_reset(env, k, worlds))(key_env)
    if resume:
        restore.restore(run, saved_meta)
        # a killed run logged past its last checkpoint; those iterations come again
        drop_rows_after(run_dir / "metrics.jsonl", "env_steps", run.env_steps)
    elif init_policy is not None:
        run.ts = warm_start.from_export(run, init_from, init_policy)
    elif init_from:
        run.ts = warm_start.from_run(run, Path(init_from), init_meta)
    if mesh.devices.size > 1:  # data-parallel: worlds split, learner replicated
        run.ts, run.env_state = sharding.place(run.ts, run.env_state, mesh, worlds)
    else:
        # orbax restores arrays committed to their device and jit lowers committed arguments
        # with sharding annotations, so a resumed run's program differed from a fresh one's
        # and missed the persistent cache (a full recompile per resumed chunk): commit both alike
        one = jax.sharding.SingleDeviceSharding(mesh.devices.flat[0])
        run.ts, run.env_state = jax.device_put((run.ts, run.env_state), one)
    config_io.save_json(config_io.to_dict(cfg), run_dir / "config.json")
    return run


def save(run: Run) -> None:
    step = int(run.ts.iteration)
    loop = {"env_steps": np.asarray(run.env_steps, np.int64),
            "wall_s": np.asarray(run.wall_s, np.float64)}
    meta = run.meta()
    run.checkpointer.save(step, restore.saved_learner(run, run.ts), run.env_state, loop, meta)
    export_policy(run.run_dir / "policy.npz", run.learner, run.ts, meta)
    config_io.save_json(meta, run.run_dir / "meta.json")


def distinct_buffers(tree):
    """`tree` with every array that appears twice (one object in two leaves) copied: a donated
    program may not be handed one buffer twice."""
    seen = set()

    def own(x):
        if not isinstance(x, jax.Array) or id(x) not in seen:
            seen.add(id(x))
            return x
        return jnp.copy(x)

    return jax.tree.map(own, tree)


def _compile_key(run: Run, what: str) -> str:
    """Everything the compiled function depends on (config, DynSyn map, schedule offset)."""
    doc = {k: v for k, v in config_io.to_dict(run.cfg).items()
           if k not in RESUMABLE_OVERRIDES or k == "total_steps"}
    groups = None if run.grouping is None else run.grouping.group_of.tolist()
    return json.dumps([what, doc, run.init_env_steps, groups], sort_keys=True)


def _policy_fn(learner):
    return lambda ts, obs: learner.policy(ts, obs, None, deterministic=True)


def train(run: Run, max_iterations: int | None = None, progress: bool = True,
          logger: MetricsLogger | None = None, max_seconds: float | None = None) -> dict:
    """Iterate until the budget (or `max_iterations` more, or `max_seconds` of wall clock from
    this call, compile included) is spent; checkpoints at the end; returns the last metrics."""
    started = time.perf_counter()
    deadline = None if max_seconds is None else started + max_seconds
    cfg, learner = run.cfg, run.learner
    logger = logger or MetricsLogger(run.run_dir)
    env_step = wrappers.batch_step(run.env)
    run.ts, run.env_state = distinct_buffers((run.ts, run.env_state))
    iteration, compile_s = compile_fn(learner.make_iteration(env_step, donate=True), run.ts,
                                      run.env_state, key=_compile_key(run, "iteration"))
    perf = {"perf/compile_s": compile_s}
    run.ts, run.env_state = fill_replay(learner, iteration, run.ts, run.env_state)
    evaluator = None
    if cfg.eval_worlds > 0:
        evaluator, perf["perf/eval_compile_s"] = compile_fn(
            make_evaluator(run.env, _policy_fn(learner), cfg.eval_worlds), run.ts,
            jax.random.PRNGKey(0), key=_compile_key(run, f"eval{cfg.eval_worlds}"))
    logger.log(run.env_steps, perf, echo=True)
    start_it = int(run.ts.iteration)
    end_it = run.total_iterations if max_iterations is None else min(
        run.total_iterations, start_it + max_iterations)
    bar = _progress(progress, run, end_it)
    metrics, last_save = {}, time.perf_counter()
    # one process per host must agree on when to stop, so a multi-host run keeps the default
    with stop_on_signal(jax.process_count() == 1) as stop:
        for it in range(start_it, end_it):
            metrics = _one_iteration(run, iteration, started)
            last = (it + 1 == end_it or stop.requested
                    or (deadline is not None and time.perf_counter() >= deadline))
            if evaluator is not None and not stop.requested and (
                    last or (cfg.eval_every and (it + 1) % cfg.eval_every == 0)):
                ev, _ = evaluator(run.ts, jax.random.PRNGKey(cfg.seed + it))
                metrics.update({k: float(v) for k, v in ev.items()})
            if (it + 1) % cfg.log_every == 0 or last:
                logger.log(run.env_steps, metrics)
            if bar is not None:
                bar.update(learner.steps_per_iteration)
                bar.set_postfix({"steps/s": f"{metrics['perf/steps_per_s']:.3g}",
                                 "reward": f"{metrics['train/reward_per_step']:.4g}"},
                                refresh=False)
            last = last or stop.requested  # also a signal that came during this iteration's log
            if last or time.perf_counter() - last_save > cfg.checkpoint_every_s:
                save(run)
                last_save = time.perf_counter()
            if last:
                break
    run.stopped_by = stop.signal
    if bar is not None:
        bar.close()
    if start_it == end_it:
        save(run)
    return metrics


def _one_iteration(run: Run, iteration, started: float) -> dict:
    """Run one compiled iteration; its metrics with the loop's own timing."""
    t = time.perf_counter()
    run.ts, run.env_state, m = iteration(run.ts, run.env_state)
    m = jax.device_get(m)
    dt = time.perf_counter() - t
    run.wall_s += dt
    run.env_steps += run.learner.steps_per_iteration
    return {**{k: float(v) for k, v in m.items()},
            **_reward_terms(run.env_state),
            "perf/steps_per_s": run.learner.steps_per_iteration / dt,
            # training time of the whole run (iterations only, summed over resumes) and this
            # process's elapsed time (compile, evaluation, checkpoints included)
            "perf/train_s": run.wall_s, "perf/elapsed_s": time.perf_counter() - started}


def fill_replay(learner, iteration, ts, env_state):
    """SAC: collect-only iterations of the same compiled program until the buffer holds
    `learning_starts` transitions (random actions in a fresh run, the policy after a resume that
    did not keep the buffer); every member of a sweep's vmapped batch alike. PPO has nothing to
    fill. Returns (ts, env_state)."""
    if learner.name != "sac":
        return ts, env_state
    while int(np.min(ts.replay.size)) < learner.fill_target:  # the program's own learn condition
        ts, env_state, _ = iteration(ts, env_state)
    return ts, env_state


def _reward_terms(env_state) -> dict:
    """Mean of each reward term over the worlds at the iteration's last step (the learners count
    `perf/nonfinite_resets` over the whole iteration)."""
    return {k: float(np.mean(v)) for k, v in jax.device_get(env_state.metrics).items()
            if k.startswith("reward/")}


def _progress(enabled: bool, run: Run, end_it: int):
    if not enabled:
        return None
    from tqdm.auto import tqdm

    spi = run.learner.steps_per_iteration
    return tqdm(total=end_it * spi, initial=int(run.ts.iteration) * spi, unit="step",
                unit_scale=True, desc=f"{run.learner.name} {run.cfg.env.variant}",
                disable=os.environ.get("MJXFOOT_NO_PROGRESS") == "1")
