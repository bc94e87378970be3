"""Where the files of a learned policy lie beside one another; no torch needed.

A weights-only policy is the pair ``NAME.pt`` (weights) and ``NAME.json`` (how to rebuild
it), see :mod:`agents.policy_file`. An SB3 ``.zip`` comes with the run config its algorithm
is read from, if there is one. These rules are apart from the loaders, which need the optional
``train`` extra, so that the files of a policy can be listed (and hashed, by the benchmark)
without it.
"""

from __future__ import annotations

from pathlib import Path


def config_path(weights_path: str | Path) -> Path:
    """The description that belongs to the weights ``NAME.pt``.

    Args:
        weights_path: ``NAME.pt`` (or ``NAME.json``).

    Returns:
        ``NAME.json``.
    """
    return Path(weights_path).with_suffix(".json")


def run_config_files(zip_path: str | Path) -> list[Path]:
    """The run configs an SB3 zip's algorithm may be read from, in the order they are tried.

    Args:
        zip_path: An SB3 ``<name>.zip``: a run's ``model.zip``, a checkpoint
            ``checkpoints/model_<steps>_steps.zip``, or rl-zoo3's output.

    Returns:
        ``<name>.yml`` beside it, ``config.yml`` beside it (a run's ``model.zip``) and
        ``config.yml`` one folder above (a checkpoint).
    """
    path = Path(zip_path)
    return [path.with_suffix(".yml"), path.parent / "config.yml", path.parent.parent / "config.yml"]
