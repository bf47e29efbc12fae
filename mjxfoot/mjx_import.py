"""Import MJX without its warning that the optional Warp backend is absent (we use the JAX one),
and, on the CPU, with the batched-Cholesky deadlock avoided (`mjxfoot.cpu_lapack`)."""

import contextlib
import io

from mjxfoot import cpu_lapack

with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx  # noqa: F401

cpu_lapack.install()
