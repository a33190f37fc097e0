# The paper's settings (FoLD.tex, Appendix "Training Configuration").
ppo:
  num_envs: 4096
  horizon: 16
  lr: 3.0e-4
  mini_epochs: 5
  minibatch: 32768
  gamma: 0.99
  gae_lambda: 0.95
  clip: 0.2
  grad_norm: 1.0
  entropy: 0.0
epochs:
  imitator: 1000
  encoder: 300
  residual: null   # by clip length: <= 200 frames 5000 (VOC forced to zero at 4000), else 10000 (9000)
  baseline: null
after_zero_epochs: 1500
bc_warmstart_steps: 2000   # behaviour-cloning warm start of the imitator/baseline actor on the reference actions
checkpoint_every: 100
residual_scale: 0.1
append_field_latent: false   # baseline stage + true = the CHORD-style integration (field latent appended to the observation)
encoder:
  latent_dim: 128
  samples_per_step: 4
  batch: 256
  lr: 1.0e-3
  beta_w: 0.1
  beta_d: 0.1
