"""The shipped policies (models/policies/, docs/results.md): they load from any working
directory, ship with the config they were trained with, and walk in MuJoCo C on a CPU as they did
on the GPU they trained on. A change to the env, the model, the engine or the export that breaks
a shipped policy fails here."""

import json

import pytest

from mjxfoot.paths import CHECKOUT, SHARED_DATA
from mjxfoot.policy import NumpyPolicy
from mjxfoot.rollout.batched import evaluate_policy

pytestmark = pytest.mark.slow

STAGE1 = "models/policies/stage1_rigid.npz"
STAGE2 = "models/policies/stage2_flex.npz"
G2354_RIGID = "models/policies/gait2354_rigid.npz"
G2354_FLEX = "models/policies/gait2354_flex.npz"
G2354_PLATES = SHARED_DATA / "opensim_gait2354/subject01_walk1_grf.mot"
# the flex foot of stage 2's last phase: the softest contact, the contact band up to 3 cm
SOFTEST_SOLE = ["solref=-5e3:-5e2", "dof_height=0.03", "contact_height=0.03"]
# r_q's weights the pair was trained with: the MTP joints out, hip flexion 5, knee and ankle 3
HIP_WEIGHTED_5 = ["mtp_angle=0", "hip_flexion=5", "knee_angle=3", "ankle_angle=3"]


def load_elsewhere(path, tmp_path_factory):
    """The export by a relative path, from another working directory."""
    import os

    here = os.getcwd()
    os.chdir(tmp_path_factory.mktemp("elsewhere"))
    try:
        return NumpyPolicy.load(path)
    finally:
        os.chdir(here)


@pytest.fixture(scope="module")
def stage1(tmp_path_factory):
    return load_elsewhere(STAGE1, tmp_path_factory)


@pytest.fixture(scope="module")
def stage2(tmp_path_factory):
    return load_elsewhere(STAGE2, tmp_path_factory)


@pytest.mark.parametrize("path,variant", [(STAGE1, "rigid"), (STAGE2, "flex"),
                                          (G2354_RIGID, "rigid"), (G2354_FLEX, "flex")])
def test_each_ships_with_its_config(path, variant):
    policy = NumpyPolicy.load(CHECKOUT / path)
    saved = json.loads((CHECKOUT / path.replace(".npz", ".config.json")).read_text())
    assert policy.meta["config"] == saved and policy.meta["variant"] == variant
    assert saved["env"]["joint_pos_weights"] == HIP_WEIGHTED_5
    assert policy.critic_layers and policy.lr_scale is not None  # a warm start reads both


def walks_in_mujoco_c(policy, variant, model_dir, flex_edges=None, speed=1.25):
    """4 worlds, seed 0, 10 s in MuJoCo C: at most one falls, the speed within 0.15 m/s of the
    clip's (the shipped clip's 1.25 m/s unless said)."""
    out = evaluate_policy(policy, variant, worlds=4, steps=500, seed=0, model_dir=model_dir,
                          impl="c", flex_edges=flex_edges)
    assert out["impl"] == "c"
    assert out["eval/fall_rate"] <= 0.25, out
    assert abs(out["eval/forward_speed"] - speed) <= 0.15, out
    return out


def test_stage1_walks_the_rigid_feet(stage1, model_dir):
    """Stage 1 recipe: three PPO runs on one H100 (84.5 M control steps), its floor phase on a
    CPU (1.54 M), its stance phase on one H100 (0.75 M), then its vertical-force phase on a CPU
    (1.92 M). MuJoCo C 4.2, 4 worlds, seed 0: 4 of 4 walk 10 s of the floor clip at 1.24 m/s,
    3.16 deg over hip, knee and ankle (64 worlds: 3.16 deg, docs/results.md)."""
    assert stage1.meta["init_env_steps"] == 86_827_008  # the recipe's first five runs
    assert stage1.meta["env_steps"] == 1_916_928
    env = stage1.meta["config"]["env"]
    assert (env["clip"], env["weights"]["stance"], env["weights"]["grf"]) == (
        "models/clips/opensim_walk_cycle_floor.npz", 150.0, 50.0)
    out = walks_in_mujoco_c(stage1, "rigid", model_dir)
    assert out["eval/target_rmse_deg"] < 3.6, out


def test_stage2_walks_the_deformable_feet(stage2, model_dir):
    """Stage 2 recipe from that stage 1: on one H100 (7.86 M control steps) on the floor clip
    with the softer contact and the vertical-force term, then (0.29 M, one H100) on the softest
    sole with the 3 cm contact band, the stance term and the vertical-force term at 100, then
    (4.72 M, one H200) with the landing term and the sharper forward-velocity term beside them.
    MuJoCo C 4.2, 4 worlds, seed 0: 4 of 4 walk 10 s at 1.26 m/s, 3.28 deg (64 worlds:
    3.21 deg, docs/results.md)."""
    assert stage2.meta["init_env_steps"] == 96_899_072  # stage 1's six runs, stage 2's first two
    assert stage2.meta["env_steps"] == 4_718_592
    env = stage2.meta["config"]["env"]
    assert (env["clip"], env["foot"], env["weights"]["stance"], env["weights"]["grf"]) == (
        "models/clips/opensim_walk_cycle_floor_flex.npz",
        SOFTEST_SOLE, 150.0, 100.0)
    assert (env["weights"]["landing"], env["weights"]["forward_vel"],
            env["forward_vel_scale"]) == (100.0, 20.0, 25.0)
    out = walks_in_mujoco_c(stage2, "flex", model_dir)
    assert out["flex_edges"] == "linear"  # the foot it trained on
    assert out["eval/target_rmse_deg"] < 3.6, out


def test_stage2_walks_the_foot_built_with_spatial_edges(stage2, model_dir):
    """The same policy on the foot whose edges are spatial tendons under equality constraints
    (`--flex-edges equality`): the two constructions are the same foot, so it still walks."""
    out = walks_in_mujoco_c(stage2, "flex", model_dir, flex_edges="equality")
    assert out["flex_edges"] == "equality"
    assert out["eval/target_rmse_deg"] < 3.6, out


@pytest.mark.parametrize("path,variant,clip,foot,weights", [
    (G2354_RIGID, "rigid", "models/clips/gait2354_cycle_floor.npz", [],
     {"stance": 150.0, "grf": 50.0, "landing": 0.0}),
    (G2354_FLEX, "flex", "models/clips/gait2354_cycle_floor_flex.npz", SOFTEST_SOLE,
     {"stance": 150.0, "grf": 100.0, "landing": 100.0})])
def test_the_gait2354_pair_walks_its_own_clip(path, variant, clip, foot, weights, model_dir):
    """The Gait2354 pair (docs/results.md): each tracks its floor clip at the trial's 1.02 m/s,
    the flex policy on the softest sole it was last trained on; both last trained with the
    stance and vertical-force terms, the flex one with the landing term too."""
    policy = NumpyPolicy.load(CHECKOUT / path)
    env = policy.meta["config"]["env"]
    assert (env["clip"], env["foot"], env["target_speed"]) == (clip, foot, 1.02)
    assert {k: env["weights"][k] for k in weights} == weights
    out = walks_in_mujoco_c(policy, variant, model_dir, speed=1.02)
    assert out["eval/target_rmse_deg"] < 5.0, out


@pytest.mark.skipif(not G2354_PLATES.is_file(), reason=f"no Gait2354 plates at {G2354_PLATES}")
@pytest.mark.parametrize("rigid_path,flex_path,min_corr,max_impact", [
    # the recommended pair on its own clip (the Gait2354 plates are another trial's): here
    # correlation 0.96 flex, 0.89 rigid, impact 0.63 / 0.94 BW; 12 episodes of 10 s in
    # docs/results.md: 0.968 / 0.843, 0.59 / 1.02
    (STAGE1, STAGE2, 0.90, 1.0),
    # the Gait2354 pair, on the trial's own clip: here 0.98 / 0.96, 0.59 / 0.77 BW; 12 episodes:
    # 0.980 / 0.959, 0.61 / 0.75
    (G2354_RIGID, G2354_FLEX, 0.90, 1.0)], ids=["recommended", "gait2354"])
def test_each_pair_loads_the_ground_as_documented(rigid_path, flex_path, min_corr, max_impact,
                                                  tmp_path, model_dir):
    """Two 6 s episodes of each foot in MuJoCo C against the Gait2354 plates: the deformable
    foot's stance curve follows the plates with no impact spike, the largest force of an
    episode is at most 1.75 BW on average (here 1.47 and 1.35), and its early heel force stays
    below rigid's (the paper's contrast; here 392 against 523 N and 311 against 432). Two
    episodes do not tell the peak forces apart reliably (here 870 against 926 N and 798 against
    903, within the episodes' spread), so the peak-GRF contrast is left to the 12-episode
    analysis. Trained with the stance and vertical-force
    terms, the rigid foot's curve follows the plates as closely, so it is not the bound."""
    from mjxfoot.analysis.analyze import analyze

    out = analyze(f"rigid={rigid_path},flex={flex_path}", ["rigid", "flex"], str(tmp_path),
                  episodes=2, steps=300, engine="c", mot=str(G2354_PLATES),
                  model_dir=model_dir)
    flex = out["human"]["flex"]
    assert flex["stance_correlation"] >= min_corr, out["human"]
    assert flex["impact_bw_sim"] <= max_impact, out["human"]
    assert out["flex"]["peak_grf_bw"]["mean"] <= 1.75, out["flex"]["peak_grf_bw"]
    assert (out["flex"]["heel_force_early_N"]["mean"]
            < out["rigid"]["heel_force_early_N"]["mean"])
