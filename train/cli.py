"""Command line of ``python -m train``: see :func:`parser` and train/README.md."""

from __future__ import annotations

import argparse
import shlex
import sys
from collections.abc import Sequence

import numpy as np

from tactile_env.objects import make_object
from tactile_env.workspace import Workspace
from train.checkpoints import NothingToResumeError
from train.config import ALGOS, DEFAULT_EVAL_OBJECTS, TrainConfig, object_specs, resolve
from train.run import TrainingInterruptedError, read_config, train

#: Options that a resumed run takes from its config.yml and that may not be given with --resume.
RESUME_FIXED = ("objects", "n_envs", "seed", "max_contacts", "config")


def positive_int(text: str) -> int:
    value = _int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    return value


def non_negative_int(text: str) -> int:
    value = _int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text!r}")
    return value


def _int(text: str) -> int:
    try:
        # "1e5" and "100_000" are common ways of writing step counts.
        value = float(text.replace("_", ""))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if not value.is_integer():
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}")
    return int(value)


def object_list(text: str) -> str:
    """A comma-separated list of env object specs, each checked by building it (a draw for "random")."""
    try:
        for spec in object_specs(text):
            make_object(spec, Workspace(), np.random.default_rng(0))
    except (ValueError, FileNotFoundError) as error:
        raise argparse.ArgumentTypeError(str(error)) from None
    return text


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m train",
        description="Train a stable-baselines3 policy on TactileExplore-v0.",
        epilog="Example: python -m train --algo ppo --objects random --timesteps 100000 --n-envs 2 --out runs/ppo",
    )
    p.add_argument("--algo", choices=sorted(ALGOS), help="the algorithm (required unless --resume)")
    p.add_argument(
        "--objects",
        type=object_list,
        help="training objects: an env object spec (random = a new train-family shape every episode, random:K, "
        "a built-in name, a mesh path) or a comma-separated list of them, one drawn per episode; random:A-B is "
        "the pool random:A..random:B (default: env_kwargs.object of the config, else random)",
    )
    p.add_argument("--timesteps", type=positive_int, help="total env steps (default: n_timesteps of the config)")
    p.add_argument(
        "--n-envs", type=positive_int, help="parallel envs, SubprocVecEnv if > 1 (default: the config's, else 1)"
    )
    p.add_argument("--seed", type=non_negative_int, help="seed of the model and the envs (default 0)")
    p.add_argument("--out", required=True, help="the run directory, e.g. runs/NAME")
    p.add_argument("--max-contacts", type=positive_int, help="contacts per episode (default: the config's, else 150)")
    p.add_argument("--config", help="rl-zoo3-style hyperparameter YAML (default train/hyperparams/ALGO.yml)")
    p.add_argument(
        "--eval-objects",
        type=object_list,
        default=",".join(DEFAULT_EVAL_OBJECTS),
        help="held-out objects of the evaluation, comma-separated (default: random-test:0-4 and the six paper objects)",
    )
    p.add_argument("--eval-freq", type=non_negative_int, default=10_000, help="env steps between evaluations; 0: none")
    p.add_argument(
        "--checkpoint-freq",
        type=positive_int,
        help="env steps between checkpoints (default: min(10000, max(timesteps // 10, one rollout)); "
        "SIGINT or SIGTERM also saves one before exiting)",
    )
    p.add_argument("--torch-threads", type=positive_int, default=1, help="torch threads of the learner (default 1)")
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --out from its newest readable checkpoint (else its model.zip)",
    )
    p.add_argument("--no-progress-bar", action="store_true", help="no progress bar (logs, CI)")
    return p


def config_from_args(args: argparse.Namespace, p: argparse.ArgumentParser) -> TrainConfig:
    """The config of a fresh run; errors in it are reported as usage errors."""
    if args.algo is None:
        p.error("--algo is required (unless --resume)")
    try:
        return resolve(
            args.algo,
            config_file=args.config,
            objects=args.objects,
            max_contacts=args.max_contacts,
            n_envs=args.n_envs,
            timesteps=args.timesteps,
            seed=0 if args.seed is None else args.seed,
            eval_objects=tuple(object_specs(args.eval_objects)) if args.eval_freq else (),
            eval_freq=args.eval_freq,
            checkpoint_freq=args.checkpoint_freq,
            torch_threads=args.torch_threads,
        )
    except (ValueError, FileNotFoundError) as error:
        p.error(str(error))


def resumed_config(args: argparse.Namespace, p: argparse.ArgumentParser) -> TrainConfig:
    """The stored config of the run in ``--out``; only ``--timesteps`` may change it."""
    given = [f"--{name.replace('_', '-')}" for name in RESUME_FIXED if getattr(args, name) is not None]
    if given:
        p.error(f"{', '.join(given)} cannot change a resumed run (its config.yml holds them); give only --timesteps")
    try:
        config = read_config(args.out)
    except FileNotFoundError as error:
        p.error(str(error))
    if args.algo is not None and args.algo != config.algo:
        p.error(f"--algo {args.algo} differs from the run's {config.algo}")
    if args.timesteps is None:
        return config
    return TrainConfig.from_dict({**config.to_dict(), "timesteps": args.timesteps})


def main(argv: Sequence[str] | None = None) -> None:
    """Train; SIGINT or SIGTERM saves a checkpoint and exits with status 130 or 143."""
    p = parser()
    args = p.parse_args(argv)
    config = resumed_config(args, p) if args.resume else config_from_args(args, p)
    try:
        model = train(config, args.out, resume=args.resume, progress_bar=not args.no_progress_bar)
    except (NothingToResumeError, FileExistsError) as error:
        p.error(str(error))
    except TrainingInterruptedError as stopped:
        print(
            f"stopped by {stopped.signal_name} after {stopped.num_timesteps} steps; saved {stopped.checkpoint}\n"
            f"continue with: python -m train --out {shlex.quote(str(args.out))} --resume",
            file=sys.stderr,
        )
        sys.exit(stopped.exit_status)
    print(f"saved {args.out}/model.zip and {args.out}/policy.pt after {model.num_timesteps} steps")
