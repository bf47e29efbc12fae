"""Find and load MS-Human-700's lower-body model, and make it ready for MJX.

The Locomotion model already is the paper's lower body: 36 joints, 100 muscle-tendon actuators, the
torso and arms welded (no DoF, no muscles). `make_mjx_ready` changes only what is listed in
`docs/model.md`: geom margins, collision filtering, and solver options.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import mujoco

from mjxfoot import constants as c
from mjxfoot.errors import ModelFormatError, ModelNotFoundError
from mjxfoot.paths import CHECKOUT

SHARED_MODEL_DIR = CHECKOUT.parent / "shared" / "models" / "ms-human-700"

_HOW_TO_GET = (
    f"pass --model-dir, set {c.MODEL_DIR_ENV}=/path/to/ms-human-700, "
    "`pip install mujoco-menagerie` (downloads "
    "'ms_human_700' once), or `git clone https://github.com/LNSGroup/MS-Human-700`"
)


def _menagerie_dir() -> Path | None:
    try:
        import mujoco_menagerie  # optional: downloads the model once into its cache
    except ImportError:
        return None
    robot = mujoco_menagerie.get(c.MENAGERIE_NAME)
    root = Path(robot.path())
    hits = sorted(root.rglob(c.MODEL_FILE))
    return hits[0].parent if hits else None


def find_model_dir(model_dir: str | os.PathLike | None = None) -> Path:
    """Directory holding `MS-Human-700-Locomotion.xml`.

    Order: the explicit argument, `$MJXFOOT_MSHUMAN_DIR`, `../shared/models/ms-human-700` seen from
    the repository root, the `mujoco-menagerie` package. An explicit path that lacks the model is an
    error rather than a fall-through, so a typo never silently loads another copy.
    """
    env = os.environ.get(c.MODEL_DIR_ENV)
    for origin, value in (("argument", model_dir), (c.MODEL_DIR_ENV, env)):
        if value:
            path = Path(value).expanduser()
            if not (path / c.MODEL_FILE).is_file():
                raise ModelNotFoundError(
                    f"{c.MODEL_FILE} not found in {path} (from {origin}); point it at the "
                    f"ms-human-700 folder, or {_HOW_TO_GET}"
                )
            return path
    if (SHARED_MODEL_DIR / c.MODEL_FILE).is_file():
        return SHARED_MODEL_DIR
    found = _menagerie_dir()
    if found is not None:
        return found
    raise ModelNotFoundError(f"MS-Human-700 model ({c.MODEL_FILE}) not found; {_HOW_TO_GET}")


def load_spec(model_dir: str | os.PathLike | None = None) -> mujoco.MjSpec:
    """The Locomotion model as an editable MjSpec (includes and meshes resolved from its folder)."""
    path = find_model_dir(model_dir) / c.MODEL_FILE
    try:
        spec = mujoco.MjSpec.from_file(str(path))
        spec.compile()
    except ValueError as err:  # MuJoCo reports parse and compile errors as ValueError
        raise ModelFormatError(f"malformed MJCF {path}: {err}; restore the original file") from err
    return spec


@dataclasses.dataclass(frozen=True)
class SolverOptions:
    """Solver settings for MJX (the original model asks Newton for 100 iterations)."""

    iterations: int = 8
    """Newton iterations per step. Measured: 4 diverges within 60 ms under full random activation
    (MuJoCo C, 2 ms step); 8 matches 100 (docs/model.md)."""
    ls_iterations: int = 16
    """Line-search iterations per Newton iteration."""
    timestep: float = 0.002
    """Physics step, s (500 Hz, as the paper)."""
    tolerance: float = 1e-8
    """Newton stops early once the cost improves less than this (MuJoCo's default). Under vmap a
    batch runs until its slowest world stops."""
    solver: str = "newton"
    """'newton' or 'cg' (cheaper iterations, more of them: a candidate where nv is large, flex)."""
    cone: str = "pyramidal"
    """Friction cone: 'pyramidal' (4 rows per condim-3 contact) or 'elliptic' (3)."""


def make_mjx_ready(spec: mujoco.MjSpec, solver: SolverOptions = SolverOptions()) -> mujoco.MjSpec:
    """Edit `spec` in place so that MJX simulates it; returns it.

    - geom margins 0 (MJX rejects margins on mesh pairs; the model used 1 mm everywhere);
    - collisions: the foot contacts against the floor only. The pelvis/sacrum/skull meshes touch
      the ground only after a fall (which ends an episode) and the leg skins only the other leg;
      in MJX every candidate pair costs constraint rows in every world, active or not;
    - Newton solver with few iterations, dense Jacobian, pyramidal cone.
    """
    foot = {n for side in c.SIDES for n in c.RIGID_FOOT_GEOMS[side]}
    for geom in spec.geoms:
        geom.margin = 0.0
        geom.gap = 0.0
        if geom.name == c.FLOOR_GEOM:
            geom.contype, geom.conaffinity = 1, 1
        elif geom.name in foot:
            geom.contype, geom.conaffinity = 0, 1
        else:
            geom.contype, geom.conaffinity = 0, 0
    set_solver(spec.option, solver)
    spec.option.jacobian = mujoco.mjtJacobian.mjJAC_DENSE
    return spec


def set_solver(opt, solver: SolverOptions) -> None:
    """Write `solver` into a spec's or model's option struct."""
    if solver.solver not in ("newton", "cg") or solver.cone not in ("pyramidal", "elliptic"):
        raise ValueError(f"solver {solver.solver!r} / cone {solver.cone!r}: use 'newton' or "
                         "'cg' and 'pyramidal' or 'elliptic'")
    opt.solver = {"newton": mujoco.mjtSolver.mjSOL_NEWTON, "cg": mujoco.mjtSolver.mjSOL_CG}[
        solver.solver]
    opt.iterations = solver.iterations
    opt.ls_iterations = solver.ls_iterations
    opt.cone = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL,
                "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}[solver.cone]
    opt.timestep = solver.timestep
    opt.tolerance = solver.tolerance


def model_files(model_dir: str | os.PathLike | None = None) -> list[str]:
    """The files the Locomotion model reads, relative to its folder: the MJCF and its includes,
    followed recursively, and every mesh, texture, height field and skin they name (MuJoCo
    resolves all of these against the main file's folder)."""
    from xml.etree import ElementTree

    root = find_model_dir(model_dir)
    seen, todo, assets = [], [c.MODEL_FILE], []
    while todo:
        name = todo.pop(0)
        if name in seen:
            continue
        seen.append(name)
        try:
            tree = ElementTree.parse(root / name)
        except (OSError, ElementTree.ParseError) as err:
            raise ModelFormatError(f"{root / name}: {err}; restore the original file") from err
        for el in tree.iter():
            if el.tag == "include":
                todo.append(el.get("file"))
            elif el.tag in ("mesh", "texture", "hfield", "skin") and el.get("file"):
                assets.append(el.get("file"))
    return seen + sorted(set(assets))
