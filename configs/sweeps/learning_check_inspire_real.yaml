# The learning check on a real clip (issues 27 and 29): inspire + ketchup-30-130-s01-use_01 from
# DexMachina's processed ARCTIC data with the real ketchup model, at the budget and schedule of
# configs/sweeps/learning_check_inspire.yaml. Why a real clip: on the synthetic demo of the time every clip
# but box-30-230 moved its object less than the SR thresholds (ketchup-30-130: 12.4 cm, 21.7 deg), so an
# object left standing scored SR 1.0 (eval.json's `static_object`; the synthetic lift is 18-26 cm since
# round 3's eighth session) and SR could not show learning; the real
# ketchup moves 21.7 cm and turns 119.5 deg, and standing still scores SR 0.17. At level 0 the residual's
# full reach (+0.1 fingers, wrists 1 cm in) keeps the real bottle 21.6 steps against 13.1
# (benchmarks/results/cpu_2026-12-24/residual_authority_inspire_real_ketchup_squeeze.json). 150 epochs at
# zero assistance, not 60: on the H200's synthetic check the residual's zero-assistance episodes were still
# growing (18 to 49 steps) when its 60 ended (benchmarks/results/h200_2026-12-24/learning_check_inspire.json).
#   ROOT=DEXMACHINA/assets/arctic GRID=configs/sweeps/learning_check_inspire_real.yaml LC=/tmp/lc3 \
#     MODE=start bash benchmarks/device/gpu_check.sh
hands: [inspire]
tasks: [ketchup-30-130-s01-use_01]
methods: [fold, dexmachina]
preset: paper
format: dexmachina
run_root: runs/learning_check_inspire_real
overrides: {epochs.imitator: 300, epochs.encoder: 60, epochs.residual: 300, epochs.baseline: 300,
            forced_zero_epoch: 150, after_zero_epochs: 150, checkpoint_every: 20, eval_every: 10,
            bc_warmstart_steps: 1000, ppo.critic_warmup_epochs: 5,
            voc.wait_epochs: 20, voc.min_spacing: 6, voc.decay: 0.8, residual_init_log_std: 0.5}
