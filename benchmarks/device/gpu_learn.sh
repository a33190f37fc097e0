#!/usr/bin/env bash
# Runs on the GPU machine after ../shared/device/prepare-wheels' install.sh and `. /tmp/site/env.sh`;
# writes logs and JSON to $OUT. From the project root: bash benchmarks/device/gpu_learn.sh
# the short-budget learning comparison (one sweep cell), run folders' records to $OUT
# (GRID=grid yaml, RUNROOT=run root, T=timeout per sweep, SPLIT=1: the methods' stages as concurrent processes)
set -u
cd "${SRC:-$(dirname "$0")/../..}" || exit 1  # the project root, or SRC (e.g. a git-archive snapshot)
# no pip install here: map kernels/ into the package as pyproject's package-dir does
[ -e fold_warp/kernels ] || ln -s ../kernels fold_warp/kernels
export PYTHONUNBUFFERED=1 PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}" WARP_CACHE_PATH=/tmp/warpcache
mkdir -p "$OUT" /tmp/demos
[ -d /tmp/demos/raw_seqs ] || python3 -m fold_warp.cli demo synth --out /tmp/demos > /dev/null
R=${RUNROOT:-/tmp/runs}
sed "s#^run_root: .*#run_root: $R#" ${GRID:-configs/sweeps/gpu_short.yaml} > /tmp/grid.yaml
if [ -n "${SPLIT:-}" ]; then  # SPLIT=1: one process per method at once on the one GPU (their stages differ), then evaluate
  for m in $(python3 -c "import yaml; print(*yaml.safe_load(open('/tmp/grid.yaml'))['methods'])"); do
    sed "s#^methods: .*#methods: [$m]#" /tmp/grid.yaml > "/tmp/grid_$m.yaml"
    timeout ${T:-560} python3 -m fold_warp.cli sweep --grid "/tmp/grid_$m.yaml" --root /tmp/demos --device cuda --no-eval > "$R.$m.log" 2>&1 &
  done
  wait; tail -n 5 "$R".*.log
fi
timeout ${T:-560} python3 -m fold_warp.cli sweep --grid /tmp/grid.yaml --root /tmp/demos --device cuda 2>&1 | tail -40
cd "$R" && find . \( -name summary.json -o -name scalars.jsonl -o -name eval.json -o -name config.yaml -o -name '*.md' -o -name '*.csv' -o -name '*.png' \) | tar -czf "$OUT/runs.tgz" -T - ; ls -la "$OUT"
