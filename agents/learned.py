"""A policy trained with stable-baselines3 (``python -m train``), behind the agent interface.

Two kinds of file hold one:

- ``NAME.pt`` beside ``NAME.json`` (:mod:`agents.policy_file`): weights and a data-only
  description; loading runs no code of the file. ``python -m train`` writes ``policy.pt`` into
  every run, the shipped policy is one, and ``python -m train.export`` converts a zip.
- an SB3 ``.zip`` (``model.zip``, a checkpoint, rl-zoo3's output): SB3 unpickles it, so a
  crafted zip runs whatever code it names. **Load only files you trust**; each load warns
  with :class:`UntrustedFileWarning`.

:func:`policy_files` lists the files the agent reads for a path. The shipped policy lies in
``agents/policies/``, package data of :mod:`agents`. Loading a policy needs the optional
``train`` extra (torch, stable-baselines3), imported only then: ``import agents`` works without it.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from agents.base import Agent, EnvLike
from agents.policy_paths import config_path, run_config_files
from tactile_env.workspace import Workspace

#: The policy shipped with the package, in the format that runs no code when loaded (see train/README.md).
SHIPPED_POLICY = Path(__file__).resolve().parent / "policies" / "ppo_tactile.pt"

#: What ``path`` may end with: a weights-only policy (either file of the pair) or an SB3 zip.
POLICY_SUFFIXES = (".pt", ".json", ".zip")


def policy_files(path: str | Path | None) -> list[Path]:
    """The files a learned agent reads for ``path`` (those that exist; the others are looked for).

    Args:
        path: The agent's ``path``, or None for the shipped policy :data:`SHIPPED_POLICY`.

    Returns:
        ``NAME.pt`` and ``NAME.json`` for a weights-only policy (``path`` names either); for
        any other path, taken as an SB3 zip, the zip and then every run config its algorithm
        may be read from (:func:`agents.policy_paths.run_config_files`).
    """
    model = SHIPPED_POLICY if path is None else Path(path)
    if model.suffix in (".pt", ".json"):
        return [model.with_suffix(".pt"), config_path(model)]
    return [model, *run_config_files(model)]


class UntrustedFileWarning(UserWarning):
    """A model file was loaded in a way that can run code it contains (an SB3 zip)."""


class LearnedAgent(Agent):
    """Waypoints from a trained SB3 policy (PPO or SAC), loaded at the first :meth:`predict`.

    ``path`` is a weights-only policy ``NAME.pt`` (with ``NAME.json`` beside it), which is
    loaded without running any code of the files, or an SB3 ``.zip``. An SB3 zip is unpickled
    by SB3 and can run arbitrary code: load only files you trust (a :class:`UntrustedFileWarning`
    says so at each load), and convert them once with ``python -m train.export``. The
    algorithm of a zip is read from the ``config.yml`` of its run (next to ``model.zip``, one
    folder above a checkpoint, or ``<name>.yml`` beside ``<name>.zip``); without one, PPO and
    then SAC are tried. Both kinds decide identically for the same weights.

    Args:
        workspace: The workspace, or an env whose ``.unwrapped.workspace`` is one.
        seed: With ``deterministic=False``, seeds torch's generator when the policy is loaded
            and at every :meth:`reset`, so the sampled actions repeat; ``None`` leaves it alone.
        path: ``runs/NAME/policy.pt``, the shipped :data:`SHIPPED_POLICY` (the default,
            ``agents/policies/ppo_tactile.pt``), or a trusted SB3 ``.zip``.
        deterministic: Act with the mean (mode) of the policy; False samples from it.

    Attributes:
        policy_: The loaded SB3 policy (``policy_.predict`` acts), set at the first decision.
        algo_: Its algorithm, "ppo" or "sac".
        max_contacts_: The ``max_contacts`` of the observations it was trained on (None if its
            observation space is not TactileExplore-v0's).

    Raises:
        ValueError: ``path`` does not end in .pt, .json or .zip.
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
        if not isinstance(path, str | Path) or not str(path).strip() or Path(path).suffix not in POLICY_SUFFIXES:
            raise ValueError(
                f"path must name a policy NAME.pt (with NAME.json beside it) or a trusted SB3 .zip, got {path!r}"
            )
        self.path = path
        self.deterministic = bool(deterministic)

    def reset(self) -> None:
        """Start a new episode; a loaded policy that samples has torch's generator re-seeded."""
        super().reset()
        if hasattr(self, "policy_"):
            self._seed_sampling()

    def predict(
        self,
        obs: Mapping[str, np.ndarray],
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """The next action for one observation ((2,) float32) or a batch of them ((n_envs, 2)).

        Args:
            obs: The env's Dict observation, or a batch of them (a leading axis on every entry).
            state: Ignored: the policies are feed-forward.
            episode_start: Ignored, likewise.
            deterministic: The action is the policy's mean only if both this and the agent's
                ``deterministic`` are True.

        Returns:
            The action(s), clipped to [-1, 1], and None (no recurrent state).

        Raises:
            ValueError: The policy was trained with another ``max_contacts``; or (at the first
                call) its file is damaged.
            FileNotFoundError: (At the first call) a file of the policy is missing.
        """
        if not hasattr(self, "policy_"):
            self._load()
        expected = self.max_contacts_
        got = np.shape(obs["contact_mask"])[-1]
        if got != expected:
            raise ValueError(
                f"the policy {self.path} was trained with max_contacts={expected}; this observation has {got}"
            )
        action, _ = self.policy_.predict(dict(obs), deterministic=self.deterministic and deterministic)
        return np.clip(action, -1.0, 1.0).astype(np.float32), None

    def _next_xy_m(self, contacts_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        raise NotImplementedError("LearnedAgent acts on whole observations (maps included); call predict()")

    def _load(self) -> None:
        # stable-baselines3 and torch come with the optional train extra: imported only when a policy is used.
        from agents.policy_file import load_policy, load_sb3_model, max_contacts

        path = Path(self.path)
        if path.suffix == ".zip":
            if path.is_file():  # a missing zip runs nothing; load_sb3_model says it is missing
                warnings.warn(
                    f"{path} is a stable-baselines3 zip, which is unpickled and can run any code it names: "
                    f"load only files you trust; `python -m train.export {path}` converts it into a policy file "
                    "that runs none",
                    UntrustedFileWarning,
                    stacklevel=3,
                )
            model, self.algo_ = load_sb3_model(path)
            self.policy_ = model.policy
        else:
            loaded = load_policy(path)
            self.policy_, self.algo_ = loaded.policy, loaded.algo
        self.max_contacts_ = max_contacts(self.policy_.observation_space)
        self._seed_sampling()

    def _seed_sampling(self) -> None:
        if self.seed is not None and not self.deterministic:
            import torch as th  # the optional train extra, as in _load

            th.manual_seed(self.seed)  # SB3 samples actions from torch's global generator
