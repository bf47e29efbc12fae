"""Correspondence sites: model points paired with markers or keypoints.

Anatomical markers of the common OpenSim gait marker set sit at bone landmarks found on
MS-Human-700's own bone meshes (e.g. the lateral femoral epicondyle is the most lateral femur vertex
within 5 cm of its distal end), pushed out by a skin offset. Cluster markers (thigh and shank
plates) have no landmark: their sites are registered from the data after a first IK pass.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

SKIN_OFFSET = 0.012  # m, marker centre above the bone surface (marker radius + soft tissue)


@dataclasses.dataclass(frozen=True)
class Landmark:
    """A bone landmark: the vertex of `geom` (right side) that maximizes `score`, among vertices
    passing `where`; both are functions of body-frame vertices [V, 3] (OpenSim frames: x anterior,
    y superior, z right)."""

    geom: str
    score: callable
    where: callable = lambda v: np.ones(len(v), bool)  # noqa: E731
    parent: bool = False
    """Attach the site to the parent of the mesh's body (the toe marker sits on a stiff shoe
    over the toes, so it moves with the calcaneus, not with the toe joint)."""


def _distal(v, span):
    return v[:, 1] < v[:, 1].min() + span


# Marker names as in the OpenSim Rajagopal (2016) walking data; right side, mirrored for left.
LANDMARKS = {
    "ASIS": Landmark("pelvis", lambda v: v[:, 0] + 0.3 * v[:, 2], lambda v: v[:, 1] > -0.03),
    "PSIS": Landmark("pelvis", lambda v: -v[:, 0], lambda v: (v[:, 2] > 0.02) & (v[:, 1] > 0)),
    "Knee": Landmark("femur", lambda v: v[:, 2], lambda v: _distal(v, 0.05)),
    "Ankle": Landmark("fibula", lambda v: v[:, 2], lambda v: _distal(v, 0.03)),
    "Heel": Landmark("foot", lambda v: -v[:, 0], lambda v: v[:, 1] < 0.02),
    "MT5": Landmark("foot", lambda v: v[:, 2], lambda v: v[:, 0] > 0.13),
    "Toe": Landmark("bofoot", lambda v: v[:, 0] + 0.5 * v[:, 1], parent=True),
}
MESH_OF = {"pelvis": "{s}_pelvis", "femur": "{s}_femur", "fibula": "{s}_fibula",
           "foot": "{s}_foot", "bofoot": "{s}_bofoot"}
CLUSTERS = {"TH": "femur_{side}", "SH": "tibia_{side}"}  # marker-name stem -> body
SIDE_PREFIX = {"r": "R.", "l": "L."}


def mesh_vertices(model: mujoco.MjModel, geom: str) -> tuple[np.ndarray, int]:
    """Vertices of a mesh geom in its body's frame [V, 3], and the body id."""
    g = model.geom(geom)
    mesh = model.geom_dataid[g.id]
    adr, num = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, model.geom_quat[g.id])
    return model.mesh_vert[adr: adr + num] @ rot.reshape(3, 3).T + model.geom_pos[g.id], \
        int(model.geom_bodyid[g.id])


def landmark_site(model: mujoco.MjModel, name: str, side: str) -> tuple[str, np.ndarray]:
    """(body name, local position) of anatomical marker `name` on `side`, skin offset included."""
    lm = LANDMARKS[name]
    verts, body = mesh_vertices(model, MESH_OF[lm.geom].format(s=side))
    mirror = np.array([1.0, 1.0, 1.0 if side == "r" else -1.0])
    v = verts * mirror  # score on the right-side convention
    ok = lm.where(v)
    best = np.flatnonzero(ok)[np.argmax(lm.score(v[ok]))]
    outward = v[best] - v.mean(axis=0)
    outward /= np.linalg.norm(outward)
    local = (v[best] + SKIN_OFFSET * outward) * mirror
    if lm.parent:  # express in the parent's frame at the joint's zero position
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.body_quat[body])
        local = model.body_pos[body] + rot.reshape(3, 3) @ local
        body = int(model.body_parentid[body])
    return model.body(body).name, local


def marker_kind(marker: str) -> tuple[str, str, str] | None:
    """('landmark'|'cluster', side, stem) for a marker name of the OpenSim set, else None."""
    for side, prefix in SIDE_PREFIX.items():
        if marker.startswith(prefix):
            stem = marker[len(prefix):]
            if stem in LANDMARKS:
                return "landmark", side, stem
            if stem[:2] in CLUSTERS and stem[2:].isdigit():
                return "cluster", side, stem[:2]
    return None


# The paper's 18 SMPL keypoints and the model points they pair with: joint centres are body
# origins; trunk points are fixed landmarks of the welded torso. (body, local position) in m.
SMPL_SITES = {
    "pelvis": ("pelvis", (-0.056, -0.03, 0.0)),
    "right_hip": ("femur_r", (0.0, 0.0, 0.0)), "left_hip": ("femur_l", (0.0, 0.0, 0.0)),
    "right_knee": ("tibia_r", (0.0, 0.0, 0.0)), "left_knee": ("tibia_l", (0.0, 0.0, 0.0)),
    "right_ankle": ("talus_r", (0.0, 0.0, 0.0)), "left_ankle": ("talus_l", (0.0, 0.0, 0.0)),
    "right_foot": ("toes_r", (0.0, 0.0, 0.0)), "left_foot": ("toes_l", (0.0, 0.0, 0.0)),
    "spine1": ("lumbar3", (0.0, 0.0, 0.0)), "spine2": ("thoracic12", (0.0, 0.0, 0.0)),
    "spine3": ("thoracic6", (0.0, 0.0, 0.0)), "neck": ("thoracic1", (0.0, 0.0, 0.0)),
    "head": ("head_neck", (0.0, 0.08, 0.0)),
    "right_collar": ("clavicle_r", (0.0, 0.0, 0.0)), "left_collar": ("clavicle_l", (0.0, 0.0, 0.0)),
    "right_shoulder": ("humerus_r", (0.0, 0.0, 0.0)),
    "left_shoulder": ("humerus_l", (0.0, 0.0, 0.0)),
}
SMPL_MEASURES = {
    "pelvis": ("right_hip", "left_hip"),
    "femur": ("{side}_hip", "{side}_knee"),
    "tibia": ("{side}_knee", "{side}_ankle"),
    "foot": ("{side}_ankle", "{side}_foot"),
}
