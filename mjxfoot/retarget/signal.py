"""Time-series tools for clips: velocities, zero-phase filtering, resampling, gait cycles."""

from __future__ import annotations

import numpy as np
from scipy import signal
from scipy.interpolate import CubicSpline


def runs(mask: np.ndarray, loop: bool) -> list[np.ndarray]:
    """Frame indices of each run of True in `mask` [T], in time order; a loop is read from a
    False frame, so a run across its seam comes whole. All True: one run of every frame."""
    n = len(mask)
    if mask.all():
        return [np.arange(n)]
    start = int(np.argmin(mask)) if loop else 0
    out, run = [], []
    for i in np.roll(np.arange(n), -start):
        if mask[i]:
            run.append(i)
        elif run:
            out.append(np.array(run))
            run = []
    if run:  # for a loop, the frame after the last one read is the first: False
        out.append(np.array(run))
    return out


def velocities(q: np.ndarray, fps: float, loop: bool = False) -> np.ndarray:
    """[T, n] central finite differences (one-sided at the ends, or wrapped for a loop)."""
    if loop:
        return (np.roll(q, -1, axis=0) - np.roll(q, 1, axis=0)) * (fps / 2.0)
    return np.gradient(q, 1.0 / fps, axis=0)


def lowpass(x: np.ndarray, fps: float, cutoff: float = 6.0, order: int = 4,
            loop: bool = False) -> np.ndarray:
    """Zero-phase Butterworth low-pass along axis 0 (filtfilt; a loop is filtered periodically)."""
    if cutoff <= 0 or cutoff >= fps / 2:
        return x.copy()
    b, a = signal.butter(order, cutoff / (fps / 2.0))
    if loop:
        tiled = np.concatenate([x, x, x], axis=0)
        return signal.filtfilt(b, a, tiled, axis=0)[len(x): 2 * len(x)]
    pad = min(3 * max(len(a), len(b)), len(x) - 1)
    return signal.filtfilt(b, a, x, axis=0, padlen=pad)


def implied_force(z: np.ndarray, fps: float, gravity: float, cutoff: float = 6.0,
                  loop: bool = False) -> np.ndarray:
    """[T] 1 + z''/g of a centre-of-mass height z [T] (m) sampled at fps, z'' low-passed at
    `cutoff` Hz: the total vertical ground force (body weights) the motion asks of the floor, as
    its vertical momentum changes by gravity (g > 0, m/s^2) and the floor alone."""
    acc = velocities(velocities(np.asarray(z)[:, None], fps, loop), fps, loop)[:, 0]
    return 1.0 + lowpass(acc, fps, cutoff, loop=loop) / gravity


def resample(x: np.ndarray, fps_in: float, fps_out: float) -> np.ndarray:
    """[T', ...] cubic-spline resampling from fps_in to fps_out over the same time span."""
    if abs(fps_in - fps_out) < 1e-12:
        return x.copy()
    t_in = np.arange(len(x)) / fps_in
    t_out = np.arange(0.0, t_in[-1] + 1e-9, 1.0 / fps_out)
    return CubicSpline(t_in, x, axis=0)(t_out)


def heel_strikes(heel_height: np.ndarray, fraction: float = 0.08, loop: bool = False
                 ) -> np.ndarray:
    """Frames where the heel comes down: first frame of each ground phase. heel_height [T].

    A ground phase is a run of frames below min + fraction * (max - min) (0.08 finds the
    force-plate heel strikes of the OpenSim walk, 0.268 s and 1.412 s, at 0.29 s and 1.43 s, from
    the model's heel capsule after IK); only phases entered
    from above count (the first frame of a clip that starts on the ground is not a strike, unless
    the clip loops and its last frame is in the air).
    """
    lo, hi = heel_height.min(), heel_height.max()
    low = heel_height < lo + fraction * (hi - lo)
    before = np.roll(low, 1) if loop else np.concatenate([[True], low[:-1]])
    return np.flatnonzero(low & ~before)


def cut_cycle(q: np.ndarray, start: int, stop: int, drift_columns: list[int]) -> np.ndarray:
    """Frames [start, stop) made to loop: each column's end-to-start jump is spread linearly over
    the cycle, except `drift_columns` (forward travel), which keep their per-cycle advance."""
    cycle = q[start:stop].copy()
    jump = q[stop] - q[start]
    jump[drift_columns] = 0.0
    ramp = np.arange(stop - start)[:, None] / (stop - start)
    return cycle - ramp * jump[None, :]
