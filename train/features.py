"""The old home of :class:`agents.tactile_extractor.TactileExtractor`, kept as an alias for one release.

The extractor moved next to the learned agent, which rebuilds it (issue 11). An SB3 zip
pickles the class path of its extractor, and run configs and hyperparameter files name it, so
the zips, ``config.yml`` files and YAMLs written before the move say
``train.features.TactileExtractor``: this re-export keeps them loadable. Remove it after one
release (0.2), once such files have been re-saved under ``agents.tactile_extractor``
(the shipped ``agents/policies/ppo_tactile.zip`` and ``ppo_tactile.yml`` included).
"""

from agents.tactile_extractor import TactileExtractor

__all__ = ["TactileExtractor"]
