"""Checkpoints of a run: ``checkpoints/model_<steps>_steps.zip``, saved whole or not at all.

A model is written to a temporary file of its own (unique per writer) and renamed into place
(:func:`tactile_env.disk_cache.write_atomically`), so a reader never sees half a file. A file
damaged some other way (a full disk, a copy cut short) is skipped by
:func:`load_newest_readable`, which names it.
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback

from tactile_env.disk_cache import write_atomically
from tactile_env.validation import check_integer

CHECKPOINT_PREFIX = "model"
CHECKPOINT_DIR = "checkpoints"
FINAL_MODEL = "model.zip"
_CHECKPOINT = re.compile(rf"{CHECKPOINT_PREFIX}_(\d+)_steps\.zip")


def checkpoint_path(out_dir: str | Path, steps: int) -> Path:
    """Where the checkpoint of a run after some env steps goes.

    Args:
        out_dir: The run directory.
        steps: Env steps (all envs together) the checkpoint holds.

    Returns:
        ``out_dir/checkpoints/model_<steps>_steps.zip``.
    """
    return Path(out_dir) / CHECKPOINT_DIR / f"{CHECKPOINT_PREFIX}_{steps}_steps.zip"


def checkpoints(out_dir: str | Path) -> list[Path]:
    """The checkpoints of a run, most steps first.

    Args:
        out_dir: The run directory.

    Returns:
        The files named as :func:`checkpoint_path` names them, most steps first; empty for none.
    """
    found = [
        (int(m.group(1)), p)
        for p in (Path(out_dir) / CHECKPOINT_DIR).glob("*.zip")
        if (m := _CHECKPOINT.fullmatch(p.name))
    ]
    return [path for _, path in sorted(found, reverse=True)]


def resume_candidates(out_dir: str | Path) -> list[Path]:
    """What ``--resume`` tries, in order.

    Args:
        out_dir: The run directory.

    Returns:
        The checkpoints, most steps first, then ``model.zip`` if there is one.
    """
    final = Path(out_dir) / FINAL_MODEL
    return [*checkpoints(out_dir), *([final] if final.is_file() else [])]


class NothingToResumeError(FileNotFoundError):
    """A run directory without a readable checkpoint or final model."""


def load_newest_readable(
    algo_class: type[BaseAlgorithm], candidates: Sequence[Path], **load_kwargs: Any
) -> tuple[BaseAlgorithm, Path]:
    """The first of ``candidates`` that ``algo_class.load`` reads, and its path.

    Each unreadable one is skipped with a warning that names it.

    Args:
        algo_class: The algorithm of the run (PPO, SAC).
        candidates: Model files to try, in order (:func:`resume_candidates`).
        **load_kwargs: Passed on to ``algo_class.load`` (``env``, ``device``).

    Returns:
        The model and the file it was read from.

    Raises:
        NothingToResumeError: None is readable (the message lists them all) or none is given.
    """
    skipped = []
    for path in candidates:
        try:
            return algo_class.load(path, **load_kwargs), path
        except Exception as error:  # a damaged zip fails in many ways: BadZipFile, EOFError, KeyError, ...
            reason = f"{type(error).__name__}: {error}"
            warnings.warn(f"skipped unreadable checkpoint {path} ({reason})", stacklevel=2)
            skipped.append(f"{path} ({reason})")
    if not skipped:
        raise NothingToResumeError("nothing to resume: no checkpoints/model_<steps>_steps.zip and no model.zip")
    raise NothingToResumeError("nothing readable to resume; skipped " + "; ".join(skipped))


def save_model(model: BaseAlgorithm, path: str | Path) -> Path:
    """``model.save`` to ``path`` through a temporary file in the same folder, renamed into place.

    Args:
        model: The model to save.
        path: The zip to write.

    Returns:
        ``path``.
    """
    path = Path(path)
    write_atomically(path, model.save)
    return path


class CheckpointEvery(BaseCallback):
    """Saves the model into ``out_dir`` about every ``interval_steps`` env steps (all envs together).

    A checkpoint is saved when a rollout starts, i.e. after the update on the previous one, at
    the first such moment at or past each multiple of ``interval_steps``: its weights are those
    the name's step count has earned. (SB3's ``CheckpointCallback`` saves inside a rollout, before
    that rollout's update, and counts calls of ``env.step()`` rather than env steps.) The end of
    training is saved by the caller. Each file is written whole (:func:`save_model`).

    Args:
        out_dir: The run directory.
        interval_steps: Env steps between checkpoints (an integer >= 1).
        verbose: 1 prints the path of each checkpoint saved; 0 is quiet.

    Raises:
        ValueError: ``interval_steps`` is not a positive integer.
    """

    def __init__(self, out_dir: str | Path, interval_steps: int, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.out_dir = Path(out_dir)
        self.interval_steps = check_integer("interval_steps", interval_steps, minimum=1)

    def _on_training_start(self) -> None:
        self._next_save = (self.num_timesteps // self.interval_steps + 1) * self.interval_steps

    def _on_rollout_start(self) -> None:
        steps = self.model.num_timesteps
        if steps >= self._next_save:
            path = save_model(self.model, checkpoint_path(self.out_dir, steps))
            if self.verbose:
                print(f"saved {path}")
            self._next_save = (steps // self.interval_steps + 1) * self.interval_steps

    def _on_step(self) -> bool:
        return True
