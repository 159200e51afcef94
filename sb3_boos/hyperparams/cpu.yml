# The CPU preset: the paper preset (tdmpc_boos.yml) shrunk until one pixel run of a headline task finishes within the
# 40 minutes of issue #12 on one torch thread of this project's 2-core CPU, two runs side by side (`figure1 --preset cpu
# --jobs 2`): 25-33 minutes measured for BOOS and TD-MPC-FT, about 1 for BC.
#
# Kept from the paper preset, unchanged: the method. Offline ratio p(t) = max(0.75 exp(-1e-6 t), 0.25) (eq. 1-2),
# BC initialisation, 5 demos, BC-seeded steps followed by a burst of as many updates, prioritized replay (alpha 0.6,
# beta 0.4) per source, reward success - 1, MPPI iterations 4 (Meta-World) / 8 (Adroit), horizon 5, frame stack 3,
# action repeat 2, learning rate, gamma, tau, latent 50, the evaluation cadence (every 2,000 env steps, sticky success).
#
# Shrunk (paper preset -> cpu), sizes only:
#   n_timesteps        100,000 -> 4,000 agent steps (8,000 env steps: 40 Meta-World / 80 Adroit pen episodes)
#   learning_starts    5,000 -> 500 BC-seeded steps, seed_updates 5,000 -> 500 (the burst)
#   buffer_size        100,000 -> 4,000 (the run's length, as in the paper preset)
#   std_schedule       floor 0.1 -> 0.05 over 12,500 -> 500 steps; horizon_schedule 1 -> 5 over 25,000 -> 1,000 steps
#                      (both / 25, the run's length ratio)
#   image_size         84 -> 48 px; pixel encoder 4 convs (32 ch, 7-5-3-3, stride 2) -> 3 convs (32 ch, 3x3, stride 2)
#   mlp_dim / enc_dim  512 / 256 -> 256 / 128
#   num_samples        512 -> 256, num_elites 64 -> 32
#   batch_size         256 -> 128
#   evaluation         30 -> 20 episodes (the `run` block below)
# Measured cost (pilot, 2026-12-13, bf16 on AVX512-BF16): see README "Results".
default: &default
  n_timesteps: 4000
  policy: CnnPolicy
  demos: 5
  offline_schedule: "exponential(alpha=0.75, beta=1e-6, p_min=0.25)"
  learning_starts: 500
  seed_updates: 500
  seed_policy: prior
  prioritized: true
  per_alpha: 0.6
  per_beta: 0.4
  batch_size: 128
  buffer_size: 4000
  learning_rate: 0.0003
  horizon: 5
  gamma: 0.99
  tau: 0.01
  std_schedule: [0.1, 0.05, 500]
  horizon_schedule: [1, 5, 1000]
  env_kwargs: {reward_mode: sparse_minus_one, image_size: 48}
  policy_kwargs: "dict(latent_dim=50, mlp_dim=256, enc_dim=128, cnn_layers=((32, 3, 2), (32, 3, 2), (32, 3, 2)), num_samples=256, num_elites=32, iterations=6)"

BOOS/mw-pick-place-v0: &metaworld
  <<: *default
  policy_kwargs: "dict(latent_dim=50, mlp_dim=256, enc_dim=128, cnn_layers=((32, 3, 2), (32, 3, 2), (32, 3, 2)), num_samples=256, num_elites=32, iterations=4)"

BOOS/mw-box-close-v0:
  <<: *metaworld

BOOS/mw-assembly-v0:
  <<: *metaworld

BOOS/adroit-door-v0: &adroit
  <<: *default
  policy_kwargs: "dict(latent_dim=50, mlp_dim=256, enc_dim=128, cnn_layers=((32, 3, 2), (32, 3, 2), (32, 3, 2)), num_samples=256, num_elites=32, iterations=8)"

BOOS/adroit-hammer-v0:
  <<: *adroit

BOOS/adroit-pen-v0:
  <<: *adroit

# Run settings of the preset (RunConfig fields; command-line flags override them).
run:
  n_eval_episodes: 20
