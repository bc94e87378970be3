# PPO on TactileExplore-v0, in rl-zoo3's format: usable by `python -m train` and by
# `python -m rl_zoo3.train --algo ppo --env TactileExplore-v0 --gym-packages tactile_env -conf train/hyperparams/ppo.yml`.
# policy_kwargs is a string as rl-zoo3 wants it; get_class_by_name is in scope in both tools.
# `python -m train` also takes a mapping here, e.g.
#   policy_kwargs: {features_extractor_class: tactile, net_arch: {pi: [64], vf: [64]}}
# with features_extractor_class: tactile (agents.tactile_extractor.TactileExtractor) or combined (SB3's CombinedExtractor).
TactileExplore-v0:
  policy: MultiInputPolicy
  n_timesteps: 100000
  n_envs: 2
  n_steps: 256            # per env: 512 env steps per update with 2 envs, ~3.4 episodes of 150 contacts
  batch_size: 128
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(features_extractor_class=get_class_by_name('agents.tactile_extractor.TactileExtractor'), net_arch=dict(pi=[64], vf=[64]), log_std_init=-0.5)"
  env_kwargs:
    object: random
    max_contacts: 150
