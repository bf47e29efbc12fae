"""The clips under models/clips load against the model and match their sources."""

from pathlib import Path

import numpy as np
import pytest

from mjxfoot.paths import SHARED_DATA as SHARED
from mjxfoot.retarget.clip import load_clip
from mjxfoot.retarget.markers import _marker_speed
from mjxfoot.retarget.sources import read_trc

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
CLIPS = ROOT / "models" / "clips"


@pytest.fixture(scope="module")
def joint_names(built):
    m = built["rigid"].model
    return [m.joint(j).name for j in range(m.njnt)]


def _speed(clip, loop):
    x = clip.column("pelvis_tx")
    step = x[-1] - x[-2] if loop else 0.0
    return (x[-1] - x[0] + step) / (clip.duration + (1 / clip.fps if loop else 0.0))


@pytest.mark.parametrize("name", ["msgym_walk", "opensim_walk", "opensim_walk_cycle",
                                  "rigid_policy", "rigid_kq2_policy", "gait2354_cycle",
                                  "gait2354_cycle_floor", "gait2354_cycle_floor_flex",
                                  "opensim_walk_cycle_floor", "opensim_walk_cycle_floor_flex"])
def test_clip_loads_and_is_in_range(built, joint_names, name):
    clip = load_clip(CLIPS / f"{name}.npz", joint_names)
    m = built["rigid"].model
    limited = m.jnt_limited.astype(bool)
    assert np.all(clip.qpos[:, limited] >= m.jnt_range[limited, 0] - 1e-9)
    assert np.all(clip.qpos[:, limited] <= m.jnt_range[limited, 1] + 1e-9)
    assert clip.source


@pytest.mark.skipif(not (SHARED / "opensim_walk/markers_walk.trc").exists(),
                    reason="OpenSim walk markers not in ../shared")
def test_opensim_clip_speed_matches_markers(joint_names):
    markers = _marker_speed(read_trc(SHARED / "opensim_walk/markers_walk.trc"))
    clip = load_clip(CLIPS / "opensim_walk.npz", joint_names)
    assert abs(_speed(clip, loop=False) / markers - 1) < 0.05


@pytest.mark.skipif(not (SHARED / "msgym_walking_gait.npz").exists(),
                    reason="msgym gait not in ../shared")
def test_msgym_clip_speed_matches_source(joint_names):
    with np.load(SHARED / "msgym_walking_gait.npz") as z:
        source = float(z["velocity"])
    clip = load_clip(CLIPS / "msgym_walk.npz", joint_names)
    assert abs(_speed(clip, loop=True) / source - 1) < 0.05
    # a loop: the last frame leads into the first (no jump beyond one frame's motion)
    jump = np.abs(clip.qpos[0] - clip.qpos[-1])
    jump[joint_names.index("pelvis_tx")] = 0
    assert jump.max() < 5 * np.abs(np.diff(clip.qpos, axis=0)).max()


@pytest.mark.skipif(not (SHARED / "opensim_gait2354/subject01_walk1_ik.mot").exists(),
                    reason="the Gait2354 trial not in ../shared")
def test_gait2354_clip_is_its_inverse_kinematics_on_a_moving_floor(joint_names):
    from mjxfoot.retarget.sources import read_storage

    names, data, _ = read_storage(SHARED / "opensim_gait2354/subject01_walk1_ik.mot")
    clip = load_clip(CLIPS / "gait2354_cycle.npz", joint_names)
    for joint, sign in (("hip_flexion_r", 1), ("knee_angle_r", -1), ("ankle_angle_r", 1)):
        source = sign * data[:, names.index(joint)]
        ours = np.rad2deg(clip.column(joint))
        assert abs(ours.max() - source.max()) < 3 and abs(ours.min() - source.min()) < 3, joint
    assert abs(_speed(clip, loop=True) - 1.03) < 0.03  # the belt's, from the stance feet
