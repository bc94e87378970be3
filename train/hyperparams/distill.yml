# Distillation of the privileged teacher into an acquisition net (python -m train --algo distill,
# train/distill/): the recipe of agents/policies/distilled_explorer.pt. It is the configuration of
# distill_60_shapes.yml (the first shipped recipe; its comments give where each value comes from)
# with a pool of 1,000 train-family shapes instead of 60, 100 episodes per round instead of 40 (181
# distinct shapes are met) and more gradient steps for the larger rounds. It was trained
# as train/hyperparams/distill_pool.yml (the name its policy's JSON records) and shipped because it
# scored best on the validation shapes random:1000-1009 (outside the pool), on the same episodes
# for every candidate: 1.20 mm against 1.27, 1.34 and 1.44 for seeds 0, 1 and 2 of
# distill_60_shapes.yml (docs/learned_explorer_experiments.md); the choice read validation scores only.
# Keys: see train/distill/config.py (DistillConfig). env_kwargs.object and max_contacts are the
# defaults of --objects and --max-contacts; the training objects must be train-family shapes random:K.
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
  learning_rate: 2.0e-3        # Adam, constant
  learning_rate_schedule: constant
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
