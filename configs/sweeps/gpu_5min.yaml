# A first look that fits beside the GPU tests in one device call (about 5 minutes on one H100; far
# from the paper's budget): paper preset at 4096 worlds, imitator 60 epochs, residual and baseline 60
# each with the VOC forced to zero at epoch 30 (then 30 epochs at zero assistance), evaluated with the
# VOC off (+ replay).   fold-warp sweep --grid configs/sweeps/gpu_5min.yaml --root DEMOS --device cuda
hands: [allegro]
tasks: [box-30-230-s01-use_01]
methods: [fold, dexmachina]
preset: paper
run_root: runs/gpu_5min
overrides: {epochs.imitator: 60, epochs.encoder: 100, epochs.residual: 60, epochs.baseline: 60,
            forced_zero_epoch: 30, after_zero_epochs: 30, checkpoint_every: 10, eval_every: 10,
            bc_warmstart_steps: 500, ppo.critic_warmup_epochs: 10}
