#!/usr/bin/env bash
# One device call after the wheel chunks were copied (../shared/device/prepare-wheels' c1..c3 calls):
# installs the wheels, maps kernels/ into the package, loads the sm_90 kernel cache, starts the learning
# check detached (gpu_check.sh MODE=start; it trains between calls while the machine is held), then runs
# the GPU tests beside it (their timing does not matter; the check's throughput is shared with them).
#   carry: .devwheels/c4 .devwheels/install.sh .wcache_sm90
#   bash benchmarks/device/gpu_burst.sh        (GRIDS="a i r": allegro + box, inspire + ketchup, inspire + the real
#                                               ketchup, ar: allegro + the real ketchup (LC=/tmp/lc4): carry
#                                               .realdata, a copy of DexMachina's arctic/ketchup and
#                                               processed/s01/ketchup_use_01.npy, ignored; T=test timeout;
#                                               TESTS=paths and K=expression narrow the tests; GRIDS=none: no check;
#                                               KL=N: first the frozen-actor KL of an N-epoch imitator;
#                                               GRIDS="r:1 ar": a grid's training seed after a colon;
#                                               BENCH=train,train_pg: gpu_bench.sh's suite first; TESTS=none;
#                                               RESUME=archive: one grid's check goes on from a PACK=1 pack)
# Later calls: OUT=$OUT/a MODE=wait W=560 bash benchmarks/device/gpu_check.sh (LC=/tmp/lc2 for the second).
set -u
cd "$(dirname "$0")/../.." || exit 1
# RESUME=<archive> (gpu_check.sh: a pack of an earlier wait call, PACK=1) belongs to one check's runs
set -- ${GRIDS:-a}
if [ -n "${RESUME:-}" ] && [ $# -gt 1 ]; then echo "gpu_burst: RESUME takes one grid, GRIDS has $#" >&2; exit 1; fi
bash .devwheels/install.sh 2>&1 | tail -3
. /tmp/site/env.sh
[ -e fold_warp/kernels ] || ln -s ../kernels fold_warp/kernels
mkdir -p /tmp/warpcache "$OUT"
[ -d .wcache_sm90 ] && cp -rn .wcache_sm90/* /tmp/warpcache/ 2>/dev/null
export WARP_CACHE_PATH=/tmp/warpcache PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}" PYTHONUNBUFFERED=1
nvidia-smi -L
# BENCH=suite: gpu_bench.sh's SUITE first, on the idle GPU (the checks would share it)
[ -n "${BENCH:-}" ] && SUITE=$BENCH bash benchmarks/device/gpu_bench.sh
seed0=${SEED:-0}
for gs in ${GRIDS:-a}; do
  g=${gs%%:*}; SEED=$seed0; [ "$g" != "$gs" ] && SEED=${gs#*:}  # GRIDS="r:1 ar": r with training seed 1
  export SEED
  case $g in
    a) OUT=$OUT/a OVERRIDES="${OVERRIDES:-}" MODE=start bash benchmarks/device/gpu_check.sh ;;
    i) GRID=configs/sweeps/learning_check_inspire.yaml LC=/tmp/lc2 OUT=$OUT/i OVERRIDES="${OVERRIDES:-}" MODE=start \
         bash benchmarks/device/gpu_check.sh ;;
    r) ROOT=.realdata/arctic GRID=configs/sweeps/learning_check_inspire_real.yaml LC=/tmp/lc3 OUT=$OUT/r \
         OVERRIDES="${OVERRIDES:-}" MODE=start bash benchmarks/device/gpu_check.sh ;;
    ar) ROOT=.realdata/arctic GRID=configs/sweeps/learning_check_allegro_real.yaml LC=/tmp/lc4 OUT=$OUT/ar \
         OVERRIDES="${OVERRIDES:-}" MODE=start bash benchmarks/device/gpu_check.sh ;;
  esac
done
if [ -n "${KL:-}" ]; then  # KL=N: N imitator epochs, the first 5 with the actor frozen: their KL must be ~0
  [ -d /tmp/demos/raw_seqs ] || python3 -m fold_warp.cli demo synth --out /tmp/demos > /dev/null 2>&1
  timeout 150 python3 -m fold_warp.cli -q train imitator --hand allegro --task box-30-230-s01-use_01 --root /tmp/demos \
    --preset paper --run-dir /tmp/kl --epochs "$KL" --device cuda ppo.critic_warmup_epochs=5 > "$OUT/kl_train.log" 2>&1
  python3 - << 'EOF' 2>&1 | tee "$OUT/frozen_actor_kl.txt"
import json
rows = [json.loads(line) for line in open("/tmp/kl/scalars.jsonl")]
print("epoch approx_kl clip_frac lr (epochs 0-4: actor frozen)")
for r in rows:
    print(r["epoch"], round(r["loss/approx_kl"], 5), round(r["loss/clip_frac"], 4), "%.2e" % r["loss/lr"])
s = json.load(open("/tmp/kl/summary.json"))
print("step_mode:", s.get("step_mode"), " frozen_actor_kl_max:", s.get("frozen_actor_kl_max"))
EOF
  tail -3 "$OUT/kl_train.log"
fi
[ "${TESTS:-}" = none ] || timeout "${T:-420}" python3 -m pytest -m gpu ${TESTS:-tests} ${K:+-k "$K"} -q \
  -p no:cacheprovider -rfE --tb=short --durations=10 2>&1 | tee "$OUT/gpu_tests.log" | tail -40
tail -3 /tmp/lc/log 2>/dev/null
exit 0
