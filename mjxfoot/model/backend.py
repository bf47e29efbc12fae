"""Which MJX implementation simulates a variant: `jax` (MJX's JAX backend, the default, every
platform) or `warp` (MuJoCo Warp through MJX: its own GPU kernels, also runs on the CPU); the
env and the learners also take `c` (MuJoCo C through a host callback, `c_backend`).

Both take the same lean MjModel and give an `mjx.Data` with the same public fields, so the env
and the learners do not change. What differs, and is handled here:

- Warp allocates contacts for all worlds at once (`naconmax` across the batch) and constraint
  rows per world (`njmax`); both are sized from the JAX backend's per-world sizes for this model,
  with a margin, so nothing is dropped. MuJoCo Warp warns when a buffer overflows.
- Warp needs the sparse Jacobian above 60 DoFs (`flex` has 170); MuJoCo C gives the same
  dynamics with either setting.
- Data from warp must be merged with `Data.where` (its contact buffer has no world axis).
- Warp is float32 only.
"""

from __future__ import annotations

import contextlib
import copy
import functools
import io
import warnings

import jax
import mujoco
import numpy as np

from mjxfoot.errors import MjxfootError, UnsupportedFeatureError

IMPLS = ("jax", "warp", "c")
"""`c`: MuJoCo C itself through a host callback (`mjxfoot.model.c_backend`), the CPU backend of
the env and the learners; the MJX functions here (`put_model`, `make_data`) take jax or warp."""
CONTACT_MARGIN = 2
"""Warp's contact buffer holds this many times the JAX backend's candidate contacts per world:
MuJoCo's own collision functions (which Warp follows) may return more points per pair."""
MIN_CONTACTS_PER_WORLD = 16
ROW_MARGIN = 2


def gpu_impl() -> str:
    """The backend for a GPU run: warp where it is installed and JAX sees one GPU (on one H100
    it steps the rigid model 3.5x faster than the JAX backend, docs/benchmarks.md), else jax
    (several devices: the worlds are split over them, which warp's batch-wide contact buffer
    does not allow)."""
    if not (jax.default_backend() == "gpu" and jax.device_count() == 1):
        return "jax"
    if warp_installed():
        return "warp"
    _warn_no_warp()
    return "jax"


NO_WARP_ON_GPU = ("MuJoCo Warp is not installed, so this GPU run uses MJX's JAX backend: its "
                  "training programs take minutes to compile and it steps the rigid model 3.5x "
                  "slower (docs/benchmarks.md); pip install 'mjxfoot[warp]'")


@functools.cache  # once a process
def _warn_no_warp() -> None:
    warnings.warn(NO_WARP_ON_GPU, stacklevel=3)


def default_impl() -> str:
    """The backend the presets train with: `gpu_impl()` on a GPU; on a CPU `c`, MuJoCo C itself
    (there it runs the imitation env about 8 times faster than MJX's JAX backend, and a training
    program compiles in seconds instead of minutes: docs/benchmarks.md)."""
    return gpu_impl() if jax.default_backend() == "gpu" else "c"


def check_impl(impl: str) -> None:
    if impl not in IMPLS:
        raise MjxfootError(f"impl={impl!r}: choose one of {IMPLS}")
    if impl == "warp" and not warp_installed():
        raise MjxfootError("impl='warp' needs NVIDIA Warp: pip install 'mjxfoot[warp]' "
                           "(warp-lang 1.20, the version mujoco-mjx 4.2 pins), or use impl=jax")


@functools.cache
def warp_installed() -> bool:
    with contextlib.redirect_stdout(io.StringIO()):  # MJX prints when warp is absent
        from mujoco.mjx import warp as mjx_warp
    return bool(mjx_warp.WARP_INSTALLED)


@functools.lru_cache(maxsize=8)  # one copy per model (MjModel hashes by identity), bounded
def physics_model(mjx_model: mujoco.MjModel, impl: str) -> mujoco.MjModel:
    """The MjModel the backend is given (for warp, a copy with the sparse Jacobian if needed)."""
    if impl != "warp" or mjx_model.nv <= 60:
        return mjx_model
    m = copy.deepcopy(mjx_model)
    m.opt.jacobian = mujoco.mjtJacobian.mjJAC_SPARSE
    return m


def put_model(model: mujoco.MjModel, impl: str, name: str, graph_mode=None):
    """`mjx.put_model` for `impl`; a feature the backend lacks raises UnsupportedFeatureError.
    `graph_mode` (warp): a `warp.JaxCallableGraphMode`, else MJX's default for the platform."""
    check_impl(impl)
    if impl == "c":
        raise MjxfootError(f"{name}: impl='c' is MuJoCo C itself, which the env and the learners "
                           "run (mjxfoot.model.c_backend); MJX takes impl=jax or impl=warp")
    from mjxfoot.mjx_import import mjx

    if impl == "warp":
        _quiet_warp()
    try:
        kw = {"graph_mode": graph_mode} if graph_mode is not None else {}
        mx = mjx.put_model(model, impl=impl, **kw)
    except (NotImplementedError, ValueError) as err:
        raise UnsupportedFeatureError(f"{name}: MJX ({impl}) rejects it: {err}") from err
    if impl == "warp":
        keep = overflow_warnings()
        mx = mx.replace(opt=mx.opt.replace(_impl=mx.opt._impl.replace(warn_overflow=keep)))
    return mx


def overflow_warnings() -> int:
    """Warp's `warn_overflow` mask: the buffer overflows (dropped contacts or rows), not the
    solver's iteration limits (8 Newton iterations is the documented setting, and the JAX
    backend stops there silently too)."""
    from mujoco.mjx.third_party.mujoco_warp._src.types import OverflowType as O

    return int(O.ALL & ~(O.ITERATIONS | O.LS_ITERATIONS))


@functools.cache
def _quiet_warp() -> None:
    import warp

    warp.config.quiet = True  # no banner
    warp.config.log_level = warp.LOG_WARNING  # nor a line per kernel module loaded


@functools.cache  # MjModel hashes by identity
def per_world_sizes(model: mujoco.MjModel) -> tuple[int, int]:
    """(candidate contacts, constraint rows) per world, as the JAX backend allocates them; for a
    model with flex (which the JAX backend cannot take) the bound of `flex_sizes`."""
    if model.nflex:
        return flex_sizes(model)
    from mjxfoot.mjx_import import mjx

    jax_model = copy.deepcopy(model)
    jax_model.opt.jacobian = mujoco.mjtJacobian.mjJAC_DENSE
    d = mjx.make_data(mjx.put_model(jax_model))
    return int(d._impl.contact.dist.shape[0]), int(d._impl.efc_J.shape[0])


EQ_ROWS = {int(mujoco.mjtEq.mjEQ_CONNECT): 3, int(mujoco.mjtEq.mjEQ_WELD): 6,
           int(mujoco.mjtEq.mjEQ_JOINT): 1, int(mujoco.mjtEq.mjEQ_TENDON): 1,
           int(mujoco.mjtEq.mjEQ_DISTANCE): 1}
FLEX_EQ = (int(mujoco.mjtEq.mjEQ_FLEX), int(mujoco.mjtEq.mjEQ_FLEXSTRAIN),
           int(mujoco.mjtEq.mjEQ_FLEXVERT))


def flex_sizes(model: mujoco.MjModel) -> tuple[int, int]:
    """An upper bound of a flex model's (contacts, constraint rows) per world: every flex vertex
    on the floor at once (one contact each), four points per pair of colliding geoms, every
    equality row (a flex equality one per edge), every limit, and the pyramidal cone's
    2 (condim - 1) rows per contact."""
    can = model.geom_contype[:, None] & model.geom_conaffinity[None, :]
    pairs = int(np.triu((can | can.T) > 0, 1).sum())
    contacts = int(model.nflexvert) + 4 * pairs
    eq = sum(int(model.flex_edgenum[model.eq_obj1id[i]]) if int(model.eq_type[i]) in FLEX_EQ
             else EQ_ROWS[int(model.eq_type[i])] for i in range(model.neq))
    condim = int(max(model.geom_condim.max(initial=1), model.flex_condim.max(initial=1)))
    rows = (eq + int(model.jnt_limited.sum()) + int(model.tendon_limited.sum())
            + contacts * max(2 * (condim - 1), 1))
    return contacts, rows


def make_data(model: mujoco.MjModel, impl: str, worlds: int = 1, like=None):
    """One world's initial `mjx.Data`; for warp its contact buffer holds `worlds` worlds, or is
    as large as `like`'s (a Data of the same batch: warp's buffer sizes are static metadata)."""
    from mjxfoot.mjx_import import mjx

    if impl == "jax":
        return mjx.make_data(model)
    if like is not None:
        naconmax, njmax = like._impl.naconmax, like._impl.njmax
    else:
        naconmax, njmax = buffer_sizes(model, worlds)
    return mjx.make_data(model, impl="warp", naconmax=naconmax, njmax=njmax)


def buffer_sizes(model: mujoco.MjModel, worlds: int,
                 row_margin: float = ROW_MARGIN) -> tuple[int, int]:
    """Warp's (contacts for all `worlds`, constraint rows per world) for `model`: the JAX
    backend's per-world sizes with their margins (`row_margin` rows)."""
    contacts, rows = per_world_sizes(model)
    if model.nflex:  # `flex_sizes` is a bound already
        return worlds * max(contacts, MIN_CONTACTS_PER_WORLD), max(rows, 8)
    return (worlds * max(CONTACT_MARGIN * contacts, MIN_CONTACTS_PER_WORLD),
            max(int(row_margin * rows), 8))

