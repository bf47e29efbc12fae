"""From recorded episodes to the paper's gait metrics and the cycle curves the figures show.

Statistics: an episode-level quantity (peak GRF, speed, CVs, ZMP margin) is mean +- standard
error over episodes; a cycle-level quantity (energy, heel and forefoot force, joint angles) is
mean +- standard error over gait cycles. Each value is {"mean", "se", "n", "over"}.
Right-foot gait cycles serve whole-body quantities; foot quantities use both feet's cycles.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import find_peaks

from mjxfoot import constants as c
from mjxfoot.analysis import events as ev
from mjxfoot.analysis import loading, signals, stability, tracking
from mjxfoot.analysis.contact import ENGAGED_N, REGION_EDGES, ContactElements
from mjxfoot.analysis.record import Episode
from mjxfoot.envs.reference import com_forward_speeds, interpolate, lookup_many
from mjxfoot.rollout.stats import mean_se

G = 9.81


def _stat(values, over: str) -> dict:
    mean, se = mean_se(values)
    return {"mean": mean, "se": se, "n": int(np.isfinite(np.asarray(values, float)).sum()),
            "over": over}


def _cycles(episodes: list[Episode], body_weight: float) -> list[dict]:
    """Per episode and side: events and the (start, end) of its gait cycles."""
    out = []
    for e in episodes:
        sides = []
        for s in (0, 1):
            events = ev.gait_events(e["grf"][:, s], e.dt, body_weight)
            sides.append({"events": events, "cycles": ev.gait_cycles(events.heel_strikes)})
        out.append(sides)
    return out


def _zmp_margins(e: Episode, acc: np.ndarray, mass: float) -> tuple[np.ndarray, np.ndarray]:
    """ZMP [T, 2] and its margin [T] to the support polygon of the engaged elements
    (`acc`: the centre of mass's acceleration [T, 3])."""
    z = stability.zmp(e["com"], acc, signals.derivative(e["angmom"], e.dt), mass)
    margins = np.full(len(z), np.nan)
    for k in range(len(z)):
        engaged = e["element_force"][k] > ENGAGED_N
        margins[k] = stability.margin(z[k], stability.support_polygon(e["element_xy"][k][engaged]))
    return z, margins


def _reference_q(env, e: Episode) -> np.ndarray:
    return lookup_many(env.ref, e.t0 + e["t"])[0]


def _reference_com_height(env, e: Episode) -> np.ndarray:
    """The reference's centre-of-mass height over the floor (m) at the episode's samples."""
    return np.asarray(interpolate(env.ref, env.com_height_ref, e.t0 + e["t"]))


def _cycle_stack(items) -> np.ndarray:
    return np.array(items) if items else np.zeros((0, ev.CYCLE_POINTS))


def analyze_episodes(env, episodes: list[Episode], elements: ContactElements) -> tuple[dict, dict]:
    """(metrics, curves) of a set of episodes of one variant."""
    mass = float(env.built.model.body_subtreemass[0])
    bw = mass * G
    cyc = _cycles(episodes, bw)
    joints = [env.skeletal_names.index(f"{j}_r") for j in c.GAIT_JOINTS]
    side_of = elements.side
    cur = {k: [] for k in ("grf", "heel", "midfoot", "forefoot", "engaged", "elements",
                           "strain", "kinetic", "potential", "speed", "speed_ref", "q", "q_ref",
                           "margin", "com_z", "com_z_ref")}
    per_ep = {k: [] for k in ("peak_grf", "speed", "speed_cv", "speed_cv_ref", "acc", "acc_cv",
                              "engaged", "margin", "inside", "rmse")}
    speed_ref = com_forward_speeds(env.ref, env.built.model, env.built.skeletal_qpos, env.pelvis)
    durations, stance, toe_off_pct, loads, distinct = [], [], [], [], []
    for e, sides in zip(episodes, cyc, strict=True):
        com_acc = signals.derivative(e["com_vel"], e.dt)
        z, margins = _zmp_margins(e, com_acc, mass)
        q_ref = _reference_q(env, e)
        com_z, com_z_ref = e["com"][:, 2] - env.floor_height, _reference_com_height(env, e)
        acc = signals.specific_force(com_acc)
        per_ep["peak_grf"].append(float(e["grf"].max()) if e.length else np.nan)
        per_ep["speed"].append(float(np.mean(e["com_vel"][:, 0])))
        per_ep["speed_cv"].append(signals.coefficient_of_variation(e["com_vel"][:, 0]))
        v_ref = np.asarray(interpolate(env.ref, speed_ref, e.t0 + e["t"]))
        per_ep["speed_cv_ref"].append(signals.coefficient_of_variation(v_ref))
        per_ep["acc"].append(float(np.mean(acc)))
        per_ep["acc_cv"].append(signals.coefficient_of_variation(acc))
        stance_any = sides[0]["events"].stance | sides[1]["events"].stance
        per_ep["engaged"].append(float(e["engaged"].sum(axis=1)[stance_any].mean())
                                 if stance_any.any() else 0.0)
        per_ep["margin"].append(float(np.nanmean(margins)) if np.isfinite(margins).any()
                                else np.nan)
        per_ep["inside"].append(float(np.mean(margins[np.isfinite(margins)] > 0))
                                if np.isfinite(margins).any() else np.nan)
        err = np.rad2deg(e["q"][:, joints] - q_ref[:, joints])
        per_ep["rmse"].append(np.sqrt(np.mean(err**2, axis=0)))
        for s, side in enumerate(sides):
            for a, b in side["cycles"]:
                def norm(x, a=a, b=b):
                    return ev.normalize_cycle(x, a, b)

                durations.append((b - a) * e.dt)
                stance.append(ev.stance_fraction(side["events"], a, b))
                offs = side["events"].toe_offs[(side["events"].toe_offs > a)
                                               & (side["events"].toe_offs < b)]
                if len(offs):
                    toe_off_pct.append(100.0 * (offs[0] - a) / (b - a))
                    loads.append(loading.stance_loads(e["grf"][:, s], e.dt, a, int(offs[0]), bw))
                    distinct.append(loading.distinct_points(
                        e["element_force"][:, side_of == s], a, int(offs[0]), ENGAGED_N))
                cur["grf"].append(norm(e["grf"][:, s]))
                for r, name in enumerate(("heel", "midfoot", "forefoot")):
                    cur[name].append(norm(e["region_force"][:, s, r]))
                cur["engaged"].append(norm(e["engaged"][:, s]))
                if s == 0:
                    cur["elements"].append(norm(e["element_force"][:, side_of == 0]))
                    if e["strain"].shape[-1]:
                        cur["strain"].append(norm(e["strain"][:, 0]))
                    cur["kinetic"].append(norm(e["energy"][:, 1]))
                    cur["potential"].append(norm(e["energy"][:, 0]))
                    cur["speed"].append(norm(e["com_vel"][:, 0]))
                    cur["speed_ref"].append(norm(v_ref))
                    cur["com_z"].append(norm(com_z))
                    cur["com_z_ref"].append(norm(com_z_ref))
                    cur["q"].append(np.rad2deg(norm(e["q"][:, joints])))
                    cur["q_ref"].append(np.rad2deg(norm(q_ref[:, joints])))
                    cur["margin"].append(norm(margins))
    curves = {k: np.array(v) for k, v in cur.items() if v}
    metrics = _summarize(per_ep, curves, durations, stance, toe_off_pct, episodes, bw, mass)
    metrics.update(_load_metrics([x for x in loads if x is not None], bw))
    metrics["contact_points_distinct"] = _stat(distinct, "stances")
    metrics.update(_strain_metrics(curves, elements, toe_off_pct))
    track, track_curves = tracking.analyze(env, episodes)
    if track:
        metrics["tracking"] = track
    curves.update(track_curves)
    curves["rest_xy"] = elements.rest_xy[side_of == 0]
    curves["zmp_example"] = z if episodes else np.zeros((0, 2))
    return metrics, curves


def _summarize(per_ep, curves, durations, stance, toe_off_pct, episodes, bw, mass) -> dict:
    n_right = len(curves.get("kinetic", []))
    rmse = np.array(per_ep["rmse"]).reshape(-1, len(c.GAIT_JOINTS))
    m = {"episodes": len(episodes), "falls": int(sum(e.fell for e in episodes)),
         "samples_per_s": 1.0 / episodes[0].dt if episodes else np.nan,
         "body_mass_kg": mass, "gait_cycles_right": n_right,
         "gait_cycles_both": len(curves.get("grf", [])),
         "peak_grf_N": _stat(per_ep["peak_grf"], "episodes"),
         "peak_grf_bw": _stat(np.array(per_ep["peak_grf"]) / bw, "episodes"),
         "forward_speed_mps": _stat(per_ep["speed"], "episodes"),
         "forward_speed_cv": _stat(per_ep["speed_cv"], "episodes"),
         # the clip's own within-stride speed swing sets most of a policy's
         "forward_speed_cv_ref": _stat(per_ep["speed_cv_ref"], "episodes"),
         "acceleration_mps2": _stat(per_ep["acc"], "episodes"),
         "acceleration_cv": _stat(per_ep["acc_cv"], "episodes"),
         "contact_points_engaged": _stat(per_ep["engaged"], "episodes"),
         "zmp_margin_m": _stat(per_ep["margin"], "episodes"),
         "zmp_inside_fraction": _stat(per_ep["inside"], "episodes"),
         "cycle_duration_s": _stat(durations, "cycles"),
         "stance_fraction": _stat(stance, "cycles"),
         "toe_off_pct": _stat(toe_off_pct, "cycles")}
    for k, name in enumerate(c.GAIT_JOINTS):
        m[f"{name}_rmse_deg"] = _stat(rmse[:, k], "episodes")
    if n_right:
        m["kinetic_energy_J"] = _stat(curves["kinetic"].mean(axis=1), "cycles")
        m["potential_energy_range_J"] = _stat(np.ptp(curves["potential"], axis=1), "cycles")
        # the vertical GRF of both feet is m (g + z''): the body's bob against the clip's
        m["com_height_range_cm"] = _stat(100 * np.ptp(curves["com_z"], axis=1), "cycles")
        m["com_height_range_ref_cm"] = _stat(100 * np.ptp(curves["com_z_ref"], axis=1), "cycles")
        m["com_height_offset_cm"] = _stat(
            100 * (curves["com_z"] - curves["com_z_ref"]).mean(axis=1), "cycles")
        # how closely the body's speed follows the clip's within the stride (about each
        # cycle's mean, which forward_speed_mps gives): a speed swing below the clip's (a
        # lower CV) can be a flattened one, not a steadier gait
        speed, speed_ref = curves["speed"], curves["speed_ref"]
        m["forward_speed_corr_ref"] = _stat([np.corrcoef(a, b)[0, 1] for a, b in
                                             zip(speed, speed_ref, strict=True)], "cycles")
        swing = speed - speed_ref
        swing -= swing.mean(axis=1, keepdims=True)
        m["forward_speed_rms_ref_mps"] = _stat(np.sqrt(np.mean(swing**2, axis=1)), "cycles")
        band = curves["q"].std(axis=0, ddof=1).mean(axis=0) if n_right > 1 else [np.nan] * 3
        for k, name in enumerate(c.GAIT_JOINTS):
            m[f"{name}_band_deg"] = float(band[k])
    if len(curves.get("heel", [])):
        heel = curves["heel"]
        m["heel_force_early_N"] = _stat(heel[:, :21].max(axis=1), "cycles")
        m["heel_force_late_N"] = _stat(heel[:, 80:].max(axis=1), "cycles")
        fore = curves["forefoot"].mean(axis=0)
        peaks, _ = find_peaks(fore, prominence=0.05 * max(fore.max(), 1e-9))
        m["forefoot_peaks_pct"] = [int(p) for p in peaks]
        m["forefoot_peak_N"] = _stat(curves["forefoot"].max(axis=1), "cycles")
    return m


def _load_metrics(loads: list[dict], bw: float) -> dict:
    """The vertical GRF's stance peaks (N and BW) and loading rate (BW/s), over stances."""
    def over(key):
        return np.array([x[key] for x in loads], float)

    return {"grf_first_peak_N": _stat(over("first_peak"), "stances"),
            "grf_first_peak_bw": _stat(over("first_peak") / bw, "stances"),
            "grf_second_peak_N": _stat(over("second_peak"), "stances"),
            "grf_second_peak_bw": _stat(over("second_peak") / bw, "stances"),
            "loading_rate_bw_per_s": _stat(over("loading_rate"), "stances"),
            "impact_peak_bw": _stat(over("impact_peak") / bw, "stances")}


def _strain_metrics(curves, elements: ContactElements, toe_off_pct) -> dict:
    if "strain" not in curves:
        return {}
    mean = curves["strain"].mean(axis=0)  # [101, E]
    mid = 0.5 * (elements.rest_vertices[elements.edges[:, 0]]
                 + elements.rest_vertices[elements.edges[:, 1]])
    s = (mid[:, 0] - elements.frames.heel_x[0]) / elements.frames.length[0]
    rear, fore = s < REGION_EDGES[0], s >= REGION_EDGES[1]
    off = int(round(np.mean(toe_off_pct))) if toe_off_pct else 60
    window = slice(max(off - 5, 0), min(off + 1, ev.CYCLE_POINTS))
    return {"strain_max_compression": float(mean.min()), "strain_max_tension": float(mean.max()),
            "strain_rearfoot_heel_strike": float(mean[:6, rear].mean()),
            "strain_forefoot_toe_off": float(mean[window, fore].mean())}
