#!/bin/bash
# One device-tool call = one training chunk that resumes where the last one stopped.
# Here: keep each run as .devruns/NAME.tar.gz (ignored through .git/info/exclude); carry
# [".whl", ".devshared", ".devruns"] (or, for impl=warp, the two-part pack of
# benchmarks/gpu_bundle.sh in the machine's first two calls, then [".devruns"]); on the device:
#   NAME=rigid-ppo STAGE=rigid LEARNER=ppo MINUTES=8 bash benchmarks/gpu_train.sh
#   NAME=flex-ppo STAGE=flex LEARNER=ppo INIT=rigid-ppo MINUTES=8 bash benchmarks/gpu_train.sh
# It unpacks .devruns/NAME.tar.gz if there (then --resume), trains at most MINUTES (compile
# included), and packs the run back into $OUT/NAME.tar.gz (copy it to .devruns/ for the next
# chunk; a warm machine resumes from its own /tmp/runs/NAME, so its next call needs no carry) beside
# metrics.jsonl, policy.npz and the log. NEW passes flags to a new run only (e.g.
# "--set env.clip=models/clips/rigid_policy.npz"), EXTRA to every chunk (resumable overrides:
# eval_every, total_steps, ...).
set -uo pipefail
source benchmarks/gpu_env.sh
OUT=${OUT:-/tmp/out}; NAME=${NAME:?}; STAGE=${STAGE:-rigid}; LEARNER=${LEARNER:-ppo}
mkdir -p /tmp/runs
args=(--stage "$STAGE" --learner "$LEARNER" --preset paper --run-dir "/tmp/runs/$NAME"
      --max-minutes "${MINUTES:-8}" --no-progress --set keep_checkpoints=1)
# a warm machine still holds a run's last chunk (at least as new as any carried copy)
held() { ls "/tmp/runs/$1/checkpoints" 2>/dev/null | grep -qx "[0-9]*"; }
if held "$NAME"; then
  args+=(--resume)
elif [ -f ".devruns/$NAME.tar.gz" ]; then
  tar xzf ".devruns/$NAME.tar.gz" -C /tmp/runs && args+=(--resume)
else
  # NEW: config overrides of a new run (a resumed run keeps its config.json)
  read -ra new <<< "${NEW:-}"; args+=("${new[@]}")
  if [ -n "${INIT:-}" ]; then
    held "$INIT" || tar xzf ".devruns/$INIT.tar.gz" -C /tmp/runs
    args+=(--init-from "/tmp/runs/$INIT")
  fi
fi
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee "$OUT/gpu.txt"
# Watchdog: a new process on a warm persistent cache once hung before its first iteration on
# an H100 (2026-12-15, no output, cause unknown). If the run logs no metrics line within FIRST_S
# seconds (its first comes once the programs are compiled), dump every thread's stack
# (PYTHONFAULTHANDLER: SIGABRT) into the log and retry once on a fresh cache.
lines() { cat "/tmp/runs/$NAME/metrics.jsonl" 2>/dev/null | wc -l; }
train() {
  local n0; n0=$(lines)
  python3 -m mjxfoot.cli train "${args[@]}" ${EXTRA:-} >> "$OUT/train_$NAME.log" 2>&1 &
  local pid=$! t=0
  while kill -0 $pid 2>/dev/null; do
    sleep 5; t=$((t + 5))
    if [ "$(lines)" -gt "$n0" ] || ! kill -0 $pid 2>/dev/null; then wait $pid; return $?; fi
    if [ $t -ge "${FIRST_S:-240}" ]; then
      echo "watchdog: no iteration after ${t}s, stacks in the log"; kill -ABRT $pid; wait $pid
      return 124
    fi
  done
  wait $pid
}
train; rc=$?
if [ $rc -eq 124 ] && [ -d "/tmp/runs/$NAME" ]; then
  export MJXFOOT_JAX_CACHE=/tmp/jaxcache-fresh-$$; echo "retry on a fresh cache"
  left=$(python3 -c "print(max(1.0, ${MINUTES:-8} - $SECONDS / 60))")
  args+=(--max-minutes "$left"); train; rc=$?
fi
echo "train rc=$rc"; tail -c 2000 "$OUT/train_$NAME.log"
tar czf "$OUT/$NAME.tar.gz" --exclude tensorboard -C /tmp/runs "$NAME"
cp "/tmp/runs/$NAME/metrics.jsonl" "$OUT/metrics_$NAME.jsonl"
cp "/tmp/runs/$NAME/policy.npz" "$OUT/policy_$NAME.npz" 2>/dev/null
ls -la "$OUT"
