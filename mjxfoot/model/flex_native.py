"""The paper's foot as a MuJoCo `flexcomp` (MuJoCo C only: MJX has no flex). The reference.

One radial slide DoF per vertex (`dof="radial"`), the ankle rim pinned, an equality on every edge
holding its rest length, Table I contact and edge parameters, and frequent-impact vertices tied to
the bone by a compliant equality on their radial DoF.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from mjxfoot import constants as c
from mjxfoot.model.foot_mesh import FootMesh
from mjxfoot.model.foot_params import FootParams


def _fmt(values) -> str:
    return " ".join(f"{v:g}" for v in np.atleast_1d(values))


def flexcomp_xml(mesh_path: Path, mesh: FootMesh, params: FootParams) -> str:
    """A one-body MJCF whose body `footroot` holds the flexcomp foot."""
    p = params
    return f"""<mujoco><worldbody><body name="footroot">
  <flexcomp name="{c.FLEX_NAME}" type="mesh" file="{mesh_path}" dim="2" dof="radial"
            radius="{p.vertex_radius:g}" mass="{p.mass:g}" rgba="0.85 0.6 0.5 1">
    <edge equality="true" solref="{_fmt(p.solref)}" solimp="{_fmt(p.solimp)}"/>
    <contact solref="{_fmt(p.solref)}" solimp="{_fmt(p.solimp)}" friction="{p.friction:g}"
             condim="3" priority="1" selfcollide="none" contype="0" conaffinity="1"/>
    <pin id="{_fmt(mesh.rim)}"/>
  </flexcomp>
</body></worldbody></mujoco>"""


def tie_vertices(mesh: FootMesh, params: FootParams) -> np.ndarray:
    """Indices of the free vertices nearest to the frequent-impact landmarks (mirrored for left)."""
    mirror = np.array([1.0, -1.0 if mesh.side == "l" else 1.0, 1.0])
    free = np.setdiff1d(np.arange(len(mesh.vertices)), mesh.rim)
    picks = []
    for landmark in params.tie_landmarks:
        target = mesh.sole_point() + np.asarray(landmark) * mirror
        d = np.linalg.norm(mesh.vertices[free] - target, axis=1)
        picks.append(int(free[np.argmin(d)]))
    return np.unique(picks)


def add_native_foot(
    spec: mujoco.MjSpec,
    side: str,
    mesh: FootMesh,
    mesh_path: Path,
    pos: np.ndarray,
    quat: np.ndarray,
    params: FootParams,
) -> None:
    """Attach the flexcomp foot to the calcaneus of `side` at (pos, quat) in the calcaneus frame."""
    child = mujoco.MjSpec.from_string(flexcomp_xml(mesh_path, mesh, params))
    frame = spec.body(c.CALCANEUS_BODY[side]).add_frame(pos=pos, quat=quat)
    prefix = f"{side}_"
    frame.attach_body(child.body("footroot"), prefix, "")
    for v in np.setdiff1d(np.arange(len(mesh.vertices)), mesh.rim):
        spec.body(f"{prefix}{c.FLEX_NAME}_{v}").first_joint().armature = params.radial_armature
    for v in tie_vertices(mesh, params):
        # flexcomp names vertex bodies <flex>_<i>; their single joint is the radial slide.
        body = spec.body(f"{prefix}{c.FLEX_NAME}_{v}")
        joint = body.first_joint()
        if not joint.name:
            joint.name = f"{prefix}{c.FLEX_NAME}_{v}_radial"
        spec.add_equality(
            type=mujoco.mjtEq.mjEQ_JOINT, name1=joint.name, data=np.zeros(12),
            solref=params.tie_solref, solimp=params.solimp,
            name=c.side_name(c.VERTEX_TIE, side, int(v)),
        )
