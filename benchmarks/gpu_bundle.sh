#!/bin/bash
# Pack what the GPU machine lacks for the device tool's 64 MiB carry limit, in parts:
#   base  mujoco, mujoco-mjx, trimesh, tqdm, tensorboardX (from .whl/) and the MS-Human-700
#         model (from .devshared/): enough for the JAX backend
#   warp  warp-lang 1.18 (impl=warp; its CUDA library alone is 81 MB compressed)
# Each is one xz stream, and the two are laid end to end over .devpack1, .devpack2, ..., each
# part as full as the tree leaves room for: pieces base.1, base.2, ... then warp.1, ...;
# .devpack1/base.parts and warp.parts say how many pieces each has. Carry [".devpack1"] in the
# machine's first call, then [".devpack2"], ... while warm: benchmarks/gpu_env.sh unpacks each
# stream once all its pieces have come (base alone is enough for the JAX backend; base was one
# piece in .devpack1 until the tree outgrew 41 MB, 2026-12-23).
# Usage, from the repository root: bash benchmarks/gpu_bundle.sh   (needs .whl/ and .devshared/;
# in a fresh checkout, about 10 minutes in all:
#   ../shared/tools/device-wheels.sh tqdm tensorboardX
#   mkdir -p .devshared/models && cp -r ../shared/models/ms-human-700 .devshared/models/
#   for p in /.whl/ /.devshared/ /.devruns/; do echo $p >> .git/info/exclude; done)
# The tree grows with each commit; once a part no longer fits ("the working tree is larger than
# 64 MiB"), RESPLIT=1 bash benchmarks/gpu_bundle.sh only cuts the streams again, into more
# parts if it must (two held it up to a tree of about 15 MB, 2026-12-21; five at 43 MB).
set -euo pipefail
# a part's budget: the carry limit (64 MiB) less the working tree (tracked and untracked files
# that git does not ignore, which travel with every call) and SPARE_MIB (default 4) for later
# commits: 0.5 MiB was used up by one session's figures after a cut for its policy export
# (2026-12-21), and a larger spare costs nothing while the last part has room
tree=$(git ls-files -z --cached --others --exclude-standard | du -cb --files0-from=- | tail -1 | cut -f1)
limit=$(( (64 * 1024 * 1024) - (${SPARE_MIB:-4} * 1024 * 1024) - tree ))
[ "$limit" -ge 1048576 ] || { echo "the working tree ($tree bytes) leaves no room for a pack part under the 64 MiB carry"; exit 1; }
split_streams() {  # NAME=FILE ...: the streams end to end over .devpack1, 2, ..., $limit bytes each
  rm -rf .devpack[0-9]*
  python3 - "$limit" "$@" <<'PY'
import os, sys
limit, part, room = int(sys.argv[1]), 1, int(sys.argv[1])
for spec in sys.argv[2:]:
    name, path = spec.split("=", 1)
    pieces = 0
    with open(path, "rb") as f:
        while chunk := f.read(room):
            pieces += 1
            os.makedirs(f".devpack{part}", exist_ok=True)
            with open(f".devpack{part}/{name}.{pieces}", "wb") as out:
                out.write(chunk)
            room -= len(chunk)
            if room == 0:
                part, room = part + 1, limit
    with open(f".devpack1/{name}.parts", "w") as out:
        out.write(f"{pieces}\n")  # gpu_env.sh unpacks the stream once all its pieces are there
PY
  for p in .devpack[0-9]*; do grep -qx "/$p/" .git/info/exclude || echo "/$p/" >> .git/info/exclude; done
  du -cb .devpack[0-9]*/*
}
join_stream() {  # NAME OUT: a stream's pieces (or an older pack's base.tar.xz) joined again
  if [ -f ".devpack1/$1.tar.xz" ]; then cp ".devpack1/$1.tar.xz" "$2"; return; fi
  local n i; n=$(cat ".devpack1/$1.parts")
  for i in $(seq 1 "$n"); do cat .devpack[0-9]*/"$1.$i"; done > "$2"
}
work=$(mktemp -d); trap 'rm -rf "$work"' EXIT
if [ "${RESPLIT:-0}" = 1 ]; then
  join_stream base "$work/base.tar.xz" && join_stream warp "$work/warp.tar.xz"
  split_streams base="$work/base.tar.xz" warp="$work/warp.tar.xz"; exit 0
fi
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
split_streams base="$work/base.tar.xz" warp="$work/warp.tar.xz"
