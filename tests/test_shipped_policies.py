"""The shipped policies (models/policies/, docs/results.md): they load from any working
directory, and stage 1 walks in MuJoCo C on a CPU as it did on the GPU it trained on. A change to
the env, the model or the export that breaks a shipped policy fails here."""

import json

import pytest

from mjxfoot.paths import CHECKOUT
from mjxfoot.policy import NumpyPolicy
from mjxfoot.rl.evaluate import evaluate_policy

STAGE1 = "models/policies/stage1_rigid.npz"


@pytest.fixture(scope="module")
def stage1(tmp_path_factory):
    import os

    here = os.getcwd()
    os.chdir(tmp_path_factory.mktemp("elsewhere"))  # a relative path, from another folder
    try:
        return NumpyPolicy.load(STAGE1)
    finally:
        os.chdir(here)


def test_stage1_ships_with_its_config(stage1):
    saved = json.loads((CHECKOUT / "models/policies/stage1_rigid.config.json").read_text())
    assert stage1.meta["config"] == saved
    assert stage1.meta["variant"] == "rigid" and stage1.meta["env_steps"] > 10_000_000


def test_stage1_walks_ten_seconds_in_mujoco_c(stage1, model_dir):
    out = evaluate_policy(stage1, "rigid", worlds=4, steps=500, seed=0, model_dir=model_dir,
                          impl="c")
    assert out["impl"] == "c"
    assert out["eval/fall_rate"] <= 0.25, out  # 16 worlds here: none fell (docs/results.md)
    assert 1.10 <= out["eval/forward_speed"] <= 1.40, out  # 1.25 +- 0.15 m/s
    assert out["eval/joint_rmse_deg"] < 13.0, out  # 10.6 measured
