"""Gait analysis: known answers on synthetic inputs, a physical ZMP check, and the report."""

import json

import mujoco
import numpy as np
import pytest

from mjxfoot.analysis import events, human, loading, signals, stability, strain, tracking
from mjxfoot.analysis.record import enable_energy
from mjxfoot.rollout import stats

pytestmark = pytest.mark.slow


def test_zmp_of_a_static_load_and_polygon_margins():
    square = stability.support_polygon(np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]]))
    assert len(square) == 4  # the interior point is not a hull vertex
    z = stability.zmp(np.array([0.3, 0.6, 0.9]), np.zeros(3), np.zeros(3), mass=60.0)
    np.testing.assert_allclose(z, [0.3, 0.6])
    assert stability.margin(z, square) == pytest.approx(0.3)
    assert stability.margin(np.array([0.5, 0.5]), square) == pytest.approx(0.5)
    assert stability.margin(np.array([1.5, 0.5]), square) == pytest.approx(-0.5)
    assert stability.support_polygon(np.array([[0, 0], [1, 1], [2, 2]])) is None  # collinear
    # Cart-table: accelerating forward at g with the COM 1 m up puts the ZMP 1 m behind it.
    z = stability.zmp(np.array([0.0, 0.0, 1.0]), np.array([9.81, 0, 0]), np.zeros(3), 60.0)
    np.testing.assert_allclose(z, [-1.0, 0.0])


def test_gait_events_of_a_scripted_contact_sequence():
    dt, bw = 0.01, 600.0
    stance = np.zeros(400, bool)
    for start in (20, 120, 220, 320):
        stance[start:start + 60] = True  # 0.6 s stance, 0.4 s swing, 1 s cycles
    force = np.where(stance, bw, 0.0)
    force[150] = 0.0  # a one-sample dropout inside a stance must not split it
    force[90] = bw  # nor a one-sample touch inside a swing start a new one
    ev = events.gait_events(force, dt, bw)
    np.testing.assert_array_equal(ev.heel_strikes, [20, 120, 220, 320])
    np.testing.assert_array_equal(ev.toe_offs, [80, 180, 280, 380])
    cycles = events.gait_cycles(ev.heel_strikes)
    assert cycles == [(20, 120), (120, 220), (220, 320)]
    assert events.stance_fraction(ev, 20, 120) == pytest.approx(0.6)
    ramp = events.normalize_cycle(np.arange(400.0), 20, 120)
    np.testing.assert_allclose(ramp, np.linspace(20, 120, 101))


def test_stance_peaks_and_loading_rate_of_a_scripted_m_curve():
    dt, bw = 0.004, 600.0
    # 0.6 s of stance: a linear rise at 12 BW/s to 1.2 BW in 0.1 s, a valley of 0.8 BW, a
    # push-off peak of 1.1 BW, off at toe-off; swing before and after.
    t = np.arange(150) * dt
    stance = np.interp(t, [0, 0.1, 0.3, 0.5, 0.596], [0, 1.2, 0.8, 1.1, 0.0]) * bw
    force = np.concatenate([np.zeros(25), stance, np.zeros(25)])
    ev = events.gait_events(force, dt, bw)
    strike, off = int(ev.heel_strikes[0]), int(ev.toe_offs[0])
    out = loading.stance_loads(force, dt, strike, off, bw)
    assert out["first_peak"] == pytest.approx(1.2 * bw)
    assert out["second_peak"] == pytest.approx(1.1 * bw, rel=0.01)
    assert out["loading_rate"] == pytest.approx(12.0, rel=1e-6)  # the ramp's own slope
    # A rise four times as steep (the same peak reached in a quarter of the time) reads 4x.
    steep = np.interp(t, [0, 0.025, 0.3, 0.5, 0.596], [0, 1.2, 0.8, 1.1, 0.0]) * bw
    force = np.concatenate([np.zeros(25), steep, np.zeros(25)])
    assert loading.stance_loads(force, dt, strike, off, bw)["loading_rate"] == pytest.approx(
        48.0, rel=1e-6)
    assert loading.stance_loads(force, dt, strike, strike + 3, bw) is None


def test_coefficient_of_variation_and_mean_se_of_known_signals():
    t = np.linspace(0, 1, 1000, endpoint=False)
    assert signals.coefficient_of_variation(2.0 + np.sin(2 * np.pi * t)) == pytest.approx(
        1 / np.sqrt(2) / 2, rel=1e-6)
    mean, se = stats.mean_se([1.0, 2.0, 3.0, 4.0])
    assert mean == 2.5 and se == pytest.approx(np.std([1, 2, 3, 4], ddof=1) / 2)
    at_rest = signals.specific_force(np.zeros((3, 3)))
    np.testing.assert_allclose(at_rest, 9.81)


def test_energy_of_a_falling_body():
    m = mujoco.MjModel.from_xml_string("""<mujoco><option timestep="0.001"/><worldbody>
      <body pos="0 0 10"><freejoint/><geom type="sphere" size="0.1" mass="2"/></body>
      </worldbody></mujoco>""")
    enable_energy(m)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    start = d.energy.copy()
    for _ in range(1000):
        mujoco.mj_step(m, d)
    mujoco.mj_forward(m, d)
    drop = 10.0 - d.qpos[2]
    assert d.energy[1] == pytest.approx(2 * 9.81 * drop, rel=1e-2)  # KE = m g h
    assert d.energy[1] == pytest.approx(0.5 * 2 * d.qvel[2] ** 2, rel=1e-6)
    assert d.energy.sum() == pytest.approx(start.sum(), rel=1e-2)


def test_strain_of_a_stretched_edge():
    rest = np.array([[0.0, 0, 0], [1.0, 0, 0], [0.0, 1.0, 0]])
    edges = np.array([[0, 1], [0, 2]])
    moved = rest.copy()
    moved[1, 0] = 1.1  # edge 0 stretched by 10 %
    moved[2, 1] = 0.8  # edge 1 compressed by 20 %
    np.testing.assert_allclose(strain.edge_strain(moved, edges, rest), [0.1, -0.2], atol=1e-12)


def _write_mot(path, cycles=4, dt=0.005, bw=700.0):
    """Two force plates: double-hump stance (1.2 BW peaks, 0.8 BW valley), 60 % stance."""
    n_cycle = int(1.0 / dt)
    t = np.arange(cycles * n_cycle) * dt
    s = np.linspace(0, 1, int(0.6 * n_cycle), endpoint=False)
    hump = bw * (np.sin(np.pi * s) * (1.0 + 0.2 * np.cos(2 * np.pi * (2 * s - 0.5))))
    right = np.zeros_like(t)
    for k in range(cycles):
        right[k * n_cycle:k * n_cycle + len(s)] = hump
    left = np.roll(right, n_cycle // 2)
    rows = "\n".join(f"{a:.4f}\t{b:.3f}\t{c:.3f}" for a, b, c in zip(t, right, left, strict=True))
    path.write_text(f"walk\nversion=1\nnRows={len(t)}\nnColumns=3\nendheader\n"
                    f"time\tground_force_vy\t1_ground_force_vy\n{rows}\n")
    return hump


def test_force_plates_against_themselves_and_bad_files(tmp_path):
    mot = tmp_path / "grf.mot"
    hump = _write_mot(mot)
    plates = human.load_force_plates(mot)
    bw = human.body_weight_from_plates(plates)
    assert bw == pytest.approx(2 * np.sum(hump) * 0.005 / 1.0, rel=0.02)  # two feet, 1 s cycles
    curves = human.stance_curves(plates.vertical["r"], plates.dt, bw)
    assert len(curves["curves"]) == 3
    np.testing.assert_allclose(curves["stance_fraction"], 0.6, atol=0.02)
    out = human.compare_stance(curves, curves)
    assert out["stance_correlation"] == pytest.approx(1.0)
    assert out["first_peak_bw_sim"] == out["first_peak_bw_human"]
    assert out["valley_bw_sim"] < out["first_peak_bw_sim"]
    bad = tmp_path / "bad.mot"
    bad.write_text("time\tx\n0\t1\n")
    with pytest.raises(human.HumanDataError, match="endheader"):
        human.load_force_plates(bad)
    with pytest.raises(human.HumanDataError, match="not found"):
        human.load_force_plates(tmp_path / "missing.mot")
    with pytest.raises(human.HumanDataError, match="--mot-columns"):
        human.vertical_columns(["time", "force_vy", "other_force_vy", "third_force_vy"])


def test_zmp_from_dynamics_matches_the_centre_of_pressure(built):
    """While the model stands on its feet (passive, from the init pose), the ZMP computed from
    the centre-of-mass motion and angular momentum equals the COP of the contact forces."""
    from mjxfoot.analysis.contact import contact_elements
    from mjxfoot.analysis.record import Sampler

    b = built["rigid"]  # shared by the session: left unchanged (MJX rejects the energy flag)
    m = b.model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("init").id)
    sampler = Sampler(b, contact_elements(b), stride=1)
    for _ in range(120):
        mujoco.mj_step(m, d)
        sampler(m, d)
    e = sampler.episode(False, m.opt.timestep, 0.0)
    acc = signals.derivative(e["com_vel"], e.dt)
    z = stability.zmp(e["com"], acc, signals.derivative(e["angmom"], e.dt),
                      m.body_subtreemass[0])
    f, xy = e["element_force"].astype(float), np.nan_to_num(e["element_xy"])
    loaded = f.sum(axis=1) > 100.0
    cop = (xy * f[..., None]).sum(axis=1)[loaded] / f.sum(axis=1, keepdims=True)[loaded]
    assert loaded.sum() > 50
    np.testing.assert_allclose(z[loaded][5:], cop[5:], atol=5e-3)


def test_tracking_error_splits_into_a_known_offset_shape_and_spread():
    """Errors built from a constant, a cycle repeated every stride and white noise: the split
    finds each, and its three parts add up to the RMSE exactly."""
    rng = np.random.default_rng(0)
    offset, amplitude, noise = np.array([2.0, -1.0]), np.array([3.0, 0.0]), np.array([0.5, 1.5])
    errors, phases = [], []
    for t0 in (0.0, 0.37, 1.9):  # episodes start at different phases
        p = np.mod(t0 / 1.14 + np.arange(3000) * 0.004 / 1.14, 1.0)
        cycle = amplitude * np.sin(2 * np.pi * p)[:, None]
        errors.append(offset + cycle + noise * rng.standard_normal((len(p), 2)))
        phases.append(p)
    got = tracking.error_structure(errors, phases, ["a", "b"])
    for j, name in enumerate("ab"):
        g = got[name]
        assert g["rmse"] ** 2 == pytest.approx(g["offset"] ** 2 + g["shape"] ** 2
                                               + g["spread"] ** 2, rel=1e-9)
        assert g["offset"] == pytest.approx(offset[j], abs=0.05)
        # each bin's mean keeps noise / sqrt(samples per bin) of the noise (tracking.py)
        leak = noise[j] ** 2 * tracking.PHASE_BINS / 9000
        assert g["shape"] == pytest.approx(np.sqrt(amplitude[j] ** 2 / 2 + leak), abs=0.03)
        assert g["spread"] == pytest.approx(noise[j], rel=0.03)
    a = got["all"]
    assert a["rmse"] ** 2 == pytest.approx(a["offset"] ** 2 + a["shape"] ** 2 + a["spread"] ** 2)
    assert got["samples"] == 9000
    with pytest.raises(ValueError, match="do not match 3 joints"):
        tracking.error_structure(errors, phases, ["a", "b", "c"])
    with pytest.raises(ValueError, match="every episode is empty"):
        tracking.error_structure([np.zeros((0, 2))], [np.zeros(0)], ["a", "b"])


def test_tracking_timing_finds_a_gait_running_ahead_of_the_clip():
    def reference(t):
        return np.stack([30 * np.sin(2 * np.pi * t / 1.14), 10 * np.cos(2 * np.pi * t / 1.14)],
                        axis=1)

    times = [np.arange(500) * 0.004 + t0 for t0 in (0.0, 0.5)]
    qs = [reference(t + 0.05) for t in times]  # the policy is 50 ms ahead of the clip
    got = tracking.timing(qs, times, reference, tracking.SHIFTS_S)
    assert got["best_shift_s"] == pytest.approx(0.05)
    assert got["rmse_at_best"] < 1e-9 < got["rmse_unshifted"]
    # one joint 50 ms ahead, the other 80 ms late: each alone finds its own shift
    qs = [np.stack([reference(t + 0.05)[:, 0], reference(t - 0.08)[:, 1]], axis=1)
          for t in times]
    got = tracking.timing(qs, times, reference, tracking.SHIFTS_S, ["a", "b"])
    assert got["by_joint"]["a"]["best_shift_s"] == pytest.approx(0.05)
    assert got["by_joint"]["b"]["best_shift_s"] == pytest.approx(-0.08)
    assert got["by_joint"]["b"]["rmse_at_best"] < 1e-9 < got["rmse_at_best"]
    assert len(got["rmse_by_shift"]) == len(tracking.SHIFTS_S)


def test_reward_view_shares_the_weighted_squared_error():
    # two samples; joint "toe" 0.3 rad off throughout, "hip" 0.1 then 0.0
    errors = [np.array([[0.3, 0.1], [0.3, 0.0]])]
    got = tracking.reward_view(errors, ["toe", "hip"], k=2.0)
    assert got["joints"]["toe"]["share"] == pytest.approx(0.09 / (0.09 + 0.005))
    assert got["joints"]["hip"]["rmse_deg"] == pytest.approx(np.rad2deg(np.sqrt(0.005)))
    assert got["r_q_mean"] == pytest.approx(np.mean(np.exp(-2.0 * np.array([0.10, 0.09]))))
    unweighted_toe = tracking.reward_view(errors, ["toe", "hip"], k=2.0, weights=[0.0, 1.0])
    assert unweighted_toe["joints"]["toe"]["share"] == 0.0
    assert unweighted_toe["r_q_mean"] == pytest.approx(np.mean(np.exp(-2.0 * np.array([0.01, 0]))))


def test_report_says_above_or_below_rigid():
    from mjxfoot.analysis.report import _cv_drop

    def metrics(rigid, flex):
        return {"rigid": {"cv": {"mean": rigid}}, "flex": {"cv": {"mean": flex}}}

    assert _cv_drop(metrics(0.10, 0.066), "cv") == "flex 34.0 % below rigid"
    assert _cv_drop(metrics(0.086, 0.123), "cv") == "flex 43.0 % above rigid"
    assert _cv_drop(metrics(float("nan"), 0.1), "cv") is None


def test_each_variant_can_have_its_own_policy():
    from mjxfoot.analysis.analyze import policies_for
    from mjxfoot.errors import MjxfootError

    assert policies_for("p.npz", ["rigid", "flex"]) == {"rigid": "p.npz", "flex": "p.npz"}
    assert policies_for("flex=b.npz,rigid=a.npz", ["rigid", "flex"]) == {
        "rigid": "a.npz", "flex": "b.npz"}
    for bad in ("rigid=a.npz", "rigid=a.npz,flex=", "rigid=a.npz,flex=b.npz,flx=c.npz"):
        with pytest.raises(MjxfootError, match="one policy for every variant"):
            policies_for(bad, ["rigid", "flex"])


@pytest.fixture(scope="module")
def reference_report(model_dir, tmp_path_factory):
    from mjxfoot.analysis.analyze import analyze

    out = tmp_path_factory.mktemp("analysis")
    mot = out / "grf.mot"
    _write_mot(mot)
    # one policy per variant, as stage 1 on rigid beside stage 2 on flex (here both the playback)
    result = analyze("rigid=reference,flex=reference", ["rigid", "flex"], out, episodes=2,
                     steps=120, mot=str(mot), model_dir=model_dir)
    return out, result


def test_report_builds_from_a_short_rollout(reference_report):
    out, result = reference_report
    text = (out / "report.md").read_text()
    assert "| quantity | rigid | flex | paper deformable | paper rigid |" in text
    assert "Policy: rigid: `reference`, flex: `reference`;" in text
    assert "Against human force plates" in text
    for name in ("grf_heatmap_rigid.png", "contact_map_flex.png", "strain_flex.png",
                 "joints.png", "tracking.png", "kinetic.png", "speed.png", "zmp_margin.png",
                 "human_grf.png", "stance_grf.png"):
        assert (out / name).stat().st_size > 10_000, name
        assert f"]({name})" in text
    saved = json.loads((out / "metrics.json").read_text())
    assert saved["rigid"]["gait_cycles_right"] >= 2
    for v in ("rigid", "flex"):  # each stance's peaks: above the stance threshold, and no
        m = saved[v]  # larger than the episodes' largest force (playback's loads are not a gait's)
        assert m["grf_first_peak_N"]["n"] >= 2, m["grf_first_peak_N"]
        peak = m["peak_grf_bw"]  # the largest episode's: within n standard errors of the mean
        largest = peak["mean"] + (peak["se"] or 0.0) * peak["n"] + 1e-9
        for key in ("grf_first_peak_bw", "grf_second_peak_bw"):
            assert 0.05 < m[key]["mean"] <= largest, (key, m[key], peak)
        assert m["loading_rate_bw_per_s"]["mean"] > 1.0, m["loading_rate_bw_per_s"]
    assert "| loading rate, 20-80 % of the first peak (BW/s) |" in text
    # The reference drives both models the same way; the mesh foot engages more points.
    engaged = {v: saved[v]["contact_points_engaged"]["mean"] for v in ("rigid", "flex")}
    assert engaged["flex"] > 2 * engaged["rigid"]
    assert saved["rigid"]["knee_angle_rmse_deg"]["mean"] < 1.0  # playback follows the clip
    # the clip's centre of mass rises and falls a few cm a cycle; playback leaves the root's
    # height to the dynamics (the body stands on its feet), so its own is near it, not on it
    ref_range = saved["rigid"]["com_height_range_ref_cm"]["mean"]
    assert 3.0 < ref_range < 4.5, ref_range  # the clip's: 3.6 cm
    assert 0.5 * ref_range < saved["rigid"]["com_height_range_cm"]["mean"] < 3 * ref_range
    assert abs(saved["rigid"]["com_height_offset_cm"]["mean"]) < 3.0
    assert "| centre of mass, rise and fall per cycle (cm) |" in text
    assert 1.0 < saved["rigid"]["forward_speed_mps"]["mean"] < 1.5
    for v in ("rigid", "flex"):  # the clip's centre of mass swings about 7 % about its speed
        assert 0.05 < saved[v]["forward_speed_cv_ref"]["mean"] < 0.09, v
        # the same over each gait cycle, the curve speed.png draws dashed: the clip's speed
        # (1.25 m/s a loop) as its centre of mass swings, sampled where the rollout's is
        curves = np.load(out / f"curves_{v}.npz")
        assert curves["speed_ref"].shape == curves["speed"].shape
        assert 1.15 < curves["speed_ref"].mean() < 1.35, curves["speed_ref"].mean()
        assert 0.03 < np.mean(curves["speed_ref"].std(axis=1) / curves["speed_ref"].mean(
            axis=1)) < 0.12
        # the body's speed against the clip's, cycle by cycle: playback prescribes the
        # horizontal motion, so they agree (measured: correlation 0.998-0.999, 3-4 mm/s; the
        # clip's frames are interpolated, the body's differenced)
        corr, rms = (saved[v][k]["mean"] for k in ("forward_speed_corr_ref",
                                                    "forward_speed_rms_ref_mps"))
        assert corr > 0.99 and 0.0 < rms < 0.01, (v, corr, rms)
        assert abs(saved[v]["forward_speed_cv"]["mean"]
                   - saved[v]["forward_speed_cv_ref"]["mean"]) < 0.002
    assert "| the reference's centre of mass, over the same samples |" in text
    assert "| the same, RMS difference about each cycle's mean (m/s) |" in text
    assert "strain_max_compression" in saved["flex"] and "strain_max_compression" not in saved[
        "rigid"]
    assert -1.0 < saved["human"]["flex"]["stance_correlation"] <= 1.0
    assert set(saved["human"]["flex"]["targets"]) <= set(human.TARGETS)
    assert "| stance-curve correlation >= 0.90 |" in text
    # every element the mesh foot loads in a stance is counted once: at least the simultaneous
    # mean, at most the foot's contact spheres
    for v, spheres in (("rigid", 5), ("flex", 67)):
        distinct = saved[v]["contact_points_distinct"]["mean"]
        assert engaged[v] / 2 <= distinct <= spheres, (v, distinct)
        impact, peak = saved[v]["impact_peak_bw"]["mean"], saved[v]["peak_grf_bw"]
        assert 0.0 < impact <= peak["mean"] + (peak["se"] or 0.0) * peak["n"] + 1e-9
    assert "## The paper's contrasts: flex against rigid" in text
    # Playback follows the clip: no error to split, no time shift that helps.
    track = saved["rigid"]["tracking"]
    assert track["all"]["rmse"] < 1.0 and abs(track["timing"]["best_shift_s"]) <= 0.01
    assert track["joints"] == ["hip_flexion_r", "knee_angle_r", "ankle_angle_r",
                               "hip_flexion_l", "knee_angle_l", "ankle_angle_l"]
    assert "## Joint-angle tracking against the reference" in text and "| all six |" in text
    # playback holds every tracked joint on the clip (the toes too): the reward pays nearly 1
    assert track["reward"]["r_q_mean"] > 0.9 and len(track["reward"]["joints"]) == 17
    assert "the tracking reward r_q (k = 2) pays" in text


def test_analyze_runs_flex_native_in_mjx_through_warp_only(monkeypatch):
    from mjxfoot.analysis import analyze
    from mjxfoot.errors import MjxfootError
    from mjxfoot.model import backend

    monkeypatch.setattr(backend, "warp_installed", lambda: False)
    with pytest.raises(MjxfootError, match="needs MuJoCo Warp"):
        analyze.choose_engine("mjx", "flex-native")
    assert analyze.choose_engine("auto", "flex-native") == "c"
    monkeypatch.setattr(backend, "warp_installed", lambda: True)
    assert analyze.choose_engine("mjx", "flex-native") == "mjx"


def test_replay_of_a_recorded_trajectory_reproduces_its_kinetics(model_dir):
    """`replay_mjx` restarts MuJoCo C from each recorded control-step state: fed a trajectory
    recorded from MuJoCo C itself, it must give back the same samples."""
    from mjxfoot.analysis.rollouts import _setup, replay_mjx
    from mjxfoot.envs.config import EnvConfig
    from mjxfoot.rollout.c import c_env, reference_state

    env = c_env(EnvConfig(variant="rigid"), model_dir)
    m, d, sampler = _setup(env, stride=1)
    reference_state(env, m, d, 0.3)
    rng = np.random.default_rng(0)
    frames = {k: [] for k in ("qpos", "qvel", "act", "ctrl", "alive", "t0")}
    for _ in range(6):
        ctrl = rng.uniform(0, 1, m.nu)
        for k, v in (("qpos", d.qpos), ("qvel", d.qvel), ("act", d.act), ("ctrl", ctrl),
                     ("alive", True), ("t0", 0.3)):
            frames[k].append(np.array(v, copy=True)[None])
        d.ctrl[:] = ctrl
        for _ in range(env.config.substeps):
            mujoco.mj_step(m, d)
            sampler(m, d)
    original = sampler.episode(False, m.opt.timestep, 0.3)
    (replayed,) = replay_mjx(env, {k: np.stack(v) for k, v in frames.items()}, stride=1)
    assert replayed.length == original.length == 60 and not replayed.fell
    assert replayed.t0 == pytest.approx(0.3)
    for key in ("q", "grf", "com_vel", "energy", "element_force"):
        np.testing.assert_allclose(replayed[key], original[key], rtol=1e-4, atol=1e-3)
