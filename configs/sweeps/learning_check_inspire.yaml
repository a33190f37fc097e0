# The learning check's second hand and task (issue 29): inspire + ketchup-30-130-s01-use_01 at the same
# budget and schedule as configs/sweeps/learning_check.yaml (see there).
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
