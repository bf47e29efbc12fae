"""`mjxfoot validate-solver`: which cheaper solver settings the full model can take.

A setting that makes the GPU step faster (fewer Newton or line-search iterations, CG, the elliptic
cone) counts only if the model still moves as it does under a converged solve. Each setting steps
the model in MuJoCo C (the same algorithms as MJX and MuJoCo Warp) from `init` under the same
random activations as the converged reference (Newton 100); the judge is the ground reaction force,
what the gait analysis reads, and whether the solve blew up.
"""

from __future__ import annotations

import copy
import dataclasses
import time

import mujoco
import numpy as np

from mjxfoot.model.musculoskeletal import SolverOptions, set_solver

REFERENCE = SolverOptions(iterations=100, ls_iterations=50)
GRF_TOLERANCE = 0.05
"""A setting holds if its mean |GRF - reference GRF| is within 5 % of the reference's mean GRF
(the flex foot's force target, docs/flex_approximation.md) and never blows up (MuJoCo C's
BADQPOS/BADQVEL/BADQACC warnings)."""

MODEL_SETTING = "the model's: Newton 8, line search 16"
"""The `SETTINGS` entry the model is built with (`SolverOptions()`); the others are candidates."""
SETTINGS = {
    MODEL_SETTING: SolverOptions(),
    "line search 8": SolverOptions(ls_iterations=8),
    "line search 4": SolverOptions(ls_iterations=4),
    "Newton 6": SolverOptions(iterations=6),
    "Newton 4": SolverOptions(iterations=4),
    "Newton 4, line search 4": SolverOptions(iterations=4, ls_iterations=4),
    "tolerance 1e-5": SolverOptions(tolerance=1e-5),
    "CG 20, line search 8": SolverOptions(solver="cg", iterations=20, ls_iterations=8),
    "CG 40, line search 8": SolverOptions(solver="cg", iterations=40, ls_iterations=8),
    "elliptic cone": SolverOptions(cone="elliptic"),
}


BAD = (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
       mujoco.mjtWarning.mjWARN_BADQACC)


def rollout(model: mujoco.MjModel, solver: SolverOptions, ctrls: np.ndarray) -> dict:
    """qpos and total contact normal force per step from `init`, the C step rate, and the time
    of a blow-up (MuJoCo C resets the data then, so the rollout stops there)."""
    model = copy.copy(model)  # the options are the model's: leave the caller's untouched
    set_solver(model.opt, solver)
    data = mujoco.MjData(model)
    data.qpos[:] = model.key_qpos[0]
    mujoco.mj_forward(model, data)
    qpos, grf, f6 = [], [], np.zeros(6)
    diverged_at = None
    start = time.perf_counter()
    for i, u in enumerate(ctrls):
        data.ctrl[:] = u
        mujoco.mj_step(model, data)
        if any(data.warning[w].number for w in BAD):
            # data.time restarted with MuJoCo's reset: count the steps instead
            diverged_at = round((i + 1) * model.opt.timestep, 6)
            break
        qpos.append(data.qpos.copy())
        total = 0.0
        for k in range(data.ncon):
            mujoco.mj_contactForce(model, data, k, f6)
            total += f6[0]
        grf.append(total)
    return {"qpos": np.array(qpos), "grf": np.array(grf), "diverged_at_s": diverged_at,
            "c_steps_per_s": max(len(qpos), 1) / (time.perf_counter() - start)}


def solver_report(model: mujoco.MjModel, settings: dict = SETTINGS, steps: int = 200,
                  seed: int = 0) -> dict:
    """Each setting against the converged reference under uniform random activations (0-1,
    changed every step: harsher than walking)."""
    ctrls = np.random.default_rng(seed).uniform(0.0, 1.0, (steps, model.nu))
    ref = rollout(model, REFERENCE, ctrls)
    scale = max(float(np.mean(np.abs(ref["grf"]))), 1e-9)
    rows = {}
    if ref["diverged_at_s"] is not None:
        raise FloatingPointError(f"the converged reference solve blew up at "
                                 f"{ref['diverged_at_s']:.3f} s: the model itself is unstable")
    for name, solver in settings.items():
        got = rollout(model, solver, ctrls)
        stable = got["diverged_at_s"] is None
        grf_rel = float(np.mean(np.abs(got["grf"] - ref["grf"])) / scale) if stable else None
        rows[name] = {
            "solver": dataclasses.asdict(solver), "diverged_at_s": got["diverged_at_s"],
            "max_qpos_dev": float(np.abs(got["qpos"] - ref["qpos"]).max()) if stable else None,
            "grf_rel_dev": grf_rel, "c_steps_per_s": got["c_steps_per_s"],
            "holds": stable and grf_rel <= GRF_TOLERANCE,
        }
    return {"steps": steps, "seed": seed, "reference": dataclasses.asdict(REFERENCE),
            "reference_mean_grf_n": float(np.mean(ref["grf"])), "grf_tolerance": GRF_TOLERANCE,
            "settings": rows}
