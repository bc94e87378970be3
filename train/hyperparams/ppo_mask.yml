# MaskablePPO (sb3-contrib) on TactileExploreDiscrete-v0, in rl-zoo3's format: one action per cell of
# a 40 x 40 grid, the cells chosen or holding a contact masked (tactile_env/discrete_waypoints.py).
# rl-zoo3 2.9.2 lists no `ppo_mask` among its --algo choices; train/zoo.py adds MaskablePPO to its
# algorithm table and runs rl-zoo3's train:
#   python -m train.zoo --algo ppo_mask --env TactileExploreDiscrete-v0 --gym-packages tactile_env \
#     -conf train/hyperparams/ppo_mask.yml
# (`--algo ppo` with this file trains plain PPO, which ignores the masks.)
# The Dict observation (uint8 maps, the flat float32 cell channels, contacts, budget) suits
# MultiInputPolicy as is: the maps go through SB3's CNN, the rest is flattened.
TactileExploreDiscrete-v0:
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
  ent_coef: 0.01          # a little entropy: 1600 actions, and the policy starts uniform over them
  policy_kwargs: "dict(net_arch=dict(pi=[64], vf=[64]))"
  env_kwargs:
    object: random
    max_contacts: 150
    n_cells: 40
