"""Stance contact of a clip against force plates (`mjxfoot/retarget/stance.py`)."""

import json
from pathlib import Path

import numpy as np
import pytest

from mjxfoot import constants as c
from mjxfoot.paths import SHARED_DATA
from mjxfoot.retarget import clearance as cl
from mjxfoot.retarget import signal as sig
from mjxfoot.retarget import stance as st
from mjxfoot.retarget.clip import load_clip

ROOT = Path(__file__).resolve().parents[1]
CLIP = ROOT / "models" / "clips" / "gait2354_cycle.npz"
GAIT2354 = SHARED_DATA / "opensim_gait2354"
PLATES = GAIT2354 / "subject01_walk1_grf.mot"
START_S = 0.52  # the cycle's first frame: the IK's 0.50 s plus frame 2 (its report)
needs_gait2354 = pytest.mark.skipif(not GAIT2354.is_dir(),
                                    reason=f"the Gait2354 trial is not at {GAIT2354}")


def test_segments_widen_merge_and_wrap():
    need = np.zeros(100, bool)
    need[[10, 11, 14]] = True  # 2 apart: one segment
    need[60] = True
    segs = st.segments(need, 3, loop=True)
    assert [(s[0], s[-1]) for s in segs] == [(7, 17), (57, 63)]
    wrap = np.zeros(100, bool)
    wrap[[0, 99]] = True
    (seg,) = st.segments(wrap, 2, loop=True)
    assert list(seg) == [97, 98, 99, 0, 1, 2]  # in time order across the seam
    (seg,) = st.segments(wrap[:50], 2, loop=False)
    assert list(seg) == [0, 1, 2]  # an open clip stops at its ends
    assert st.segments(np.zeros(10, bool), 2, loop=True) == []


def test_plate_stance_takes_the_nearest_sample_and_refuses_another_span():
    time = np.arange(0, 2, 0.006)
    on = {"r": time < 1.0, "l": time >= 0.5}
    mask = st.plate_stance(time, on, 0.2, 100, 100.0)  # 0.20-1.19 s
    t = 0.2 + np.arange(100) / 100
    assert np.array_equal(mask[:, 0], t < 1.0 - 1e-9) and mask.shape == (100, 2)
    assert mask[29, 1] == (t[29] >= 0.5 - 0.003)
    with pytest.raises(ValueError, match="span"):
        st.plate_stance(time, on, 1.5, 100, 100.0)


@pytest.fixture(scope="module")
def rigid(built):
    return built["rigid"].model


@pytest.fixture(scope="module")
def plate_mask():
    from mjxfoot.analysis.events import gait_events
    from mjxfoot.analysis.human import body_weight_from_plates, load_force_plates

    plates = load_force_plates(PLATES)
    weight = body_weight_from_plates(plates)
    on = {s: gait_events(plates.vertical[s], plates.dt, weight).stance for s in "rl"}
    return st.plate_stance(plates.time, on, START_S, len(load_clip(CLIP).qpos), 100.0)


@pytest.fixture(scope="module")
def plate_force():
    from mjxfoot.analysis.human import body_weight_from_plates, load_force_plates

    plates = load_force_plates(PLATES)
    return st.plate_force(plates.time, plates.vertical, body_weight_from_plates(plates), START_S,
                          len(load_clip(CLIP).qpos), 100.0)


@needs_gait2354
def test_touch_puts_the_feet_on_the_floor_when_the_plates_do(rigid, plate_mask, plate_force):
    """The Gait2354 cycle on the rigid foot: 2 % double support before, the plates' 25 % after,
    each plate stance frame's foot on the floor at the clip's own root height (lowered by
    `root_offset`), so that grounding frame by frame leaves the root as it is and the centre of
    mass's implied force follows the plates (docs/retargeting.md, 'Stance contact')."""
    clip = load_clip(CLIP, [rigid.joint(j).name for j in range(rigid.njnt)])
    plates, before = st.mask_shares(plate_mask), st.contact_shares(rigid, clip)
    assert before["double"] < 0.05 and before["r"] < plates["r"] - 0.1
    offset = st.root_offset(rigid, clip, plate_mask)
    assert -0.02 < offset < -0.01  # the clip floats its stance feet about 14 mm on average
    touched, change = st.touch(rigid, clip, plate_mask, loop=True, clear_mm=15.0, offset=offset)
    after = st.contact_shares(rigid, touched)
    for key in ("r", "l", "double"):
        assert abs(after[key] - plates[key]) <= 0.002, (key, after, plates)
    low = st.floor_heights(rigid, touched)
    assert (low[plate_mask] <= st.TOUCH_MM / 1000 + 1e-5).all() and low.min() > -1e-5
    grf = [np.corrcoef(st.implied_grf(rigid, x, True), plate_force)[0, 1] for x in (clip, touched)]
    assert grf[0] < 0.88 and grf[1] > 0.94, grf
    size = cl.change_summary(change, loop=True)
    assert 0.3 < size["change_rms_deg"] < 2.0 and size["largest_step_deg"] < 1.0
    moved = [clip.joint_names.index(f"{g}_{s}") for s in c.SIDES for g in c.GAIT_JOINTS]
    height = clip.joint_names.index(c.HEIGHT_JOINT)
    rest = np.setdiff1d(np.arange(len(clip.joint_names)), [*moved, height])
    assert np.array_equal(touched.qpos[:, rest], clip.qpos[:, rest])
    assert np.allclose(touched.qpos[:, height], clip.qpos[:, height] + offset)
    assert np.allclose(touched.qpos[:, moved] - clip.qpos[:, moved], change)
    assert not np.allclose(touched.qvel[:, moved], clip.qvel[:, moved])
    assert cl.clearance(rigid, touched, loop=True)["r"]["mid_swing_min_mm"] > 14.0


@needs_gait2354
def test_touch_with_no_stance_off_the_floor_changes_nothing(rigid):
    clip = load_clip(CLIP, [rigid.joint(j).name for j in range(rigid.njnt)])
    no = np.zeros((len(clip.qpos), 2), bool)
    touched, change = st.touch(rigid, clip, no, loop=True, offset=0.05)  # 5 cm up: in the air
    height = clip.joint_names.index(c.HEIGHT_JOINT)
    assert not change.any() and np.allclose(touched.qpos[:, height], clip.qpos[:, height] + 0.05)
    with pytest.raises(ValueError, match="one .right, left. row per clip frame"):
        st.touch(rigid, clip, np.zeros((3, 2), bool), loop=True)


@needs_gait2354
def test_kinematic_stance_finds_the_plates_events(rigid, plate_mask):
    """Zeni et al.'s coordinate method on the Gait2354 cycle: each heel strike and toe-off
    within 3 frames (30 ms) of the plates' (they report 1-2 frames at 60 Hz on markers)."""
    clip = load_clip(CLIP, [rigid.joint(j).name for j in range(rigid.njnt)])
    mask = st.kinematic_stance(rigid, clip, loop=True)
    for j in range(2):
        for m in (mask, plate_mask):
            assert len(sig.runs(m[:, j], loop=True)) == 1  # one stance a foot a cycle
        starts = [np.flatnonzero(np.diff(np.r_[m[-1, j], m[:, j]].astype(int)) == e)[0]
                  for m in (mask, plate_mask) for e in (1, -1)]
        assert abs(starts[0] - starts[2]) <= 3 and abs(starts[1] - starts[3]) <= 3, starts
    assert (mask == plate_mask).mean() > 0.95


@needs_gait2354
def test_touch_clip_cli_writes_the_clip_and_names_a_wrong_start(model_dir, tmp_path, capsys):
    from mjxfoot.cli import main

    out, report = tmp_path / "touched.npz", tmp_path / "touch.json"
    argv = ["touch-clip", str(CLIP), "--mot", str(PLATES), "--start-s", str(START_S)]
    assert main([*argv, "--clip", str(out), "--out", str(report)]) == 0
    result = json.loads(report.read_text())
    assert result["on_floor"]["double"] > 0.2 > result["on_floor_before"]["double"]
    assert result["implied_grf_corr"] > 0.94 > result["implied_grf_corr_before"]
    assert result["stance"] == "plates" and "touch-clip" in load_clip(out).source
    assert main(["touch-clip", str(CLIP), "--clip", str(out), "--out", str(report)]) == 0
    result = json.loads(report.read_text())  # no plates: the kinematic stance
    assert result["stance"] == "kinematic" and "implied_grf_corr" not in result
    assert result["on_floor"]["double"] > 0.2 and result["grounding_mm"] <= 0.5
    capsys.readouterr()
    bad = ["touch-clip", str(CLIP), "--mot", str(PLATES), "--start-s", "50",
           "--clip", str(tmp_path / "late.npz")]
    assert main(bad) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--start-s 50.0" in err[0] and "first frame" in err[0]
    assert not (tmp_path / "late.npz").exists()


@pytest.mark.parametrize("name", ["gait2354_cycle_floor", "gait2354_cycle_floor_flex",
                                  "opensim_walk_cycle_floor", "opensim_walk_cycle_floor_flex"])
def test_the_shipped_floor_clips_hold_their_reports(built, name):
    """`models/clips/*_floor{,_flex}.npz`, made by the commands in their reports: each foot is on
    the floor as often as the stance mask's (the Gait2354 plates', or the OpenSim walk's
    kinematic one) and 15 mm up in its swings, the env's frame-by-frame grounding moves the root
    by at most 0.5 mm, and the implied vertical force stays in a walking person's range."""
    variant = "flex" if name.endswith("_flex") else "rigid"
    report = json.loads((CLIP.parent / f"{name}.report.json").read_text())
    model = built[variant].model
    clip = load_clip(CLIP.parent / f"{name}.npz", [model.joint(j).name for j in range(model.njnt)])
    assert st.contact_shares(model, clip, variant == "flex") == report["on_floor"]
    for key in ("r", "l", "double"):
        assert abs(report["on_floor"][key] - report["on_floor_mask"][key]) <= 0.002
    assert min(report["mask_swing_min_mm"].values()) >= 15.0 - st.TOUCH_MM - 0.1
    heights = st.floor_heights(model, clip, variant == "flex")
    low = heights.min(axis=1)
    assert np.abs(low).max() * 1000 <= report["grounding_mm"] + 0.05 <= 0.55
    grf = st.implied_grf(model, clip, loop=True, contact=variant == "flex", heights=heights)
    assert [round(float(grf.min()), 2), round(float(grf.max()), 2)] == report["implied_grf_bw"]
    assert 0.65 < grf.min() and grf.max() < 1.35  # the plates: 0.80-1.30 BW
    assert report["implied_grf_bw_before"][1] > 1.35 or report["implied_grf_corr_before"] < 0.9
    if report["stance"] == "plates":
        assert report["implied_grf_corr"] > 0.94 > report["implied_grf_corr_before"]
    assert report["on_floor_before"]["double"] < 0.05 and "touch-clip" in clip.source


def test_mid_swings_leave_each_swing_s_ends_free():
    stance = np.ones(40, bool)
    stance[10:30] = False  # a 20-frame swing
    mid = st.mid_swings(stance, 0.1, loop=True)
    assert np.flatnonzero(mid).tolist() == list(range(12, 28))
    assert not st.mid_swings(np.ones(40, bool), 0.1, loop=True).any()


@pytest.mark.parametrize("flags", [["--mm", "-3"], ["--edge", "0.5"],
                                   ["--root-offset-mm", "nan"], ["--start-s", "0.5"]])
def test_touch_clip_refuses_bad_flags_in_one_line(flags, tmp_path, capsys):
    """A bad height, edge or root offset, or --start-s without --mot: one line naming it, exit
    status 2, before anything is read or built."""
    from mjxfoot.cli import main

    assert main(["touch-clip", str(tmp_path / "none.npz"), "--clip", str(tmp_path / "x.npz"),
                 *flags]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and flags[0] in err[0] and "none.npz" not in err[0], err
