"""The ``tactile`` feature extractor of the learned policies (see :mod:`tactile_env.observation`).

:class:`TactileExtractor` reads the two maps with a small CNN and the contact list with an
MLP. SB3's policies hand it the observation already preprocessed: the uint8 ``maps`` divided
by 255 (``normalize_images=True``, the default), the float entries as they are.

A saved SB3 model names this class by its path, ``agents.tactile_extractor.TactileExtractor``:
it lives beside the learned agent, which rebuilds it, so that the path stays put. Models saved
before it moved name ``train.features.TactileExtractor``, which :mod:`train.features` keeps
as an alias for one release. Configs select it by name (``features_extractor_class: tactile``),
see :data:`agents.sb3_classes.FEATURE_EXTRACTORS`.

Needs the optional ``train`` extra (torch, stable-baselines3): :mod:`agents` does not import
this module; :class:`agents.learned.LearnedAgent` does, when it loads a policy.
"""

from __future__ import annotations

import gymnasium as gym
import torch as th
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from tactile_env.validation import check_integer


class TactileExtractor(BaseFeaturesExtractor):
    """CNN over ``maps`` + MLP over the contact summary, concatenated.

    The CNN sees the reconstruction and the sampled-cells map, shape (2, N, N) in [0, 1], plus
    two coordinate channels (x and y of each query cell in [-1, 1], CoordConv) so that it can
    tell the policy *where* something is, which the action (a waypoint) has to express. A
    4 x 4 patch convolution and two stride-2 ones take 80 x 80 to 5 x 5 (kept small: a saved
    model stays near 2 MB and a PPO update cheap on a CPU); a linear layer maps them to ``cnn_dim``.
    The MLP sees ``contacts * contact_mask`` (the (max_contacts, 3) table, flat) and
    ``budget_left``.

    Args:
        observation_space: The env's Dict space.
        cnn_dim: Features from the maps (an integer >= 1).
        mlp_dim: Features from the contact list and the budget (an integer >= 1).

    Raises:
        ValueError: The space is not TactileExplore-v0's, or a dimension is not a positive integer.
    """

    coords: th.Tensor  # the CoordConv channels, (1, 2, N, N), a buffer registered in __init__

    def __init__(self, observation_space: gym.spaces.Dict, cnn_dim: int = 128, mlp_dim: int = 64) -> None:
        shapes = {
            key: _box_shape(observation_space, key) for key in ("maps", "contacts", "contact_mask", "budget_left")
        }
        cnn_dim = check_integer("cnn_dim", cnn_dim, minimum=1)
        mlp_dim = check_integer("mlp_dim", mlp_dim, minimum=1)
        super().__init__(observation_space, features_dim=cnn_dim + mlp_dim)
        n_channels, height, width = shapes["maps"]
        # Index [c, i, j] of the maps is the query point (x_i, y_j): i runs along x, j along y.
        x, y = th.meshgrid(th.linspace(-1.0, 1.0, height), th.linspace(-1.0, 1.0, width), indexing="ij")
        self.register_buffer("coords", th.stack([x, y])[None], persistent=False)
        self.cnn = nn.Sequential(
            # 4 x 4 patches first: the cheapest way down from 80 x 80 on a CPU (6.5 mm x 5 mm of the workspace each).
            nn.Conv2d(n_channels + 2, 32, kernel_size=4, stride=4),
            nn.ReLU(),
            nn.Conv2d(32, 32, kernel_size=3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(32, 32, kernel_size=3, stride=2, padding=1),
            nn.ReLU(),
            nn.Flatten(),
        )
        with th.no_grad():
            n_flat = self.cnn(th.zeros(1, n_channels + 2, height, width)).shape[1]
        self.cnn_head = nn.Sequential(nn.Linear(n_flat, cnn_dim), nn.ReLU())
        n_summary = shapes["contacts"][0] + shapes["budget_left"][0]
        self.mlp = nn.Sequential(nn.Linear(n_summary, mlp_dim), nn.ReLU(), nn.Linear(mlp_dim, mlp_dim), nn.ReLU())

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        """The features of a preprocessed batch of observations, shape (n, cnn_dim + mlp_dim).

        Args:
            observations: The Dict observation as tensors with a leading batch axis of n.

        Returns:
            The CNN's features of the maps, then the MLP's of the contacts and the budget.
        """
        maps = observations["maps"]
        coords = self.coords.expand(maps.shape[0], -1, -1, -1)
        image_features = self.cnn_head(self.cnn(th.cat([maps, coords], dim=1)))
        mask = observations["contact_mask"]
        # contacts holds (max_contacts, 3) rows flattened; repeat each mask entry over its row.
        contacts = observations["contacts"] * th.repeat_interleave(mask, 3, dim=1)
        summary = th.cat([contacts, observations["budget_left"]], dim=1)
        return th.cat([image_features, self.mlp(summary)], dim=1)


def _box_shape(observation_space: gym.spaces.Dict, key: str) -> tuple[int, ...]:
    """The shape of the Box ``observation_space[key]``; ValueError if the key is missing."""
    space = observation_space.spaces.get(key)
    if not isinstance(space, gym.spaces.Box):
        raise ValueError(
            f"TactileExtractor needs the TactileExplore-v0 observation; key {key!r} is missing or not a Box"
        )
    return space.shape
