"""Learning curves of training runs from their `metrics.jsonl`: a figure for a paper and a
table of the last evaluation (`mjxfoot curves`)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from mjxfoot.errors import MjxfootError
from mjxfoot.rl.logger import read_jsonl

PANELS = (("train/reward_per_step", "reward per control step (train)"),
          ("eval/episode_length", "evaluation episode length (steps)"),
          ("eval/joint_rmse_deg", "joint-angle RMSE (deg, eval)"),
          ("eval/forward_speed", "forward speed (m/s, eval)"))
TARGETS = {"eval/joint_rmse_deg": 5.0, "eval/forward_speed": 1.25}  # issue 7's walking targets
LAST = ("env_steps", "perf/train_s", "eval/fall_rate", "eval/episode_length",
        "eval/joint_rmse_deg", "eval/forward_speed", "eval/episode_return")


def load_run(run: str | os.PathLike) -> list[dict]:
    """The rows of a run folder's metrics.jsonl (or of the file itself), in logged order."""
    path = Path(run)
    path = path / "metrics.jsonl" if path.is_dir() else path
    if not path.is_file():
        raise MjxfootError(f"{run}: no metrics.jsonl (pass a run folder of `mjxfoot train`)")
    try:
        return read_jsonl(path)
    except ValueError as err:
        raise MjxfootError(f"{path}: a line is not JSON ({err})") from err


def series(rows: list[dict], metric: str) -> tuple[np.ndarray, np.ndarray]:
    """(env steps, values) of the rows that carry `metric`."""
    pts = [(r["env_steps"], r[metric]) for r in rows if metric in r]
    if not pts:
        return np.zeros(0), np.zeros(0)
    x, y = np.asarray(pts, float).T
    return x, y


def last_eval(rows: list[dict]) -> dict:
    """The last evaluated row's headline numbers (training time: the last logged)."""
    evals = [r for r in rows if "eval/fall_rate" in r]
    if not evals:
        return {}
    out = {k: evals[-1][k] for k in LAST if k in evals[-1]}
    trained = [r["perf/train_s"] for r in rows if "perf/train_s" in r]
    if trained:
        out["perf/train_s"] = trained[-1]
    return out


def plot_curves(runs: dict[str, list[dict]], path: str | os.PathLike,
                smooth: int = 5) -> Path:
    """One panel per metric of PANELS, one line per run (label -> rows); the training reward
    is smoothed by a running mean over `smooth` logged iterations."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(PANELS), figsize=(4.2 * len(PANELS), 3.4))
    for ax, (metric, title) in zip(axes, PANELS, strict=True):
        for label, rows in runs.items():
            x, y = series(rows, metric)
            if metric.startswith("train/") and len(y) >= smooth > 1:
                y = np.convolve(y, np.ones(smooth) / smooth, mode="valid")
                x = x[smooth - 1:]
            ax.plot(x / 1e6, y, label=label, marker="o" if len(x) < 30 else None, ms=3)
        if metric in TARGETS:
            ax.axhline(TARGETS[metric], color="0.4", ls="--", lw=1, label="target")
        ax.set(title=title, xlabel="control steps (millions)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path
