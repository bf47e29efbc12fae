#!/bin/bash
# Sourced by the GPU scripts: make mjxfoot importable on the device machine. With the two-part
# pack (benchmarks/gpu_bundle.sh, includes warp): each part is kept in /tmp when it arrives (the
# machine keeps /tmp while warm), and once both are there they are unpacked into /tmp/pack. Else
# the carried .whl/ (no warp) is installed as before.
for i in 1 2; do [ -f .devpack$i/part ] && [ ! -f /tmp/devpack$i ] && cp .devpack$i/part /tmp/devpack$i; done
if [ ! -d /tmp/pack/site ] && [ -f /tmp/devpack1 ] && [ -f /tmp/devpack2 ]; then
  python3 - <<'PY' || exit 1
import io, lzma, tarfile
data = open("/tmp/devpack1", "rb").read() + open("/tmp/devpack2", "rb").read()
tarfile.open(fileobj=io.BytesIO(lzma.decompress(data))).extractall("/tmp/pack")
PY
fi
if [ -d /tmp/pack/site ]; then
  export PYTHONPATH=/tmp/pack/site:$PWD MJXFOOT_MSHUMAN_DIR=/tmp/pack/devshared/models/ms-human-700
elif [ -d .whl ]; then
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site .whl/*.whl || exit 1
  export PYTHONPATH=/tmp/site:$PWD
  [ -d .devshared/models/ms-human-700 ] && export MJXFOOT_MSHUMAN_DIR=$PWD/.devshared/models/ms-human-700
else
  echo "gpu_env.sh: only part of the pack is here (carry .devpack2 next, while warm)"; return 3 2>/dev/null || exit 3
fi
export PYTHONFAULTHANDLER=1 PYTHONUNBUFFERED=1 MJXFOOT_JAX_CACHE=/tmp/jaxcache WARP_CACHE_PATH=/tmp/warpcache
