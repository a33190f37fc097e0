# The learning check of issue 25 (benchmarks/device/learning_check.py): does FoLD beat replaying its
# imitator on one GPU call? allegro + box-30-230, the paper preset at 4096 worlds with a faster VOC
# schedule than the paper's (x0.9 every >= 40 epochs after 100), so that the assistance falls far in a
# short run: wait 20 epochs, then a decay of x0.8 every >= 6 epochs while the gate passes (80 -> 4.4 in
# 13 decays, ~100 epochs at the earliest), forced to zero at 150, then 150 epochs at zero assistance;
# 5 critic-only epochs (not 20), a zero-assistance probe every 10 epochs. Not the paper's budget
# (1000 / 5000 epochs). The H200 run of 2026-12-23 (benchmarks/results/h200_2026-12-23/) used x0.7
# every >= 4 epochs: two decays 4 epochs apart took both methods from 80 to 39.2, episodes fell from
# ~250 steps to 26 (the task-reward termination), the residual did not recover in 90 epochs and the
# baseline took ~90; its 120-epoch imitator was still improving (imitation reward 0.59 -> 0.73 over
# epochs 10-119, entropy falling), so the imitator now gets 300 epochs (~20 M env steps).
# The residual explores with sigma 0.165 on the action (residual_init_log_std 0.5; the paper fixes the
# scale 0.1, not the std; the preset's 0.0 gives 0.1): under the KL-adaptive rate a Gaussian mean moves
# about sigma x sqrt(2 KL / dims) a dimension per epoch, so at sigma 0.1 the residual's +0.1 squeeze
# (residual_authority.json) is ~50 epochs away; the H200 run's residual crept from 26.7 to 33 steps
# in 70 epochs at kp 39.2 while the baseline (sigma 0.37) went from 35 to 156. Noise costs task reward
# (benchmarks/results/cpu_2026-12-23/residual_noise_cost.json, kp 20, actor frozen): 0.954 per step at
# sigma 0.1, 0.884 at 0.165, 0.754 at 0.27 (close to the 0.6 termination), so not more.
# The H100 run of this grid (benchmarks/results/h100_2026-12-23/learning_check_valid_shortfall.json, the
# captured step, 483 s) fell short: SR replay 0.543, FoLD 0.543, baseline 0.545; the gate held kp at 51.2
# from epoch ~30 to the forced zero, and at zero every policy's episodes last 15-17 steps. The cell is
# beyond the residual's reach: its full output as a constant squeeze keeps the box 20.9 steps against
# 17.9 (benchmarks/residual_authority.py --wrist-in; the reference grasp presses the box with < 1 N).
# Its replay row was the box left standing (eval.json's static_object: SR 0.550, lid 34.10 deg); inspire
# cannot carry this box either (21.9 steps against 18.8, benchmarks/results/cpu_2026-12-24/). The check
# that passes is configs/sweeps/learning_check_inspire_real.yaml (the real ketchup clip).
# Since round 3's eighth session the synthetic clips lift their object 18-26 cm (was 8-16), so the box left
# standing scores SR 0.105 here, not 0.550, and the replay's floor fell with it; the residual and the
# baseline get 300 epochs with 150 at zero assistance, as the real-clip check that passed did (its
# zero-assistance episodes were still growing at 60). Its H100 run at this lift (2026-12-24,
# benchmarks/results/h100_2026-12-24/learning_check_allegro_box.*) fell short: every row is the box left standing
# (SR 0.101, the static object's); the gate held kp at 51.2 from epoch ~30 to the forced zero.
#   python benchmarks/device/learning_check.py --root DEMOS --device cuda --split --out $OUT/learning_check.json
hands: [allegro]
tasks: [box-30-230-s01-use_01]
methods: [fold, dexmachina]
preset: paper
run_root: runs/learning_check
overrides: {epochs.imitator: 300, epochs.encoder: 60, epochs.residual: 300, epochs.baseline: 300,
            forced_zero_epoch: 150, after_zero_epochs: 150, checkpoint_every: 20, eval_every: 10,
            bc_warmstart_steps: 1000, ppo.critic_warmup_epochs: 5,
            voc.wait_epochs: 20, voc.min_spacing: 6, voc.decay: 0.8, residual_init_log_std: 0.5}
