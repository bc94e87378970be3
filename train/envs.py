"""The vectorised training envs: TactileExplore-v0 behind Monitor, in a Dummy- or SubprocVecEnv."""

from __future__ import annotations

import signal
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv

import tactile_env
from train.config import ENV_ID

#: Episode-end entries of ``info`` that Monitor writes into monitor.csv beside return and length.
MONITOR_KEYWORDS = ("rmse_mm", "start_rmse_mm")


class ObjectSampler(gym.Wrapper):
    """Draws the object of each episode uniformly from ``specs`` (reset option ``object``).

    The draw uses a generator of its own, seeded by the seed of the first seeded reset, so that
    the choice is made before the env resets (and draws from its own RNG).

    Args:
        env: A TactileExplore-v0 env.
        specs: Object specs of the env (built-in names, ``random:K``, ``random``, mesh paths...).

    Raises:
        ValueError: ``specs`` is empty.
    """

    def __init__(self, env: gym.Env, specs: Sequence[str]) -> None:
        super().__init__(env)
        if not specs:
            raise ValueError("ObjectSampler needs at least one object spec")
        self.specs = tuple(specs)
        self._rng = np.random.default_rng()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Reset the env on the object drawn, unless ``options`` name one.

        Args:
            seed: Seeds the draws of this and the next resets, and the env.
            options: Reset options of the env; an ``object`` given here is not replaced.

        Returns:
            The env's first observation and info.
        """
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        options = dict(options or {})
        options.setdefault("object", self.specs[int(self._rng.integers(len(self.specs)))])
        return self.env.reset(seed=seed, options=options)


def make_env_fn(
    specs: Sequence[str],
    env_kwargs: dict[str, Any],
    monitor_path: Path | None = None,
    append: bool = False,
    in_worker: bool = False,
) -> Callable[[], gym.Env]:
    """A picklable constructor of one training env (for SubprocVecEnv's workers).

    Args:
        specs: Object specs; more than one puts an :class:`ObjectSampler` around the env.
        env_kwargs: Keyword arguments of the env besides ``object``.
        monitor_path: Monitor's file (``.monitor.csv`` is appended); None writes none.
        append: Continue an existing monitor file (a resumed run) instead of replacing it.
        in_worker: The constructor runs in a worker process, which then ignores SIGINT.

    Returns:
        A function of no arguments that builds the monitored env.
    """

    def make() -> gym.Env:
        if in_worker:
            # Ctrl-C reaches the whole process group: the main process alone stops the run (and
            # closes the workers); a worker that died of KeyboardInterrupt would break the env first.
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        tactile_env.register_envs()
        env = gym.make(ENV_ID, object=specs[0], **env_kwargs)
        if len(specs) > 1:
            env = ObjectSampler(env, specs)
        filename = None if monitor_path is None else str(monitor_path)
        return Monitor(env, filename=filename, info_keywords=MONITOR_KEYWORDS, override_existing=not append)

    return make


def make_vec_env(
    specs: Sequence[str],
    env_kwargs: dict[str, Any],
    n_envs: int,
    monitor_dir: Path | None = None,
    append: bool = False,
) -> VecEnv:
    """Monitored training envs: a DummyVecEnv for one, a SubprocVecEnv (one process each) for more.

    A script that builds the SubprocVecEnv must guard its entry point with
    ``if __name__ == "__main__":``, since the workers re-import the main module.

    Args:
        specs: Object specs of every env (see :func:`make_env_fn`).
        env_kwargs: Keyword arguments of every env besides ``object``.
        n_envs: How many envs.
        monitor_dir: Folder of the monitor files ``env_<i>.monitor.csv``; None writes none.
        append: Continue existing monitor files (a resumed run).

    Returns:
        The vectorised envs.
    """
    if monitor_dir is not None:
        monitor_dir.mkdir(parents=True, exist_ok=True)
    fns = [
        make_env_fn(specs, env_kwargs, None if monitor_dir is None else monitor_dir / f"env_{rank}", append, n_envs > 1)
        for rank in range(n_envs)
    ]
    if n_envs == 1:
        return DummyVecEnv(fns)
    return SubprocVecEnv(fns)
