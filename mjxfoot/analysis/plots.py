"""Figures of one variant's curves, and overlays of several variants (PNG, paper-ready)."""

from __future__ import annotations

import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mjxfoot import constants as c  # noqa: E402

PCT = np.arange(101)
COLORS = {"rigid": "tab:blue", "flex": "tab:orange", "flex-native": "tab:green"}


def _band(ax, curves, label=None, color=None):
    """Mean +- standard error over cycles (axis 0)."""
    curves = np.asarray(curves, float)
    with warnings.catch_warnings():  # a point NaN in every cycle (no support polygon) is a gap
        warnings.simplefilter("ignore", RuntimeWarning)
        mean = np.nanmean(curves, axis=0)
        se = (np.nanstd(curves, axis=0, ddof=1) / np.sqrt(len(curves)) if len(curves) > 1
              else 0 * mean)
    ax.plot(PCT, mean, label=label, color=color)
    ax.fill_between(PCT, mean - se, mean + se, alpha=0.3, color=color)


def _legend(ax) -> None:
    if ax.get_legend_handles_labels()[0]:  # a variant without gait cycles draws nothing
        ax.legend()


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path


def grf_heatmap(curves: dict, path: Path) -> Path:
    """Normal force of each contact element (heel -> toe) over the right foot's gait cycle."""
    order = np.argsort(curves["rest_xy"][:, 0])
    data = curves["elements"].mean(axis=0)[:, order].T
    fig, ax = plt.subplots(figsize=(6, 3.5))
    im = ax.imshow(data, aspect="auto", origin="lower", extent=[0, 100, 0, len(order)],
                   cmap="magma")
    ax.set(xlabel="gait cycle (%)", ylabel="contact element (heel -> toe)",
           title="GRF per contact element, right foot")
    fig.colorbar(im, ax=ax, label="normal force (N)")
    return _save(fig, path)


def contact_map(curves: dict, path: Path, phases=(0, 10, 30, 45, 60)) -> Path:
    """Plantar contact-force map at several phases of the gait cycle (right foot, sole view)."""
    xy, force = curves["rest_xy"], curves["elements"].mean(axis=0)
    vmax = max(float(force.max()), 1e-6)
    fig, axes = plt.subplots(1, len(phases), figsize=(2.2 * len(phases), 4), sharey=True)
    for ax, p in zip(axes, phases, strict=True):
        sc = ax.scatter(xy[:, 1], xy[:, 0], c=force[p], cmap="viridis", vmin=0, vmax=vmax, s=18)
        ax.set(title=f"{p} %", xlabel="y (m)", aspect="equal")
    axes[0].set_ylabel("x, heel -> toe (m)")
    fig.colorbar(sc, ax=axes, label="normal force (N)", shrink=0.8)
    fig.suptitle("plantar contact force over the gait cycle (right foot)")
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path


def strain_map(curves: dict, edges: np.ndarray, rest: np.ndarray, path: Path,
               phases=(2, 60)) -> Path:
    """Edge strain of the right foot mesh at heel strike and near toe-off (sole view)."""
    from matplotlib.collections import LineCollection

    mean = curves["strain"].mean(axis=0)
    lim = max(float(np.abs(mean).max()), 1e-6)
    seg = rest[edges][:, :, [1, 0]]
    fig, axes = plt.subplots(1, len(phases), figsize=(3 * len(phases), 4.2))
    for ax, p in zip(axes, phases, strict=True):
        lc = LineCollection(seg, array=mean[p], cmap="coolwarm", clim=(-lim, lim), linewidths=1.5)
        ax.add_collection(lc)
        ax.autoscale()
        ax.set(title=f"{p} % of the cycle", aspect="equal", xlabel="y (m)")
    axes[0].set_ylabel("x, heel -> toe (m)")
    fig.colorbar(lc, ax=axes, label="edge strain (< 0 compression)")
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path


def overlay(all_curves: dict, key: str, ylabel: str, title: str, path: Path,
            ref_key: str | None = None) -> Path:
    """One curve set (`key`) of each variant, mean +- SE over cycles, on one axis; with
    `ref_key`, dashed, the mean of what each variant's clip asks over the same cycles."""
    fig, ax = plt.subplots(figsize=(5, 3.2))
    for variant, curves in all_curves.items():
        if key in curves and len(curves[key]):
            _band(ax, curves[key], variant, COLORS.get(variant))
        if ref_key and len(curves.get(ref_key, [])):
            ax.plot(PCT, curves[ref_key].mean(axis=0), "--", color=COLORS.get(variant),
                    label=f"{variant}'s clip")
    ax.set(xlabel="gait cycle (%)", ylabel=ylabel, title=title)
    _legend(ax)
    return _save(fig, path)


def joints(all_curves: dict, path: Path) -> Path:
    """Hip, knee and ankle angle of each variant against the reference (band: +- SD over
    cycles, the cycle-to-cycle spread)."""
    fig, axes = plt.subplots(1, len(c.GAIT_JOINTS), figsize=(12, 3.2))
    for k, (ax, name) in enumerate(zip(axes, c.GAIT_JOINTS, strict=True)):
        ref_drawn = False
        for variant, curves in all_curves.items():
            if "q" not in curves:
                continue
            q = curves["q"][:, :, k]
            mean, sd = q.mean(axis=0), q.std(axis=0)
            color = COLORS.get(variant)
            ax.plot(PCT, mean, label=variant, color=color)
            ax.fill_between(PCT, mean - sd, mean + sd, alpha=0.25, color=color)
            if not ref_drawn:
                ax.plot(PCT, curves["q_ref"][:, :, k].mean(axis=0), "k--", label="reference")
                ref_drawn = True
        ax.set(title=f"{name}_r (mean +- SD)", xlabel="gait cycle (%)", ylabel="angle (deg)")
    _legend(axes[0])
    return _save(fig, path)


def tracking(all_curves: dict, path: Path) -> Path:
    """Each variant's phase-averaged hip, knee and ankle angle (rows: right, left) against the
    reference's, over the reference phase the reward compares them at: where the gap is
    widest is where the tracking error sits."""
    fig, axes = plt.subplots(2, len(c.GAIT_JOINTS), figsize=(12, 5.6), sharex=True)
    for k, (ax, name) in enumerate(zip(axes.ravel(), c.TARGET_JOINTS, strict=True)):
        ref_drawn = False
        for variant, curves in all_curves.items():
            if "tracking_q" not in curves:
                continue
            x = 100 * (np.arange(len(curves["tracking_q"])) + 0.5) / len(curves["tracking_q"])
            ax.plot(x, curves["tracking_q"][:, k], label=variant, color=COLORS.get(variant))
            if not ref_drawn:
                ax.plot(x, curves["tracking_ref"][:, k], "k--", label="reference")
                ref_drawn = True
        ax.set(title=name, ylabel="angle (deg)")
    for ax in axes[-1]:
        ax.set_xlabel("reference phase (%)")
    _legend(axes[0, 0])
    return _save(fig, path)


def zmp_trace(all_curves: dict, path: Path) -> Path:
    """ZMP stability margin over the gait cycle (> 0: inside the support polygon)."""
    return overlay(all_curves, "margin", "ZMP margin (m)", "ZMP to support-polygon edge", path)


def stance_grf(sim: dict, path: Path) -> Path:
    """Vertical GRF over stance (heel strike to toe-off), body weights, per variant."""
    fig, ax = plt.subplots(figsize=(5, 3.2))
    for variant, curves in sim.items():
        if len(curves):
            _band(ax, curves, variant, COLORS.get(variant))
    ax.set(xlabel="stance (%)", ylabel="vertical GRF (BW)", title="vertical GRF over stance")
    _legend(ax)
    return _save(fig, path)


def stance_grf_feet(sim: dict, plates: dict, path: Path) -> Path:
    """Vertical GRF over stance against force plates, one panel per foot: `sim` variant ->
    {"r", "l"} -> [n, 101], `plates` {"r", "l"} -> [n, 101] (body weights, mean +- SE)."""
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.2), sharey=True)
    for ax, (side, name) in zip(axes, (("r", "right foot"), ("l", "left foot")), strict=True):
        for variant, feet in sim.items():
            if len(feet[side]):
                _band(ax, feet[side], variant, COLORS.get(variant))
        if len(plates[side]):
            _band(ax, plates[side], f"force plates (n = {len(plates[side])})", "k")
        ax.set(xlabel="stance (%)", title=name)
        _legend(ax)
    axes[0].set_ylabel("vertical GRF (BW)")
    return _save(fig, path)
