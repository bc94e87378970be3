"""A policy trained with stable-baselines3 (``python -m train``), behind the agent interface.

Two kinds of file hold one:

- ``NAME.pt`` beside ``NAME.json`` (:mod:`train.policy_file`): weights and a data-only
  description; loading runs no code of the file. ``python -m train`` writes ``policy.pt`` into
  every run, the shipped policy is one, and ``python -m train.export`` converts a zip.
- an SB3 ``.zip`` (``model.zip``, a checkpoint, rl-zoo3's output): SB3 unpickles it, so a
  crafted zip runs whatever code it names. **Load only files you trust**; each load warns
  with :class:`UntrustedFileWarning`.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from agents.base import Agent, EnvLike
from tactile_env.workspace import Workspace

#: The policy shipped with the package, in the format that runs no code when loaded (see train/README.md).
SHIPPED_POLICY = Path(__file__).resolve().parent.parent / "train" / "policies" / "ppo_tactile.pt"

#: What ``path`` may end with: a weights-only policy (either file of the pair) or an SB3 zip.
POLICY_SUFFIXES = (".pt", ".json", ".zip")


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

    Arguments:
        workspace: the workspace, or an env whose ``.unwrapped.workspace`` is one.
        seed: with ``deterministic=False``, seeds torch's generator when the policy is loaded
            and at every :meth:`reset`, so the sampled actions repeat; ``None`` leaves it alone.
        path: ``runs/NAME/policy.pt``, the shipped ``train/policies/ppo_tactile.pt`` (the
            default), or a trusted SB3 ``.zip``.
        deterministic: act with the mean (mode) of the policy; False samples from it.

    Attributes set by decisions:
        policy_: the loaded SB3 policy (``policy_.predict`` acts).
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
        if not isinstance(path, str | Path) or not str(path).strip() or Path(path).suffix not in POLICY_SUFFIXES:
            raise ValueError(
                f"path must name a policy NAME.pt (with NAME.json beside it) or a trusted SB3 .zip, got {path!r}"
            )
        self.path = path
        self.deterministic = bool(deterministic)

    def reset(self) -> None:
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

        The policies are feed-forward, so ``state`` and ``episode_start`` are ignored. The action
        is the policy's mean only if both ``deterministic`` here and the agent's are True.
        """
        if not hasattr(self, "policy_"):
            self._load()
        expected = self.policy_.observation_space["contact_mask"].shape[0]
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
        from train.policy_file import load_policy, load_sb3_model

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
        self._seed_sampling()

    def _seed_sampling(self) -> None:
        if self.seed is not None and not self.deterministic:
            import torch as th  # the optional train extra, as in _load

            th.manual_seed(self.seed)  # SB3 samples actions from torch's global generator
