"""Edge strain of the foot mesh: (length - rest length) / rest length, < 0 compression."""

from __future__ import annotations

import numpy as np


def edge_lengths(vertices: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """vertices [..., V, 3], edges [E, 2] -> lengths [..., E]."""
    v = np.asarray(vertices)
    return np.linalg.norm(v[..., edges[:, 1], :] - v[..., edges[:, 0], :], axis=-1)


def edge_strain(vertices: np.ndarray, edges: np.ndarray, rest_vertices: np.ndarray) -> np.ndarray:
    """Engineering strain [..., E] of each edge against the rest shape."""
    rest = edge_lengths(rest_vertices, edges)
    return edge_lengths(vertices, edges) / rest - 1.0
