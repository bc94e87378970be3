# The run behind ppo_tactile.zip (runs/ppo_tactile/config.yml, as train/run.py now writes it).
# Trained for 15.7 min of wall clock (2 cores shared with other jobs) with 2 SubprocVecEnv envs,
# stopped by hand after the 70 000-step checkpoint (of the 100 000 asked), then resumed up to
# 70 001 steps, i.e. one more PPO rollout of 512 steps: 70 512 steps in all.
# The first run's git commit was lost when the resume rewrote this file (fixed since).
algo: ppo
objects: random:0-39
max_contacts: 150
n_envs: 2
seed: 0
timesteps: 70001
hyperparams:
  policy: MultiInputPolicy
  n_steps: 256
  batch_size: 128
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: dict(features_extractor_class=get_class_by_name('train.features.TactileExtractor'),
    net_arch=dict(pi=[64], vf=[64]), log_std_init=-0.5)
config_file: train/hyperparams/ppo.yml
eval_objects:
- random-test:0
- random-test:1
- random-test:2
- random-test:3
- random-test:4
- arch
- sawtooth
- wave
- ridge
- block
- rounded_block
eval_freq: 20000
checkpoint_freq: 10000
torch_threads: 1
env_kwargs: {}
provenance:
  tactile_env_version: 0.1.0
  stable_baselines3_version: 2.9.2
  torch_version: 2.13.0+cpu
  git_commit: unknown
  command: .venv/bin/python -m train --algo ppo --objects random:0-39 --timesteps 100000 --n-envs
    2 --seed 0 --out runs/ppo_tactile --max-contacts 150 --eval-freq 20000 --checkpoint-freq 10000
resumes:
- tactile_env_version: 0.1.0
  stable_baselines3_version: 2.9.2
  torch_version: 2.13.0+cpu
  git_commit: 71590d810f6ae0300afe550f6479fd54de0e2a6e
  command: .venv/bin/python -m train --out runs/ppo_tactile --resume --timesteps 70001
  from: runs/ppo_tactile/checkpoints/model_70000_steps.zip
