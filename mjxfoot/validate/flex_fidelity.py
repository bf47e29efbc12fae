"""`mjxfoot validate-flex`: the MJX-ready foot (`flex`) against MuJoCo's native flex foot.

Both feet stand on the rig of `foot_rig` (MuJoCo C, same mesh, same Table I parameters) in the
paper's loading cases; the metrics are those of the plantar analysis: total normal force, centre
of pressure, vertices in contact, peak vertex displacement, heel/midfoot/forefoot force split.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from mjxfoot.constants import CALCANEUS_BODY
from mjxfoot.model.build import FOOT_MESH_FILE, MESH_DIR
from mjxfoot.model.foot_mesh import FootMesh
from mjxfoot.model.foot_params import FlexMjxParams, FootParams
from mjxfoot.model.musculoskeletal import SolverOptions
from mjxfoot.validate.foot_rig import RIG_SOLVER, SIDE, build_rig

GRAVITY = 9.81
TARGETS = {"force_rel": 0.05, "cop_mm": 10.0, "contacts_rel": 0.20, "split_points": 10.0}
CONTACT_FORCE_MIN = 0.5  # N: a vertex counts as engaged above this normal force


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A loading case: pitch (rad, + = toes down) ramps from pitch0 to pitch1 over `duration`."""

    name: str
    pitch0: float
    pitch1: float
    duration: float = 0.5
    drop: float = 0.0  # m above first touch at the start
    load_mass: float = 60.0  # kg carried by the foot (body weight in single support)


SCENARIOS = (
    Scenario("stance_heel", -0.15, -0.15),
    Scenario("stance_flat", 0.0, 0.0),
    Scenario("stance_forefoot", 0.2, 0.2),
    Scenario("drop", 0.0, 0.0, duration=0.4, drop=0.02),
    Scenario("roll_heel_to_toe", -0.15, 0.25, duration=0.8),
)


def _foot_frame_x(mesh: FootMesh, x: np.ndarray) -> np.ndarray:
    """Fraction of foot length from the heel, [N]."""
    lo, hi = mesh.vertices[:, 0].min(), mesh.vertices[:, 0].max()
    return (x - lo) / (hi - lo)


def plantar_metrics(model, data, mesh: FootMesh, flex_qpos: np.ndarray) -> dict:
    """Contact metrics of the rig's foot at one instant (forces in N, COP in the foot frame, m)."""
    body = model.body(CALCANEUS_BODY[SIDE]).id
    rot, origin = data.xmat[body].reshape(3, 3), data.xpos[body]
    forces, points = [], []
    f6 = np.zeros(6)
    for k in range(data.ncon):
        mujoco.mj_contactForce(model, data, k, f6)
        forces.append(f6[0])
        points.append(rot.T @ (data.contact.pos[k] - origin))
    forces = np.array(forces).reshape(-1)
    points = np.array(points).reshape(-1, 3)
    total = float(forces.sum())
    cop = (forces @ points[:, :2] / total) if total > 1e-9 else np.zeros(2)
    frac = _foot_frame_x(mesh, points[:, 0])  # rig and foot frames share x
    split = [forces[(frac >= a) & (frac < b)].sum() for a, b in ((-1, 0.3), (0.3, 0.6), (0.6, 2))]
    return {
        "force": total,
        "cop": cop.tolist(),
        "contacts": int(np.sum(forces > CONTACT_FORCE_MIN)),
        "peak_displacement": float(np.abs(data.qpos[flex_qpos]).max()),
        "split": (100.0 * np.array(split) / max(total, 1e-9)).tolist(),
    }


def _start_height(mesh: FootMesh, pitch: float, radius: float, drop: float) -> float:
    rig_pts = mesh.vertices - [0, 0, mesh.vertices[:, 2].min()]
    z = -np.sin(pitch) * rig_pts[:, 0] + np.cos(pitch) * rig_pts[:, 2]
    return radius + drop - z.min()


def simulate(variant: str, mesh: FootMesh, sc: Scenario, foot: FootParams, flex: FlexMjxParams,
             mesh_path=None, every: int = 5, solver: SolverOptions = RIG_SOLVER) -> list[dict]:
    """Metrics every `every` steps of one scenario on one foot variant (MuJoCo C)."""
    model = build_rig(variant, mesh, sc.load_mass, foot, flex, mesh_path, solver)
    data = mujoco.MjData(model)
    data.qpos[0] = _start_height(mesh, sc.pitch0, foot.vertex_radius, sc.drop)
    data.qpos[1] = sc.pitch0
    steps = int(round(sc.duration / model.opt.timestep))
    flex_qpos = np.arange(2, model.nq)
    series = []
    for i in range(steps):
        data.ctrl[0] = sc.pitch0 + (sc.pitch1 - sc.pitch0) * i / max(steps - 1, 1)
        mujoco.mj_step(model, data)
        if (i + 1) % every == 0:
            series.append({"t": float(data.time), **plantar_metrics(model, data, mesh, flex_qpos)})
    if not np.all(np.isfinite(data.qpos)) or data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number:
        raise FloatingPointError(f"{variant} foot diverged in scenario {sc.name}")
    return series


def summarize(series: list[dict], sc: Scenario) -> dict:
    """One number per metric: the last 0.1 s mean for static cases, time means otherwise."""
    if sc.name.startswith("stance"):
        series = [s for s in series if s["t"] > sc.duration - 0.1]
    out = {k: np.mean([s[k] for s in series], axis=0).tolist()
           for k in ("force", "cop", "contacts", "split")}
    out["peak_displacement"] = max(s["peak_displacement"] for s in series)
    out["peak_force"] = max(s["force"] for s in series)
    return out


def _differences(ref: list[dict], approx: list[dict]) -> dict:
    """Worst differences over time between two equally sampled series (loaded samples only)."""
    f_ref = np.array([s["force"] for s in ref])
    f_app = np.array([s["force"] for s in approx])
    loaded = f_ref > 0.2 * f_ref.max()
    cop = np.linalg.norm(np.array([s["cop"] for s in ref]) - [s["cop"] for s in approx], axis=1)
    n_ref = np.array([s["contacts"] for s in ref], float)
    n_app = np.array([s["contacts"] for s in approx], float)
    split = np.abs(np.array([s["split"] for s in ref]) - [s["split"] for s in approx]).max(axis=1)
    return {
        "force_rel": float(np.mean(np.abs(f_app - f_ref)[loaded]) / np.mean(f_ref[loaded])),
        "cop_mm": float(1e3 * np.mean(cop[loaded])),
        "contacts_rel": float(abs(n_app[loaded].mean() - n_ref[loaded].mean())
                              / max(n_ref[loaded].mean(), 1.0)),
        "split_points": float(np.mean(split[loaded])),
    }


def compare(mesh: FootMesh, mesh_path, foot: FootParams = FootParams(),
            flex: FlexMjxParams = FlexMjxParams(), scenarios=SCENARIOS,
            solver: SolverOptions = RIG_SOLVER) -> dict:
    """Native vs MJX-ready foot over all scenarios: summaries, differences, pass/fail per target.

    Differences are means over the loaded part of each run (force above 20 % of its peak), so a
    static stance is judged on its settled state and the drop and roll on their whole course.
    `solver` is the `flex` foot's solve (the native reference keeps the rig's converged one): a
    cheaper setting is judged by how far it moves the foot from the reference.
    """
    report = {"targets": TARGETS, "flex": dataclasses.asdict(flex),
              "flex_solver": dataclasses.asdict(solver),
              "reference_solver": dataclasses.asdict(RIG_SOLVER), "scenarios": {}}
    for sc in scenarios:
        ref = simulate("flex-native", mesh, sc, foot, flex, mesh_path)
        try:
            app = simulate("flex", mesh, sc, foot, flex, mesh_path, solver=solver)
        except FloatingPointError as err:  # a cheap solve that blows up fails, it is not a crash
            report["scenarios"][sc.name] = {"diverged": str(err),
                                            "pass": {k: False for k in TARGETS}}
            continue
        if sc.name.startswith("stance"):
            keep = [i for i, s in enumerate(ref) if s["t"] > sc.duration - 0.1]
            ref, app = [ref[i] for i in keep], [app[i] for i in keep]
        diff = _differences(ref, app)
        report["scenarios"][sc.name] = {
            "flex_native": summarize(ref, sc), "flex": summarize(app, sc), "difference": diff,
            "pass": {k: diff[k] <= TARGETS[k] for k in TARGETS},
        }
    report["all_pass"] = all(all(s["pass"].values()) for s in report["scenarios"].values())
    return report


def mjx_vs_c_rig(mesh: FootMesh, steps: int = 100, foot: FootParams = FootParams(),
                 flex: FlexMjxParams = FlexMjxParams(),
                 solver: SolverOptions = RIG_SOLVER, variant: str = "flex",
                 impl: str = "jax") -> dict:
    """A rig (`flex`, or `flex-native` on impl=warp) stepped in MJX and in MuJoCo C from the same
    state (a 1 cm drop, flat)."""
    from mjxfoot.validate.mjx_parity import rollout_c, rollout_mjx

    mesh_path = (MESH_DIR / FOOT_MESH_FILE.format(side=SIDE)).resolve()
    model = build_rig(variant, mesh, 60.0, foot, flex, mesh_path=mesh_path, solver=solver)
    q0 = model.qpos0.copy()
    q0[0] = _start_height(mesh, 0.0, foot.vertex_radius, 0.01)
    ctrls = np.zeros((steps, model.nu))
    ref, got = rollout_c(model, q0, ctrls), rollout_mjx(model, q0, ctrls, impl)
    return {
        "variant": variant,
        "impl": impl,
        "steps": steps,
        "rig_height_max_dev_mm": float(1e3 * np.abs(got[:, 0] - ref[:, 0]).max()),
        "vertex_max_dev_mm": float(1e3 * np.abs(got[:, 2:] - ref[:, 2:]).max()),
        "rig_height_final_mm": {"c": float(1e3 * ref[-1, 0]), "mjx": float(1e3 * got[-1, 0])},
        "finite": bool(np.all(np.isfinite(got))),
    }
