"""The shipped policies (models/policies/, docs/results.md): they load from any working
directory, and stage 1 walks in MuJoCo C on a CPU as it did on the GPU it trained on. A change to
the env, the model or the export that breaks a shipped policy fails here."""

import json

import pytest

from mjxfoot.paths import CHECKOUT
from mjxfoot.policy import NumpyPolicy
from mjxfoot.rl.evaluate import evaluate_policy

STAGE1 = "models/policies/stage1_rigid.npz"
# r_q's weights of the fine-tunes that reach the target: the MTP joints out, the target's three
# joints weighted 3 (docs/environment.md)
HIP_KNEE_ANKLE_WEIGHTED = ["mtp_angle=0", "hip_flexion=3", "knee_angle=3", "ankle_angle=3"]
# and the closest-tracking pair's, hip flexion weighted 5
HIP_WEIGHTED_5 = ["mtp_angle=0", "hip_flexion=5", "knee_angle=3", "ankle_angle=3"]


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
    assert out["eval/target_rmse_deg"] < 11.5, out  # hip, knee, ankle: 9.60 measured


def shipped(name, variant):
    """A shipped export and its config file, which must be the config it was trained with."""
    policy = NumpyPolicy.load(CHECKOUT / f"models/policies/{name}.npz")
    saved = json.loads((CHECKOUT / f"models/policies/{name}.config.json").read_text())
    assert policy.meta["config"] == saved and policy.meta["variant"] == variant
    return policy, saved


def walks_in_mujoco_c(policy, variant, model_dir, max_speed=1.40, flex_edges=None):
    """4 worlds, seed 0, 10 s in MuJoCo C: at most one falls, the speed in 1.25 +- 0.15 m/s."""
    out = evaluate_policy(policy, variant, worlds=4, steps=500, seed=0, model_dir=model_dir,
                          impl="c", flex_edges=flex_edges)
    assert out["eval/fall_rate"] <= 0.25, out
    assert 1.10 <= out["eval/forward_speed"] <= max_speed, out
    return out


def test_stage2_walks_on_the_deformable_feet(model_dir):
    """Stage 2 (stage 1 at k_q = 2 trained on `flex` on the GPU): its config and critic ship with
    it, its steps count from stage 1's, and it walks on the deformable feet where stage 1 falls
    (4 worlds, seed 0: 4 of 4 walk 10 s at 1.379 m/s, RMSE 8.92 deg; stage 1 alone: 73.6 control
    steps, all falling)."""
    policy, _ = shipped("stage2_flex", "flex")
    assert policy.meta["init_env_steps"] == 97_386_496  # rigid-ppo-v4 and rigid-kq2
    assert policy.critic_layers and policy.lr_scale is not None
    out = walks_in_mujoco_c(policy, "flex", model_dir, max_speed=1.45)  # 1.379: near the edge
    assert out["eval/joint_rmse_deg"] < 11.0, out  # 8.92 measured; the CPU's interim 15.0
    assert out["eval/target_rmse_deg"] < 9.0, out  # 7.30 measured


def test_stage1_at_the_papers_tracking_scale_tracks_closer(model_dir):
    """Stage 1 fine-tuned on the GPU at the paper's tracking scale (k_q = 2 for 0.5): it walks
    as stage 1 does and tracks the clip closer (4 worlds, seed 0: 4 of 4 walk 10 s at 1.301 m/s,
    RMSE 6.80 deg against stage 1's 10.6)."""
    policy, saved = shipped("stage1_rigid_kq2", "rigid")
    assert saved["env"]["joint_pos_scale"] == 2.0
    assert policy.meta["init_env_steps"] == 48_103_424  # stage 1's rigid-ppo-v4
    out = walks_in_mujoco_c(policy, "rigid", model_dir)
    assert out["eval/joint_rmse_deg"] < 8.5, out  # 6.80 measured; stage 1 10.6
    assert out["eval/target_rmse_deg"] < 7.5, out  # 6.33 measured; stage 1 9.60


def test_stage1_with_hip_knee_and_ankle_weighted_tracks_them_under_the_target(model_dir):
    """`stage1_rigid_kq2w.npz` (4.87 deg, since in git history: docs/results.md) trained on
    (2-core CPU, MuJoCo C, 512 worlds) with hip flexion, knee and ankle weighted 3 in r_q: it
    walks as before with margin under issue 7's 5 deg (4 worlds, seed 0: 4 of 4 walk 10 s at
    1.282 m/s, 4.10 deg; 64 worlds, seed 1: 4.11, docs/results.md). stage1_rigid_kq2w (4.91
    here) fails the bound."""
    policy, saved = shipped("stage1_rigid_kq2w3", "rigid")
    assert saved["env"]["joint_pos_weights"] == HIP_KNEE_ANKLE_WEIGHTED
    assert policy.meta["init_env_steps"] == 102_137_856  # v4, kq2 and kq2w's 4.75 M
    assert policy.critic_layers and policy.lr_scale is not None
    out = walks_in_mujoco_c(policy, "rigid", model_dir)
    assert out["eval/target_rmse_deg"] < 4.5, out  # 4.10 measured; stage1_rigid_kq2w 4.91


def test_stage1_with_the_hip_weighted_5_tracks_closer_than_its_start(model_dir):
    """`stage1_rigid_kq2w3.npz` trained on with hip flexion weighted 5 in r_q (2-core CPU, MuJoCo
    C, 512 worlds x 32, 2.62 M control steps, run rigid-hip5-cpu): stage 2's hip-5 recipe on the
    rigid feet. MuJoCo C, 4 worlds, seed 0: 4 of 4 walk 10 s at 1.263 m/s, 3.81 deg (64 worlds,
    seed 1: 64 of 64 at 1.26 m/s, 3.83 deg, docs/results.md); its start gives 4.10 here and
    fails the bound."""
    policy, saved = shipped("stage1_rigid_hip5", "rigid")
    assert saved["env"]["joint_pos_weights"] == HIP_WEIGHTED_5
    assert policy.meta["init_env_steps"] == 105_250_816  # kq2w3's 102.1 M + its 3.11 M
    assert policy.meta["env_steps"] == 2_621_440
    assert policy.critic_layers and policy.lr_scale is not None
    out = walks_in_mujoco_c(policy, "rigid", model_dir)
    assert out["eval/target_rmse_deg"] < 3.95, out  # 3.81 measured; kq2w3 4.10


def test_stage1_trained_whole_on_one_h100_tracks_closest(model_dir):
    """Stage 1 from scratch on one H100 in three runs (rigid-h100, rigid-h100-kq2,
    rigid-h100-hip5: 84.5 M control steps in 1,075 s of iterations, docs/results.md): its steps
    count from the first two runs', and it walks closer to the clip than any CPU fine-tune.
    MuJoCo C, 4 worlds, seed 0: 4 of 4 walk 10 s at 1.255 m/s, 2.90 deg (64 worlds, seed 1:
    64 of 64 at 1.25 m/s, 2.88 deg); stage1_rigid_hip5 gives 3.81 here and fails the bound."""
    policy, saved = shipped("stage1_rigid_h100", "rigid")
    assert saved["env"]["joint_pos_weights"] == HIP_WEIGHTED_5
    assert saved["env"]["joint_pos_scale"] == 2.0
    assert policy.meta["init_env_steps"] == 26_214_400 + 29_491_200  # A, then B at k_q = 2
    assert policy.meta["versions"]["device"] == "NVIDIA H100 80GB HBM3"
    assert policy.critic_layers and policy.lr_scale is not None
    out = walks_in_mujoco_c(policy, "rigid", model_dir)
    assert out["eval/target_rmse_deg"] < 3.3, out  # 2.90 measured; stage1_rigid_hip5 3.81


def test_stage2_with_hip_knee_and_ankle_weighted_tracks_them_under_the_target(model_dir):
    """`stage2_flex.npz` trained on (2-core CPU, MuJoCo C, 512 worlds) with stage 1's r_q weights
    (MTP out, hip flexion, knee and ankle 3) in two runs, 1.03 M and 0.74 M control steps: it
    walks on the deformable feet as before, under issue 7's 5 deg (4 worlds, seed 0: 4 of 4 walk
    10 s at 1.338 m/s, 4.75 deg; 64 worlds, seed 1: 4.77, docs/results.md). The first run's
    export (stage2_flex_w3, 5.61 here) and stage2_flex (7.30) fail the bound. Trained on the
    foot's spatial edge tendons (its config predates `env.flex_edges`), it walks the linear
    edges, today's default, alike (4 worlds, seed 0: 4.77 deg at 1.336 m/s; 64 worlds, seed 1:
    4.774 deg against 4.769)."""
    policy, saved = shipped("stage2_flex_w3b", "flex")
    assert saved["env"]["joint_pos_weights"] == HIP_KNEE_ANKLE_WEIGHTED
    # v4, kq2, flex-kq2's 11.1 M and flex-w3-cpu's 1.03 M
    assert policy.meta["init_env_steps"] == 109_559_808
    assert policy.critic_layers and policy.lr_scale is not None
    out = walks_in_mujoco_c(policy, "flex", model_dir, max_speed=1.45)
    assert out["flex_edges"] == "equality"  # the foot it trained on
    assert out["eval/target_rmse_deg"] < 5.0, out  # 4.75 measured; stage2_flex_w3 5.61
    linear = walks_in_mujoco_c(policy, "flex", model_dir, max_speed=1.45, flex_edges="linear")
    assert linear["flex_edges"] == "linear"
    assert abs(linear["eval/target_rmse_deg"] - out["eval/target_rmse_deg"]) < 0.1, linear


def test_stage2_from_the_weighted_stage_1_meets_issue_7_on_the_gpu(model_dir):
    """`stage1_rigid_kq2w3.npz` trained on `flex` on the GPU (PPO paper, 4,096 worlds, r_q
    weighted as stage 1's): 4.06 M control steps on one H100 (285 s of iterations, the spatial
    edges, run flex-kq2w3), then 5.77 M on one H200 (314 s, the linear edges, run flex-kq2w3b).
    It walks on the deformable feet under issue 7's 5 deg (MuJoCo C; 4 worlds, seed 0: 4 of 4
    walk 10 s at 1.354 m/s, 4.30 deg; 64 worlds, seed 1: 64 of 64 at 1.35 m/s, 4.33 deg,
    docs/results.md). The first chunk's export (5.66 deg over 64 worlds) and stage2_flex
    (7.30) fail the bound."""
    policy, saved = shipped("stage2_flex_kq2w3b", "flex")
    assert saved["env"]["joint_pos_weights"] == HIP_KNEE_ANKLE_WEIGHTED
    assert saved["env"]["flex_edges"] == "linear"
    assert policy.meta["versions"]["device"] == "NVIDIA H200"
    # v4, kq2, kq2w's 4.75 M, kq2w3's 3.11 M and flex-kq2w3's 4.06 M on the H100
    assert policy.meta["init_env_steps"] == 109_314_048
    assert policy.meta["env_steps"] == 5_767_168
    out = walks_in_mujoco_c(policy, "flex", model_dir)
    assert out["flex_edges"] == "linear"  # the foot it trained on
    assert out["eval/target_rmse_deg"] < 4.8, out  # 4.33 over 64 worlds; stage2_flex_w3b 4.77


def test_stage2_with_the_hip_weighted_5_tracks_closer_than_its_start(model_dir):
    """`stage2_flex_kq2w3b.npz` trained on with hip flexion weighted 5 in r_q (2-core CPU, MuJoCo
    C, 512 worlds x 32, 1.61 M control steps, run flex-hip5b-cpu). MuJoCo C, 4 worlds, seed 0:
    4 of 4 walk 10 s at 1.355 m/s, 3.82 deg (64 worlds, seed 1: 64 of 64 at 1.35 m/s, 3.76 deg,
    docs/results.md); its start gives 4.30 here and fails the bound."""
    policy, saved = shipped("stage2_flex_hip5", "flex")
    assert saved["env"]["joint_pos_weights"] == HIP_WEIGHTED_5
    assert policy.meta["init_env_steps"] == 115_081_216  # kq2w3b's 109.3 M + its 5.77 M
    assert policy.meta["env_steps"] == 1_605_632
    out = walks_in_mujoco_c(policy, "flex", model_dir)
    assert out["flex_edges"] == "linear"
    assert out["eval/target_rmse_deg"] < 4.1, out  # 3.82 measured; kq2w3b 4.30


def test_stage2_from_the_h100_stage1_walks_the_deformable_feet_closest(model_dir):
    """`stage1_rigid_h100.npz` trained on `flex` by the stage2 recipe on one H200 (MuJoCo Warp,
    PPO paper, 6.55 M control steps in 348.7 s of iterations, run flex-from-h100, 2026-12-23).
    MuJoCo C, 4 worlds, seed 0: 4 of 4 walk 10 s at 1.270 m/s, 3.13 deg (64 worlds, seed 1: 64
    of 64 at 1.27 m/s, 3.12 deg); the same recipe's CPU run that shipped under this name before
    it (git show 9c717e4:models/policies/stage2_flex_from_h100.npz) gives 3.47 here and fails
    the bound."""
    policy, saved = shipped("stage2_flex_from_h100", "flex")
    assert saved["env"]["joint_pos_weights"] == HIP_WEIGHTED_5
    assert policy.meta["init_env_steps"] == 84_541_440  # stage1_rigid_h100's three runs
    assert policy.meta["env_steps"] == 6_553_600
    out = walks_in_mujoco_c(policy, "flex", model_dir)
    assert out["eval/target_rmse_deg"] < 3.35, out  # 3.13 measured; the CPU run's 3.47
