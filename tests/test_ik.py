"""Known poses, forward kinematics, retargeted back: the IK recovers them (with and without
scaling the model to the subject)."""

import mujoco
import numpy as np
import pytest

from mjxfoot.retarget import ik
from mjxfoot.retarget import markers as mk
from mjxfoot.retarget.ik import apply_couplings
from mjxfoot.retarget.sources import PointTrajectories

MARKERS = [f"{s}.{n}" for s in ("R", "L") for n in ("ASIS", "PSIS", "Knee", "Ankle", "Heel",
                                                    "MT5", "Toe", "TH1", "TH2", "TH3", "SH1",
                                                    "SH2", "SH3")]
CLUSTER_OFFSETS = {"TH1": (0.06, -0.12, 0.07), "TH2": (0.02, -0.2, 0.08),
                   "TH3": (0.05, -0.28, 0.06), "SH1": (0.05, -0.1, 0.05),
                   "SH2": (0.03, -0.2, 0.06), "SH3": (0.05, -0.3, 0.04)}
POSE = {"pelvis_tx": 0.3, "pelvis_ty": -0.05, "pelvis_tz": 0.02, "pelvis_tilt": 0.05,
        "pelvis_list": -0.03, "pelvis_rotation": 0.08, "hip_flexion_r": 0.35,
        "hip_adduction_r": -0.06, "hip_rotation_r": 0.1, "knee_angle_r": 0.5,
        "ankle_angle_r": 0.12, "subtalar_angle_r": 0.08, "hip_flexion_l": -0.2,
        "hip_adduction_l": 0.04, "hip_rotation_l": -0.05, "knee_angle_l": 0.25,
        "ankle_angle_l": -0.1, "subtalar_angle_l": -0.05}
DEGREE = np.pi / 180


def _synthetic(model_dir, factors):
    """Marker trajectories (3 identical frames) of the model scaled by `factors` in POSE."""
    scaled = mk._spec(model_dir, factors).compile()
    sites = mk.opensim_markers(scaled, MARKERS).sites
    for n in sites:
        if n[2:4] in ("TH", "SH"):
            mirror = np.array([1, 1, 1 if n[0] == "R" else -1])
            sites[n] = (sites[n][0], np.array(CLUSTER_OFFSETS[n[2:]]) * mirror)
    model = mk._with_sites(model_dir, factors, sites)
    data = mujoco.MjData(model)
    for name, value in POSE.items():
        data.qpos[model.joint(name).qposadr[0]] = value
    data.qpos[:] = apply_couplings(model, data.qpos)  # the knee/patella follow the knee angle
    mujoco.mj_kinematics(model, data)
    pts = np.array([data.site_xpos[model.site(mk.SITE_PREFIX + n).id] for n in MARKERS])
    return PointTrajectories(np.repeat(pts[None], 3, axis=0), tuple(MARKERS), 100.0, "synthetic")


def _worst_joint_error(model_dir, qpos):
    model = mk._spec(model_dir, {}).compile()
    errs = {n: abs(qpos[-1, model.joint(n).qposadr[0]] - v) for n, v in POSE.items()
            if not n.startswith("pelvis_t")}
    worst = max(errs, key=errs.get)
    return worst, errs[worst] / DEGREE


@pytest.mark.parametrize("factors", [{}, {"pelvis": 1.03, "femur_r": 1.06, "femur_l": 1.06,
                                          "tibia_r": 1.08, "tibia_l": 1.08, "foot_r": 1.04,
                                          "foot_l": 1.04}], ids=["unscaled", "scaled"])
def test_known_pose_recovered(model_dir, factors, monkeypatch):
    traj = _synthetic(model_dir, factors)
    made, make = [], ik.make_solver
    monkeypatch.setattr(ik, "make_solver", lambda *a: made.append(make(*a)) or made[-1])
    qpos, report = mk.retarget_points(traj, mk.opensim_markers, model_dir,
                                      mk.MarkerSettings(scale=bool(factors)), progress=False,
                                      ik_settings=ik.IKSettings(chunk=len(traj.positions)))
    # one solver, traced once, for every pass over the scaled and re-registered models
    assert len(made) == 1 and made[0].jitted._cache_size() == 1
    worst, degrees = _worst_joint_error(model_dir, qpos)
    assert degrees < 0.5, (worst, degrees, report["scale_factors"])
    assert report["residual_mean_mm"] < 1.0
    for key, value in factors.items():
        assert abs(report["scale_factors"][key] - value) < 0.03, (key, report["scale_factors"])
