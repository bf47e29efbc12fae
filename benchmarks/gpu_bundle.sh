#!/bin/bash
# Pack what the GPU machine lacks (mujoco, mujoco-mjx, trimesh, tqdm, tensorboardX wheels from
# .whl/, warp-lang 1.18 for impl=warp, and the MS-Human-700 model from .devshared/) into one
# xz tarball split in two parts, .devpack1/ and .devpack2/, each under the device tool's 64 MiB
# carry limit (warp's CUDA library alone is 81 MB compressed). Carry .devpack1 in one call and
# .devpack2 in the next while the machine is warm; gpu_run.sh unpacks them (benchmarks/gpu_env.sh).
# Usage, from the repository root: bash benchmarks/gpu_bundle.sh   (needs .whl/ and .devshared/)
set -euo pipefail
work=$(mktemp -d); trap 'rm -rf "$work"' EXIT
mkdir -p "$work/site" "$work/devshared"
python3 -m pip download -q --no-deps --only-binary=:all: --platform manylinux_2_28_x86_64 \
  -d "$work/wheels" warp-lang==1.18.0
for w in .whl/*.whl "$work"/wheels/*.whl; do
  python3 -c "import sys, zipfile; zipfile.ZipFile(sys.argv[1]).extractall(sys.argv[2])" "$w" "$work/site"
done
# warp's CPU compiler (warp-clang.so, 69 MB) is optional at runtime; the GPU runs CUDA kernels
rm -rf "$work"/site/warp/bin/warp-clang.so "$work"/site/warp/examples "$work"/site/warp/tests
cp -r .devshared/models "$work/devshared/"
tar cf - -C "$work" site devshared | xz -T0 -7 > "$work/pack.tar.xz"
rm -rf .devpack1 .devpack2 && mkdir -p .devpack1 .devpack2
size=$(stat -c %s "$work/pack.tar.xz"); half=$(( (size + 1) / 2 ))
head -c "$half" "$work/pack.tar.xz" > .devpack1/part
tail -c +$(( half + 1 )) "$work/pack.tar.xz" > .devpack2/part
for p in .devpack1 .devpack2; do grep -qx "/$p/" .git/info/exclude || echo "/$p/" >> .git/info/exclude; done
ls -la .devpack1/part .devpack2/part
