# The run behind distilled_explorer_60_shapes.pt (runs/distill/config.yml, as train/distill/run.py
# writes it). It was shipped as distilled_explorer.pt until the 1,000-shape recipe replaced it; its
# config file was then train/hyperparams/distill.yml, now distill_60_shapes.yml:
#   python -m train --algo distill --n-jobs 2 --out runs/distill
# from commit 22ea4ff (exported with git archive, so provenance.git_commit below reads unknown),
# from scratch (an empty benchmark-scan cache: 81 scans), on this project's 2-core machine shared
# with other jobs (load average 3.5 to 4.5): 19 min 38 s of wall clock, 833 s of user CPU.
# Round 1 (one DAgger round after cloning) was shipped: validation score 1.309 mm against 1.581 for
# round 0 on random:1000-1009 (train family, never trained on); distilled_explorer_evaluations.csv
# holds every evaluation episode of both rounds (the held-out ones are reported only).
objects: random:0-59
max_contacts: 150
seed: 0
rounds: 2
episodes_per_round: 40
keep_every: 2
random_episode_prob: 0.25
beta_range:
- 0.3
- 1.0
dagger_teacher_prob: 0.5
n_cells: 40
width: 16
dilations:
- 2
- 4
distance_scale_cells: 4.0
n_random_initial: 1
sigma_query: 2.0
learning_rate: 0.002
batch_size: 32
huber_beta_mm: 2.0
steps_per_round:
- 1500
- 1200
val_fraction: 0.05
channels_last: true
validation_objects:
- random:1000
- random:1001
- random:1002
- random:1003
- random:1004
- random:1005
- random:1006
- random:1007
- random:1008
- random:1009
validation_runs: 2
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
eval_runs: 1
torch_threads: 1
env_kwargs: {}
config_file: /tmp/distill_snap/train/hyperparams/distill.yml
algo: distill
provenance:
  tactile_env_version: 0.1.0
  stable_baselines3_version: 2.9.2
  torch_version: 2.13.0+cpu
  git_commit: unknown
  command: /work/main/.venv/bin/python -m train --algo distill --n-jobs 2 --out /tmp/distill_runs/default
