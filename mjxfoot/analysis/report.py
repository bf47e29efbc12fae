"""The Markdown report: variants side by side, against the paper's table (PAPER.md)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mjxfoot.analysis import human

# The paper's numbers (12 episodes, > 70 gait cycles; mean +- SE), for the table's last columns.
PAPER = {
    "contact_points_engaged": ("-", "few (capsules)"),
    "contact_points_distinct": ("> 50", "-"),
    "peak_grf_N": ("876", "1116"),
    "forward_speed_mps": ("1.38", "1.29"),
    "acceleration_mps2": ("9.98", "10.03"),
    "kinetic_energy_J": ("84.0 +- 1.1", "71.5 +- 1.3"),
    "heel_force_early_N": ("~400", "> 900"),
    "forward_speed_cv": ("34.3 % below rigid", "-"),
    "acceleration_cv": ("21.4 % below rigid", "-"),
}

ROWS = [
    ("contact points engaged (stance, both feet)", "contact_points_engaged", "{:.1f}"),
    ("distinct contact points loaded over a stance (one foot)", "contact_points_distinct",
     "{:.1f}"),
    ("peak ground reaction force (N)", "peak_grf_N", "{:.0f}"),
    ("peak ground reaction force (BW)", "peak_grf_bw", "{:.2f}"),
    ("vertical GRF, first peak per stance (N)", "grf_first_peak_N", "{:.0f}"),
    ("vertical GRF, second peak per stance (N)", "grf_second_peak_N", "{:.0f}"),
    ("loading rate, 20-80 % of the first peak (BW/s)", "loading_rate_bw_per_s", "{:.0f}"),
    ("impact peak, first 10 % of stance (BW)", "impact_peak_bw", "{:.2f}"),
    ("mean forward velocity (m/s)", "forward_speed_mps", "{:.2f}"),
    ("mean acceleration magnitude (m/s^2)", "acceleration_mps2", "{:.2f}"),
    ("CV of forward velocity", "forward_speed_cv", "{:.3f}"),
    ("the reference's centre of mass, over the same samples", "forward_speed_cv_ref",
     "{:.3f}"),
    ("forward velocity against the reference's over the cycle, correlation",
     "forward_speed_corr_ref", "{:.2f}"),
    ("the same, RMS difference about each cycle's mean (m/s)", "forward_speed_rms_ref_mps",
     "{:.3f}"),
    ("CV of acceleration", "acceleration_cv", "{:.3f}"),
    ("kinetic energy over the cycle (J)", "kinetic_energy_J", "{:.1f}"),
    ("potential energy range per cycle (J)", "potential_energy_range_J", "{:.1f}"),
    ("centre of mass, rise and fall per cycle (cm)", "com_height_range_cm", "{:.2f}"),
    ("the reference's, over the same cycles (cm)", "com_height_range_ref_cm", "{:.2f}"),
    ("centre of mass above (+) or below the reference's (cm)", "com_height_offset_cm",
     "{:+.2f}"),
    ("heel force peak, 0-20 % (N)", "heel_force_early_N", "{:.0f}"),
    ("heel force peak, 80-100 % (N)", "heel_force_late_N", "{:.0f}"),
    ("forefoot force peak (N)", "forefoot_peak_N", "{:.0f}"),
    ("ZMP margin to the support polygon (m)", "zmp_margin_m", "{:.3f}"),
    ("ZMP inside the support polygon (fraction)", "zmp_inside_fraction", "{:.2f}"),
    ("gait cycle duration (s)", "cycle_duration_s", "{:.2f}"),
    ("stance fraction", "stance_fraction", "{:.2f}"),
    ("hip flexion RMSE vs reference (deg)", "hip_flexion_rmse_deg", "{:.1f}"),
    ("knee angle RMSE vs reference (deg)", "knee_angle_rmse_deg", "{:.1f}"),
    ("ankle angle RMSE vs reference (deg)", "ankle_angle_rmse_deg", "{:.1f}"),
]


def fmt(value, spec: str) -> str:
    if isinstance(value, dict):
        mean, se = value["mean"], value["se"]
        if mean != mean:  # NaN: nothing to average
            return "-"
        text = spec.format(mean)
        return text if se != se else f"{text} +- {spec.format(se)}"
    if value is None:
        return "-"
    return spec.format(value) if isinstance(value, float | int) else str(value)


def _cv_drop(metrics: dict, key: str) -> str | None:
    if "rigid" not in metrics or "flex" not in metrics:
        return None
    r, f = metrics["rigid"][key]["mean"], metrics["flex"][key]["mean"]
    if not (r == r and f == f and r):
        return None
    drop = 100 * (1 - f / r)
    return f"flex {abs(drop):.1f} % {'below' if drop >= 0 else 'above'} rigid"


# The paper's contrasts of the deformable foot against the rigid one: metric, the sign of
# (flex - rigid) it reports, and what it says.
CONTRASTS = (("peak_grf_N", -1, "peak GRF lower"),
             ("heel_force_early_N", -1, "early heel force peak lower"),
             ("forward_speed_cv", -1, "velocity CV lower"),
             ("acceleration_cv", -1, "acceleration CV lower"))


def contrasts(metrics: dict, deformable: str) -> list[dict]:
    """Each of `CONTRASTS`, `deformable` against `rigid`: the difference, its standard error
    (the two SEs in quadrature), and whether it goes the paper's way by more than two SEs."""
    out = []
    for key, sign, what in CONTRASTS:
        r, f = metrics["rigid"].get(key), metrics[deformable].get(key)
        if not (isinstance(r, dict) and isinstance(f, dict)):
            continue
        diff = f["mean"] - r["mean"]
        se = float(np.hypot(r["se"], f["se"]))
        out.append({"metric": key, "claim": what, "diff": diff, "se": se,
                    "holds": bool(sign * diff > 2 * se)})
    return out


def _human_section(metrics: dict, variants: list[str]) -> list[str]:
    lines = ["", "## Against human force plates", "",
             "Both feet's stances, mean stance curves; errors are simulated / plates - 1.", "",
             "| target | " + " | ".join(variants) + " |", "| --- |" + " --- |" * len(variants)]
    for name in human.TARGETS:
        cells = []
        for v in variants:
            t = metrics["human"][v].get("targets", {}).get(name)
            cells.append("-" if t is None
                         else f"{t['value']:.3f} ({'met' if t['met'] else 'missed'})")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", "| quantity | " + " | ".join(variants) + " |",
              "| --- |" + " --- |" * len(variants)]
    keys = [k for k in metrics["human"][variants[0]] if k not in ("stance_cycles_human", "targets")]
    for k in keys:
        lines.append(f"| {k} | " + " | ".join(fmt(metrics["human"][v].get(k), "{:.3f}")
                                               for v in variants) + " |")
    return lines


def _contrast_section(metrics: dict, variants: list[str]) -> list[str]:
    if "rigid" not in variants:
        return []
    lines = []
    for v in (x for x in variants if x != "rigid"):
        rows = contrasts(metrics, v)
        if rows:
            lines += ["", f"## The paper's contrasts: {v} against rigid", "",
                      "| claim | difference (+- SE) | beyond 2 SE, the paper's way |",
                      "| --- | --- | --- |"]
            lines += [f"| {r['claim']} ({r['metric']}) | {r['diff']:+.3g} +- {r['se']:.2g} | "
                      f"{'yes' if r['holds'] else 'no'} |" for r in rows]
    return lines


def _tracking(metrics: dict, variants: list[str]) -> list[str]:
    """Where the joint-angle error comes from: RMSE^2 = offset^2 + shape^2 + spread^2
    (analysis/tracking.py), per joint, and what one time shift of the reference would remove."""
    have = [v for v in variants if "tracking" in metrics[v]]
    if not have:
        return []
    lines = ["", "## Joint-angle tracking against the reference", "",
             "RMSE (deg) = sqrt(offset^2 + shape^2 + spread^2): offset, the mean error; shape, "
             "the phase-averaged cycle's error about it (the same every stride); spread, the "
             "stride-to-stride scatter (docs/analysis.md).", "",
             "| joint | " + " | ".join(f"{v}: RMSE (offset / shape / spread)" for v in have)
             + " |", "| --- |" + " --- |" * len(have)]
    for j in [*metrics[have[0]]["tracking"]["joints"], "all"]:
        cells = []
        for v in have:
            t = metrics[v]["tracking"][j]
            cells.append(f"{t['rmse']:.2f} ({t['offset']:+.2f} / {t['shape']:.2f} / "
                         f"{t['spread']:.2f})")
        lines.append(f"| {'all six' if j == 'all' else j} | " + " | ".join(cells) + " |")
    lines.append("")
    for v in have:
        t = metrics[v]["tracking"]["timing"]
        lines.append(f"- {v}: the best constant shift of the reference, {t['best_shift_s']:+.2f} s,"
                     f" takes the RMSE from {t['rmse_unshifted']:.2f} to {t['rmse_at_best']:.2f} "
                     "deg; each joint alone: " + ", ".join(
                         f"{n} {b['best_shift_s']:+.2f} s ({b['rmse_at_best']:.2f})"
                         for n, b in t.get("by_joint", {}).items()) + ".")
    for v in have:
        r = metrics[v]["tracking"].get("reward")
        if r:
            top = sorted(r["joints"].items(), key=lambda x: -x[1]["share"])[:3]
            six = sum(r["joints"][j]["share"] for j in metrics[v]["tracking"]["joints"])
            lines.append(f"- {v}: the tracking reward r_q (k = {r['k']:g}) pays "
                         f"{r['r_q_mean']:.2f} on average; most of its squared error is "
                         + ", ".join(f"{n} {100 * x['share']:.0f} % ({x['rmse_deg']:.1f} deg)"
                                     for n, x in top)
                         + f"; the six above hold {100 * six:.0f} %.")
    return lines


def markdown(metrics: dict, figures: dict, info: dict) -> str:
    variants = [v for v in metrics if v != "human"]
    policy = info["policy"]
    policy = ", ".join(f"{v}: `{p}`" for v, p in policy.items()) if isinstance(policy, dict) \
        else f"`{policy}`"
    lines = [f"# Gait analysis: {', '.join(variants)}", "",
             f"Policy: {policy}; engine: {info['engines']}; {info['episodes']} episodes "
             f"of {info['steps']} control steps; samples at {info['sample_hz']:.0f} Hz; "
             f"machine: {info['machine']}; {info['date']}.", "",
             "Mean +- standard error (over episodes or gait cycles: `metrics.json` says which "
             "and how many). Paper columns: PAPER.md.", "",
             "| quantity | " + " | ".join(variants) + " | paper deformable | paper rigid |",
             "| --- |" + " --- |" * (len(variants) + 2)]
    for label, key, spec in ROWS:
        paper = PAPER.get(key, ("", ""))
        cells = [fmt(metrics[v].get(key), spec) for v in variants]
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {paper[0]} | {paper[1]} |")
    counts = " | ".join(f"{metrics[v]['gait_cycles_right']} / {metrics[v]['gait_cycles_both']}"
                        for v in variants)
    lines.append(f"| gait cycles (right / both feet) | {counts} | > 70 | > 70 |")
    falls = " | ".join(f"{metrics[v]['falls']} / {metrics[v]['episodes']}" for v in variants)
    lines.append(f"| falls / episodes | {falls} | | |")
    for key in ("forward_speed_cv", "acceleration_cv"):
        drop = _cv_drop(metrics, key)
        if drop:
            lines += ["", f"{key}: {drop} (paper: {PAPER[key][0]})."]
    for v in variants:
        peaks = metrics[v].get("forefoot_peaks_pct")
        if peaks is not None:
            lines.append(f"- {v}: forefoot force peaks at {peaks} % of the cycle "
                         "(paper: flex double peak near 15 and 35 %, rigid one spike).")
        strain = {k: metrics[v][k] for k in metrics[v] if k.startswith("strain_")}
        if strain:
            lines.append(f"- {v}: edge strain " + ", ".join(f"{k[7:]} {x:+.4f}"
                                                            for k, x in strain.items()))
    lines += _contrast_section(metrics, variants)
    lines += _tracking(metrics, variants)
    if "human" in metrics:
        lines += _human_section(metrics, variants)
    lines += ["", "## Figures", ""]
    for title, path in figures.items():
        lines += [f"### {title}", "", f"![{title}]({Path(path).name})", ""]
    return "\n".join(lines) + "\n"
