"""Benchmarking exploration agents on TactileExplore-v0: runner, summary, plots, the ``tactile-explore`` command."""
