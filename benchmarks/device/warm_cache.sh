#!/usr/bin/env bash
# Runs HERE (a CPU machine), before a GPU session: the GPU drivers' workloads at tiny sizes on the CPU,
# with benchmarks/device/aot/sitecustomize.py compiling every Warp module they load for sm_90 (H100 /
# H200) ahead of time. Leaves the CUDA binaries in .wcache_sm90/ (ignored; carry it and copy it into
# the device's WARP_CACHE_PATH): the GPU machine then loads those modules instead of compiling them
# (Warp keys its cache on module content, so anything that differs there still compiles as usual).
#   bash benchmarks/device/warm_cache.sh        (FOLD_AOT_ARCH=90 by default)
set -u
root=$(git rev-parse --show-toplevel); cd "$root"
grep -qx '/.wcache/' .git/info/exclude || echo '/.wcache/' >> .git/info/exclude
grep -qx '/.wcache_sm90/' .git/info/exclude || echo '/.wcache_sm90/' >> .git/info/exclude
export WARP_CACHE_PATH="$root/.wcache" PYTHONPATH="$root/benchmarks/device/aot${PYTHONPATH:+:$PYTHONPATH}" PYTHONUNBUFFERED=1
t0=$(date +%s); lap() { echo "[$1: $(( $(date +%s) - t0 )) s]"; }
demos=$(mktemp -d); python -m fold_warp.cli demo synth --out "$demos" > /dev/null
# the GPU tests with their device swapped for the CPU (their assertions on CUDA itself fail: only the
# kernels they load matter here)
sed 's/"cuda"/"cpu"/g' tests/test_gpu.py > tests/test_zz_aot_gpu_on_cpu.py
python -m pytest -m gpu tests/test_zz_aot_gpu_on_cpu.py -q -p no:cacheprovider 2>&1 | tail -3; rm -f tests/test_zz_aot_gpu_on_cpu.py; lap tests
python benchmarks/bench_sim.py --hand allegro --object box --nworld 2 --steps 2 --c-steps 2 --device cpu --out /tmp/aot_sim.json 2>&1 | tail -1; lap sim
python benchmarks/bench_field.py --nworld 2 --anchors 256 --device cpu --repeats 1 --proxsuite-repeats 1 --out /tmp/aot_field.json 2>&1 | tail -1; lap field
python benchmarks/bench_env.py --nworld 2 --field on,off --steps 2 --device cpu --out /tmp/aot_env.json 2>&1 | tail -1; lap env
python -m fold_warp.cli profile train --nworld 2 --steps 2 --device cpu --json > /dev/null 2>&1; lap profile
python benchmarks/bench_train.py --hand allegro --task box-30-230-s01-use_01 --device cpu --nworld 4 --epochs 1 --encoder-epochs 1 --profile-steps 2 --out /tmp/aot_train.json 2>&1 | tail -1; lap train
# the learning comparison's stages and evaluation (gpu_learn.sh's grid, at tiny sizes)
cat > /tmp/aot_grid.yaml <<EOG
hands: [allegro, inspire]
tasks: [box-30-230-s01-use_01, ketchup-30-130-s01-use_01]
methods: [fold, dexmachina]
preset: paper
run_root: /tmp/aot_runs
overrides: {ppo.num_envs: 4, ppo.minibatch: 16, ppo.mini_epochs: 1, epochs.imitator: 2, epochs.encoder: 2, epochs.residual: 3,
            epochs.baseline: 3, forced_zero_epoch: 1, after_zero_epochs: 2, checkpoint_every: 1, eval_every: 1,
            bc_warmstart_steps: 2, ppo.critic_warmup_epochs: 1, encoder.samples_per_step: 1}
EOG
rm -rf /tmp/aot_runs; python -m fold_warp.cli sweep --grid /tmp/aot_grid.yaml --root "$demos" --device cpu 2>&1 | tail -3; lap sweep
rm -rf .wcache_sm90 && mkdir .wcache_sm90
# only the CUDA binaries and their metadata, under Warp's version folder (<cache>/<warp version>/<module>/)
(cd .wcache && for d in */*/; do ls "$d" | grep -q '\.sm90\.cubin$' || continue; mkdir -p "../.wcache_sm90/$d"; cp "$d"*.sm90.cubin "$d"*.meta "../.wcache_sm90/$d"; done)
echo "$(ls -d .wcache_sm90/*/*/ | wc -l) module variants, $(du -sh .wcache_sm90 | cut -f1) in .wcache_sm90"; lap done
