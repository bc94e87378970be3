"""``python -m train --algo distill``: a privileged teacher distilled into an acquisition net (issue 9).

The student is :class:`agents.acquisition.AcquisitionNet`, which scores every cell of a 40 x 40
grid from the observation alone; the teacher is the argmax of the contact-aware labels of
:mod:`tactile_env.privileged_labels`, which read the benchmark scan. Round 0 clones the teacher
(behaviour cloning); each later round is a DAgger round, whose episodes mix the student's own
choices with the teacher's, relabelled and added to the pool. Training shapes come from the
procedural train family only. The modules, one per concern:

- :mod:`train.distill.config`: the run's config, ``train/hyperparams/distill.yml``;
- :mod:`train.distill.collect`: the behaviours, the labelled episodes, in parallel with joblib;
- :mod:`train.distill.shards`: the labelled states on disk, read back as untrusted;
- :mod:`train.distill.fit`: the Huber regression of the label maps, and its checkpoints;
- :mod:`train.distill.evaluate`: the per-round evaluation, and the selection on validation shapes;
- :mod:`train.distill.layout`: the run directory's files; :mod:`train.distill.run`: one run.

``runs/NAME/`` holds:

- ``config.yml``: the resolved :class:`~train.distill.config.DistillConfig` (seed included), the
  provenance and one ``resumes`` entry per ``--resume``, as an SB3 run's;
- ``shards/round<RR>/episode<EEE>.npz``: the labelled states of every episode;
- ``checkpoints/round<RR>_step<SSSSSS>.pt``: the fit's state (net and Adam) at the end of each
  round, and where SIGINT or SIGTERM stopped one;
- ``models/round<RR>.pt`` + ``.json``: each round's explorer (:mod:`agents.acquisition`'s format);
- ``evaluations.json`` / ``evaluations.csv``: every evaluation episode of every round (RMSE at
  25/50/100/150 contacts), the per-round means, and the round selected on the validation shapes;
- ``rounds.json``: per round, the states collected, the wall time of collection, labels, fit and
  evaluation, and the losses;
- ``policy.pt`` + ``policy.json``: the selected round's explorer, what ``learned:runs/NAME/policy.pt``
  plays.
"""
