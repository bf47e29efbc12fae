#!/bin/bash
# Sourced by the GPU scripts: mjxfoot and the MuJoCo 4.2 stack (mujoco-core, mujoco-mjx,
# warp-lang for impl=warp) must import. On a GPU host without a package index (an air-gapped
# cluster), unpack the parts that ../shared/tools/offline-pack.sh makes and put them on
# PYTHONPATH first (docs/training.md, "A GPU host without a package index").
export PYTHONPATH=${PYTHONPATH:+$PYTHONPATH:}$PWD
if ! python3 -c "import mujoco, mujoco.mjx, mjxfoot" 2>/dev/null; then
  echo "gpu_env.sh: mujoco, mujoco-mjx or mjxfoot does not import here: pip install -e '.[warp]'" \
    "(or the offline pack, docs/training.md)"
  return 3 2>/dev/null || exit 3
fi
# Headless rendering (mjxfoot render): mujoco's Renderer needs PyOpenGL and the GL loaders; a
# host without them takes PyOpenGL's wheel and libglvnd's debs from a folder .gl/.
if [ -d .gl ] && [ ! -d /tmp/glsite/OpenGL ]; then
  for f in .gl/*.deb; do dpkg -x "$f" /; done; ldconfig
  python3 -m pip install -q --no-index --no-deps --no-compile --target /tmp/glsite .gl/*.whl
fi
if [ -d /tmp/glsite/OpenGL ]; then
  export PYTHONPATH=$PYTHONPATH:/tmp/glsite MUJOCO_GL=${MUJOCO_GL:-egl}
  egl=/usr/local/nvidia/share/glvnd/egl_vendor.d/10_nvidia.json  # the card's EGL driver
  [ -f $egl ] && export __EGL_VENDOR_LIBRARY_FILENAMES=${__EGL_VENDOR_LIBRARY_FILENAMES:-$egl}
fi
export PYTHONFAULTHANDLER=1 PYTHONUNBUFFERED=1
export MJXFOOT_JAX_CACHE=${MJXFOOT_JAX_CACHE:-/tmp/jaxcache} WARP_CACHE_PATH=${WARP_CACHE_PATH:-/tmp/warpcache}
