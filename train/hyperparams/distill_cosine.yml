# distill.yml (the shipped recipe) with one change: the learning rate of each round's fit follows a
# cosine from 2e-3 down to nearly 0 instead of staying at 2e-3. Why: the shipped recipe's draws
# (seeds and thread counts) scored 1.20 to 1.42 mm on the validation shapes, and a constant rate
# leaves each round's last weights one noisy step of many; annealing is the usual cure. Scored on
# the validation shapes random:1000-1009 only (docs/make_explorer_experiments.sh, section 6).
TactileExplore-v0:
  env_kwargs:
    object: "random:0-999"
    max_contacts: 150
  rounds: 2                    # round 0 clones the teacher, each later one is a DAgger round
  episodes_per_round: 100
  keep_every: 2                # one state labelled in every 2 steps (at a random offset per episode)
  random_episode_prob: 0.25    # episodes acted at uniform random cells
  beta_range: [0.3, 1.0]       # cloning: the teacher acts with probability beta ~ U(range), else random cells
  dagger_teacher_prob: 0.5     # DAgger: the teacher acts with this probability, else the student
  n_cells: 40                  # cells per side: 2 x 2 query points, 3.3 mm x 2.5 mm each
  width: 16                    # the U-Net's channels at full resolution: 72,561 parameters
  dilations: [2, 4]
  distance_scale_cells: 4.0    # the divisor of input channel 2 [cells]
  n_random_initial: 1          # the first contact of an episode at a random cell
  sigma_query: 2.0             # the window of the local error [query points]
  learning_rate: 2.0e-3        # Adam, at the start of each round's fit
  learning_rate_schedule: cosine  # annealed to nearly 0 at the end of each round's fit
  batch_size: 32
  huber_beta_mm: 2.0
  steps_per_round: [2500, 2000]  # gradient steps of each round; the last entry repeats
  val_fraction: 0.05           # states held out of each round's fit, for its validation loss
  channels_last: true          # ~35 % faster convolutions on one CPU core
  training_scan_method: taps  # the per-tap benchmark scan of each training shape
  validation_objects: "random:1000-1009"  # train-family shapes, never trained on: model selection
  validation_runs: 2
  eval_runs: 1                 # episodes per held-out object (--eval-objects), reported only (tactile-explore
                               # benchmark --runs 10 gives the figures to publish)
