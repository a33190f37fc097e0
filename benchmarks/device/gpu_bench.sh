#!/usr/bin/env bash
# Runs on the GPU machine after ../shared/device/prepare-wheels' install.sh and `. /tmp/site/env.sh`;
# writes logs and JSON to $OUT. From the project root: bash benchmarks/device/gpu_bench.sh
set -u
cd "${SRC:-$(dirname "$0")/../..}" || exit 1  # the project root, or SRC (e.g. a git-archive snapshot)
# no pip install here: map kernels/ into the package as pyproject's package-dir does
[ -e fold_warp/kernels ] || ln -s ../kernels fold_warp/kernels
export PYTHONUNBUFFERED=1 PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}" WARP_CACHE_PATH=/tmp/warpcache
mkdir -p "$OUT"; t0=$(date +%s); lap() { echo "[$1: $(( $(date +%s) - t0 )) s]"; }
want=${SUITE:-field,profile,sim,env,encoder,train,train_bf16,train_pg,train_fused,train_ws}  # run in this order: the field and the profile first
has() { [[ ",$want," == *",$1,"* ]]; }
has field && { timeout 240 python3 benchmarks/bench_field.py --nworld 256,1024,4096 --anchors 256 --device cuda --env-steps 20 --env-warm-steps 8,16,4,0 ${FIELD_ARGS:-} --out "$OUT/field.json" 2>&1 | tail -20; lap field; }
has profile && { timeout 100 python3 -m fold_warp.cli profile train --nworld 4096 --steps 16 --device cuda --json > "$OUT/profile_train.json" 2> "$OUT/profile_train.err"; tail -c 1200 "$OUT/profile_train.json"; lap profile; }
has sim && { timeout 120 python3 benchmarks/bench_sim.py --hand allegro --object box --nworld 1024,4096,8192 --steps 200 --device cuda --out "$OUT/sim.json" 2>&1 | tail -4; lap sim; }
has env && { timeout 150 python3 benchmarks/bench_env.py --nworld 1024,4096 --field on,off --device cuda --out "$OUT/env.json" 2>&1 | tail -5; lap env; }
has encoder && { timeout 90 python3 benchmarks/bench_encoder.py --nworld 1024,4096 --anchors 256 --device cuda --out "$OUT/encoder.json" 2>&1 | tail -3; lap encoder; }
has train && { timeout 240 python3 benchmarks/bench_train.py --hand allegro --task box-30-230-s01-use_01 --device cuda --nworld 4096 --epochs 6 --encoder-epochs 20 --out "$OUT/train.json" 2>&1 | tail -6; lap train; }
# the field encoder under bfloat16 autocast (encoder_bf16; its latent within 2e-2 of float32, bench_encoder)
has train_bf16 && { timeout 240 python3 benchmarks/bench_train.py --hand allegro --task box-30-230-s01-use_01 --device cuda --nworld 4096 --epochs 6 --encoder-epochs 20 --out "$OUT/train_encoder_bf16.json" encoder_bf16=true 2>&1 | tail -6; lap train_bf16; }
# the rollout's policy step captured too (ppo.policy_graph: off by default, 8 % slower on the H100 of 2026-12-24)
has train_pg && { timeout 240 python3 benchmarks/bench_train.py --hand allegro --task box-30-230-s01-use_01 --device cuda --nworld 4096 --epochs 6 --encoder-epochs 20 --out "$OUT/train_policy_graph.json" ppo.policy_graph=true 2>&1 | tail -6; lap train_pg; }
# the reward stage as one Warp launch (env.fused_rewards: off by default until measured here)
has train_fused && { timeout 240 python3 benchmarks/bench_train.py --hand allegro --task box-30-230-s01-use_01 --device cuda --nworld 4096 --epochs 6 --encoder-epochs 20 --out "$OUT/train_fused_rewards.json" env.fused_rewards=true 2>&1 | tail -6; lap train_fused; }
# the residual again with the warm-start budget (field.warm_steps) that was fastest on FoldEnv's states at 4096
# worlds in field.json (bench_field's warp_warm_env*), where that is not the default
has train_ws && [ -f "$OUT/field.json" ] && {
  ws=$(python3 -c "import json,sys; r=[r for r in json.load(open(sys.argv[1]))['rows'] if r['nworld']==4096][0]
k=min((k for k in r if k.startswith('warp_warm_env')), key=lambda k: r[k]['ms'])
print(8 if k=='warp_warm_env' else k.rsplit('_ws',1)[1])" "$OUT/field.json")
  echo "fastest warm_steps on FoldEnv states: $ws"
  [ "$ws" != 8 ] && timeout 240 python3 benchmarks/bench_train.py --hand allegro --task box-30-230-s01-use_01 --device cuda \
    --nworld 4096 --epochs 6 --encoder-epochs 20 --out "$OUT/train_warm_steps_$ws.json" field.warm_steps=$ws 2>&1 | tail -6
  lap train_ws; }
exit 0
