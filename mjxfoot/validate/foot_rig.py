"""A single foot on flat ground, loaded like the body loads it: the fidelity test bed.

The rig's body (named as the calcaneus, so the foot builders attach to it unchanged) hangs on a
vertical slide carrying a body-weight share and a pitch hinge driven by a stiff position servo; the
foot mesh sits where it sits on the musculoskeletal model (sole at the rig's z = 0 when the body is
at its rest height). `flex` and `flex-native` feet are added by the same code as in `build`.
"""

from __future__ import annotations

import mujoco
import numpy as np

from mjxfoot import constants as c
from mjxfoot.model.flex_mjx import add_mjx_foot
from mjxfoot.model.flex_native import add_native_foot
from mjxfoot.model.foot_mesh import FootMesh
from mjxfoot.model.foot_params import FlexMjxParams, FootParams
from mjxfoot.model.musculoskeletal import SolverOptions, set_solver

SIDE = "r"
PITCH_ACTUATOR = "pitch_servo"
RIG_SOLVER = SolverOptions(iterations=50, ls_iterations=50)
"""The rig's reference solve: converged Newton (MuJoCo's default line search), the model's 2 ms."""


def rig_spec(load_mass: float, solver: SolverOptions = RIG_SOLVER) -> mujoco.MjSpec:
    if solver.timestep != RIG_SOLVER.timestep:
        raise ValueError(f"rig timestep {solver.timestep}: the rig compares feet sample by sample "
                         f"at {RIG_SOLVER.timestep} s; change the solver, not the step")
    spec = mujoco.MjSpec()
    set_solver(spec.option, solver)
    spec.worldbody.add_geom(name=c.FLOOR_GEOM, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2, 2, 0.1],
                            contype=1, conaffinity=1)
    body = spec.worldbody.add_body(name=c.CALCANEUS_BODY[SIDE], pos=[0, 0, 0], mass=load_mass,
                                   inertia=[1.0, 1.0, 1.0], explicitinertial=True)
    body.add_joint(name="rig_z", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1])
    body.add_joint(name="rig_pitch", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0],
                   damping=300.0)  # joint damping: implicit in Euler, stable
    act = spec.add_actuator(name=PITCH_ACTUATOR, target="rig_pitch",
                            trntype=mujoco.mjtTrn.mjTRN_JOINT)
    act.set_to_position(kp=2.0e4)
    return spec


def build_rig(variant: str, mesh: FootMesh, load_mass: float, foot: FootParams = FootParams(),
              flex: FlexMjxParams = FlexMjxParams(), mesh_path=None,
              solver: SolverOptions = RIG_SOLVER) -> mujoco.MjModel:
    """The rig with a `flex` or `flex-native` foot. Foot frame = rig frame shifted so sole z = 0."""
    spec = rig_spec(load_mass, solver)
    pos = -mesh.sole_point() * [0, 0, 1]
    quat = np.array([1.0, 0, 0, 0])
    if variant == "flex":
        add_mjx_foot(spec, SIDE, mesh, pos, quat, foot, flex)
    elif variant == "flex-native":
        add_native_foot(spec, SIDE, mesh, mesh_path, pos, quat, foot)
    else:
        raise ValueError(f"rig variant {variant!r}: use 'flex' or 'flex-native'")
    return spec.compile()
