"""The benchmark of exploration agents on TactileExplore-v0: runner, summary, plots and the ``tactile-explore`` command."""
