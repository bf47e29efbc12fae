"""The deformable foot's surface mesh: 223 vertices, 426 triangles, an open rim at the ankle.

Generated in code, deterministic. The shape is a smooth union of ellipsoids for the heel pad, the
midfoot, the metatarsal heads, the toes and the instep, minus the medial longitudinal arch, scaled
to the paper's bounding box (29.8 x 11.6 x 12 cm). Foot frame: x forward, z up, y to the left; the
right foot's medial side is +y; the origin is the radial centre inside the midfoot, from which each
vertex's radial DoF points (`sole_point` gives the heel-bottom corner). The left foot is the mirror
image (y -> -y).

Topology: vertices are spread evenly over the surface (farthest-point sampling), the open rim of
`N_RIM` vertices is a ring around the ankle. Triangles come from the convex hull of the points
projected onto an ellipsoid around the foot's centre (a spherical Delaunay triangulation) with one
extra pole vertex closing the ankle opening; dropping the pole's fan leaves a disc. For a disc,
V - E + F = 1 with 2E = 3F + rim, so 223 vertices and a rim of 18 give exactly 426 triangles.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import ConvexHull

from mjxfoot.errors import ModelFormatError

N_VERTICES = 223
N_TRIANGLES = 426
N_RIM = 2 * N_VERTICES - 2 - N_TRIANGLES  # 18: Euler's formula for a disc (see module docstring)
BBOX = (0.298, 0.116, 0.120)  # length, width, height, m (paper)

# (centre, radii) in metres, before scaling to BBOX. Right foot, medial = +y.
_LOBES = (
    ((0.045, 0.000, 0.040), (0.046, 0.034, 0.042)),  # heel pad (calcaneus)
    ((0.120, -0.008, 0.042), (0.070, 0.038, 0.044)),  # midfoot, lateral column
    ((0.195, 0.006, 0.028), (0.052, 0.058, 0.030)),  # metatarsal heads (ball)
    ((0.255, 0.012, 0.017), (0.043, 0.048, 0.018)),  # toes
    ((0.075, 0.002, 0.080), (0.055, 0.036, 0.060)),  # instep / ankle
)
_ARCH = ((0.125, 0.045, -0.004), (0.055, 0.030, 0.020))  # medial longitudinal arch (removed)
_CENTRE = np.array([0.12, 0.0, 0.045])
_HALF_EXTENT = np.array([0.15, 0.058, 0.06])
_ANKLE_AXIS = np.array([-0.35, 0.0, 1.0]) / np.linalg.norm([-0.35, 0.0, 1.0])
_ANKLE_HALF_ANGLE = np.deg2rad(32.0)  # opening of the rim seen from the centre


@dataclasses.dataclass(frozen=True)
class FootMesh:
    """A foot surface. vertices [V, 3] (m, foot frame), faces [F, 3], rim [R] (boundary loop)."""

    vertices: np.ndarray
    faces: np.ndarray
    rim: np.ndarray
    side: str = "r"

    def to_trimesh(self) -> trimesh.Trimesh:
        return trimesh.Trimesh(self.vertices, self.faces, process=False)

    def sole_point(self) -> np.ndarray:
        """Back-bottom-centre of the bounding box: x at the heel, z at the sole, y mid-width."""
        lo, hi = self.vertices.min(axis=0), self.vertices.max(axis=0)
        return np.array([lo[0], 0.5 * (lo[1] + hi[1]), lo[2]])

    def edges(self) -> np.ndarray:
        """Unique undirected edges [E, 2], sorted."""
        return np.unique(np.sort(self.to_trimesh().edges, axis=1), axis=0)


def _inside(points: np.ndarray) -> np.ndarray:
    """Smooth-union field of the lobes minus the arch: > 0 inside. points [..., 3]."""
    def q(centre, radii):
        return np.sum(((points - np.array(centre)) / np.array(radii)) ** 2, axis=-1)

    lobes = np.stack([1.0 - q(cen, rad) for cen, rad in _LOBES])
    union = np.log(np.sum(np.exp(8.0 * lobes), axis=0)) / 8.0
    arch = q(*_ARCH) - 1.0
    return -np.log(np.exp(-8.0 * union) + np.exp(-8.0 * arch)) / 8.0


def _surface_along(directions: np.ndarray, samples: int = 400) -> np.ndarray:
    """Outermost surface point along each ray from the centre. directions [N, 3] -> [N, 3]."""
    t = np.linspace(0.0, 0.25, samples)
    pts = _CENTRE + directions[:, None, :] * t[None, :, None]
    inside = _inside(pts) > 0
    last = samples - 1 - np.argmax(inside[:, ::-1], axis=1)
    lo, hi = t[last], t[np.minimum(last + 1, samples - 1)]
    for _ in range(30):  # bisection between the last inside and the first outside sample
        mid = 0.5 * (lo + hi)
        ok = _inside(_CENTRE + directions * mid[:, None]) > 0
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    return _CENTRE + directions * lo[:, None]


def _fibonacci_directions(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    phi = np.pi * (1.0 + 5.0**0.5) * i
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def _squash(directions: np.ndarray) -> np.ndarray:
    """Directions seen in the frame where the foot is about a unit sphere (normalized)."""
    s = directions / _HALF_EXTENT
    return s / np.linalg.norm(s, axis=-1, keepdims=True)


def _unsquash(directions: np.ndarray) -> np.ndarray:
    s = directions * _HALF_EXTENT
    return s / np.linalg.norm(s, axis=-1, keepdims=True)


def _rim_points() -> np.ndarray:
    """The ankle rim: a circle around the ankle axis in the squashed frame, on the surface."""
    axis = _squash(_ANKLE_AXIS)
    u = np.cross(axis, [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    theta = 2 * np.pi * np.arange(N_RIM) / N_RIM
    ring = np.cos(theta)[:, None] * u + np.sin(theta)[:, None] * v
    dirs = np.cos(_ANKLE_HALF_ANGLE) * axis + np.sin(_ANKLE_HALF_ANGLE) * ring
    return _surface_along(_unsquash(dirs))


def _farthest_points(candidates: np.ndarray, fixed: np.ndarray, n: int) -> np.ndarray:
    """n candidates chosen greedily farthest from everything chosen so far (even spacing)."""
    dist = np.min(np.linalg.norm(candidates[:, None] - fixed[None], axis=-1), axis=1)
    chosen = []
    for _ in range(n):
        k = int(np.argmax(dist))
        chosen.append(k)
        dist = np.minimum(dist, np.linalg.norm(candidates - candidates[k], axis=1))
    return candidates[chosen]


def _triangulate(points: np.ndarray) -> np.ndarray:
    """Faces of the open surface through `points` (rim first), outward-wound. [F, 3]."""
    on_sphere = _squash(points - _CENTRE)
    pole = len(points)
    hull = ConvexHull(np.vstack([on_sphere, _squash(_ANKLE_AXIS)]))
    faces = hull.simplices[~np.any(hull.simplices == pole, axis=1)]
    p0, p1, p2 = points[faces[:, 0]], points[faces[:, 1]], points[faces[:, 2]]
    outward = np.sum(np.cross(p1 - p0, p2 - p0) * (p0 + p1 + p2 - 3 * _CENTRE), axis=1) > 0
    return np.where(outward[:, None], faces, faces[:, ::-1])


def generate_foot_mesh(side: str = "r") -> FootMesh:
    """The paper's foot: 223 vertices, 426 triangles, rim of 18, box BBOX; deterministic."""
    rim = _rim_points()
    dense = _surface_along(_fibonacci_directions(12000))
    cos_open = _squash(dense - _CENTRE) @ _squash(_ANKLE_AXIS)
    away_from_ankle = cos_open < np.cos(_ANKLE_HALF_ANGLE + np.deg2rad(6.0))
    interior = _farthest_points(dense[away_from_ankle], rim, N_VERTICES - N_RIM)
    points = np.vstack([rim, interior])
    faces = _triangulate(points)
    lo, hi = points.min(axis=0), points.max(axis=0)
    scale = np.array(BBOX) / (hi - lo)
    # Origin at the radial centre: flexcomp's radial DoF points from the frame origin.
    points = (points - _CENTRE) * scale
    mesh = FootMesh(points, faces.astype(np.int64), np.arange(N_RIM), "r")
    validate_foot_mesh(mesh, "generated foot mesh")
    return mirror(mesh) if side == "l" else mesh


def mirror(mesh: FootMesh) -> FootMesh:
    """The other foot: y -> -y, with the winding reversed so normals stay outward."""
    other = "l" if mesh.side == "r" else "r"
    return FootMesh(mesh.vertices * [1.0, -1.0, 1.0], mesh.faces[:, ::-1].copy(), mesh.rim, other)


def boundary_loops(faces: np.ndarray) -> list[np.ndarray]:
    """Boundary vertex loops of a triangle mesh (edges used by one face only), in order."""
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    key = np.sort(directed, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    nxt = {int(a): int(b) for a, b in directed[counts[inverse.ravel()] == 1]}
    loops = []
    while nxt:
        start = next(iter(nxt))
        loop = [start]
        while (v := nxt.pop(loop[-1], None)) is not None and v != start:
            loop.append(v)
        loops.append(np.array(loop))
    return loops


def validate_foot_mesh(mesh: FootMesh, name: str) -> None:
    """Raise ModelFormatError naming `name` unless the mesh is the paper's kind of foot surface."""
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    fix = "regenerate it with `mjxfoot foot-mesh` or fix the file"
    if v.shape != (N_VERTICES, 3) or f.shape != (N_TRIANGLES, 3):
        raise ModelFormatError(
            f"{name}: {len(v)} vertices and {len(f)} triangles; the foot needs {N_VERTICES} and "
            f"{N_TRIANGLES}; {fix}")
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, uses = np.unique(edges, axis=0, return_counts=True)
    if uses.max() > 2:
        raise ModelFormatError(f"{name}: non-manifold (an edge is shared by {uses.max()} "
                               f"triangles); {fix}")
    loops = boundary_loops(f)
    if len(loops) != 1 or len(loops[0]) != N_RIM:
        raise ModelFormatError(f"{name}: needs one open rim of {N_RIM} vertices, has "
                               f"{[len(x) for x in loops]}; {fix}")
    area = np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    if area.min() < 1e-8 or not mesh.to_trimesh().is_winding_consistent:
        raise ModelFormatError(f"{name}: degenerate or inconsistently wound triangles; {fix}")


def save_obj(mesh: FootMesh, path: str | Path) -> Path:
    """Write the mesh as OBJ, vertex order kept (the rim is found again from the topology)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [f"# mjxfoot foot mesh, side {mesh.side}: {len(mesh.vertices)} vertices, "
             f"{len(mesh.faces)} triangles"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in mesh.vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in mesh.faces]
    path.write_text("\n".join(lines) + "\n")
    return path


def load_obj(path: str | Path, side: str = "r") -> FootMesh:
    """Read and validate a foot mesh OBJ (e.g. a user's own, instead of the generated one)."""
    path = Path(path)
    if not path.is_file():
        raise ModelFormatError(f"foot mesh not found: {path}; run `mjxfoot foot-mesh` to make it")
    try:
        tm = trimesh.load(path, process=False, force="mesh")
    except Exception as err:  # trimesh raises many types for unreadable files
        raise ModelFormatError(f"unreadable foot mesh {path}: {err}") from err
    faces = np.asarray(tm.faces, dtype=np.int64)
    loops = boundary_loops(faces) if len(faces) else []
    rim = loops[0] if len(loops) == 1 else np.zeros(0, np.int64)
    mesh = FootMesh(np.asarray(tm.vertices, dtype=float), faces, rim, side)
    validate_foot_mesh(mesh, str(path))
    return mesh
