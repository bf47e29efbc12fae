"""MJX's Cholesky calls on the CPU: one matrix per LAPACK call under vmap, same numbers."""

import jax
import numpy as np

from mjxfoot import cpu_lapack


def _spd(shape, rng):
    a = rng.normal(size=shape + shape[-1:])
    return a @ np.swapaxes(a, -1, -2) + shape[-1] * np.eye(shape[-1])


def test_installed_on_cpu_and_equal_to_jax_under_nested_vmap():
    import mujoco.mjx  # noqa: F401  (through mjxfoot.mjx_import in the package)

    import mjxfoot.mjx_import  # noqa: F401

    assert jax.scipy.linalg.cho_factor is cpu_lapack.cho_factor  # the test machine is a CPU
    rng = np.random.default_rng(0)
    a, b = _spd((3, 4, 6), rng), rng.normal(size=(3, 4, 6))

    def ours(a, b):
        return cpu_lapack.cho_solve(cpu_lapack.cho_factor(a), b)

    def jax_own(a, b):
        return cpu_lapack._CHO_SOLVE(cpu_lapack._CHO_FACTOR(a), b)

    np.testing.assert_allclose(jax.jit(jax.vmap(jax.vmap(ours)))(a, b),
                               jax.vmap(jax.vmap(jax_own))(a, b), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(jax.vmap(ours, in_axes=(None, 0))(a[0, 0], b[0]),
                               jax.vmap(jax_own, in_axes=(None, 0))(a[0, 0], b[0]), rtol=1e-6,
                               atol=1e-8)


def test_vmapped_factorization_calls_lapack_one_matrix_at_a_time():
    a = _spd((8, 5), np.random.default_rng(1)).astype(np.float32)
    text = str(jax.make_jaxpr(jax.vmap(lambda m: cpu_lapack.cho_factor(m)[0]))(a))
    assert "scan[" in text  # the per-world loop
    line = next(x for x in text.splitlines() if "= cholesky" in x)
    assert "f32[5,5]" in line and "f32[8,5,5]" not in line  # one matrix per call
