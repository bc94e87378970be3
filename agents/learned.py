"""A policy trained with stable-baselines3 (``python -m train``), behind the agent interface."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from agents.base import Agent, EnvLike
from tactile_env.workspace import Workspace

#: The policy shipped with the package (see train/README.md).
SHIPPED_POLICY = Path(__file__).resolve().parent.parent / "train" / "policies" / "ppo_tactile.zip"


class LearnedAgent(Agent):
    """Waypoints from a trained SB3 model (PPO or SAC), loaded at the first :meth:`predict`.

    The algorithm is read from the ``config.yml`` of the run the model belongs to (next to
    ``model.zip``, one folder above a checkpoint, or ``<name>.yml`` beside ``<name>.zip``);
    without one, PPO and then SAC are tried.

    Arguments:
        workspace: the workspace, or an env whose ``.unwrapped.workspace`` is one.
        seed: with ``deterministic=False``, seeds torch's generator when the model is loaded
            and at every :meth:`reset`, so the sampled actions repeat; ``None`` leaves it alone.
        path: the model's ``.zip`` (``runs/NAME/model.zip``, a checkpoint, or the shipped one).
        deterministic: act with the mean (mode) of the policy; False samples from it.

    Attributes set by decisions:
        model_: the loaded SB3 model.
        algo_: its algorithm, "ppo" or "sac".
    """

    def __init__(
        self,
        workspace: Workspace | EnvLike,
        *,
        seed: int | None = None,
        path: str | Path = SHIPPED_POLICY,
        deterministic: bool = True,
    ) -> None:
        super().__init__(workspace, seed=seed)
        if not isinstance(path, str | Path) or not str(path).strip():
            raise ValueError(f"path must name a model .zip, got {path!r}")
        self.path = path
        self.deterministic = bool(deterministic)

    def reset(self) -> None:
        super().reset()
        if hasattr(self, "model_"):
            self._seed_sampling()

    def predict(
        self,
        obs: Mapping[str, np.ndarray],
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """The next action for one observation ((2,) float32) or a batch of them ((n_envs, 2)).

        The policies are feed-forward, so ``state`` and ``episode_start`` are ignored. The action
        is the policy's mean only if both ``deterministic`` here and the agent's are True.
        """
        if not hasattr(self, "model_"):
            self._load()
        expected = self.model_.observation_space["contact_mask"].shape[0]
        got = np.shape(obs["contact_mask"])[-1]
        if got != expected:
            raise ValueError(
                f"the policy {self.path} was trained with max_contacts={expected}; this observation has {got}"
            )
        action, _ = self.model_.predict(dict(obs), deterministic=self.deterministic and deterministic)
        return np.clip(action, -1.0, 1.0).astype(np.float32), None

    def _next_xy_m(self, contacts_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        raise NotImplementedError("LearnedAgent acts on whole observations (maps included); call predict()")

    def _load(self) -> None:
        from train.config import ALGOS  # stable-baselines3 and torch only when a model is used

        path = Path(self.path)
        if not path.is_file():
            raise FileNotFoundError(f"no model at {path}; train one with `python -m train` (see train/README.md)")
        known = _run_algo(path)
        order = [known] if known in ALGOS else list(ALGOS)
        errors = []
        for algo in order:
            try:
                self.model_ = ALGOS[algo].load(path, device="cpu")
            except Exception as error:  # an SB3 zip of another algorithm fails in many ways
                errors.append(f"{algo}: {error}")
                continue
            self.algo_ = algo
            break
        else:
            raise ValueError(f"{path} is not a model of {' or '.join(order)}: " + "; ".join(errors))
        self._seed_sampling()

    def _seed_sampling(self) -> None:
        if self.seed is not None and not self.deterministic:
            import torch as th

            th.manual_seed(self.seed)  # SB3 samples actions from torch's global generator


def _run_algo(path: Path) -> str | None:
    """The ``algo`` of the config that belongs to the model at ``path``, if there is one."""
    for candidate in (path.with_suffix(".yml"), path.parent / "config.yml", path.parent.parent / "config.yml"):
        if candidate.is_file():
            with candidate.open() as stream:
                config = yaml.safe_load(stream)
            if isinstance(config, dict) and "algo" in config:
                return str(config["algo"])
    return None
