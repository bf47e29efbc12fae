"""Foot contact elements of a model variant and the per-sample contact readout (MuJoCo C data).

A contact element is what touches the ground: a rigid skin capsule (`rigid`), a vertex sphere
(`flex`), a flex vertex (`flex-native`). Each has a side and a rest position in the foot frame
(the foot mesh's frame on the calcaneus, the same for all variants), which orders the GRF
heatmap heel -> toe and places the plantar map. Vertical GRF on the flat floor is the sum of the
contacts' normal forces (friction is horizontal there).
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from mjxfoot import constants as c
from mjxfoot.model.build import BuiltModel, foot_meshes, foot_placement

# Plantar regions by position along the foot, heel = 0, toe tip = 1 (rearfoot / midfoot /
# forefoot with toes), the usual thirds of plantar-pressure masks.
REGIONS = ("heel", "midfoot", "forefoot")
REGION_EDGES = (0.3, 0.6)
ENGAGED_N = 1.0  # a contact element carrying more than this normal force is engaged


@dataclasses.dataclass(frozen=True)
class FootFrames:
    calcaneus: np.ndarray  # [2] body ids (r, l)
    rot: np.ndarray  # [2, 3, 3] foot frame -> calcaneus frame
    pos: np.ndarray  # [2, 3] foot-frame origin in the calcaneus frame
    heel_x: np.ndarray  # [2] mesh heel x (foot frame)
    length: np.ndarray  # [2] mesh length along x

    def to_foot(self, d: mujoco.MjData, side: int, points: np.ndarray) -> np.ndarray:
        b = self.calcaneus[side]
        local = (points - d.xpos[b]) @ d.xmat[b].reshape(3, 3)
        return (local - self.pos[side]) @ self.rot[side]

    def region(self, side: int, x: np.ndarray) -> np.ndarray:
        s = (x - self.heel_x[side]) / self.length[side]
        return np.digitize(s, REGION_EDGES)


@dataclasses.dataclass(frozen=True)
class ContactElements:
    side: np.ndarray  # [P] 0 right, 1 left
    rest_xy: np.ndarray  # [P, 2] rest position in the foot frame
    geom_elem: np.ndarray  # [ngeom] element of a geom, -1 if none
    flex_base: np.ndarray  # [nflex] element of a flex's vertex 0, -1 if none
    frames: FootFrames
    floor: int
    edges: np.ndarray | None  # [E, 2] foot-mesh edges (flex variants)
    rest_vertices: np.ndarray | None  # [V, 3]
    vertex_site: np.ndarray | None  # [2, V] site ids (flex)
    vertex_adr: np.ndarray | None  # [2] flexvert addresses (flex-native)

    @property
    def count(self) -> int:
        return len(self.side)


def _frames(built: BuiltModel, meshes) -> FootFrames:
    m = built.model
    rot, pos = [], []
    for side in c.SIDES:
        place = foot_placement(m, side, meshes[side])
        r = np.zeros(9)
        mujoco.mju_quat2Mat(r, place.quat)
        rot.append(r.reshape(3, 3))
        pos.append(place.pos)
    v = [meshes[s].vertices[:, 0] for s in c.SIDES]
    return FootFrames(np.array([m.body(c.CALCANEUS_BODY[s]).id for s in c.SIDES]),
                      np.array(rot), np.array(pos), np.array([x.min() for x in v]),
                      np.array([x.max() - x.min() for x in v]))


def _rigid_rest(built: BuiltModel, frames: FootFrames) -> tuple[list, list, list]:
    m = built.model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key(c.INIT_KEY).id)
    mujoco.mj_kinematics(m, d)
    geoms, sides, xy = [], [], []
    for k, side in enumerate(c.SIDES):
        for name in c.RIGID_FOOT_GEOMS[side]:
            g = m.geom(name).id
            geoms.append(g)
            sides.append(k)
            xy.append(frames.to_foot(d, k, d.geom_xpos[g][None])[0, :2])
    return geoms, sides, xy


def _site(m: mujoco.MjModel, side: str, i: int) -> int:
    """The site of mesh vertex i: on its vertex body if free, on the foot root if pinned."""
    for stem in (c.VERTEX_BODY, c.PIN_SITE):
        k = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, c.side_name(stem, side, i))
        if k >= 0:
            return k
    raise KeyError(f"no site for foot vertex {side} {i}")


def contact_elements(built: BuiltModel) -> ContactElements:
    m = built.model
    meshes = built.meshes or foot_meshes()
    frames = _frames(built, meshes)
    geom_elem, flex_base = np.full(m.ngeom, -1), np.full(max(m.nflex, 1), -1)
    edges = rest = sites = adr = None
    if built.variant == "rigid":
        geoms, sides, xy = _rigid_rest(built, frames)
        geom_elem[geoms] = np.arange(len(geoms))
    else:
        edges, rest = meshes["r"].edges(), meshes["r"].vertices
        sides, xy = [], []
        if built.variant == "flex":
            sites = np.array([[_site(m, s, i) for i in range(len(rest))] for s in c.SIDES])
            for k, side in enumerate(c.SIDES):
                for i, p in enumerate(meshes[side].vertices):
                    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM,
                                          c.side_name(c.VERTEX_GEOM, side, i))
                    if g >= 0:  # only vertices near the sole carry a contact sphere
                        geom_elem[g] = len(sides)
                        sides.append(k)
                        xy.append(p[:2])
        else:
            flex_id = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_FLEX, f"{s}_{c.FLEX_NAME}")
                       for s in c.SIDES]
            adr = m.flex_vertadr[flex_id]
            for k, side in enumerate(c.SIDES):
                flex_base[flex_id[k]] = len(sides)
                sides += [k] * len(meshes[side].vertices)
                xy += list(meshes[side].vertices[:, :2])
    return ContactElements(np.array(sides), np.array(xy), geom_elem, flex_base, frames,
                           m.geom(c.FLOOR_GEOM).id, edges, rest, sites, adr)
