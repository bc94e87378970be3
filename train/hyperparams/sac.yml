# SAC on TactileExplore-v0, in rl-zoo3's format (see ppo.yml).
# The replay buffer stores each observation twice (obs, next_obs), ~26 kB per transition with
# its two 80 x 80 maps: 20 000 transitions take ~0.5 GB.
TactileExplore-v0:
  policy: MultiInputPolicy
  n_timesteps: 50000
  n_envs: 1
  buffer_size: 20000
  learning_starts: 1000
  batch_size: 128
  learning_rate: 3.0e-4
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(features_extractor_class=get_class_by_name('agents.tactile_extractor.TactileExtractor'), net_arch=[64, 64])"
  env_kwargs:
    object: random
    max_contacts: 150
