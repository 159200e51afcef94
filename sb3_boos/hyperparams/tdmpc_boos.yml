# TDMPC_BOOS hyperparameters in rl-baselines3-zoo's format: one block per env id, plus `default`.
# The paper's values (Noh et al.): alpha 0.75, beta 1e-6, p_min 0.25, 5 demos, 100k agent steps; the rest are
# TD-MPC's pixel defaults (Hansen et al. 2022). `demos: N` loads N shipped expert demos for the env.
# With `python -m sb3_boos train`, the `default` block is read first and an env's block overrides it.
default: &default
  n_timesteps: 100000
  policy: CnnPolicy
  demos: 5
  offline_schedule: "exponential(alpha=0.75, beta=1e-6, p_min=0.25)"
  learning_starts: 5000
  batch_size: 256
  buffer_size: 1000000
  learning_rate: 0.0003
  horizon: 5
  gamma: 0.99
  tau: 0.01
  seed_policy: prior
  env_kwargs: {}
  policy_kwargs: "dict(latent_dim=50, mlp_dim=512, enc_dim=256, num_samples=512, num_elites=64, iterations=6)"

BOOS/mw-pick-place-v0:
  <<: *default

BOOS/mw-box-close-v0:
  <<: *default

BOOS/mw-assembly-v0:
  <<: *default

BOOS/adroit-door-v0:
  <<: *default

BOOS/adroit-hammer-v0:
  <<: *default

BOOS/adroit-pen-v0:
  <<: *default

# Not in the paper: the tiny pixel task of the test suite, with the settings that solve it in about 1,200 steps.
BOOS/point-reach-v0:
  <<: *default
  n_timesteps: 1200
  learning_starts: 250
  batch_size: 64
  buffer_size: 20000
  learning_rate: 0.001
  horizon: 3
  augmentation_pad: 1
  std_schedule: [0.5, 0.05, 1500]
  horizon_schedule: [1, 3, 1000]
  policy_kwargs: "dict(latent_dim=32, mlp_dim=128, enc_dim=64, cnn_layers=((16, 3, 2), (16, 3, 2)), num_samples=128, num_elites=16, iterations=4)"
