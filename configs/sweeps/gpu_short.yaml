# A short-budget comparison that fits one 10-minute GPU call per cell (not the paper's budget):
# paper preset at 4096 worlds, imitator 100 epochs, residual and baseline 100 epochs each with the VOC
# forced to zero at epoch 60 (then 40 epochs at zero assistance), evaluated with VOC off (+ replay).
#   fold-warp sweep --grid configs/sweeps/gpu_short.yaml --root DEMOS --device cuda
hands: [allegro]
tasks: [box-30-230-s01-use_01]
methods: [fold, dexmachina]
preset: paper
run_root: runs/gpu_short
overrides: {epochs.imitator: 100, epochs.encoder: 300, epochs.residual: 100, epochs.baseline: 100,
            forced_zero_epoch: 60, after_zero_epochs: 40, checkpoint_every: 20, eval_every: 10, bc_warmstart_steps: 1000}
