#!/bin/bash
# Sourced by the GPU scripts: make mjxfoot importable on the device machine. With the pack of
# benchmarks/gpu_bundle.sh: each carried part is kept in /tmp/devpack (the machine keeps /tmp
# while warm); the base (mujoco, mujoco-mjx, the model: the JAX backend) is unpacked into
# /tmp/pack as soon as all its pieces are here, warp once all of its are (.devpack1/base.parts,
# warp.parts). Else the carried .whl/ (no warp) is installed as before.
# an active environment that already runs mjxfoot (this repository's .venv) is used as it is
if [ -n "${VIRTUAL_ENV:-}" ] && python3 -c "import mujoco, mjxfoot" 2>/dev/null; then
  export PYTHONFAULTHANDLER=1 PYTHONUNBUFFERED=1; return 0 2>/dev/null || exit 0
fi
mkdir -p /tmp/devpack /tmp/pack
for f in .devpack[0-9]*/*; do
  [ -f "$f" ] && [ ! -f "/tmp/devpack/${f##*/}" ] && cp "$f" /tmp/devpack/
done
python3 - <<'PY' || exit 1
import io, lzma, os, tarfile
d = "/tmp/devpack"
def unpack(parts, done):
    if os.path.exists(done) or not all(os.path.exists(f"{d}/{p}") for p in parts):
        return
    data = b"".join(open(f"{d}/{p}", "rb").read() for p in parts)
    tarfile.open(fileobj=io.BytesIO(lzma.decompress(data))).extractall("/tmp/pack")
def pieces(name):  # an older pack held base whole, as base.tar.xz
    if os.path.exists(f"{d}/{name}.tar.xz"):
        return [f"{name}.tar.xz"]
    n = int(open(f"{d}/{name}.parts").read()) if os.path.exists(f"{d}/{name}.parts") else 2
    return [f"{name}.{i}" for i in range(1, n + 1)]
unpack(pieces("base"), "/tmp/pack/site/mujoco")
unpack(pieces("warp"), "/tmp/pack/site/warp")
PY
if [ -d /tmp/pack/site/mujoco ]; then
  export PYTHONPATH=/tmp/pack/site:$PWD MJXFOOT_MSHUMAN_DIR=/tmp/pack/devshared/models/ms-human-700
  [ -d /tmp/pack/site/warp ] || echo "gpu_env.sh: the JAX backend only; impl=warp once every part of the pack has been carried, while warm"
elif [ -f /tmp/devpack/base.parts ]; then  # a part's call before the base is whole: not an error
  echo "gpu_env.sh: the pack's pieces so far: $(ls /tmp/devpack | tr '\n' ' '); carry its next part"
  return 0 2>/dev/null || exit 0
elif [ -d .whl ]; then
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site .whl/*.whl || exit 1
  export PYTHONPATH=/tmp/site:$PWD
  [ -d .devshared/models/ms-human-700 ] && export MJXFOOT_MSHUMAN_DIR=$PWD/.devshared/models/ms-human-700
else
  echo "gpu_env.sh: no pack here: carry .devpack1 (benchmarks/gpu_bundle.sh) or .whl"; return 3 2>/dev/null || exit 3
fi
# Headless rendering (mjxfoot render, issue 8): the image has no PyOpenGL, without which mujoco
# drops its Renderer (2026-12-20), and maybe no GL loaders. A call that renders carries .gl/
# (PyOpenGL's wheel and libglvnd's debs; docs/training_log.md says how to fill it): kept in /tmp
# while the machine is warm.
if [ -d .gl ] && [ ! -d /tmp/glsite/OpenGL ]; then
  for f in .gl/*.deb; do dpkg -x "$f" /; done; ldconfig
  python3 -m pip install -q --no-index --no-deps --no-compile --target /tmp/glsite .gl/*.whl
fi
if [ -d /tmp/glsite/OpenGL ]; then
  export PYTHONPATH=${PYTHONPATH:+$PYTHONPATH:}/tmp/glsite MUJOCO_GL=${MUJOCO_GL:-egl}
  egl=/usr/local/nvidia/share/glvnd/egl_vendor.d/10_nvidia.json  # the card's EGL driver
  [ -f $egl ] && export __EGL_VENDOR_LIBRARY_FILENAMES=${__EGL_VENDOR_LIBRARY_FILENAMES:-$egl}
fi
export PYTHONFAULTHANDLER=1 PYTHONUNBUFFERED=1 MJXFOOT_JAX_CACHE=/tmp/jaxcache WARP_CACHE_PATH=/tmp/warpcache
