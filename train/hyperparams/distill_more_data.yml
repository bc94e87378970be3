# distill.yml (the shipped recipe) with twice the episodes per round (200; 400 draws from the pool
# of 1,000 shapes meet about 330 distinct ones) and each training shape's benchmark surface made by the
# height-field scan (about 20 ms a new shape instead of the per-tap scan's 1.2 s; the labels then
# follow the exact vertical touch, which differs from pybullet's per-tap contacts at some mesh
# edges). Why: the shipped recipe's draws scored 1.20 to 1.42 mm on the validation shapes; more
# states per round may narrow that spread, and the fast scan pays for them. Scored on the
# validation shapes random:1000-1009 only (docs/make_explorer_experiments.sh, section 7).
TactileExplore-v0:
  env_kwargs:
    object: "random:0-999"
    max_contacts: 150
  rounds: 2                    # round 0 clones the teacher, each later one is a DAgger round
  episodes_per_round: 200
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
  learning_rate: 2.0e-3        # Adam, constant
  learning_rate_schedule: constant
  batch_size: 32
  huber_beta_mm: 2.0
  steps_per_round: [2500, 2000]  # gradient steps of each round; the last entry repeats
  val_fraction: 0.05           # states held out of each round's fit, for its validation loss
  channels_last: true          # ~35 % faster convolutions on one CPU core
  training_scan_method: height_field  # each new training shape scanned in about 20 ms
  validation_objects: "random:1000-1009"  # train-family shapes, never trained on: model selection
  validation_runs: 2
  eval_runs: 1                 # episodes per held-out object (--eval-objects), reported only (tactile-explore
                               # benchmark --runs 10 gives the figures to publish)
