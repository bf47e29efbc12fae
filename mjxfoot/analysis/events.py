"""Gait events from foot contact, and gait cycles normalized to 0-100 %.

A foot is in stance while its vertical ground reaction force exceeds `threshold` (a fraction of
body weight, as force-plate practice does, so noise at light touch-down does not split a
stance). Contact changes shorter than `min_phase_s` are merged away. Heel strike = swing ->
stance, toe-off = stance -> swing. A gait cycle runs from one heel strike of a foot to its next.
"""

from __future__ import annotations

import dataclasses

import numpy as np

CYCLE_POINTS = 101  # 0, 1, ..., 100 % of the gait cycle


@dataclasses.dataclass(frozen=True)
class GaitEvents:
    """Sample indices of one foot's events in one episode."""

    heel_strikes: np.ndarray
    toe_offs: np.ndarray
    stance: np.ndarray  # bool [T]


def _debounce(on: np.ndarray, min_samples: int) -> np.ndarray:
    """Flip runs shorter than `min_samples` (inner runs only) until none is left."""
    on = on.copy()
    while True:
        edges = np.flatnonzero(np.diff(on.astype(np.int8))) + 1
        bounds = np.concatenate([[0], edges, [len(on)]])
        lengths = np.diff(bounds)
        inner = np.arange(1, len(lengths) - 1)
        short = inner[lengths[inner] < min_samples]
        if not len(short):
            return on
        k = short[np.argmin(lengths[short])]
        on[bounds[k]:bounds[k + 1]] = ~on[bounds[k]]


def gait_events(vertical_force: np.ndarray, dt: float, body_weight: float,
                threshold: float = 0.05, min_phase_s: float = 0.06) -> GaitEvents:
    """Heel strikes and toe-offs of one foot from its vertical force [T] (N)."""
    stance = _debounce(np.asarray(vertical_force) > threshold * body_weight,
                       max(1, round(min_phase_s / dt)))
    change = np.diff(stance.astype(np.int8))
    return GaitEvents(np.flatnonzero(change == 1) + 1, np.flatnonzero(change == -1) + 1, stance)


def gait_cycles(heel_strikes: np.ndarray, valid_until: int | None = None,
                tolerance: float = 0.5) -> list[tuple[int, int]]:
    """(start, end) sample pairs between successive heel strikes, ending by `valid_until`;
    cycles whose duration is off the median by more than `tolerance` (a fraction) are dropped
    (a stumble or a missed strike is not a gait cycle)."""
    hs = np.asarray(heel_strikes)
    if valid_until is not None:
        hs = hs[hs <= valid_until]
    pairs = list(zip(hs[:-1].tolist(), hs[1:].tolist(), strict=True))
    if not pairs:
        return []
    length = np.array([b - a for a, b in pairs])
    med = np.median(length)
    return [p for p, n in zip(pairs, length, strict=True) if abs(n - med) <= tolerance * med]


def normalize_cycle(signal: np.ndarray, start: int, end: int,
                    points: int = CYCLE_POINTS) -> np.ndarray:
    """signal [T, ...] between samples start..end resampled to `points` samples (0..100 %)."""
    x = np.arange(start, end + 1)
    seg = np.asarray(signal)[start:end + 1].reshape(len(x), -1)
    at = np.linspace(start, end, points)
    out = np.stack([np.interp(at, x, seg[:, j]) for j in range(seg.shape[1])], axis=1)
    return out.reshape((points,) + np.asarray(signal).shape[1:])


def stance_fraction(events: GaitEvents, start: int, end: int) -> float:
    """Share of the cycle start..end spent in stance."""
    return float(np.mean(events.stance[start:end]))
