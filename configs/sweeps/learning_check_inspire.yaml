# The learning check's second hand and task (issue 29): inspire + ketchup-30-130-s01-use_01 at the same
# budget and schedule as configs/sweeps/learning_check.yaml (see there). This is the cell where FoLD can
# show learning: at zero assistance the residual's full reach (+0.1 fingers, wrists 1 cm inwards) keeps
# the bottle 61.9 steps against 21.4 (benchmarks/results/cpu_2026-12-23/residual_authority_*_squeeze.json),
# where allegro's box gains nothing. At a cut budget on an H100 (OVERRIDES="epochs.imitator=80
# epochs.encoder=30 epochs.residual=80 epochs.baseline=80 voc.wait_epochs=5 forced_zero_epoch=30
# after_zero_epochs=50", benchmarks/results/h100_2026-12-23/learning_check_inspire_short.json, 296 s):
# FoLD SR 0.364, replay 0.157, baseline 0.313; lid error not below replay's (55.30 / 55.22 deg).
# At this full budget on an H200 (benchmarks/results/h200_2026-12-24/learning_check_inspire.json): replay
# SR 1.000, FoLD 0.424 (ADD-AUC 0.380 against 0.129, lid 48.3 against 55.4), baseline 1.000. SR cannot
# show learning on that synthetic clip: the bottle moved 12.4 cm and turned 21.7 deg, inside the SR
# thresholds, so a bottle left standing scored SR 1.0 (eval.json's static_object) and so did the replay.
# Since round 3's eighth session the synthetic clips lift their object 18-26 cm (data/synthetic.py
# LIFT_RANGE), and a standing bottle scores SR 0.18 on this clip; the figures above are from the old lift.
# The real clip of the same name does not have this problem: configs/sweeps/learning_check_inspire_real.yaml.
#   GRID=configs/sweeps/learning_check_inspire.yaml LC=/tmp/lc2 MODE=start bash benchmarks/device/gpu_check.sh
hands: [inspire]
tasks: [ketchup-30-130-s01-use_01]
methods: [fold, dexmachina]
preset: paper
run_root: runs/learning_check_inspire
overrides: {epochs.imitator: 300, epochs.encoder: 60, epochs.residual: 220, epochs.baseline: 220,
            forced_zero_epoch: 150, after_zero_epochs: 60, checkpoint_every: 20, eval_every: 10,
            bc_warmstart_steps: 1000, ppo.critic_warmup_epochs: 5,
            voc.wait_epochs: 20, voc.min_spacing: 6, voc.decay: 0.8, residual_init_log_std: 0.5}
