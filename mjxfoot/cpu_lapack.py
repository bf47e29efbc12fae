"""MJX's Cholesky factor and solve on the CPU without a deadlock in jaxlib's batched LAPACK.

Under vmap, jaxlib's CPU LAPACK kernels (potrf, trsm) split the batch over XLA's intra-op thread
pool from inside that same pool and wait for the pieces. When every pool thread is such a waiter
(two concurrent factorizations on a 2-core machine), nothing runs them and the program never
finishes: seen here as the `flex` training iteration hanging forever in `block_until_ready`,
every thread idle, gdb stacks parked in `jax::ParallelBatchMap` under `CholeskyFactorization`.
On the CPU, `install()` routes `jax.scipy.linalg.cho_factor`/`cho_solve` (what MJX's Newton
solver, mass-matrix factorization and implicit integrator call) through a per-world `lax.map`
under vmap, so each LAPACK call factors one matrix inline. Same arithmetic, one matrix at a time;
GPUs (cuSOLVER) are left alone.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import custom_batching

_CHO_FACTOR = jax.scipy.linalg.cho_factor
_CHO_SOLVE = jax.scipy.linalg.cho_solve


def _per_item(fn, axis_size, in_batched, *args):
    args = [a if b else jnp.broadcast_to(a, (axis_size,) + a.shape)
            for a, b in zip(args, in_batched, strict=True)]
    return jax.lax.map(lambda xs: fn(*xs), tuple(args)), True


@custom_batching.custom_vmap
def _factor(a):
    return _CHO_FACTOR(a, lower=False)[0]


@_factor.def_vmap
def _factor_vmap(axis_size, in_batched, a):
    return _per_item(_factor, axis_size, in_batched, a)


@custom_batching.custom_vmap
def _solve(c, b):
    return _CHO_SOLVE((c, False), b)


@_solve.def_vmap
def _solve_vmap(axis_size, in_batched, c, b):
    return _per_item(_solve, axis_size, in_batched, c, b)


def cho_factor(a, lower=False, overwrite_a=False, check_finite=True):
    """`jax.scipy.linalg.cho_factor`, batched one matrix at a time (upper factor)."""
    if lower:
        return _CHO_FACTOR(a, lower=True)
    return _factor(a), False


def cho_solve(c_and_lower, b, overwrite_b=False, check_finite=True):
    """`jax.scipy.linalg.cho_solve`, batched one system at a time (upper factor)."""
    c, lower = c_and_lower
    if lower:
        return _CHO_SOLVE(c_and_lower, b)
    return _solve(c, b)


def install() -> bool:
    """On the CPU backend, use the functions above for MJX; returns whether it did."""
    if jax.default_backend() != "cpu":
        return False
    jax.scipy.linalg.cho_factor, jax.scipy.linalg.cho_solve = cho_factor, cho_solve
    return True
