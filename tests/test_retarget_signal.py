import numpy as np
import pytest

from mjxfoot.retarget import signal as sig
from mjxfoot.retarget.sources import InputFormatError, read_trc

TRC = """PathFileType\t4\t(X/Y/Z)\tsmall.trc
DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames
100.0\t100.0\t3\t2\tmm\t100.0\t1\t3
Frame#\tTime\tR.Heel\t\t\tR.Toe\t\t
\t\tX1\tY1\tZ1\tX2\tY2\tZ2

1\t0.00\t100.0\t50.0\t-20.0\t300.0\t40.0\t-25.0
2\t0.01\t110.0\t51.0\t-20.0\t310.0\t41.0\t-25.0
3\t0.02\t120.0\t52.0\t-20.0\t\t\t
"""


def test_trc_units_axes_and_gaps(tmp_path):
    path = tmp_path / "small.trc"
    path.write_text(TRC)
    t = read_trc(path)
    assert t.names == ("R.Heel", "R.Toe") and t.fps == 100.0 and t.positions.shape == (3, 2, 3)
    # OpenSim (x fwd, y up, z right) mm -> MuJoCo (x fwd, y left, z up) m
    np.testing.assert_allclose(t.positions[0, 0], [0.1, 0.02, 0.05])
    assert np.isnan(t.positions[2, 1]).all()  # a gap stays a gap


def test_trc_bad_header(tmp_path):
    path = tmp_path / "bad.trc"
    path.write_text("PathFileType\t4\nnothing here\n")
    with pytest.raises(InputFormatError, match="bad.trc"):
        read_trc(path)


def test_velocity_filter_resample():
    t = np.arange(200) / 100.0
    x = np.sin(2 * np.pi * t)[:, None]
    np.testing.assert_allclose(sig.velocities(x, 100.0)[50:150, 0],
                               2 * np.pi * np.cos(2 * np.pi * t[50:150]), atol=5e-3)
    noisy = x + 0.05 * np.random.default_rng(0).standard_normal(x.shape)
    smooth = sig.lowpass(noisy, 100.0, cutoff=4.0)
    assert np.abs(smooth - x)[20:-20].max() < 0.04  # zero phase: no lag
    assert len(sig.resample(x, 100.0, 50.0)) == 100


def test_heel_strikes_and_loop_cut():
    height = np.array([0, 0, 1, 2, 1, 0, 0, 0, 1, 2, 1, 0, 0], float)
    np.testing.assert_array_equal(sig.heel_strikes(height), [5, 11])
    q = np.stack([np.arange(13.0), np.arange(13.0) * 0.1 + np.sin(np.arange(13.0))], axis=1)
    cyc = sig.cut_cycle(q, 5, 11, drift_columns=[0])
    assert cyc.shape == (6, 2)
    np.testing.assert_allclose(cyc[:, 0], np.arange(5.0, 11.0))  # forward travel kept
    # the other column's end-to-start jump is spread over the cycle, so it loops
    ramp = np.arange(6) / 6 * (q[11, 1] - q[5, 1])
    np.testing.assert_allclose(cyc[:, 1], q[5:11, 1] - ramp)
