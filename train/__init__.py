"""Training of learned explorers for TactileExplore-v0 with stable-baselines3.

Run ``python -m train --help``; the modules, one per concern:

- :mod:`train.config`: rl-zoo3-style hyperparameter files and the resolved run config;
- :mod:`train.envs`: the monitored, vectorised training envs;
- :mod:`train.callbacks`: stopping on SIGINT/SIGTERM, evaluation on held-out objects;
- :mod:`train.checkpoints`: checkpoint files, written whole, and the newest readable one;
- :mod:`train.run`: one run and its directory (config, model, checkpoints, curves);
- :mod:`train.cli`: the command line; :mod:`train.export`: ``python -m train.export``, a zip to a policy file;
- :mod:`train.plot`: the training curve of a run;
- :mod:`train.features`: an alias of the feature extractor's old home, for models saved before it moved.

What a trained policy is made of and read from lives beside the agent that plays it, so that
:mod:`agents` needs nothing of this package: :mod:`agents.tactile_extractor` (the ``tactile``
feature extractor), :mod:`agents.sb3_classes` (the algorithms, activations and extractors by
name) and :mod:`agents.policy_file` (policy files that run no code when loaded, ``NAME.pt`` +
``NAME.json``, and trusted SB3 zips).
"""
