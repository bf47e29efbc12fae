"""Zero-moment point from whole-body centroidal dynamics, and its margin to the support polygon.

ZMP on flat ground (Kajita et al.): with total mass M, centre of mass c, its acceleration a,
the rate of the angular momentum about the centre of mass Ldot and gravity g (down, 9.81),
    x_zmp = c_x - (c_z - z_g) a_x / (a_z + g) - Ldot_y / (M (a_z + g))
    y_zmp = c_y - (c_z - z_g) a_y / (a_z + g) + Ldot_x / (M (a_z + g)).
It is computed from the motion, not from the contact forces, so it can leave the support polygon
(the convex hull of the engaged contact points) when the gait is dynamically unstable. The
stability margin is the signed distance from the ZMP to the polygon's boundary: positive inside.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, QhullError

G = 9.81


def zmp(com: np.ndarray, com_acc: np.ndarray, angmom_rate: np.ndarray, mass: float,
        ground_z: float = 0.0, g: float = G) -> np.ndarray:
    """ZMP [..., 2] from com [..., 3], com_acc [..., 3], angmom_rate [..., 3] (about the COM)."""
    fz = com_acc[..., 2] + g
    h = com[..., 2] - ground_z
    x = com[..., 0] - h * com_acc[..., 0] / fz - angmom_rate[..., 1] / (mass * fz)
    y = com[..., 1] - h * com_acc[..., 1] / fz + angmom_rate[..., 0] / (mass * fz)
    return np.stack([x, y], axis=-1)


def support_polygon(points: np.ndarray) -> np.ndarray | None:
    """Counter-clockwise hull vertices [K, 2] of contact points [N, 2]; None for fewer than 3
    points or a degenerate (collinear) set: there is no area to balance over."""
    points = np.asarray(points, float)
    if len(points) < 3:
        return None
    try:
        hull = ConvexHull(points)
    except QhullError:
        return None
    return points[hull.vertices]  # 2-D hulls come counter-clockwise


def margin(point: np.ndarray, polygon: np.ndarray | None) -> float:
    """Signed distance from `point` [2] to the polygon's boundary (> 0 inside); NaN if none."""
    if polygon is None:
        return float("nan")
    a, b = polygon, np.roll(polygon, -1, axis=0)
    edge = b - a
    t = np.clip(np.sum((point - a) * edge, axis=1) / np.sum(edge**2, axis=1), 0.0, 1.0)
    dist = np.linalg.norm(a + t[:, None] * edge - point, axis=1).min()
    cross = edge[:, 0] * (point[1] - a[:, 1]) - edge[:, 1] * (point[0] - a[:, 0])
    return float(dist if np.all(cross >= 0) else -dist)
