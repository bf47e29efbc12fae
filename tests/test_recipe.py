"""Recipes (mjxfoot/rl/recipe.py): a shipped policy's chain of runs in one command. The stage-1
recipe at the paper preset is the shipped stage1_rigid's config; in tiny runs its six
phases chain their warm starts, a cut recipe resumes where it stopped, and bad input is refused
without touching a run."""

import json
from pathlib import Path

import pytest

from mjxfoot import cli, config_io
from mjxfoot.config_io import ConfigError
from mjxfoot.envs.config import EnvConfig
from mjxfoot.paths import CHECKOUT
from mjxfoot.policy import NumpyPolicy, PolicyFormatError
from mjxfoot.rl import curves, recipe, warm_start
from mjxfoot.rl.config import resolve

pytestmark = pytest.mark.slow

# 2 iterations of 4 worlds x 4 steps a phase, MuJoCo C (tiny's backend on a CPU), no evaluation
PHASES = ("1-scratch", "2-kq2", "3-hip5", "4-floor", "5-stance", "6-grf")
TINY = ("ppo.worlds=4", "ppo.unroll=4", "ppo.epochs=1", "ppo.minibatches=2", "total_steps=32",
        "eval_worlds=0")


def _train(run_dir, *extra, resume=False, name="stage1"):
    argv = ["train", "--recipe", name, "--preset", "tiny", "--run-dir", str(run_dir),
            "--no-progress", *[a for o in TINY for a in ("--set", o)], *extra]
    args = cli.parser().parse_args(argv + (["--resume"] if resume else []))
    return args.fn(args)


@pytest.fixture(scope="module")
def chain(tmp_path_factory, model_dir):
    """The stage-1 recipe cut after its first iteration, then resumed to its end (it needs the
    model: `model_dir` skips where it is absent)."""
    run_dir = tmp_path_factory.mktemp("recipe") / "rigid"
    cut = _train(run_dir, "--max-iterations", "1")
    whole = _train(run_dir, resume=True)
    return run_dir, cut, whole


def test_the_stage1_recipe_is_the_shipped_policys_config():
    """Its last phase at the paper preset resolves to stage1_rigid's env and PPO settings,
    and its six budgets add up to that policy's 88.7 M steps, in whole PPO iterations."""
    phases = recipe.RECIPES["stage1"].phases
    cfgs = [resolve("paper", "rigid", "ppo", recipe.phase_overrides(p, "paper", ()))
            for p in phases]
    shipped = json.loads((CHECKOUT / "models/policies/stage1_rigid.config.json").read_text())
    last = json.loads(json.dumps(config_io.to_dict(cfgs[-1])))
    # the shipped config as a run reads it back: fields added since hold their defaults
    read_back = json.loads(json.dumps(config_io.to_dict(
        config_io.from_dict(EnvConfig, shipped["env"], "stage1_rigid.config.json"))))
    assert {**last["env"], "impl": None} == {**read_back, "impl": None}
    # fields added since, at defaults that keep the shipped training: the centre-of-mass term's
    # scale (its weight, 0, sits in `weights`); the last two phases trained with the stance
    # term, the last with the vertical-force term
    assert set(read_back) - set(shipped["env"]) <= {"com_height_scale"}
    assert read_back["weights"]["landing"] == read_back["weights"]["com_height"] == 0.0
    assert [c.env.weights.stance for c in cfgs] == [0.0] * 4 + [150.0] * 2
    assert [c.env.weights.grf for c in cfgs] == [0.0] * 5 + [50.0]
    assert last["ppo"] == shipped["ppo"]
    policy = NumpyPolicy.load(CHECKOUT / "models/policies/stage1_rigid.npz")
    assert sum(c.total_steps for c in cfgs) == (policy.meta["init_env_steps"]
                                                + policy.meta["env_steps"])
    assert all(c.total_steps % (c.ppo.worlds * c.ppo.unroll) == 0 for c in cfgs)
    assert [c.env.joint_pos_scale for c in cfgs] == [0.5, 2.0, 2.0, 2.0, 2.0, 2.0]
    assert [c.ppo.worlds for c in cfgs] == [4096, 4096, 4096, 256, 256, 256]  # fine-tunes: 256
    assert cfgs[-1].env.clip == "models/clips/opensim_walk_cycle_floor.npz"
    # a preset other than paper keeps its own budget: tiny runs the chain in minutes
    tiny = resolve("tiny", "rigid", "ppo", recipe.phase_overrides(phases[0], "tiny", ()))
    assert tiny.total_steps == resolve("tiny", "rigid", "ppo").total_steps


def test_the_stage2_recipe_is_the_shipped_flex_policys_config():
    """At the paper preset its last phase resolves to stage2_flex's env and PPO settings (the
    floor clip, the softest sole with the 3 cm contact band, the stance term, the vertical-force
    term at 100, the landing term, the sharper forward-velocity term, 4,096 worlds) and its
    budgets are that policy's: 7.86 M steps, 0.29 M on 128 worlds, then 4.72 M."""
    first, softer, phase = recipe.RECIPES["stage2"].phases
    cfg = resolve("paper", "flex", "ppo", recipe.phase_overrides(phase, "paper", ()))
    shipped = json.loads((CHECKOUT / "models/policies/stage2_flex.config.json").read_text())
    env = json.loads(json.dumps(config_io.to_dict(cfg)))["env"]
    read_back = json.loads(json.dumps(config_io.to_dict(
        config_io.from_dict(EnvConfig, shipped["env"], "stage2_flex.config.json"))))
    assert {**env, "impl": None} == {**read_back, "impl": None}
    assert env["foot"] == ["solref=-5e3:-5e2", "dof_height=0.03", "contact_height=0.03"]
    assert env["weights"]["grf"] == 100.0 and env["weights"]["stance"] == 150.0
    assert env["weights"]["landing"] == 100.0 and env["weights"]["forward_vel"] == 20.0
    assert env["forward_vel_scale"] == 25.0
    assert cfg.total_steps == 4_718_592 and cfg.ppo.worlds == 4096
    assert json.loads(json.dumps(config_io.to_dict(cfg)))["ppo"] == shipped["ppo"]
    policy = NumpyPolicy.load(CHECKOUT / "models/policies/stage2_flex.npz")
    assert cfg.total_steps == policy.meta["env_steps"]
    before = [resolve("paper", "flex", "ppo", recipe.phase_overrides(p, "paper", ()))
              for p in (first, softer)]
    assert before[0].env.foot == ("solref=-1e4:-5e2",) and before[0].total_steps == 7_864_320
    assert list(before[1].env.foot) == env["foot"] and before[1].ppo.worlds == 128
    assert before[1].env.weights.landing == 0.0 and before[1].env.forward_vel_scale == 4.0
    # stage 1's budget, then the first two phases'
    assert policy.meta["init_env_steps"] == 88_743_936 + sum(c.total_steps for c in before)


def test_a_cut_recipe_resumes_where_it_stopped(chain):
    run_dir, cut, whole = chain
    assert not cut["finished"] and cut["done"] == [] and cut["policy"] is None
    assert cut["phases"]["1-scratch"]["env_steps"] == 16  # one of its two iterations
    assert whole["finished"] and whole["done"] == list(PHASES)
    assert whole["phases"]["1-scratch"]["env_steps"] == 32  # resumed, not restarted
    rows = [json.loads(r) for r in (run_dir / "1-scratch/metrics.jsonl").read_text().splitlines()]
    assert [r["env_steps"] for r in rows if "train/reward_per_step" in r] == [16, 32]


def test_each_phase_starts_from_the_last_with_its_own_settings(chain):
    run_dir, _, _ = chain
    cfgs = [json.loads((run_dir / p / "config.json").read_text())
            for p in PHASES]
    assert [c["env"]["joint_pos_scale"] for c in cfgs] == [0.5, 2.0, 2.0, 2.0, 2.0, 2.0]
    assert [c["ppo"]["critic_warmup_iterations"] for c in cfgs] == [0, 5, 3, 3, 3, 3]
    assert [c["env"]["clip"].endswith("_floor.npz") for c in cfgs] == [False] * 3 + [True] * 3
    assert [c["env"]["weights"]["stance"] for c in cfgs] == [0.0] * 4 + [150.0] * 2
    assert [c["env"]["weights"]["grf"] for c in cfgs] == [0.0] * 5 + [50.0]
    assert cfgs[2]["env"]["joint_pos_weights"] == [
        "mtp_angle=0", "hip_flexion=5", "knee_angle=3", "ankle_angle=3"]
    assert all(c["ppo"]["worlds"] == 4 and c["total_steps"] == 32 for c in cfgs)  # --set: all
    exports = [NumpyPolicy.load(run_dir / p / "policy.npz") for p in PHASES]
    assert [e.meta["init_env_steps"] for e in exports] == [0, 32, 64, 96, 128, 160]
    assert (run_dir / "policy.npz").read_bytes() == (run_dir / "6-grf/policy.npz").read_bytes()
    assert warm_start.resolve_init(run_dir) == run_dir / "6-grf"  # --init-from the recipe folder


def test_a_finished_recipe_resumed_trains_nothing_more(chain):
    run_dir, _, _ = chain
    before = (run_dir / "policy.npz").read_bytes()
    again = _train(run_dir, resume=True)
    assert again["finished"] and again["phases"] == {}
    assert (run_dir / "policy.npz").read_bytes() == before


def test_bad_recipe_input_is_refused_and_nothing_is_overwritten(chain, tmp_path):
    run_dir, _, _ = chain
    record = (run_dir / recipe.RECIPE_FILE).read_text()
    with pytest.raises(ConfigError, match="--resume"):
        _train(run_dir)  # a recipe folder again, without --resume
    with pytest.raises(ConfigError, match="stage2"):
        _train(run_dir, resume=True, name="stage2")
    with pytest.raises(ConfigError, match="--init-from"):
        _train(tmp_path / "flex", name="stage2")
    with pytest.raises(ConfigError, match="PPO"):
        _train(tmp_path / "sac", "--learner", "sac")
    with pytest.raises(ConfigError, match="does not exist"):
        _train(tmp_path / "none", resume=True)
    with pytest.raises(ConfigError, match="stage rigid"):
        _train(tmp_path / "flexstage", "--stage", "flex")
    assert (run_dir / recipe.RECIPE_FILE).read_text() == record


def test_a_cut_recipe_resumes_with_its_own_settings_and_refuses_new_ones(model_dir, tmp_path):
    """A resume that does not repeat the start's `--set` entry still runs the phases to come
    with it (recipe.json keeps it); a resume that would change a run is refused."""
    run_dir = tmp_path / "cut"
    _train(run_dir, "--set", "env.joint_vel_scale=0.2", "--max-iterations", "1")
    record = json.loads((run_dir / recipe.RECIPE_FILE).read_text())
    assert record["overrides"][-1] == "env.joint_vel_scale=0.2"
    with pytest.raises(ConfigError, match="would change"):
        _train(run_dir, "--set", "ppo.epochs=2", "--max-iterations", "1", resume=True)
    with pytest.raises(ConfigError, match="finish it first"):
        warm_start.resolve_init(Path(run_dir))
    cut = _train(run_dir, "--max-iterations", "1", resume=True)  # 1-scratch ends, 2-kq2 is cut
    assert cut["done"] == ["1-scratch"] and "2-kq2" in cut["phases"]
    scales = [json.loads((run_dir / p / "config.json").read_text())["env"]["joint_vel_scale"]
              for p in PHASES[:2]]
    assert scales == [0.2, 0.2]
    # a record from before recipes kept their entries: the repeated command resumes it
    record = json.loads((run_dir / recipe.RECIPE_FILE).read_text())
    del record["overrides"]
    (run_dir / recipe.RECIPE_FILE).write_text(json.dumps(record))
    old = _train(run_dir, "--set", "env.joint_vel_scale=0.2", "--max-iterations", "1",
                 resume=True)
    assert old["done"] == ["1-scratch", "2-kq2"]


def test_curves_of_a_recipe_folder_read_as_one_chain(chain, tmp_path):
    run_dir, _, _ = chain
    args = cli.parser().parse_args(["curves", str(run_dir), "--png", str(tmp_path / "c.png")])
    out = args.fn(args)
    assert (tmp_path / "c.png").stat().st_size > 10_000
    assert [k for k in out if k != "png"] == [f"rigid {p}" for p in PHASES]
    runs = curves.load_runs(run_dir, "rigid")
    steps = [[r["env_steps"] for r in rows if "train/reward_per_step" in r]
             for rows in runs.values()]
    assert steps == [[16, 32], [48, 64], [80, 96], [112, 128], [144, 160],
                     [176, 192]]  # counted on


def test_an_unfinished_recipe_folder_names_its_phases_exports(chain, tmp_path):
    run_dir = tmp_path / "cut"
    _train(run_dir, "--max-iterations", "1")
    with pytest.raises(PolicyFormatError, match="phase"):
        NumpyPolicy.load(run_dir)


def test_the_stage2_recipe_on_the_native_foot_leaves_the_stance_term_out(model_dir):
    """flex-native's feet have no contact geoms for the stance term: its phases run without it
    (and a run that asks for it is refused before anything is built)."""
    import dataclasses

    from mjxfoot.rl import loop

    for phase in recipe.RECIPES["stage2"].phases:
        cfg = resolve("paper", "flex-native", "ppo",
                      recipe.phase_overrides(phase, "paper", (), "flex-native"))
        assert cfg.env.variant == "flex-native" and cfg.env.weights.stance == 0.0
        loop.check_inputs(cfg, model_dir)
    softer = recipe.RECIPES["stage2"].phases[-1]
    flex = resolve("paper", "flex", "ppo", recipe.phase_overrides(softer, "paper", (), "flex"))
    assert flex.env.weights.stance == 150.0
    native = dataclasses.replace(flex, env=dataclasses.replace(flex.env, variant="flex-native"))
    with pytest.raises(ConfigError, match=r"env\.weights\.stance=150\.0.*has none"):
        loop.check_inputs(native, model_dir)
