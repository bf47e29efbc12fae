import numpy as np
import pytest

from mjxfoot.retarget.clip import Clip, ClipFormatError, load_clip, save_clip

NAMES = ("pelvis_tx", "knee_angle_r")


def _clip(**kw):
    base = dict(qpos=np.zeros((5, 2)), qvel=np.zeros((5, 2)), joint_names=NAMES, fps=100.0,
                source="test")
    return Clip(**{**base, **kw})


def _write(tmp_path, **arrays):
    base = dict(qpos=np.zeros((5, 2)), qvel=np.zeros((5, 2)), joint_names=np.array(NAMES),
                fps=np.float64(100.0), source=np.array("test"))
    base.update(arrays)
    base = {k: v for k, v in base.items() if v is not None}
    path = tmp_path / "c.npz"
    np.savez(path, **base)
    return path


def test_round_trip(tmp_path):
    clip = _clip(qpos=np.arange(10.0).reshape(5, 2), site_pos=np.ones((5, 1, 3)),
                 site_names=("R.Heel",))
    back = load_clip(save_clip(clip, tmp_path / "x.npz"), joint_names=list(NAMES))
    np.testing.assert_array_equal(back.qpos, clip.qpos)
    assert back.joint_names == NAMES and back.site_names == ("R.Heel",) and back.fps == 100.0
    assert not list(tmp_path.glob("*.tmp*"))  # the atomic write leaves no temporary file


@pytest.mark.parametrize("arrays, message", [
    (dict(qvel=None), r"missing key\(s\) \['qvel'\]"),
    (dict(qvel=np.zeros((5, 3))), "qvel has shape"),
    (dict(qpos=np.full((5, 2), np.nan)), "not finite at frame 0, joint 'pelvis_tx'"),
    (dict(fps=np.float64(60.0)), "fps is 60"),
    (dict(joint_names=np.array(["pelvis_tx"])), "1 joint_names for 2"),
    (dict(site_pos=np.zeros((4, 1, 3)), site_names=np.array(["a"])), "site_pos has shape"),
])
def test_bad_clips_say_what_is_wrong(tmp_path, arrays, message):
    with pytest.raises(ClipFormatError, match=message):
        load_clip(_write(tmp_path, **arrays))


def test_unknown_joint_and_unreadable(tmp_path):
    with pytest.raises(ClipFormatError, match="unknown joint"):
        load_clip(_write(tmp_path), joint_names=["pelvis_tx"])
    bad = tmp_path / "bad.npz"
    bad.write_text("not a zip")
    with pytest.raises(ClipFormatError, match="not a readable"):
        load_clip(bad)
    with pytest.raises(ClipFormatError, match="not found"):
        load_clip(tmp_path / "absent.npz")
