#!/bin/bash
# One device-tool call = one training chunk that resumes where the last one stopped.
# Here: keep each run as .devruns/NAME.tar.gz (ignored through .git/info/exclude); carry
# [".whl", ".devshared", ".devruns"] (or, for impl=warp, the two-part pack of
# benchmarks/gpu_bundle.sh in the machine's first two calls, then [".devruns"]); on the device:
#   NAME=rigid-ppo STAGE=rigid LEARNER=ppo CALL_S=570 bash benchmarks/gpu_train.sh
#   NAME=flex-ppo STAGE=flex LEARNER=ppo INIT=rigid-ppo CALL_S=570 bash benchmarks/gpu_train.sh
# (INIT: a run kept in .devruns, or a policy export in the tree: INIT=models/policies/X.npz)
# It unpacks .devruns/NAME.tar.gz if there (then --resume), trains until the call's budget is
# spent (CALL_S, the seconds the device call was given, default 570: the time already taken by
# unpacking and a margin for the last evaluation, checkpoint and pack come off it; MINUTES caps
# it), and packs the run into $OUT/NAME.tar.gz (copy it to .devruns/ for the next chunk; a warm
# machine resumes from its own /tmp/runs/NAME, so its next call needs no carry) beside
# metrics.jsonl, policy.npz and the log. The pack is also refreshed after every checkpoint
# (every CKPT_S seconds, default 120), so a call killed at its limit still brings the last one
# back. One run at a time: two runs on one H200 each got half the steps/s of one (2026-12-16).
# NEW passes flags to a new run only (e.g. "--set env.clip=models/clips/rigid_policy.npz"), EXTRA
# to every chunk (resumable overrides: eval_every, total_steps, ...). RECIPE=stage1|stage2|...
# trains a recipe (docs/training.md, Recipes) instead: its phases are folders of /tmp/runs/NAME,
# a chunk resumes the recipe, and NEW is not needed (the recipe sets each phase's env).
set -uo pipefail
source benchmarks/gpu_env.sh
OUT=${OUT:-/tmp/out}; NAME=${NAME:?}; STAGE=${STAGE:-rigid}; LEARNER=${LEARNER:-ppo}
mkdir -p /tmp/runs
# minutes left for training: the call's budget less what unpacking took and a margin (MARGIN_S)
# for the last evaluation, checkpoint and pack: 75 s ran over on a fresh machine (2026-12-16)
minutes() { python3 -c "print(round(max(1.0, min(${MINUTES:-60}, (${CALL_S:-570} - $SECONDS - ${MARGIN_S:-120}) / 60)), 2))"; }
args=(--stage "$STAGE" --learner "$LEARNER" --preset "${PRESET:-paper}" --run-dir "/tmp/runs/$NAME"
      --no-progress --set keep_checkpoints=1 --set "checkpoint_every_s=${CKPT_S:-120}")
[ -n "${RECIPE:-}" ] && args+=(--recipe "$RECIPE")
# a warm machine still holds a run's last chunk (at least as new as any carried copy)
held() { [ -f "/tmp/runs/$1/recipe.json" ] || ls "/tmp/runs/$1/checkpoints" 2>/dev/null | grep -qx "[0-9]*"; }
# the newest checkpoint of the run (or of any phase of a recipe's), as "phase/step"
newest() {
  find "/tmp/runs/$NAME" -maxdepth 3 -regextype posix-extended -regex ".*/checkpoints/[0-9]+" \
    -printf "%T@ %P\n" 2>/dev/null | sort -n | tail -1 | cut -d" " -f2
}
if held "$NAME"; then
  args+=(--resume)
elif [ -f ".devruns/$NAME.tar.gz" ]; then
  tar xzf ".devruns/$NAME.tar.gz" -C /tmp/runs && args+=(--resume)
else
  # NEW: config overrides of a new run (a resumed run keeps its config.json)
  read -ra new <<< "${NEW:-}"; args+=("${new[@]}")
  if [[ "${INIT:-}" == *.npz ]]; then  # a policy export in the tree (models/policies/...)
    args+=(--init-from "$INIT")
  elif [ -n "${INIT:-}" ]; then
    held "$INIT" || tar xzf ".devruns/$INIT.tar.gz" -C /tmp/runs
    args+=(--init-from "/tmp/runs/$INIT")
  fi
fi
# the card into the log, not a file of its own: a call returns at most 8 files (device README),
# and the chunk needs 6 of them (log, metrics, export, the pack's parts), leaving 2 for others
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee -a "$OUT/train_$NAME.log"
# Watchdog: a new process on a warm persistent cache once hung before its first iteration on
# an H100 (2026-12-15, no output, cause unknown). If the run logs no metrics line within FIRST_S
# seconds (its first comes once the programs are compiled), dump every thread's stack
# (PYTHONFAULTHANDLER: SIGABRT) into the log and retry once on a fresh cache. FIRST_S defaults to
# 240 s for rigid and 480 s for flex: on a fresh machine Warp builds flex's CUDA kernels before the
# first iteration, and its tiled Cholesky for 170 DoFs alone took over 125 s (2026-12-16).
lines() { cat "/tmp/runs/$NAME/metrics.jsonl" "/tmp/runs/$NAME"/*/metrics.jsonl 2>/dev/null | wc -l; }
# The run as it stands into $OUT/NAME/NAME.tgz.0, .1, ... (a checkpoint of 4,096 worlds is over
# the 16 MiB a returned file may hold; here: cat NAME/NAME.tgz.* > .devruns/NAME.tar.gz). Written
# aside, then swapped in, so a kill mid-pack leaves the last complete one.
pack() {
  rm -rf "$OUT/.new_$NAME"; mkdir -p "$OUT/.new_$NAME"
  tar czf - --exclude tensorboard -C /tmp/runs "$NAME" 2>/dev/null |
    split -b 15m -d -a 1 - "$OUT/.new_$NAME/$NAME.tgz." &&
    { rm -rf "$OUT/$NAME"; mv "$OUT/.new_$NAME" "$OUT/$NAME"; }
  # a recipe's phases' metrics in one file, each row with its phase
  python3 - "$NAME" "$OUT/metrics_$NAME.jsonl" <<'PY' 2>/dev/null
import json, pathlib, sys
run = pathlib.Path("/tmp/runs") / sys.argv[1]
files = [run / "metrics.jsonl"] if (run / "metrics.jsonl").exists() else sorted(
    run.glob("*/metrics.jsonl"))
with open(sys.argv[2], "w") as out:
    for f in files:
        for line in f.read_text().splitlines():
            row = json.loads(line)
            if f.parent != run:
                row["phase"] = f.parent.name
            out.write(json.dumps(row) + "\n")
PY
}
# re-pack whenever the newest checkpoint changes, until told to stop (it finishes a pack first)
stop=/tmp/packer_stop_$$
packer() {
  local seen="" now
  while [ ! -f "$stop" ]; do
    sleep 5
    now=$(newest)
    [ -n "$now" ] && [ "$now" != "$seen" ] && sleep 5 && pack && seen=$now
  done
}
train() {
  local n0; n0=$(lines)
  python3 -m mjxfoot.cli train "${args[@]}" --max-minutes "$(minutes)" ${EXTRA:-} \
    >> "$OUT/train_$NAME.log" 2>&1 &
  local pid=$! t=0
  while kill -0 $pid 2>/dev/null; do
    sleep 5; t=$((t + 5))
    if [ "$(lines)" -gt "$n0" ] || ! kill -0 $pid 2>/dev/null; then wait $pid; return $?; fi
    if [ $t -ge "${FIRST_S:-$([ "$STAGE" = flex ] && echo 480 || echo 240)}" ]; then
      echo "watchdog: no iteration after ${t}s, stacks in the log"; kill -ABRT $pid; wait $pid
      return 124
    fi
  done
  wait $pid
}
packer & packer_pid=$!
train; rc=$?
if [ $rc -eq 124 ] && [ -d "/tmp/runs/$NAME" ]; then
  export MJXFOOT_JAX_CACHE=/tmp/jaxcache-fresh-$$; echo "retry on a fresh cache"
  train; rc=$?
fi
touch "$stop"; wait $packer_pid; rm -f "$stop"
echo "train rc=$rc"; tail -c 2000 "$OUT/train_$NAME.log"
pack
# a recipe's policy.npz once it is finished, else its newest phase's
policy=/tmp/runs/$NAME/policy.npz
[ -f "$policy" ] || policy=$(ls -t /tmp/runs/"$NAME"/*/policy.npz 2>/dev/null | head -1)
[ -n "$policy" ] && cp "$policy" "$OUT/policy_$NAME.npz"
ls -la "$OUT"
n=$(find "$OUT" -type f -not -path "*/.new_*" | wc -l)
[ "$n" -le 8 ] || echo "gpu_train.sh: WARNING: $n files under \$OUT, the device tool returns 8: the pack's parts come last and are left out; write less beside the chunk"
