"""Recipes: the shipped policies' training as named chains of runs, one command each.

Stage 1, `stage1_rigid`, was trained in six runs, each warm-started from the last
(docs/results.md, "Stage 1"). First from scratch at a loose tracking scale, k_q = 0.5: at the
paper's 2, r_q pays 0.001 of its 1 at an early policy's 13-36 deg errors and so carries next to
no gradient. Then at the paper's k_q = 2. Then with hip, knee and ankle weighted in r_q and the
MTP joints out of it: the clip holds them at 0, and they took 60 % of r_q's error. Then on the
floor clip, whose feet stand on the floor over the stances, as stage 2's does (the grounded
clip holds the leading heel 2 cm up; docs/analysis.md). Then with the stance term, which pays
each foot for being on the floor when the clip's is: the stance then meets the force plates',
and stage 2 keeps it. Last with the vertical-force term too, which pays the body's vertical
ground force for following the one the clip's centre of mass asks. Stage 2 trains on the
deformable foot's floor clip with the softer contact that moved the kinetics the paper's way
(`solref=-1e4:-5e2`) and the vertical-force term, then on a softer sole whose contact band
reaches 3 cm, which loads the paper's 50 contact points a stance, with the stance term back on
and the vertical-force term at twice its weight, last with the landing term and a sharper
forward-velocity term beside them.

`mjxfoot train --recipe stage1` runs that chain into one folder: a phase's run in
`<run-dir>/<phase>`, the last phase's export copied to `<run-dir>/policy.npz`, and `recipe.json`
recording the start (preset, `--init-from`, `--set` entries) and which phases are done.
`--resume` continues the phase that was cut and then the rest, with the start's `--set` entries;
`--init-from <run-dir>` of a recipe folder warm-starts from its last phase.

A phase's budget and evaluation interval (`Phase.paper`) are the measured runs' and hold for the
`paper` preset (4,096 worlds; `4-floor`, `5-stance` and `6-grf` ran with 256, as their
`paper` entries say); any other preset keeps its own `total_steps`, so `tiny` runs the whole
chain in minutes on a CPU. `--set` overrides apply to every phase, after the phase's own.
"""

from __future__ import annotations

import dataclasses
import shutil
import time
from pathlib import Path

from mjxfoot.config_io import ConfigError, load_json, save_json
from mjxfoot.paths import RECIPE_FILE, make_dir

# the env of the from-scratch runs (rigid-ppo-v4's): a loose tracking scale, a tighter fall on
# tracking error, and a fall for a model left half a metre behind the reference
SCRATCH_ENV = ("env.max_root_lag=0.5", "env.joint_pos_scale=0.5", "env.max_tracking_rms=0.4")
# the warm starts' env: the paper's tracking scale; PPO's step kept in a trust region (a warm
# start at the fixed rate moved a walking actor by a KL of 1.2 in one iteration)
TRACKING_ENV = ("env.max_root_lag=0.5", "env.joint_pos_scale=2.0", "env.max_tracking_rms=0.4",
                "ppo.desired_kl=0.03")
HIP_WEIGHTED_5 = "env.joint_pos_weights=mtp_angle=0,hip_flexion=5,knee_angle=3,ankle_angle=3"
FLOOR_CLIP = {"rigid": "env.clip=models/clips/opensim_walk_cycle_floor.npz",
              "flex": "env.clip=models/clips/opensim_walk_cycle_floor_flex.npz"}
SOFT_FOOT = "env.foot=solref=-1e4:-5e2"
"""The deformable foot's contact 5 times softer than Table I's default (docs/analysis.md)."""
SOFTER_FOOT = "env.foot=solref=-5e3:-5e2,dof_height=0.03,contact_height=0.03"
"""Half that stiffness again, the contact band up to 3 cm (89 spheres a foot): the sole conforms
and loads over 50 of them a stance (docs/analysis.md, "The contact count")."""
STANCE = "env.weights.stance=150"
"""The optional stance term (docs/environment.md) at the weight that met the plates' stance."""
GRF = "env.weights.grf=50"
"""The optional vertical-force term (docs/environment.md): the loading curve the clip asks."""
GRF_100 = "env.weights.grf=100"
"""The term at twice that weight, beside the stance term, on the softest sole: its stance met the
plates' again (docs/analysis.md, "The contact count")."""
LANDING = "env.weights.landing=100"
"""The optional landing term (docs/environment.md) at the weight that took the Gait2354 flex
policy's heel strike away."""
STEADY_SPEED = ("env.forward_vel_scale=25", "env.weights.forward_vel=20")
"""r_vel 6 times sharper (k_f 25 against 4: 0.2 m/s its scale) at 4 times the paper's weight:
at k_f = 4 a 0.1 m/s swing within the stride costs 4 % of the term's 5, so it barely pays for
a steady pace (docs/analysis.md, "The velocity CV")."""
HIP5_ENV = TRACKING_ENV + ("ppo.critic_warmup_iterations=3", HIP_WEIGHTED_5)
"""`3-hip5`'s settings, which every phase after it keeps (stage 2's included)."""
SMALL_RUN = ("eval_every=10", "ppo.worlds=256", "ppo.minibatches=4", "eval_worlds=16")
"""The `paper` entries of stage 1's fine-tunes on the floor clip: 256 worlds (a CPU runs them)."""
STAGE_VARIANTS = {"rigid": ("rigid",), "flex": ("flex", "flex-native")}
"""The variants a recipe's stage trains: stage 2 on the emulated foot or on MuJoCo's own flex
(`--stage flex-native`, MuJoCo Warp or MuJoCo C)."""


@dataclasses.dataclass(frozen=True)
class Phase:
    name: str
    """The phase's run folder inside the recipe's."""
    overrides: tuple[str, ...]
    """`--set` entries of every preset."""
    paper: tuple[str, ...] = ()
    """`--set` entries of the `paper` preset alone: the measured run's budget and evaluations."""


@dataclasses.dataclass(frozen=True)
class Recipe:
    stage: str
    phases: tuple[Phase, ...]
    needs_init: bool = False
    """The first phase warm-starts from `--init-from` (stage 2 from stage 1)."""


RECIPES = {
    # made models/policies/stage1_rigid.npz (docs/results.md)
    "stage1": Recipe("rigid", (
        Phase("1-scratch", SCRATCH_ENV, ("total_steps=26214400", "eval_every=50")),
        Phase("2-kq2", TRACKING_ENV + ("ppo.critic_warmup_iterations=5",),
              ("total_steps=29491200", "eval_every=25")),
        Phase("3-hip5", HIP5_ENV, ("total_steps=28835840", "eval_every=25")),
        # a fine-tune small enough for a CPU: it was run with 256 worlds in MuJoCo C
        Phase("4-floor", HIP5_ENV + (FLOOR_CLIP["rigid"],), ("total_steps=1540096",) + SMALL_RUN),
        # the feet on the floor when the clip's are: the stance, and the stage 2 trained from
        # it, close to the force plates' (docs/analysis.md, "The stance term")
        Phase("5-stance", HIP5_ENV + (FLOOR_CLIP["rigid"], STANCE),
              ("total_steps=745472",) + SMALL_RUN),
        # the body's vertical ground force as the clip's centre of mass asks it: the push-off
        # peak and the curve's shape (docs/analysis.md, "The vertical-force term")
        Phase("6-grf", HIP5_ENV + (FLOOR_CLIP["rigid"], STANCE, GRF),
              ("total_steps=1916928",) + SMALL_RUN),
    )),
    # made models/policies/stage2_flex.npz from stage1_rigid (docs/results.md)
    "stage2": Recipe("flex", (
        Phase("1-floor-soft", HIP5_ENV + (FLOOR_CLIP["flex"], SOFT_FOOT, GRF),
              ("total_steps=7864320", "eval_every=10")),
        # a fine-tune small enough for a CPU (128 worlds); the measured run: MuJoCo Warp on one
        # H100, stopped by --max-minutes at these steps (its learning rate is adaptive, not
        # scheduled over total_steps, so this budget reproduces it)
        Phase("2-softer", HIP5_ENV + (FLOOR_CLIP["flex"], SOFTER_FOOT, STANCE, GRF_100),
              ("total_steps=290816", "eval_every=5", "ppo.worlds=128", "ppo.minibatches=4",
               "eval_worlds=16")),
        # the landing term and a steadier pace on the same sole: the velocity CV falls to
        # rigid's, and the valley and the push-off peak move a little the plates' way. The
        # measured run: MuJoCo Warp on one H200, stopped by --max-minutes at these steps
        Phase("3-steady", HIP5_ENV + (FLOOR_CLIP["flex"], SOFTER_FOOT, STANCE, GRF_100, LANDING)
              + STEADY_SPEED, ("total_steps=4718592", "eval_every=10", "eval_worlds=64")),
    ), needs_init=True),
    # stage 1's from-scratch run on the deformable feet at stage 2's budget, the control: no
    # episode walks after its whole budget (docs/results.md)
    "stage2-scratch": Recipe("flex", (
        Phase("1-scratch", SCRATCH_ENV, ("total_steps=11141120", "eval_every=10")),
    )),
}


def get(name: str) -> Recipe:
    if name not in RECIPES:
        raise ConfigError(f"recipe {name!r}: choose one of {sorted(RECIPES)} (or none)")
    return RECIPES[name]


def phase_overrides(phase: Phase, preset: str, user: tuple[str, ...],
                    variant: str | None = None) -> tuple[str, ...]:
    """The phase's `--set` entries, then the user's. On a variant whose feet have no contact
    geoms (flex-native) the phase's stance entry is left out: the term has nothing to read."""
    from mjxfoot import config_io
    from mjxfoot.envs.imitation import STANCE_VARIANTS

    own = phase.overrides + (phase.paper if preset == "paper" else ())
    if variant is not None and variant not in STANCE_VARIANTS:
        own = tuple(o for o in own if config_io.override_key(o) != "env.weights.stance")
    return own + tuple(user)


def run(name: str, preset: str, run_dir, *, learner: str | None = None, resume: bool = False,
        overrides: tuple[str, ...] = (), init_from=None, model_dir=None, progress: bool = True,
        max_iterations: int | None = None, max_seconds: float | None = None,
        variant: str | None = None) -> dict:
    """Train the recipe's phases in order into `run_dir`, each from the last; stop where a phase
    is cut (`max_seconds`, `max_iterations` of each phase, a signal) so `resume` goes on there.
    `variant`: one of the stage's `STAGE_VARIANTS` (default the stage's own)."""
    from mjxfoot.rl import loop

    recipe, run_dir = get(name), Path(run_dir)
    if learner not in (None, "ppo"):
        raise ConfigError(f"recipe {name!r} trains with PPO, as its measured runs did; train "
                          f"{learner} without a recipe (--recipe none)")
    if variant not in (None, *STAGE_VARIANTS[recipe.stage]):
        raise ConfigError(f"recipe {name!r} trains {STAGE_VARIANTS[recipe.stage]}, not "
                          f"{variant!r}")
    record = run_dir / RECIPE_FILE
    state = load_json(record) if record.exists() else None
    if state is not None and variant not in (None, state.get("variant", recipe.stage)):
        raise ConfigError(f"--resume: {run_dir} trains {state.get('variant', recipe.stage)!r}, "
                          f"not {variant!r}; resume it without --stage, or choose a new --run-dir")
    if state is not None and not resume:
        raise ConfigError(f"{run_dir} already holds a {state['recipe']!r} recipe: pass --resume "
                          "to continue it, or choose a new --run-dir (nothing was overwritten)")
    if state is not None and state["recipe"] != name:
        raise ConfigError(f"--resume: {run_dir} holds the recipe {state['recipe']!r}, not "
                          f"{name!r}")
    if state is None:
        if resume:
            raise ConfigError(f"--resume: {record} does not exist; start the recipe without "
                              "--resume")
        if recipe.needs_init and init_from is None:
            raise ConfigError(f"recipe {name!r} starts from a stage-1 policy: pass --init-from "
                              "(a run folder or a policy export, e.g. models/policies/"
                              "stage1_rigid.npz)")
        # the preset and start are the recipe's: a resume on another machine keeps them
        state = {"recipe": name, "preset": preset, "variant": variant or recipe.stage,
                 "init_from": None if init_from is None else str(init_from),
                 "overrides": list(overrides),
                 "phases": [p.name for p in recipe.phases], "done": []}
        _check_start(recipe, state, overrides, model_dir)
        make_dir(run_dir, "--run-dir")
        save_json(state, record)
    else:
        overrides = _resume_overrides(state, overrides, run_dir)
    start, last, result = time.monotonic(), None, {}
    previous = state["init_from"]  # a recipe folder: loop.prepare resolves it
    for phase in recipe.phases:
        folder = run_dir / phase.name
        if phase.name in state["done"]:
            previous = folder
            continue
        left = None if max_seconds is None else max_seconds - (time.monotonic() - start)
        if left is not None and left <= 0:
            break
        one = _phase_run(phase, state["preset"], state.get("variant", recipe.stage), folder,
                         previous, overrides, model_dir)
        last = loop.train(one, max_iterations=max_iterations, progress=progress,
                          max_seconds=left)
        result[phase.name] = {"env_steps": one.env_steps, "train_wall_s": round(one.wall_s, 1),
                              "stopped_by": one.stopped_by}
        if one.stopped_by is not None or int(one.ts.iteration) < one.total_iterations:
            break  # cut: --resume goes on from this phase's checkpoint
        state["done"].append(phase.name)
        save_json(state, record)
        previous = folder
    finished = state["done"] == state["phases"]
    if finished:  # the chain's result where a single run keeps its own
        shutil.copyfile(run_dir / recipe.phases[-1].name / "policy.npz", run_dir / "policy.npz")
    return {"recipe": name, "run_dir": str(run_dir), "done": list(state["done"]),
            "finished": finished, "phases": result,
            "policy": str(run_dir / "policy.npz") if finished else None, "last": last}


def _resume_overrides(state: dict, given: tuple[str, ...], run_dir: Path) -> tuple[str, ...]:
    """The `--set` entries a resumed recipe runs with: those it was started with (so a phase
    not yet begun gets them too, whether or not the resume repeats them), then the resume's own,
    of which only `loop.RESUMABLE_OVERRIDES` may be new. A record written before recipes kept
    their entries has none: there the resume's entries stand for the start's, and a cut phase
    still refuses those that would change its run (`_phase_run`)."""
    from mjxfoot import config_io
    from mjxfoot.rl import loop

    if "overrides" not in state:
        return tuple(given)
    started = tuple(state["overrides"])
    for o in given:
        if o not in started and config_io.override_key(o) not in loop.RESUMABLE_OVERRIDES:
            raise ConfigError(f"--resume: override {o!r} would change the recipe in {run_dir}, "
                              f"started with {list(started)}; only {loop.RESUMABLE_OVERRIDES} "
                              "may change when resuming")
    return started + tuple(o for o in given if o not in started)


def _check_start(recipe: Recipe, state: dict, overrides, model_dir) -> None:
    """What would stop every phase, checked before the recipe's folder is made: the model, each
    phase's config, its clip and foot entries (a folder left behind would block the retry)."""
    from mjxfoot.rl import loop
    from mjxfoot.rl.config import resolve

    for phase in recipe.phases:
        loop.check_inputs(resolve(state["preset"], state["variant"], "ppo",
                                  phase_overrides(phase, state["preset"], overrides,
                                                  state["variant"])), model_dir)


def _phase_run(phase: Phase, preset: str, stage: str, folder: Path, previous, overrides,
               model_dir):
    """The phase's run, prepared: resumed where it holds a checkpoint (its config.json keeps the
    phase's settings, so only resumable `--set` entries pass), else warm-started from the
    phase before it (or the recipe's --init-from)."""
    from mjxfoot import config_io
    from mjxfoot.rl import loop
    from mjxfoot.rl.checkpoint import has_checkpoint
    from mjxfoot.rl.config import resolve

    if has_checkpoint(folder / "checkpoints"):
        resumable = tuple(o for o in overrides
                          if config_io.override_key(o) in loop.RESUMABLE_OVERRIDES)
        cfg = resolve(preset, stage, "ppo", resumable, load_json(folder / "config.json"),
                      loop.RESUMABLE_OVERRIDES)
        for o in overrides:  # the command that started the recipe, repeated, resumes it
            if o not in resumable and config_io.override(cfg, o) != cfg:
                raise ConfigError(f"--resume: override {o!r} would change {folder}'s run; only "
                                  f"{loop.RESUMABLE_OVERRIDES} may change when resuming")
        return loop.prepare(cfg, folder, resume=True, model_dir=model_dir)
    cfg = resolve(preset, stage, "ppo", phase_overrides(phase, preset, overrides, stage))
    return loop.prepare(cfg, folder, init_from=previous, model_dir=model_dir)


