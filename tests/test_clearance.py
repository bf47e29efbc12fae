"""Swing-foot clearance of a clip (`mjxfoot/retarget/clearance.py`)."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from mjxfoot.retarget import clearance as cl
from mjxfoot.retarget.clip import load_clip

CLIPS = Path(__file__).resolve().parents[1] / "models" / "clips"


def test_swings_wrap_a_loop_and_drop_flickers_and_cut_runs():
    fps = 100.0
    h = np.zeros(100)
    h[80:] = h[:20] = 0.03  # one 40-frame swing across a loop's seam
    h[50:55] = 0.01  # a 50 ms flicker of a rolling foot
    runs = cl.swings(h, fps, loop=True)
    assert len(runs) == 1 and len(runs[0]) == 40
    assert list(runs[0][:2]) == [80, 81] and runs[0][-1] == 19  # in time order
    assert cl.swings(h, fps, loop=False) == []  # an open clip: both halves cut by its ends
    assert cl.swings(np.zeros(100), fps, loop=True) == []


@pytest.fixture(scope="module")
def rigid(built):
    return built["rigid"].model


def test_clearance_ignores_grounding_and_rises_with_the_swing_leg(rigid):
    clip = load_clip(CLIPS / "opensim_walk_cycle.npz")
    base = cl.clearance(rigid, clip, loop=True)
    up = clip.qpos.copy()
    up[:, clip.joint_names.index("pelvis_ty")] += 0.05
    lifted = cl.clearance(rigid, dataclasses.replace(clip, qpos=up), loop=True)
    assert lifted == base  # a whole-clip height shift does not move a foot against the other
    swing = cl.swings(cl.swing_heights(rigid, clip)[:, 0], clip.fps, loop=True)[0]
    bent = clip.qpos.copy()
    bent[swing, clip.joint_names.index("hip_flexion_r")] += np.radians(10)  # thigh forward
    more = cl.clearance(rigid, dataclasses.replace(clip, qpos=bent), loop=True)
    assert more["r"]["mid_swing_min_mm"] > base["r"]["mid_swing_min_mm"] + 10
    assert more["l"] == base["l"]


def test_shipped_clips_swing_clearance(rigid):
    """The OpenSim cycle's swing feet pass within 1 cm of the floor on this model in mid-swing
    (docs/retargeting.md, 'Swing clearance'); msgym's and stage 1's own gait clear it."""
    report = {name: cl.clearance(rigid, load_clip(CLIPS / f"{name}.npz"), loop=True)
              for name in ("opensim_walk_cycle", "msgym_walk", "rigid_kq2_policy")}
    assert all(report["opensim_walk_cycle"][s]["mid_swing_min_mm"] < cl.SCUFF_MM for s in "rl")
    for name in ("msgym_walk", "rigid_kq2_policy"):
        assert min(report[name][s]["mid_swing_min_mm"] for s in "rl") > 15
    warnings = cl.scuff_warnings(report["opensim_walk_cycle"], "cycle.npz")
    assert len(warnings) == 2 and "right swing foot" in warnings[0] and "cycle.npz" in warnings[1]
    assert cl.scuff_warnings(report["msgym_walk"], "x") == []


def test_lift_holds_the_swing_foot_up_with_small_changes(rigid):
    clip = load_clip(CLIPS / "opensim_walk_cycle.npz")
    lifted, change = cl.lift(rigid, clip, 15.0, loop=True, edge=0.25)
    after = cl.clearance(rigid, lifted, loop=True)
    assert all(after[s]["mid_swing_min_mm"] >= 15.0 - 0.1 for s in "rl")
    moved = np.flatnonzero(np.abs(change).sum(axis=1))
    assert 0 < len(moved) < len(clip.qpos) // 2
    names = list(clip.joint_names)
    others = [i for i, n in enumerate(names)
              if not any(n == f"{g}_{s}" for g in ("hip_flexion", "knee_angle", "ankle_angle")
                         for s in "rl")]
    np.testing.assert_array_equal(lifted.qpos[:, others], clip.qpos[:, others])
    assert np.degrees(np.abs(change)).max() < 5.0  # a few degrees at most, where it scrapes
    same, none = cl.lift(rigid, clip, 0.0, loop=True, edge=0.25)  # already clear of 0 mm
    assert not none.any() and np.array_equal(same.qpos, clip.qpos)


def test_smooth_lift_stays_in_range_with_velocities_that_follow(rigid):
    clip = load_clip(CLIPS / "opensim_walk_cycle.npz")
    _, rough = cl.lift(rigid, clip, 15.0, loop=True, smooth=0.0)
    lifted, change = cl.lift(rigid, clip, 15.0, loop=True, smooth=300.0)
    after = cl.clearance(rigid, lifted, loop=True)
    assert all(after[s]["mid_swing_min_mm"] >= 15.0 - 0.1 for s in "rl")
    smooth, least = cl.change_summary(change, True), cl.change_summary(rough, True)
    assert smooth["largest_step_deg"] < 0.5 * least["largest_step_deg"]  # no kinks
    assert least["change_rms_deg"] < smooth["change_rms_deg"] < 2 * least["change_rms_deg"]
    cols = [clip.joint_names.index(f"{g}_{s}") for s in "rl"
            for g in ("hip_flexion", "knee_angle", "ankle_angle")]
    np.testing.assert_allclose(lifted.qpos[:, cols] - clip.qpos[:, cols], change, atol=1e-12)
    np.testing.assert_allclose(lifted.qvel[:, cols] - clip.qvel[:, cols],
                               (np.roll(change, -1, 0) - np.roll(change, 1, 0)) * clip.fps / 2,
                               atol=1e-9)
    for i in cols:  # the knee sits on its limit at full extension: the lift keeps it in range
        j = rigid.joint(clip.joint_names[i]).id
        if rigid.jnt_limited[j]:
            assert rigid.jnt_range[j, 0] - 1e-9 <= lifted.qpos[:, i].min()
            assert lifted.qpos[:, i].max() <= rigid.jnt_range[j, 1] + 1e-9


def test_lift_on_the_flex_foot_and_the_cli(built, tmp_path):
    from mjxfoot.cli import main
    from mjxfoot.errors import MjxfootError

    flex = built["flex"].model
    clip = load_clip(CLIPS / "opensim_walk_cycle.npz")
    spheres = cl.foot_geoms(flex, contact=True)
    assert [len(s) for s in spheres] == [67, 67]  # the vertex spheres that can touch the floor
    assert {flex.geom_bodyid[g] for g in spheres[0]}.isdisjoint(
        {flex.geom_bodyid[g] for g in spheres[1]})
    with pytest.raises(MjxfootError, match="native flex"):
        cl.foot_geoms(built["flex-native"].model, contact=True)
    out, report = tmp_path / "lifted.npz", tmp_path / "lift.json"
    assert main(["lift-clip", str(CLIPS / "opensim_walk_cycle.npz"), "--clip", str(out),
                 "--variant", "flex", "--mm", "10", "--out", str(report)]) == 0
    result = json.loads(report.read_text())
    assert all(result["swing_clearance"][s]["mid_swing_min_mm"] >= 10.0 - 0.1 for s in "rl")
    assert result["swing_clearance_before"]["r"]["mid_swing_min_mm"] < 10.0
    assert 0 < result["change_rms_deg"] < 1.5
    lifted = load_clip(out)
    assert lifted.joint_names == clip.joint_names and "lift-clip" in lifted.source
    assert cl.clearance(flex, lifted, loop=True, contact=True) == result["swing_clearance"]
    assert main(["lift-clip", str(CLIPS / "opensim_walk_cycle.npz"), "--clip",
                 str(tmp_path / "high.npz"), "--mm", "1000"]) == 2  # out of the joints' reach
    assert not (tmp_path / "high.npz").exists()


def test_shipped_lifted_own_clip_clears_the_flex_foot(built):
    """Stage 1's own kinematics drag the deformable foot's left toes (0 mm in mid-swing); the
    lifted clip that ships holds both feet 15 mm up at under 1 deg RMS (docs/results.md)."""
    flex = built["flex"].model
    own = cl.clearance(flex, load_clip(CLIPS / "rigid_kq2_policy.npz"), loop=True, contact=True)
    lifted = load_clip(CLIPS / "rigid_kq2_policy_lift15_flex.npz")
    after = cl.clearance(flex, lifted, loop=True, contact=True)
    report = json.loads((CLIPS / "rigid_kq2_policy_lift15_flex.report.json").read_text())
    assert own["l"]["mid_swing_min_mm"] < 1.0
    assert all(after[s]["mid_swing_min_mm"] >= 15.0 - 0.1 for s in "rl")
    assert after == report["swing_clearance"] and report["change_rms_deg"] < 1.0


def test_the_policy_clip_report_warns_for_the_flex_foot():
    """`mjxfoot policy-clip` reports both feet's clearance; stage 1's own gait (the shipped
    `rigid_policy` report, by that command) clears the rigid foot and scrapes the flex one."""
    report = json.loads((CLIPS / "rigid_policy.report.json").read_text())
    assert report["swing_clearance_flex"]["l"]["mid_swing_min_mm"] < 1.0
    assert report["swing_clearance_flex"]["r"]["mid_swing_min_mm"] > 15.0
    lines = cl.scuff_warnings(report["swing_clearance_flex"], "own.npz on the flex foot")
    assert len(lines) == 1 and "left swing foot" in lines[0] and "lift-clip" in lines[0]
