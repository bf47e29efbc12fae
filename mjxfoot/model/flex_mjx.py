"""The deformable foot from MJX-supported parts (MJX's JAX backend has no flex).

The same vertices, masses and radial axes as `flexcomp dof="radial"` makes (one small body per free
vertex with a slide joint along its radial direction), pinned vertices as sites on the foot's root
body, and each mesh edge as a spatial tendon between two vertex sites whose length is held either
by a tendon equality (the same constraint, row for row, as the native flex edge equality) or by a
spring-damper (or, `edges="foundation"`, by no edges at all: a spring-damper on each vertex's
own DoF; `edges="linear"`: the equality on a fixed tendon, the length to first order). Only
vertices near the sole carry a contact sphere. docs/flex_approximation.md compares the choices
against `flex-native`.
"""

from __future__ import annotations

import mujoco
import numpy as np

from mjxfoot import constants as c
from mjxfoot.model.flex_native import tie_vertices
from mjxfoot.model.foot_mesh import FootMesh
from mjxfoot.model.foot_params import FlexMjxParams, FootParams


def free_vertices(mesh: FootMesh, flex: FlexMjxParams) -> np.ndarray:
    """Boolean [V]: vertices that get a radial DoF (not on the rim, not above `dof_height`)."""
    free = np.ones(len(mesh.vertices), bool)
    free[mesh.rim] = False
    if flex.dof_height is not None:
        free &= mesh.vertices[:, 2] - mesh.vertices[:, 2].min() <= flex.dof_height
    return free


def _vertex_inertia(params: FootParams, n_vertices: int) -> tuple[float, np.ndarray]:
    mass = params.mass / n_vertices  # flexcomp spreads `mass` evenly over all vertices
    return mass, np.full(3, 0.4 * mass * params.vertex_radius**2)


def _foundation(params: FootParams, flex: FlexMjxParams, mass: float) -> tuple[float, float]:
    """(stiffness, damping) of each vertex DoF: zero unless `flex.edges == 'foundation'`."""
    if flex.edges != "foundation":
        return 0.0, 0.0
    k, m = flex.foundation_stiffness, params.radial_armature + mass
    return k, 2.0 * flex.foundation_damping_ratio * float(np.sqrt(k * m))


def radial_axes(vertices: np.ndarray) -> np.ndarray:
    """Each vertex's unit DoF axis, the radial direction of `flexcomp dof="radial"` (from the
    flex's origin, here the foot root), so both models move a vertex the same way."""
    return vertices / np.linalg.norm(vertices, axis=-1, keepdims=True)


def _add_vertex(root, side, i, pos, params, mass, inertia, collide, spring=(0.0, 0.0)):
    body = root.add_body(name=c.side_name(c.VERTEX_BODY, side, i), pos=pos, mass=mass,
                         inertia=inertia, explicitinertial=True)
    body.add_joint(name=c.side_name(c.VERTEX_JOINT, side, i), type=mujoco.mjtJoint.mjJNT_SLIDE,
                   axis=radial_axes(pos), limited=mujoco.mjtLimited.mjLIMITED_FALSE,
                   damping=spring[1], armature=params.radial_armature, stiffness=spring[0])
    body.add_site(name=c.side_name(c.VERTEX_BODY, side, i), pos=[0, 0, 0], group=4)
    if collide:
        body.add_geom(name=c.side_name(c.VERTEX_GEOM, side, i), type=mujoco.mjtGeom.mjGEOM_SPHERE,
                      size=[params.vertex_radius, 0, 0], contype=0, conaffinity=1, condim=3,
                      priority=1, friction=[params.friction, 0.005, 0.0001],
                      solref=params.solref, solimp=params.solimp, mass=0, density=0,
                      rgba=[0.85, 0.6, 0.5, 1])


def _edge_spring(mesh: FootMesh, free: np.ndarray, params: FootParams, mass: float,
                 spring_scale: float = 1.0):
    """Stiffness and damping [E] of spring edges matched to the equality they replace.

    A soft equality row gives a force d / A * (a_ref - a0), A its inverse effective mass, so the
    matching spring is k = d |solref_k| / A, b = d |solref_b| / A with d = solimp's dmax, times
    `spring_scale`.
    """
    v, e = mesh.vertices, mesh.edges()
    u = v[e[:, 1]] - v[e[:, 0]]
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    axes = radial_axes(v)
    inv_w = sum(free[e[:, k]] * np.sum(u * axes[e[:, k]], axis=1) ** 2 for k in (0, 1)) / (
        mass + params.radial_armature)
    scale = spring_scale * params.solimp[1] / np.maximum(inv_w, 1e-9)
    return -params.solref[0] * scale, -params.solref[1] * scale


def add_mjx_foot(spec, side, mesh, pos, quat, params: FootParams, flex: FlexMjxParams) -> None:
    """Attach the MJX-ready foot to the calcaneus of `side` at (pos, quat) in its frame."""
    root = spec.body(c.CALCANEUS_BODY[side]).add_body(name=f"{side}_footroot", pos=pos, quat=quat)
    free = free_vertices(mesh, flex)
    mass, inertia = _vertex_inertia(params, len(mesh.vertices))
    root.mass, root.inertia, root.explicitinertial = mass * (~free).sum(), inertia, True
    sole = mesh.vertices[:, 2].min()
    spring = _foundation(params, flex, mass)  # the same for every vertex
    for i, p in enumerate(mesh.vertices):
        if free[i]:
            _add_vertex(root, side, i, p, params, mass, inertia,
                        collide=p[2] - sole <= flex.contact_height, spring=spring)
        else:
            root.add_site(name=c.side_name(c.PIN_SITE, side, i), pos=p, group=4)
    _add_edges(spec, side, mesh, free, params, flex, mass)
    for v in tie_vertices(mesh, params):
        if free[v]:
            spec.add_equality(type=mujoco.mjtEq.mjEQ_JOINT, data=np.zeros(12),
                              name1=c.side_name(c.VERTEX_JOINT, side, int(v)),
                              solref=params.tie_solref, solimp=params.solimp,
                              name=c.side_name(c.VERTEX_TIE, side, int(v)))


def _add_edges(spec, side, mesh, free, params, flex, mass) -> None:
    edges = mesh.edges()
    site = [c.side_name(c.VERTEX_BODY if free[i] else c.PIN_SITE, side, i)
            for i in range(len(mesh.vertices))]
    if flex.edges == "spring":
        stiffness, damping = _edge_spring(mesh, free, params, mass, flex.spring_scale)
        # Explicit tendon damping summed over a vertex's edges breaks the 2 ms step (measured);
        # implicitfast integrates it implicitly (MJX too: derivative.deriv_smooth_vel).
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    elif flex.edges == "foundation":
        return  # each vertex DoF holds itself (`_foundation`)
    elif flex.edges not in ("equality", "linear"):
        raise ValueError(f"FlexMjxParams.edges={flex.edges!r}; use 'equality', 'linear', "
                         "'spring' or 'foundation'")
    for k, (a, b) in enumerate(edges):
        if not (free[a] or free[b]):
            continue  # both ends on the bone: the edge cannot change length
        name = c.side_name(c.EDGE_TENDON, side, k)
        tendon = spec.add_tendon(name=name, group=4)
        if flex.edges == "linear":
            _wrap_linear(tendon, side, mesh.vertices, free, a, b)
        else:
            tendon.wrap_site(site[a])
            tendon.wrap_site(site[b])
        if flex.edges in ("equality", "linear"):
            # data[0] = 0: hold the length the tendon has at qpos0, the rest shape.
            spec.add_equality(type=mujoco.mjtEq.mjEQ_TENDON, name1=name, data=np.zeros(12),
                              solref=params.solref, solimp=params.solimp)
        else:
            rest = float(np.linalg.norm(mesh.vertices[a] - mesh.vertices[b]))
            tendon.stiffness = [float(stiffness[k]), 0.0, 0.0]  # linear spring
            tendon.damping = [float(damping[k]), 0.0, 0.0]
            tendon.springlength = [rest, rest]


def _wrap_linear(tendon, side, v, free, a, b) -> None:
    """Edge (a, b) as a fixed tendon: its length to first order in the two radial DoFs.

    Both ends move along axes fixed in the foot's root frame, so the edge's length is a function
    of the two DoFs alone, whatever the leg does: L = |v_b + s_b n_b - v_a - s_a n_a|, whose
    gradient at rest is (-u.n_a, u.n_b), u the edge's unit vector. A fixed tendon with those
    coefficients has a constant Jacobian, none of a spatial tendon's per-step site kinematics.
    """
    u = (v[b] - v[a]) / np.linalg.norm(v[b] - v[a])
    for i, sign in ((a, -1.0), (b, 1.0)):
        if free[i]:
            tendon.wrap_joint(c.side_name(c.VERTEX_JOINT, side, int(i)),
                              sign * float(u @ radial_axes(v[i])))
