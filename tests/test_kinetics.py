"""Kinetics against force plates: the impact and distinct-contact measures on scripted
sequences, the stance-curve targets, the paper's contrasts, and the Gait2354 trial's data."""

from pathlib import Path

import numpy as np
import pytest

from mjxfoot.analysis import events, human, loading
from mjxfoot.analysis.report import contrasts
from mjxfoot.paths import SHARED_DATA
from mjxfoot.retarget.sources import InputFormatError, read_storage

GAIT2354 = SHARED_DATA / "opensim_gait2354"
needs_gait2354 = pytest.mark.skipif(not GAIT2354.is_dir(),
                                    reason=f"the Gait2354 trial is not at {GAIT2354}")


def _m_curve(n: int, spike: float | None = None) -> np.ndarray:
    """A stance of n samples in body weights: first peak 1.1 at 25 %, valley 0.75, second peak
    1.2 at 75 %; `spike`: an impact of that height at 3 % of stance."""
    s = np.linspace(0, 1, n)
    f = np.interp(s, [0, 0.25, 0.5, 0.75, 1.0], [0.05, 1.1, 0.75, 1.2, 0.05])
    if spike is not None:
        f = f + (spike - f[int(0.03 * n)]) * np.exp(-0.5 * ((s - 0.03) / 0.008) ** 2)
    return f


def test_impact_peak_sees_a_heel_spike_and_not_the_rise_to_the_first_peak():
    dt, bw, n = 0.004, 700.0, 190  # 0.76 s of stance
    for spike, expect in ((None, None), (1.6, 1.6)):
        force = np.concatenate([np.zeros(20), _m_curve(n, spike), np.zeros(20)]) * bw
        ev = events.gait_events(force, dt, bw)
        out = loading.stance_loads(force, dt, int(ev.heel_strikes[0]), int(ev.toe_offs[0]), bw)
        if expect is None:  # the smooth curve at 10 % of stance is still rising: 0.05 + 0.4 * 1.05
            assert out["impact_peak"] / bw == pytest.approx(0.47, abs=0.03)
            assert out["impact_peak"] < out["first_peak"]
        else:
            assert out["impact_peak"] / bw == pytest.approx(expect, rel=0.02)


def test_distinct_points_count_every_element_loaded_within_the_stance_only():
    force = np.zeros((100, 6))
    force[10:30, 0] = 50.0  # heel, early stance
    force[25:60, 1] = 80.0  # midfoot
    force[55:80, 2] = 120.0  # toe, push-off
    force[40, 3] = 0.5  # under the threshold: not loaded
    force[90:95, 4] = 200.0  # after toe-off: another stance's
    assert loading.distinct_points(force, 10, 80, threshold=1.0) == 3
    assert loading.distinct_points(force, 10, 100, threshold=1.0) == 4
    assert loading.distinct_points(force, 10, 80, threshold=100.0) == 1
    assert loading.distinct_points(force, 50, 50, threshold=1.0) == 0


def _stances(curves) -> dict:
    return {"curves": np.array(curves), "stance_fraction": np.full(len(curves), 0.62)}


def test_targets_hold_against_the_plates_themselves_and_name_what_misses():
    person = _stances([_m_curve(101) for _ in range(4)])
    same = human.check_targets(human.compare_stance(person, person))
    assert set(same) == set(human.TARGETS) and all(t["met"] for t in same.values())
    stiff = _stances([_m_curve(101, spike=1.5) for _ in range(4)])
    stiff["stance_fraction"] = stiff["stance_fraction"] - 0.08  # leaves the ground early
    out = human.compare_stance(stiff, person)
    met = {k: t["met"] for k, t in human.check_targets(out).items()}
    assert not met["impact (0-10 % of stance) <= 1.3 BW"]
    assert not met["stance fraction within 0.03"]
    # the spike is the impact's, not weight acceptance's: the three features still hold
    assert met["first peak within 10 %"] and met["valley within 10 %"]
    assert met["second peak within 10 %"]
    assert out["stance_fraction_diff"] == pytest.approx(-0.08)
    assert out["impact_bw_sim"] == pytest.approx(1.5, rel=0.02)
    assert out["first_peak_error"] == pytest.approx(0.0, abs=1e-9)


def test_contrasts_need_the_paper_direction_beyond_two_standard_errors():
    def stat(mean, se):
        return {"mean": mean, "se": se, "n": 12, "over": "episodes"}

    metrics = {"rigid": {"peak_grf_N": stat(1116, 20), "acceleration_cv": stat(0.25, 0.01)},
               "flex": {"peak_grf_N": stat(876, 20), "acceleration_cv": stat(0.24, 0.01)}}
    rows = {r["metric"]: r for r in contrasts(metrics, "flex")}
    assert set(rows) == {"peak_grf_N", "acceleration_cv"}
    assert rows["peak_grf_N"]["holds"] and rows["peak_grf_N"]["diff"] == -240
    assert rows["peak_grf_N"]["se"] == pytest.approx(np.hypot(20, 20))
    assert not rows["acceleration_cv"]["holds"]  # lower, but within two SEs
    metrics["flex"]["peak_grf_N"] = stat(1463, 20)  # the wrong way
    assert not {r["metric"]: r for r in contrasts(metrics, "flex")}["peak_grf_N"]["holds"]


def test_storage_tables_refuse_gaps_and_cut_files(tmp_path):
    path = tmp_path / "ik.mot"
    path.write_text("Coordinates\ninDegrees=yes\nendheader\ntime\tknee_angle_r\n0\t1\n0.01\tnan\n")
    with pytest.raises(InputFormatError, match="knee_angle_r is not a number at time row 2"):
        read_storage(path)
    path.write_text("Coordinates\nendheader\n")
    with pytest.raises(InputFormatError, match="cut off"):
        read_storage(path)


@needs_gait2354
def test_gait2354_plates_hold_twelve_right_stances_of_the_documented_length():
    plates = human.load_force_plates(GAIT2354 / "subject01_walk1_grf.mot")
    bw = human.body_weight_from_plates(plates)
    # walking at a steady speed, the plates' mean force over whole cycles is the body weight
    assert bw == pytest.approx(714, abs=3)
    ev = events.gait_events(plates.vertical["r"], plates.dt, bw)
    strikes, offs = ev.heel_strikes, ev.toe_offs
    stances = [(a, offs[offs > a][0]) for a in strikes if (offs > a).any()]
    durations = np.array([(b - a) * plates.dt for a, b in stances])
    # at the 5 % BW stance threshold 0.73-0.78 s (a 20 N threshold: 0.75-0.80 s)
    assert len(durations) == 12, durations
    assert durations.min() >= 0.72 and durations.max() <= 0.79, durations
    assert np.median(durations) == pytest.approx(0.767, abs=0.01)
    curves = human.stance_curves(plates.vertical["r"], plates.dt, bw)
    assert curves["stance_fraction"].mean() == pytest.approx(0.635, abs=0.01)


@needs_gait2354
def test_gait2354_inverse_kinematics_becomes_a_treadmill_clip(model_dir):
    from mjxfoot.retarget import pipeline as pl

    ik = GAIT2354 / "subject01_walk1_ik.mot"
    with pytest.raises(InputFormatError, match="--convention gait2354"):
        pl.retarget_mot(ik, model_dir=model_dir)  # its knee flexes negative
    with pytest.raises(InputFormatError, match="pass --treadmill"):
        pl.retarget_mot(ik, model_dir=model_dir, convention="gait2354")
    clip, report = pl.retarget_mot(ik, pl.Processing(treadmill=True), model_dir, "gait2354")
    assert len(clip.qpos) == 351 and report["cycles_found"] == 2
    assert report["treadmill_speed_mps"] == pytest.approx(1.03, abs=0.03)
    assert report["mean_forward_speed_mps"] == pytest.approx(report["treadmill_speed_mps"],
                                                             abs=0.02)
    assert abs(report["stance_foot_speed_mps"]) < 0.03  # the stance foot now stays put
    assert report["start_s"] == pytest.approx(0.5)  # the IK's first time: no cycle cut
    knee = np.rad2deg(clip.column("knee_angle_r"))
    assert 55 < knee.max() < 75 and knee.min() > -1  # flexion positive, as MS-Human-700's


def test_foot_parameters_change_by_name_and_refuse_what_is_not_one():
    from mjxfoot.config_io import ConfigError
    from mjxfoot.envs.config import EnvConfig
    from mjxfoot.envs.imitation import flex_params, foot_params
    from mjxfoot.model.foot_params import FootParams

    cfg = EnvConfig(foot=("solref=-2e4:-3e2", "radial_armature=0.02", "contact_height=0.03"))
    p = foot_params(cfg)
    assert p.solref == (-2e4, -3e2) and p.radial_armature == 0.02
    assert p.solimp == FootParams().solimp
    f = flex_params(cfg)
    assert f.contact_height == 0.03 and f.edges == "linear"
    assert flex_params(EnvConfig(foot=("dof_height=none",))).dof_height is None
    for bad, match in (("stiffness=1", "FIELD one of"), ("solref=-2e4", "takes 2 numbers"),
                       ("mass=heavy", "not a number"), ("mass", "FIELD=VALUE"),
                       ("edges=spring", "FIELD one of"),
                       ("tie_landmarks=0.03:0:0", "FIELD one of")):
        with pytest.raises(ConfigError, match=match):
            foot_params(EnvConfig(foot=(bad,)))


def test_coordinates_read_in_the_units_the_header_gives(built, tmp_path):
    from mjxfoot.retarget.sources import read_coordinates_mot

    model = built["rigid"].model
    rows = "\n".join(f"{t / 100:.2f}\t{v}\t0.9\t1.5" for t, v in enumerate((10, 20, 30)))
    for header, knee in (("inDegrees=yes", np.deg2rad([10, 20, 30])),
                         ("inDegrees=no", [10, 20, 30])):
        path = tmp_path / "ik.mot"
        path.write_text(f"Coordinates\n{header}\nendheader\n"
                        f"time\tknee_angle_r\tpelvis_ty\tlumbar_extension\n{rows}\n")
        src = read_coordinates_mot(path, model)
        assert src.names == ("knee_angle_r", "pelvis_ty")  # the lumbar is not the model's
        np.testing.assert_allclose(src.qpos[:, 0], knee)
        np.testing.assert_allclose(src.qpos[:, 1], 0.9)  # a slide: metres either way
        assert src.fps == pytest.approx(100.0)
    path.write_text(f"Coordinates\nendheader\ntime\tknee_angle_r\tpelvis_ty\tlumbar_extension\n"
                    f"{rows}\n")
    with pytest.raises(InputFormatError, match="inDegrees=yes or inDegrees=no"):
        read_coordinates_mot(path, model)


@needs_gait2354
def test_the_gait2354_cycle_report_gives_its_start_on_the_trial_clock():
    """`start_s`: the IK's first time (0.50 s) plus the cycle's first frame (2 at 100 Hz), what
    `touch-clip --start-s` takes."""
    import json

    from mjxfoot.retarget.sources import read_storage

    clips = Path(__file__).resolve().parents[1] / "models" / "clips"
    report = json.loads((clips / "gait2354_cycle.report.json").read_text())
    _, data, _ = read_storage(GAIT2354 / "subject01_walk1_ik.mot")
    assert report["start_s"] == pytest.approx(data[0, 0] + report["right_heel_strikes"][0] / 100)
    assert report["start_s"] == pytest.approx(0.52)
