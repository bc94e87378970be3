"""A trained explorer (``python -m train``) behind the agent interface: a distilled one or an SB3 policy.

Three kinds of file hold one (:func:`policy_kind` tells them apart):

- a **distilled explorer**, ``NAME.pt`` beside ``NAME.json`` whose ``format`` is
  ``tactile-explore-acquisition`` (:mod:`agents.acquisition`): the weights of an acquisition net
  and a data-only description; ``python -m train --algo distill`` writes ``policy.pt`` into its run.
- an **SB3 policy file**, ``NAME.pt`` beside ``NAME.json`` whose ``format`` is
  ``tactile-explore-policy`` (:mod:`agents.policy_file`): weights and a data-only description.
  ``python -m train --algo ppo|sac`` writes ``policy.pt`` into every run, and
  ``python -m train.export`` converts a zip. Loading either ``.pt`` kind runs no code of the files.
- an **SB3 zip** (``model.zip``, a checkpoint, rl-zoo3's output): SB3 unpickles it, so a
  crafted zip runs whatever code it names. **Load only files you trust**; each load warns
  with :class:`UntrustedFileWarning`.

:func:`policy_files` lists the files the agent reads for a path. The shipped explorer lies in
``agents/policies/``, package data of :mod:`agents`. Loading one needs the optional ``train``
extra (torch; stable-baselines3 for SB3 policies), imported only then: ``import agents`` works
without it.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from agents.base import Agent, EnvLike
from agents.policy_paths import config_path, run_config_files
from tactile_env.workspace import Workspace

#: The PPO policy of the first release, kept as a baseline (``learned:agents/policies/ppo_tactile.pt``).
PPO_POLICY = Path(__file__).resolve().parent / "policies" / "ppo_tactile.pt"

#: The distilled explorer trained by ``python -m train --algo distill`` with the shipped config
#: (``agents/policies/distilled_explorer.yml`` is its run's record); ``learned:agents/policies/distilled_explorer.pt``.
DISTILLED_POLICY = Path(__file__).resolve().parent / "policies" / "distilled_explorer.pt"

#: The distilled explorer fine-tuned by MaskablePPO (``python -m train.finetune``: 20,480 steps, then
#: resumed to 40,448; its JSON records the distillation and the resumed run's arguments);
#: ``learned:agents/policies/finetuned_explorer.pt``. The 20,480-step net, shipped before, is
#: ``learned:agents/policies/finetuned_explorer_20k_steps.pt``.
FINETUNED_POLICY = Path(__file__).resolve().parent / "policies" / "finetuned_explorer.pt"

#: The explorer shipped with the package (``learned`` without a path), a file that runs no code when loaded.
SHIPPED_POLICY = FINETUNED_POLICY

#: What ``path`` may end with: a weights-only file (either file of the pair) or an SB3 zip.
POLICY_SUFFIXES = (".pt", ".json", ".zip")

#: The kinds of :func:`policy_kind`, by the ``format`` of a weights-only file's JSON (the
#: ``FORMAT`` of :mod:`agents.acquisition` and of :mod:`agents.policy_file`, which need torch).
KIND_OF_FORMAT: dict[str, str] = {
    "tactile-explore-acquisition": "distilled",
    "tactile-explore-policy": "sb3_policy",
}


def policy_files(path: str | Path | None) -> list[Path]:
    """The files a learned agent reads for ``path`` (those that exist; the others are looked for).

    Args:
        path: The agent's ``path``, or None for the shipped policy :data:`SHIPPED_POLICY`.

    Returns:
        ``NAME.pt`` and ``NAME.json`` for a weights-only file, a distilled explorer or an SB3
        policy alike (``path`` names either); for
        any other path, taken as an SB3 zip, the zip and then every run config its algorithm
        may be read from (:func:`agents.policy_paths.run_config_files`).
    """
    model = SHIPPED_POLICY if path is None else Path(path)
    if model.suffix in (".pt", ".json"):
        return [model.with_suffix(".pt"), config_path(model)]
    return [model, *run_config_files(model)]


def policy_kind(path: str | Path) -> str:
    """Which kind of trained explorer a file holds, without torch.

    Args:
        path: ``NAME.pt`` or ``NAME.json`` (a weights-only pair), or an SB3 ``.zip``.

    Returns:
        ``"distilled"`` or ``"sb3_policy"`` for a weights-only pair, by the ``format`` field of its
        JSON (:data:`KIND_OF_FORMAT`); ``"sb3_zip"`` for a ``.zip``.

    Raises:
        FileNotFoundError: the JSON of a weights-only pair is missing.
        ValueError: another suffix, or a JSON that is not readable or names no known format.
    """
    path = Path(path)
    if path.suffix == ".zip":
        return "sb3_zip"
    if path.suffix not in (".pt", ".json"):
        raise ValueError(f"a trained explorer is NAME.pt (with NAME.json beside it) or an SB3 .zip, got {path}")
    description = config_path(path)
    if not description.is_file():
        raise FileNotFoundError(f"no policy file {description} (a weights-only explorer is NAME.pt beside NAME.json)")
    try:
        data = json.loads(description.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{description} is not a JSON description: {error}") from None
    found = data.get("format") if isinstance(data, dict) else None
    if found not in KIND_OF_FORMAT:
        raise ValueError(f"{description}: format must be one of {', '.join(map(repr, KIND_OF_FORMAT))}, got {found!r}")
    return KIND_OF_FORMAT[found]


class UntrustedFileWarning(UserWarning):
    """A model file was loaded in a way that can run code it contains (an SB3 zip)."""


class LearnedAgent(Agent):
    """Waypoints from a trained explorer, a distilled one or an SB3 policy, loaded at the first :meth:`predict`.

    ``path`` is a weights-only file ``NAME.pt`` (with ``NAME.json`` beside it), loaded without
    running any code of the files: a distilled explorer (:class:`agents.acquisition.AcquisitionAgent`
    plays it) or an SB3 policy (PPO or SAC); or an SB3 ``.zip``. :func:`policy_kind` tells them
    apart. An SB3 zip is unpickled by SB3 and can run arbitrary code: load only files you trust (a
    :class:`UntrustedFileWarning` says so at each load), and convert them once with
    ``python -m train.export``. The algorithm of a zip is read from the ``config.yml`` of its run
    (next to ``model.zip``, one folder above a checkpoint, or ``<name>.yml`` beside ``<name>.zip``);
    without one, PPO and then SAC are tried. A zip and its export decide identically.

    Args:
        workspace: The workspace, or an env whose ``.unwrapped.workspace`` is one.
        seed: A distilled explorer's first cells are drawn from it; for an SB3 policy with
            ``deterministic=False`` it seeds torch's generator when the policy is loaded and at
            every :meth:`reset`, so the sampled actions repeat. ``None`` draws fresh entropy
            (distilled) or leaves torch's generator alone (SB3).
        path: ``runs/NAME/policy.pt``, the shipped :data:`SHIPPED_POLICY` (the default), or a
            trusted SB3 ``.zip``.
        deterministic: An SB3 policy acts with the mean (mode) of its distribution; False
            samples from it. A distilled explorer always takes its best cell.

    Attributes:
        policy_: What acts, set at the first decision: the SB3 policy (``policy_.predict``), or the
            :class:`~agents.acquisition.AcquisitionAgent` of a distilled explorer.
        algo_: "distill", "ppo" or "sac".
        max_contacts_: The ``max_contacts`` of the observations an SB3 policy was trained on (None
            for a distilled explorer, which reads any, and for an observation space that is not
            TactileExplore-v0's).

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
        """Start a new episode; a distilled explorer forgets its chosen cells, an SB3 policy
        that samples has torch's generator re-seeded."""
        super().reset()
        if hasattr(self, "policy_"):
            if self.algo_ == "distill":
                self.policy_.reset()
            else:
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
            episode_start: ``episode_start[i]`` true starts a new episode in slot i (a distilled
                explorer forgets the cells it chose there); SB3 policies ignore it.
            deterministic: An SB3 policy acts with its mean only if both this and the agent's
                ``deterministic`` are True.

        Returns:
            The action(s), in [-1, 1], and None (no recurrent state).

        Raises:
            ValueError: The SB3 policy was trained with another ``max_contacts``; or (at the first
                call) a file is damaged.
            FileNotFoundError: (At the first call) a file of the policy is missing.
        """
        if not hasattr(self, "policy_"):
            self._load()
        if self.algo_ == "distill":
            return self.policy_.predict(obs, state, episode_start, deterministic)
        expected = self.max_contacts_
        got = np.shape(obs["contact_mask"])[-1]
        if expected is not None and got != expected:
            raise ValueError(
                f"the policy {self.path} was trained with max_contacts={expected}; this observation has {got}"
            )
        action, _ = self.policy_.predict(dict(obs), deterministic=self.deterministic and deterministic)
        return np.clip(action, -1.0, 1.0).astype(np.float32), None

    def _next_xy_m(self, contacts_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        raise NotImplementedError("LearnedAgent acts on whole observations (maps included); call predict()")

    def _load(self) -> None:
        path = Path(self.path)
        kind = policy_kind(path)
        if kind == "distilled":
            # torch comes with the optional train extra: imported only when a distilled explorer is used.
            from agents.acquisition import AcquisitionAgent

            explorer = AcquisitionAgent(self.workspace, seed=self.seed, path=path)
            explorer.load()
            self.policy_: Any = explorer
            self.algo_ = "distill"
            self.max_contacts_: int | None = None
            return
        # stable-baselines3 and torch come with the optional train extra: imported only when a policy is used.
        from agents.policy_file import load_policy, load_sb3_model, max_contacts

        if kind == "sb3_zip":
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
