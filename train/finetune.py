"""MaskablePPO fine-tuning of a distilled explorer: ``python -m train.finetune --init PATH --out DIR``.

MaskablePPO (sb3-contrib) trains on the discrete-waypoint env (``DiscreteWaypoints`` over
TactileExplore-v0, a train-family pool, 150 contacts, the init's cells), its policy started
from a distilled explorer (``python -m train --algo distill``):

- the logits of the cells are the net's scores [mm] divided by ``--temperature-mm``, so at the
  start the policy samples near the net's argmax, and the masks are the env's;
- the value is a small head (64 tanh units) on the scores pooled to 5 x 5 and the budget used;
  the pooled scores are detached, so the value loss does not move the net.

The observation's distance channel is the env's ``d / n_cells``; the net reads
``min(d / distance_scale_cells, 2)``, rescaled here from it (the same up to float32 rounding).
The run folder holds checkpoints (``checkpoints/model_<steps>_steps.zip``, one per rollout;
Ctrl-C or SIGTERM saves one before exiting, and ``--resume`` continues from the newest), and at
the end the fine-tuned net as a distilled-explorer pair, ``finetuned.pt`` and ``finetuned.json``
(which ``learned:PATH`` loads), its JSON recording the init's training and this one's.
Rollouts run torch on one thread, the updates on ``--torch-threads`` (default 1, as the shipped
net was trained); the weights depend on the latter, so a resumed run should keep it.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any, cast

import gymnasium as gym
import torch
from sb3_contrib import MaskablePPO
from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, MlpExtractor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv
from torch import nn
from torch.nn import functional

import tactile_env
from agents.acquisition import AcquisitionNet, load_model, save_model
from agents.learned import DISTILLED_POLICY
from tactile_env.cells import DISTANCE_CAP, N_CHANNELS, CellGrid
from tactile_env.discrete_waypoints import DiscreteWaypoints
from tactile_env.objects import expand_object_specs
from tactile_env.validation import integer_argument
from tactile_env.workspace import Workspace
from train.callbacks import StopOnSignal, UpdateThreads
from train.checkpoints import CheckpointEvery, checkpoint_path, checkpoints, load_newest_readable
from train.checkpoints import save_model as save_checkpoint
from train.distill.config import train_family_shape
from train.envs import ObjectSampler

#: The fine-tuned net's file in the run folder (with its .json beside it).
FINETUNED_NAME = "finetuned.pt"

#: The value head's inputs: the scores pooled to 5 x 5, and the budget used.
POOLED_SIDE = 5
VALUE_INPUTS = POOLED_SIDE * POOLED_SIDE + 1


class ScoreMapExtractor(BaseFeaturesExtractor):
    """Observation -> (the cells' logits, the value head's inputs), concatenated.

    Args:
        observation_space: the discrete env's Dict space.
        net: the acquisition net, trained further.
        n_cells: cells per side.
        distance_scale_cells: the net's divisor of the distance channel [cells].
        temperature_mm: the logits are scores / temperature [mm].
    """

    def __init__(
        self,
        observation_space: gym.spaces.Dict,
        net: AcquisitionNet,
        n_cells: int,
        distance_scale_cells: float,
        temperature_mm: float,
    ) -> None:
        super().__init__(observation_space, features_dim=n_cells * n_cells + VALUE_INPUTS)
        self.net = net
        self.n_cells = n_cells
        self.distance_ratio = n_cells / distance_scale_cells
        self.temperature_mm = temperature_mm

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        cells = observations["cells"].reshape(-1, N_CHANNELS, self.n_cells, self.n_cells)
        distance = torch.clamp(cells[:, 2:3] * self.distance_ratio, max=DISTANCE_CAP)
        scores = self.net(torch.cat([cells[:, :2], distance, cells[:, 3:]], dim=1))
        pooled = functional.adaptive_avg_pool2d(scores[:, None].detach(), POOLED_SIDE).flatten(1)
        budget_used = cells[:, 5, 0, :1]
        return torch.cat([scores.flatten(1) / self.temperature_mm, pooled, budget_used], dim=1)


class SplitLatent(nn.Module):
    """The actor's latent is the logits as they are; the critic's, a 64-unit tanh layer on the rest."""

    def __init__(self, n_actions: int) -> None:
        super().__init__()
        self.n_actions = n_actions
        self.latent_dim_pi = n_actions
        self.latent_dim_vf = 64
        self.critic = nn.Sequential(nn.Linear(VALUE_INPUTS, 64), nn.Tanh())

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.forward_actor(features), self.forward_critic(features)

    def forward_actor(self, features: torch.Tensor) -> torch.Tensor:
        return features[:, : self.n_actions]

    def forward_critic(self, features: torch.Tensor) -> torch.Tensor:
        return self.critic(features[:, self.n_actions :])


class ScoreMapPolicy(MaskableActorCriticPolicy):
    """MaskablePPO's policy with the score map as its logits (no linear layer after them)."""

    def _build_mlp_extractor(self) -> None:
        n_actions = int(cast(gym.spaces.Discrete, self.action_space).n)
        # Duck-typed: SB3 reads only latent_dim_pi, latent_dim_vf and the three forwards.
        self.mlp_extractor = cast(MlpExtractor, SplitLatent(n_actions))

    def _build(self, lr_schedule: Any) -> None:
        super()._build(lr_schedule)
        self.action_net = nn.Identity()
        # Again, so that the optimizer holds no parameters of the linear layer just dropped.
        # As SB3's own _build calls it (optimizer_class is typed as the Optimizer base, which takes no lr).
        self.optimizer = self.optimizer_class(  # type: ignore[call-arg]
            self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
        )


def _make_env(specs: list[str], n_cells: int) -> Monitor:
    """One training env: a new pool shape each episode (ObjectSampler), discrete cells outermost."""
    tactile_env.register_envs()
    env = gym.make("TactileExplore-v0", object=specs[0], max_contacts=150)
    return Monitor(DiscreteWaypoints(ObjectSampler(env, specs), n_cells=n_cells))


def _vec_env(specs: list[str], n_cells: int, n_envs: int, seed: int) -> VecEnv:
    fns: list[Callable[[], gym.Env]] = [partial(_make_env, specs, n_cells) for _ in range(n_envs)]
    envs: VecEnv = SubprocVecEnv(fns) if n_envs > 1 else DummyVecEnv(fns)
    envs.seed(seed)
    return envs


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m train.finetune", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--init", default=str(DISTILLED_POLICY), help="the distilled net to start from (NAME.pt)")
    parser.add_argument("--out", required=True, help="the run folder, e.g. runs/finetune")
    parser.add_argument("--objects", default="random:0-999", help="training objects: train-family shapes random:K")
    parser.add_argument("--timesteps", type=integer_argument(1, 10_000_000), default=20_000, help="env steps")
    parser.add_argument("--n-envs", type=integer_argument(1, 64), default=2, help="parallel envs (one process each)")
    parser.add_argument("--n-steps", type=integer_argument(2, 100_000), default=256, help="rollout steps per env")
    parser.add_argument("--temperature-mm", type=float, default=0.1, help="the logits are scores / this [mm]")
    parser.add_argument("--learning-rate", type=float, default=1e-4)
    parser.add_argument(
        "--gamma", type=float, default=0.99, help="PPO's discount of the rewards (RMSE reductions [mm]), in (0, 1]"
    )
    parser.add_argument("--seed", type=integer_argument(0), default=0)
    parser.add_argument(
        "--torch-threads",
        type=integer_argument(1, 64),
        default=1,
        help="torch threads of each update (rollouts use one; the weights depend on it; default 1)",
    )
    parser.add_argument("--resume", action="store_true", help="continue the run in --out from its newest checkpoint")
    parser.add_argument("--no-progress-bar", action="store_true")
    return parser


def main(argv: list[str] | None = None) -> None:
    parser = _parser()
    args = parser.parse_args(argv)
    if not args.temperature_mm > 0.0 or not args.learning_rate > 0.0:
        parser.error("--temperature-mm and --learning-rate must be positive numbers")
    if not 0.0 < args.gamma <= 1.0:
        parser.error(f"--gamma must be in (0, 1], got {args.gamma}")
    specs = expand_object_specs(args.objects)
    if not all(train_family_shape(spec) is not None for spec in specs):
        parser.error(
            f"--objects must be train-family shapes random:K (the test sets stay unseen), got {args.objects!r}"
        )
    out = Path(args.out)
    found = checkpoints(out)
    if args.resume and not found:
        parser.error(f"nothing to resume in {out}: no {checkpoint_path(out, 0).parent}/model_<steps>_steps.zip")
    if not args.resume and (found or (out / FINETUNED_NAME).exists()):
        parser.error(f"{out} already holds a run; pass --resume to continue it or choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    loaded = load_model(args.init)
    envs = _vec_env(specs, loaded.n_cells, args.n_envs, args.seed)
    with StopOnSignal(verbose=1) as stop:
        try:
            if args.resume:
                loaded_model, start_from = load_newest_readable(MaskablePPO, found, env=envs, device="cpu")
                model = cast(MaskablePPO, loaded_model)
                _check_resumed_settings(model, args, parser)
                print(f"resuming from {start_from} at {model.num_timesteps} steps")
            else:
                model = _new_model(loaded, envs, args)
            remaining = args.timesteps - model.num_timesteps
            start = time.perf_counter()
            if remaining > 0:
                try:
                    model.learn(
                        total_timesteps=remaining,
                        callback=[
                            stop,
                            UpdateThreads(args.torch_threads),
                            CheckpointEvery(out, args.n_steps * args.n_envs),
                        ],
                        reset_num_timesteps=not args.resume,
                        progress_bar=not args.no_progress_bar,
                    )
                except Exception:
                    # Workers killed by the same signal break the env; the model is intact.
                    if stop.signal_received_ is None:
                        raise
            wall_s = time.perf_counter() - start
            if stop.signal_received_ is not None:
                # the steps of the rollout the signal cut short were never learned from: not counted
                model.num_timesteps = getattr(stop, "learned_timesteps_", model.num_timesteps)
            save_checkpoint(model, checkpoint_path(out, model.num_timesteps))
        finally:
            envs.close()
    if stop.signal_received_ is not None:
        print(f"stopped by {stop.signal_received_.name}; python -m train.finetune --out {out} --resume continues")
        raise SystemExit(stop.exit_status)
    net = cast(AcquisitionNet, model.policy.features_extractor.net)
    init_training = dict(loaded.description.get("training", {}))
    training = {
        # The init's training config stays the model's "config" (its pools and validation shapes).
        "config": init_training.get("config", {}),
        "init": {"path": str(args.init), "training": init_training},
        "finetune": {**vars(args), "algorithm": "MaskablePPO", "timesteps_trained": int(model.num_timesteps)},
        "wall_s_last_session": round(wall_s, 1),
    }
    grid = CellGrid(Workspace(query_grid_n=loaded.query_grid_n), loaded.n_cells)
    path = save_model(
        net.eval(),
        grid,
        out / FINETUNED_NAME,
        distance_scale_cells=loaded.distance_scale_cells,
        n_random_initial=loaded.n_random_initial,
        training=training,
    )
    print(f"{model.num_timesteps} steps; wrote {path} (play it with learned:{path})")


def _check_resumed_settings(model: MaskablePPO, args: argparse.Namespace, parser: argparse.ArgumentParser) -> None:
    """A resumed run keeps the settings it was made with: a different one given is an error, not ignored."""
    made_with = {
        "--gamma": (model.gamma, args.gamma),
        "--learning-rate": (model.learning_rate, args.learning_rate),
        "--n-steps": (model.n_steps, args.n_steps),
        "--temperature-mm": (model.policy.features_extractor.temperature_mm, args.temperature_mm),
    }
    differing = [f"{option} {saved} (given {given})" for option, (saved, given) in made_with.items() if saved != given]
    if differing:
        parser.error(f"the run to resume was made with {', '.join(differing)}; pass the same values to resume it")


def _new_model(loaded: Any, envs: VecEnv, args: argparse.Namespace) -> MaskablePPO:
    net = AcquisitionNet(**loaded.net.config)
    net.load_state_dict(loaded.net.state_dict())
    policy_kwargs = {
        "features_extractor_class": ScoreMapExtractor,
        "features_extractor_kwargs": {
            "net": net,
            "n_cells": loaded.n_cells,
            "distance_scale_cells": loaded.distance_scale_cells,
            "temperature_mm": args.temperature_mm,
        },
        "ortho_init": False,  # the net's weights are the point; only the critic starts fresh
        "share_features_extractor": True,
    }
    return MaskablePPO(
        ScoreMapPolicy,
        envs,
        learning_rate=args.learning_rate,
        n_steps=args.n_steps,
        batch_size=128,
        n_epochs=2,
        gamma=args.gamma,
        gae_lambda=0.95,
        clip_range=0.1,
        ent_coef=0.0,
        vf_coef=0.5,
        policy_kwargs=policy_kwargs,
        seed=args.seed,
        verbose=1,
        device="cpu",
    )


if __name__ == "__main__":
    main()
