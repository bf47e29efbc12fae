#!/bin/bash
# Cold and warm (persistent-cache) compile times of the env step and of one training iteration.
# Each measurement is a fresh process: "cold" starts from an empty cache folder, "warm" reuses it.
# Usage: bash benchmarks/compile_times.sh OUT_DIR [variants] [learner]   (JSON per run in OUT_DIR)
set -uo pipefail
out=${1:-out/compile}; variants=${2:-rigid,flex}; learner=${3:-ppo}
mkdir -p "$out"
MJX=${MJXFOOT_CLI:-.venv/bin/mjxfoot}
for v in ${variants//,/ }; do
  cache=$(mktemp -d)
  for phase in cold warm; do
    MJXFOOT_JAX_CACHE=$cache /usr/bin/time -f "%e" -o "$out/env_${v}_${phase}.wall" \
      $MJX bench --env --worlds 4 --steps 1 --variants "$v" --out "$out/env_${v}_${phase}.json" \
      > /dev/null 2>&1
  done
  cache=$(mktemp -d)
  for phase in cold warm; do
    MJXFOOT_JAX_CACHE=$cache /usr/bin/time -f "%e" -o "$out/train_${v}_${phase}.wall" \
      $MJX bench --train --preset tiny --worlds 8 --steps 1 --learners "$learner" \
      --variants "$v" --out "$out/train_${v}_${phase}.json" > /dev/null 2>&1
  done
done
python3 - "$out" <<'PY'
import json, pathlib, sys
out = pathlib.Path(sys.argv[1]); rows = []
for f in sorted(out.glob("*_*_*.json")):
    if f.name == "summary.json":
        continue
    kind, variant, phase = f.stem.split("_")
    r = json.loads(f.read_text()); r = (r.get("env") or r.get("train"))[0]
    wall = (out / f"{f.stem}.wall").read_text().split()[-1]
    rows.append({"kind": kind, "variant": variant, "phase": phase, "compile_s": r["compile_s"],
                 "process_wall_s": float(wall)})
(out / "summary.json").write_text(json.dumps(rows, indent=1)); print(json.dumps(rows, indent=1))
PY
