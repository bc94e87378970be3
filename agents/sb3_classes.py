"""The stable-baselines3 classes a learned policy may be built from, each by name: the allowlists.

A hyperparameter file, a run config and a policy file (:mod:`agents.policy_file`) name the
algorithm, the activation and the feature extractor of a policy by these names, never by an
import path of their own choosing, so that none of them can make a loader import or run other
code.

Needs the optional ``train`` extra (torch, stable-baselines3): :mod:`agents` does not import
this module; :class:`agents.learned.LearnedAgent` does, when it loads a policy.
"""

from __future__ import annotations

from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import BasePolicy, MultiInputActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, CombinedExtractor
from stable_baselines3.sac.policies import MultiInputPolicy as SACMultiInputPolicy
from torch import nn

from agents.tactile_extractor import TactileExtractor

#: The algorithms by name (``--algo`` of ``python -m train``, ``algo`` of a policy file).
ALGOS: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC}

#: The policy class of each algorithm (the ``MultiInputPolicy`` of the Dict observation).
POLICY_CLASSES: dict[str, type[BasePolicy]] = {"ppo": MultiInputActorCriticPolicy, "sac": SACMultiInputPolicy}

#: The activations a ``policy_kwargs`` may name: ``activation_fn: tanh`` in a mapping, ``nn.Tanh`` in a string.
ACTIVATIONS: dict[str, type[nn.Module]] = {
    "relu": nn.ReLU,
    "tanh": nn.Tanh,
    "elu": nn.ELU,
    "leaky_relu": nn.LeakyReLU,
    "gelu": nn.GELU,
    "silu": nn.SiLU,
    "selu": nn.SELU,
    "sigmoid": nn.Sigmoid,
}

#: The feature extractors a ``policy_kwargs`` may name as ``features_extractor_class``.
FEATURE_EXTRACTORS: dict[str, type[BaseFeaturesExtractor]] = {
    "tactile": TactileExtractor,
    "combined": CombinedExtractor,
}
