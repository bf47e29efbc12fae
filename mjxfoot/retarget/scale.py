"""Segment scaling: bone lengths of the model matched to the subject through MjSpec."""

from __future__ import annotations

import mujoco
import numpy as np

# segment -> bodies scaled by its factor (right side; "_l" for left)
SEGMENTS = {
    "pelvis": ("pelvis",),
    "femur": ("femur_{s}", "patella_{s}"),
    "tibia": ("tibia_{s}",),
    "foot": ("talus_{s}", "calcn_{s}", "toes_{s}"),
}
# segment -> marker pair whose distance measures it (on both sides where the stem is sided)
MEASURES = {
    "pelvis": ("R.ASIS", "L.ASIS"),
    "femur": ("{S}.ASIS", "{S}.Knee"),
    "tibia": ("{S}.Knee", "{S}.Ankle"),
    "foot": ("{S}.Heel", "{S}.Toe"),
}


def scale_body(spec: mujoco.MjSpec, name: str, factor: float) -> None:
    """Scale one body's contents (children's positions, geoms, meshes, sites, joint anchors)."""
    if factor == 1.0:
        return
    body = spec.body(name)
    for child in body.bodies:
        child.pos = np.asarray(child.pos) * factor
    for site in body.sites:
        site.pos = np.asarray(site.pos) * factor
    for joint in body.joints:
        joint.pos = np.asarray(joint.pos) * factor
    for geom in body.geoms:
        geom.pos = np.asarray(geom.pos) * factor
        if geom.type == mujoco.mjtGeom.mjGEOM_MESH:
            mesh = spec.mesh(geom.meshname)
            mesh.scale = np.asarray(mesh.scale) * factor
        else:
            geom.size = np.asarray(geom.size) * factor


def scale_segments(spec: mujoco.MjSpec, factors: dict[str, float]) -> None:
    """Apply factors keyed 'pelvis', 'femur_r', 'tibia_l', ... (missing keys: 1)."""
    for segment, bodies in SEGMENTS.items():
        for side in ("r", "l") if segment != "pelvis" else ("",):
            factor = factors.get(f"{segment}_{side}" if side else segment, 1.0)
            for body in bodies:
                scale_body(spec, body.format(s=side), factor)
