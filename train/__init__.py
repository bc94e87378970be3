"""Training of learned explorers for TactileExplore-v0 with stable-baselines3.

Run ``python -m train --help``; the modules, one per concern:

- :mod:`train.config`: rl-zoo3-style hyperparameter files and the resolved run config;
- :mod:`train.features`: the ``tactile`` feature extractor (CNN over the maps + MLP over the contacts);
- :mod:`train.envs`: the monitored, vectorised training envs;
- :mod:`train.callbacks`: stopping on SIGINT/SIGTERM, evaluation on held-out objects;
- :mod:`train.checkpoints`: checkpoint files, written whole, and the newest readable one;
- :mod:`train.policy_file`: policy files that run no code when loaded (``NAME.pt`` + ``NAME.json``);
- :mod:`train.run`: one run and its directory (config, model, checkpoints, curves);
- :mod:`train.cli`: the command line; :mod:`train.export`: ``python -m train.export``, a zip to a policy file.
"""
