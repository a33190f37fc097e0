# The learning check on a real clip with a second hand (issues 27 and 29): allegro + ketchup-30-130-s01-use_01
# from DexMachina's processed ARCTIC data with the real ketchup model, at the budget and schedule of
# configs/sweeps/learning_check_inspire_real.yaml (which passed on the H200 with inspire). Allegro retargets
# this clip at 10.1 mm mean fingertip error, 41.6 max, 2.0 mm penetration (CPU, this round).
# Its H100 run (2026-12-24, benchmarks/results/h100_2026-12-24/learning_check_allegro_real.*) fell short of the
# bar: FoLD SR 0.207, replay 0.167, baseline 0.172 (its episode diverged); the gate held kp at 64 from epoch ~20
# to the forced zero, and the residual's zero-assistance episodes grew 12 -> 29 steps in the 150 epochs after.
# The next try gives the zero-assistance phase the time it was still using (the gate holds kp from epoch ~20
# anyway): GRIDS=ar OVERRIDES="epochs.residual=500 epochs.baseline=500 forced_zero_epoch=100 after_zero_epochs=400"
# (about 1,100 s on the H100 for both methods side by side; PACK=1 on each wait call keeps it resumable).
#   ROOT=DEXMACHINA/assets/arctic GRID=configs/sweeps/learning_check_allegro_real.yaml LC=/tmp/lc4 \
#     MODE=start bash benchmarks/device/gpu_check.sh          (gpu_burst.sh: GRIDS=ar)
hands: [allegro]
tasks: [ketchup-30-130-s01-use_01]
methods: [fold, dexmachina]
preset: paper
format: dexmachina
run_root: runs/learning_check_allegro_real
overrides: {epochs.imitator: 300, epochs.encoder: 60, epochs.residual: 300, epochs.baseline: 300,
            forced_zero_epoch: 150, after_zero_epochs: 150, checkpoint_every: 20, eval_every: 10,
            bc_warmstart_steps: 1000, ppo.critic_warmup_epochs: 5,
            voc.wait_epochs: 20, voc.min_spacing: 6, voc.decay: 0.8, residual_init_log_std: 0.5}
