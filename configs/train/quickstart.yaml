# A small preset that runs every stage end to end on a CPU in minutes (not for results).
ppo:
  num_envs: 16
  horizon: 16
  lr: 3.0e-4
  mini_epochs: 2
  minibatch: 128
  gamma: 0.99
  gae_lambda: 0.95
  clip: 0.2
  grad_norm: 1.0
  entropy: 0.0
  hidden: [128, 64]
epochs:
  imitator: 6
  encoder: 20
  residual: 6
  baseline: 6
after_zero_epochs: 1500
forced_zero_epoch: 4
bc_warmstart_steps: 300   # behaviour-cloning warm start of the imitator/baseline actor on the reference actions
checkpoint_every: 2
residual_scale: 0.1
append_field_latent: false   # baseline stage + true = the CHORD-style integration (field latent appended to the observation)
encoder:
  latent_dim: 128
  samples_per_step: 2
  batch: 64
  lr: 1.0e-3
  beta_w: 0.1
  beta_d: 0.1
