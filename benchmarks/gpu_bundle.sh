#!/bin/bash
# Pack what the GPU machine lacks for the device tool's 64 MiB carry limit, in parts:
#   .devpack1/base.tar.xz  mujoco, mujoco-mjx, trimesh, tqdm, tensorboardX (from .whl/) and the
#                          MS-Human-700 model (from .devshared/): enough for the JAX backend
#   .devpack1/warp.1, .devpack2/warp.2, ...  warp-lang 1.18 (impl=warp), one xz stream cut in
#                          as many parts as the tree leaves room for (warp's CUDA library alone
#                          is 81 MB compressed); .devpack1/warp.parts says how many
# So the machine's first call (carry [".devpack1"]) can already run JAX-backend work, and the
# next ones (carry [".devpack2"], then [".devpack3"] if there is one, while warm) add MuJoCo
# Warp: benchmarks/gpu_env.sh unpacks it once all its parts have come.
# Usage, from the repository root: bash benchmarks/gpu_bundle.sh   (needs .whl/ and .devshared/;
# in a fresh checkout, about 10 minutes in all:
#   ../shared/tools/device-wheels.sh tqdm tensorboardX
#   mkdir -p .devshared/models && cp -r ../shared/models/ms-human-700 .devshared/models/
#   for p in /.whl/ /.devshared/ /.devruns/; do echo $p >> .git/info/exclude; done)
# The tree grows with each commit; once a part no longer fits ("the working tree is larger than
# 64 MiB"), RESPLIT=1 bash benchmarks/gpu_bundle.sh only cuts warp's stream again, into more
# parts if it must (two held it up to a tree of about 15 MB, 2026-12-21).
set -euo pipefail
# a part's budget: the carry limit (64 MiB) less the working tree (tracked and untracked files
# that git does not ignore, which travel with every call) and SPARE_MIB (default 4) for later
# commits: 0.5 MiB was used up by one session's figures after a cut for its policy export
# (2026-12-21), and a larger spare costs nothing while the last part has room
tree=$(git ls-files -z --cached --others --exclude-standard | du -cb --files0-from=- | tail -1 | cut -f1)
limit=$(( (64 * 1024 * 1024) - (${SPARE_MIB:-4} * 1024 * 1024) - tree ))
split_warp() {  # $1: warp's one xz stream, cut where .devpack1 is full, then a part a pack
  local first=$(( limit - $(stat -c %s .devpack1/base.tar.xz) )) size n=1 p
  size=$(stat -c %s "$1")
  [ "$first" -gt 0 ] || { echo "no room for warp beside base.tar.xz under the carry limit"; exit 1; }
  rm -f .devpack[0-9]*/warp.*
  head -c "$first" "$1" > .devpack1/warp.1
  while [ $(( first + (n - 1) * limit )) -lt "$size" ]; do
    n=$((n + 1)); p=.devpack$n; mkdir -p "$p"
    # dd, not tail | head: head's early exit would SIGPIPE tail and end the script (pipefail)
    dd if="$1" of="$p/warp.$n" iflag=skip_bytes,count_bytes skip=$(( first + (n - 2) * limit )) \
      count="$limit" bs=1M status=none
    grep -qx "/$p/" .git/info/exclude || echo "/$p/" >> .git/info/exclude
  done
  echo "$n" > .devpack1/warp.parts  # gpu_env.sh unpacks warp once all n parts are there
  for p in .devpack[0-9]*; do [ "${p#.devpack}" -le "$n" ] || rm -rf "$p"; done
}
if [ "${RESPLIT:-0}" = 1 ]; then
  joined=$(mktemp); trap 'rm -f "$joined"' EXIT
  n=$(cat .devpack1/warp.parts 2>/dev/null || echo 2)
  for i in $(seq 1 "$n"); do cat ".devpack$i/warp.$i"; done > "$joined" && split_warp "$joined"
  du -cb .devpack[0-9]*/*; exit 0
fi
work=$(mktemp -d); trap 'rm -rf "$work"' EXIT
mkdir -p "$work/base/site" "$work/base/devshared" "$work/warp/site"
python3 -m pip download -q --no-deps --only-binary=:all: --platform manylinux_2_28_x86_64 \
  -d "$work/wheels" warp-lang==1.18.0
extract_wheel() { python3 -c "import sys, zipfile; zipfile.ZipFile(sys.argv[1]).extractall(sys.argv[2])" "$@"; }
for w in .whl/*.whl; do extract_wheel "$w" "$work/base/site"; done
for w in "$work"/wheels/*.whl; do extract_wheel "$w" "$work/warp/site"; done
# warp's CPU compiler (warp-clang.so, 69 MB) is optional at runtime; the GPU runs CUDA kernels
rm -rf "$work"/warp/site/warp/bin/warp-clang.so "$work"/warp/site/warp/examples "$work"/warp/site/warp/tests
cp -r .devshared/models "$work/base/devshared/"
# -9e: 3.5 MB smaller than -7 for the same tars (2026-12-20), room the tree grows into; about 7
# minutes on 2 cores
tar cf - -C "$work/base" site devshared | xz -T0 -9e > "$work/base.tar.xz"
tar cf - -C "$work/warp" site | xz -T0 -9e > "$work/warp.tar.xz"
rm -rf .devpack[0-9]* && mkdir -p .devpack1
grep -qx "/.devpack1/" .git/info/exclude || echo "/.devpack1/" >> .git/info/exclude
cp "$work/base.tar.xz" .devpack1/
split_warp "$work/warp.tar.xz"
du -cb .devpack[0-9]*/*
