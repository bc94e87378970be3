# The first shipped recipe, now agents/policies/distilled_explorer_60_shapes.pt (python -m train
# --algo distill --config train/hyperparams/distill_60_shapes.yml); distill.yml, its successor,
# differs in the pool of shapes, the episodes per round and the gradient steps.
# Distillation of the privileged teacher into an acquisition net (python -m train --algo distill,
# train/distill/). Every value is the best configuration of the prototype's log
# (/work/proto/runs/*/config.json and evaluations.jsonl), chosen there on train-family shapes only:
# its validation shapes random:1000-1009 and dev shapes random:2000-2009, never on the test family
# or the paper's objects.
#  - rounds 2 (cloning, then one DAgger round): on random:1000-1009 (3 runs) the run "base" scored
#    1.98/1.50/1.09/0.84 mm at 25/50/100/150 contacts after cloning, 2.03/1.56/1.06/0.81 after one
#    DAgger round and 2.19/1.67/1.11/0.89 after two; the pipeline picks the better of the rounds on
#    validation_objects (train/distill/evaluate.py).
#  - distance_scale_cells 4: cloned from the same states, d4_bc scored 2.62/1.93/1.01/0.82 on
#    random:2000-2009 (3 runs), d40_bc (the scale n_cells = 40) 2.65/2.02/1.44/1.14.
#  - the loss: Huber with beta 2 mm on the target in mm ("base", d4_bc); the log target (log_bc),
#    a listwise loss (lw_bc), a near-MSE Huber (mse_bc, beta 20), a cosine rate over 3 rounds
#    (pool3_cos) and a wider pool of 120 shapes at 1 state in 6 (div_bc) all scored worse.
# Keys: see train/distill/config.py (DistillConfig). env_kwargs.object and max_contacts are the
# defaults of --objects and --max-contacts; the training objects must be train-family shapes random:K.
TactileExplore-v0:
  env_kwargs:
    object: "random:0-59"
    max_contacts: 150
  rounds: 2                    # round 0 clones the teacher, each later one is a DAgger round
  episodes_per_round: 40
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
  steps_per_round: [1500, 1200]  # gradient steps of each round; the last entry repeats
  val_fraction: 0.05           # states held out of each round's fit, for its validation loss
  channels_last: true          # ~35 % faster convolutions on one CPU core
  training_scan_method: taps  # the per-tap benchmark scan of each training shape
  validation_objects: "random:1000-1009"  # train-family shapes, never trained on: model selection
  validation_runs: 2
  eval_runs: 1                 # episodes per held-out object (--eval-objects), reported only (tactile-explore
                               # benchmark --runs 10 gives the figures to publish)
