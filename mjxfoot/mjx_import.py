"""Import MJX without its warning that the optional Warp backend is absent (we use the JAX one)."""

import contextlib
import io

with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx  # noqa: F401
