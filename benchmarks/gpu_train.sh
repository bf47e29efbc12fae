#!/bin/bash
# One device-tool call = one training chunk that resumes where the last one stopped.
# Here: keep each run as .devruns/NAME.tar.gz (ignored through .git/info/exclude); carry
# [".whl", ".devshared", ".devruns"] (or, for impl=warp, the two-part pack of
# benchmarks/gpu_bundle.sh in the machine's first two calls, then [".devruns"]); on the device:
#   NAME=rigid-ppo STAGE=rigid LEARNER=ppo MINUTES=8 bash benchmarks/gpu_train.sh
#   NAME=flex-ppo STAGE=flex LEARNER=ppo INIT=rigid-ppo MINUTES=8 bash benchmarks/gpu_train.sh
# It unpacks .devruns/NAME.tar.gz if there (then --resume), trains at most MINUTES (compile
# included), and packs the run back into $OUT/NAME.tar.gz (copy it to .devruns/ for the next
# chunk) beside metrics.jsonl, policy.npz and the log. EXTRA passes more train flags.
set -uo pipefail
source benchmarks/gpu_env.sh
OUT=${OUT:-/tmp/out}; NAME=${NAME:?}; STAGE=${STAGE:-rigid}; LEARNER=${LEARNER:-ppo}
mkdir -p /tmp/runs
args=(--stage "$STAGE" --learner "$LEARNER" --preset paper --run-dir "/tmp/runs/$NAME"
      --max-minutes "${MINUTES:-8}" --no-progress --set keep_checkpoints=1)
if [ -f ".devruns/$NAME.tar.gz" ]; then
  tar xzf ".devruns/$NAME.tar.gz" -C /tmp/runs && args+=(--resume)
elif [ -n "${INIT:-}" ]; then
  tar xzf ".devruns/$INIT.tar.gz" -C /tmp/runs && args+=(--init-from "/tmp/runs/$INIT")
fi
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee "$OUT/gpu.txt"
python3 -m mjxfoot.cli train "${args[@]}" ${EXTRA:-} > "$OUT/train_$NAME.log" 2>&1
echo "train rc=$?"; tail -c 2000 "$OUT/train_$NAME.log"
tar czf "$OUT/$NAME.tar.gz" -C /tmp/runs "$NAME" --exclude tensorboard
cp "/tmp/runs/$NAME/metrics.jsonl" "$OUT/metrics_$NAME.jsonl"
cp "/tmp/runs/$NAME/policy.npz" "$OUT/policy_$NAME.npz" 2>/dev/null
ls -la "$OUT"
