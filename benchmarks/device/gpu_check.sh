#!/usr/bin/env bash
# Runs on the GPU machine after ../shared/device/prepare-wheels' install.sh and `. /tmp/site/env.sh`:
# the learning check (benchmarks/device/learning_check.py, configs/sweeps/learning_check.yaml) as a
# detached process that goes on training between device calls while the machine is held.
#   MODE=start bash benchmarks/device/gpu_check.sh   snapshot the tree to $LC/src, start the check there
#                                                    (setsid; log /tmp/lc/log), return at once
#   MODE=wait W=540 bash benchmarks/device/gpu_check.sh   wait up to W s for it, then copy its JSON, plot,
#                                                    log and run records (runs.tgz) to $OUT
# GRID=... picks another grid (configs/sweeps/learning_check_inspire.yaml: inspire + ketchup-30-130); ROOT=... its
# demo root (default: the synthetic demo in /tmp/demos; a real grid's DexMachina folder, carried); LC=/tmp/lc
# its folder; SEED=N the training seed (default 0); OVERRIDES="key=value ..." on top of the grid's (a shorter budget when device time is short);
# PACK=1 (wait) packs the runs' portable checkpoints into $OUT/pack/, RESUME=<archive> (start) unpacks such a pack first.
set -u
src=${SRC:-$(cd "$(dirname "$0")/../.." && pwd)}
lc=${LC:-/tmp/lc}
export PYTHONUNBUFFERED=1 WARP_CACHE_PATH=/tmp/warpcache
mkdir -p "$OUT" "$lc" /tmp/warpcache
case "${MODE:-start}" in
start)
  snap="$lc/src"  # the run reads its own snapshot (the next call re-sends the working tree), so
  rm -rf "$snap" && mkdir -p "$snap"  # two checks with different LC folders can run side by side
  (cd "$src" && tar --exclude=./.devwheels --exclude=./.whl --exclude=./.git --exclude=./.venv -cf - .) | (cd "$snap" && tar -xf -)
  cd "$snap" || exit 1
  # a relative ROOT is the snapshot's copy: the working tree's carried copy is gone at the next call that
  # does not carry it (the first real-data check lost its root between the imitator and the encoder)
  case "${ROOT:-}" in ""|/*) ;; *) ROOT=$snap/$ROOT ;; esac
  [ -e fold_warp/kernels ] || ln -s ../kernels fold_warp/kernels
  [ -d .wcache_sm90 ] && cp -rn .wcache_sm90/* /tmp/warpcache/ 2>/dev/null
  export PYTHONPATH="$snap${PYTHONPATH:+:$PYTHONPATH}"
  [ -n "${ROOT:-}" ] || [ -d /tmp/demos/raw_seqs ] || python3 -m fold_warp.cli demo synth --out /tmp/demos > /dev/null 2>&1
  # RESUME=archive: a check packed by an earlier wait call (PACK=1), on a machine since given back: unpack
  # it and the check resumes its unfinished stages from their portable checkpoints (fold_warp/train/pack.py)
  [ -n "${RESUME:-}" ] && { python3 -m fold_warp.cli unpack "$RESUME" --into "$lc/runs" || exit 1; }
  ov=(); for kv in ${OVERRIDES:-}; do ov+=(--override "$kv"); done
  setsid nohup python3 benchmarks/device/learning_check.py --grid "${GRID:-configs/sweeps/learning_check.yaml}" \
    --root "${ROOT:-/tmp/demos}" --seed "${SEED:-0}" --device cuda --split --run-root "$lc/runs" --out "$lc/learning_check.json" "${ov[@]}" \
    > "$lc/log" 2>&1 < /dev/null &
  echo "started $! at $(date +%T)"; sleep 20; tail -5 "$lc/log";;
wait)
  t0=$(date +%s)
  while [ ! -e "$lc/learning_check.json" ] && (( $(date +%s) - t0 < ${W:-540} )); do
    pgrep -f "$lc/learning_check.json" > /dev/null || break; sleep 10; done
  tail -25 "$lc/log"; ls "$lc"; tail -n 3 "$lc"/learning_check_*.log 2>/dev/null
  cp "$lc"/learning_check.json "$lc"/learning_check.png "$lc"/log "$OUT/" 2>/dev/null
  (cd "$lc/runs" 2>/dev/null && find . \( -name summary.json -o -name scalars.jsonl -o -name eval.json -o -name config.yaml \) \
    | tar -czf "$OUT/runs.tgz" -T -)
  # PACK=1: the runs' portable checkpoints too (15 MiB parts: $OUT's file limit is 16), to go on with RESUME=
  # on a fresh machine if this one is taken back
  [ -n "${PACK:-}" ] && (cd "$lc/src" && python3 -m fold_warp.cli pack "$lc/runs" --out "$OUT/pack/cell.tar.gz" \
    --part-mb 15)
  ls -la "$OUT";;
esac
exit 0
