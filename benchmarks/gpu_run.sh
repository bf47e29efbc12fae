#!/bin/bash
# One device-tool call: install the carried wheels, then the model-stack benchmark and MJX parity.
# Usage on the GPU machine (carry [".whl"]): bash benchmarks/gpu_run.sh
set -uo pipefail
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site .whl/*.whl || exit 1
export PYTHONPATH=/tmp/site:$PWD PYTHONUNBUFFERED=1 MJXFOOT_JAX_CACHE=/tmp/jaxcache
OUT=${OUT:-/tmp/out}
nvidia-smi --query-gpu=name,memory.total --format=csv | tee "$OUT/gpu.txt"
python3 -m mjxfoot.cli bench --worlds "${RIGID_WORLDS:-4096,16384,65536}" --variants rigid --steps 50 \
  --c-seconds 2 --out "$OUT/bench_rigid.json" > "$OUT/bench_rigid.log" 2>&1; tail -c 3000 "$OUT/bench_rigid.log"
python3 -m mjxfoot.cli bench --worlds "${FLEX_WORLDS:-1024,4096,16384}" --variants flex --steps 50 \
  --c-seconds 1 --out "$OUT/bench_flex.json" > "$OUT/bench_flex.log" 2>&1; tail -c 3000 "$OUT/bench_flex.log"
