"""Command line of ``python -m train``: see :func:`parser` and train/README.md.

``--algo ppo|sac`` trains a stable-baselines3 policy (:mod:`train.run`); ``--algo distill``
distils the privileged teacher into an acquisition net (:mod:`train.distill`). A ``--resume``
reads the algorithm from the run's ``config.yml``.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from agents.sb3_classes import ALGOS
from tactile_env.env import MAX_CONTACTS_LIMIT
from tactile_env.objects import expand_object_specs, make_object
from tactile_env.validation import integer_argument
from tactile_env.workspace import Workspace
from train.checkpoints import NothingToResumeError
from train.config import DEFAULT_EVAL_OBJECTS, TrainConfig, resolve
from train.distill import config as distill_config
from train.distill.run import DistillInterruptedError, distill, run_algo
from train.distill.run import read_config as read_distill_config
from train.run import TrainingInterruptedError, read_config, train

#: Options that a resumed run takes from its config.yml and that may not be given with --resume.
RESUME_FIXED = ("objects", "n_envs", "seed", "max_contacts", "config")
#: Options of the SB3 algorithms only, and of ``--algo distill`` only.
SB3_ONLY = ("timesteps", "n_envs", "checkpoint_freq")
DISTILL_ONLY = ("n_jobs", "rounds")
#: Env steps between held-out evaluations of an SB3 run, unless --eval-freq says otherwise.
DEFAULT_EVAL_FREQ = 10_000

_positive_integer = integer_argument(minimum=1)
_non_negative_integer = integer_argument(minimum=0)


def object_list(text: str) -> str:
    """An argparse type: an object list, each spec checked by building it (a draw for "random").

    Args:
        text: An object list of :func:`tactile_env.objects.expand_object_specs`.

    Returns:
        ``text`` as given (it is expanded again where it is used).

    Raises:
        argparse.ArgumentTypeError: An entry is malformed, unknown or its file is missing.
    """
    try:
        for spec in expand_object_specs(text):
            make_object(spec, Workspace(), np.random.default_rng(0))
    except (ValueError, FileNotFoundError) as error:
        raise argparse.ArgumentTypeError(str(error)) from None
    return text


def parser() -> argparse.ArgumentParser:
    """The parser of ``python -m train``'s options (``--help`` lists them)."""
    p = argparse.ArgumentParser(
        prog="python -m train",
        description="Train a learned explorer on TactileExplore-v0: a stable-baselines3 policy (ppo, sac) or "
        "an acquisition net distilled from a privileged teacher (distill).",
        epilog="Examples: python -m train --algo ppo --objects random --timesteps 100000 --n-envs 2 --out runs/ppo; "
        "python -m train --algo distill --n-jobs 2 --out runs/distill",
    )
    p.add_argument(
        "--algo", choices=[*sorted(ALGOS), distill_config.ALGO], help="the algorithm (required unless --resume)"
    )
    p.add_argument(
        "--objects",
        type=object_list,
        help="training objects: an env object spec (random = a new train-family shape every episode, random:K, "
        "a built-in name, a mesh path) or a comma-separated list of them, one drawn per episode; random:A-B is "
        "the pool random:A..random:B (default: env_kwargs.object of the config, else random); distill takes "
        "train-family shapes random:K only",
    )
    p.add_argument("--timesteps", type=_positive_integer, help="total env steps (default: n_timesteps of the config)")
    p.add_argument(
        "--n-envs", type=_positive_integer, help="parallel envs, SubprocVecEnv if > 1 (default: the config's, else 1)"
    )
    p.add_argument("--seed", type=_non_negative_integer, help="seed of the model and the envs (default 0)")
    p.add_argument("--out", required=True, help="the run directory, e.g. runs/NAME")
    p.add_argument(
        "--max-contacts",
        type=integer_argument(1, MAX_CONTACTS_LIMIT),
        help="contacts per episode (default: the config's, else 150)",
    )
    p.add_argument("--config", help="rl-zoo3-style hyperparameter YAML (default train/hyperparams/ALGO.yml)")
    p.add_argument(
        "--eval-objects",
        type=object_list,
        default=",".join(DEFAULT_EVAL_OBJECTS),
        help="held-out objects of the evaluation, comma-separated (default: random-test:0-4 and the six paper objects)",
    )
    p.add_argument(
        "--eval-freq",
        type=_non_negative_integer,
        help=f"env steps between evaluations; 0: none (default {DEFAULT_EVAL_FREQ}; distill evaluates after every "
        "round, and takes only 0, for no held-out evaluation)",
    )
    p.add_argument(
        "--checkpoint-freq",
        type=_positive_integer,
        help="env steps between checkpoints (default: min(10000, max(timesteps // 10, one rollout)); "
        "SIGINT or SIGTERM also saves one before exiting)",
    )
    p.add_argument(
        "--torch-threads", type=_positive_integer, default=1, help="torch threads of the learner (default 1)"
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --out from its newest readable checkpoint (else its model.zip)",
    )
    p.add_argument("--no-progress-bar", action="store_true", help="no progress bar (logs, CI)")
    p.add_argument(
        "--rounds",
        type=_positive_integer,
        help="distill: rounds, cloning then DAgger (default: the config's); with --resume it extends the run",
    )
    p.add_argument(
        "--n-jobs",
        type=_positive_integer,
        help="distill: joblib workers of collection and evaluation (default 1; the result does not depend on it)",
    )
    return p


def config_from_args(args: argparse.Namespace, p: argparse.ArgumentParser) -> TrainConfig:
    """The config of a fresh run; errors in it are reported as usage errors.

    Args:
        args: The parsed options.
        p: Their parser, which reports the errors (and exits with status 2).

    Returns:
        The resolved config.
    """
    if args.algo is None:
        p.error("--algo is required (unless --resume)")
    eval_freq = DEFAULT_EVAL_FREQ if args.eval_freq is None else args.eval_freq
    try:
        return resolve(
            args.algo,
            config_file=args.config,
            objects=args.objects,
            max_contacts=args.max_contacts,
            n_envs=args.n_envs,
            timesteps=args.timesteps,
            seed=0 if args.seed is None else args.seed,
            eval_objects=tuple(expand_object_specs(args.eval_objects)) if eval_freq else (),
            eval_freq=eval_freq,
            checkpoint_freq=args.checkpoint_freq,
            torch_threads=args.torch_threads,
        )
    except (ValueError, FileNotFoundError) as error:
        p.error(str(error))


def resumed_config(args: argparse.Namespace, p: argparse.ArgumentParser) -> TrainConfig:
    """The stored config of the run in ``--out``; only ``--timesteps`` may change it.

    Args:
        args: The parsed options.
        p: Their parser, which reports the errors (and exits with status 2).

    Returns:
        The run's config, with the new ``timesteps`` if given.
    """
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
    """Train; SIGINT or SIGTERM saves a checkpoint and exits with status 130 or 143.

    Args:
        argv: The command-line arguments; None reads ``sys.argv``.
    """
    p = parser()
    args = p.parse_args(argv)
    is_distill = run_algo(args.out) == distill_config.ALGO if args.resume else args.algo == distill_config.ALGO
    if is_distill:
        distill_main(args, p)
        return
    given = [_option(name) for name in DISTILL_ONLY if getattr(args, name) is not None]
    if given:
        p.error(f"{', '.join(given)} belong to --algo distill")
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


def _option(name: str) -> str:
    return f"--{name.replace('_', '-')}"


def distill_config_from_args(args: argparse.Namespace, p: argparse.ArgumentParser) -> distill_config.DistillConfig:
    """The config of a fresh distillation run; errors in it are reported as usage errors.

    Args:
        args: The parsed options.
        p: Their parser, which reports the errors (and exits with status 2).

    Returns:
        The resolved config.
    """
    try:
        return distill_config.resolve(
            config_file=args.config,
            objects=args.objects,
            max_contacts=args.max_contacts,
            seed=0 if args.seed is None else args.seed,
            rounds=args.rounds,
            eval_objects=() if args.eval_freq == 0 else tuple(expand_object_specs(args.eval_objects)),
            torch_threads=args.torch_threads,
        )
    except (ValueError, FileNotFoundError) as error:
        p.error(str(error))


def distill_resumed_config(args: argparse.Namespace, p: argparse.ArgumentParser) -> distill_config.DistillConfig:
    """The stored config of the distillation run in ``--out``; only ``--rounds`` may change it.

    Args:
        args: The parsed options.
        p: Their parser, which reports the errors (and exits with status 2).

    Returns:
        The run's config, with the new ``rounds`` if given.
    """
    given = [_option(name) for name in RESUME_FIXED if getattr(args, name) is not None]
    if given:
        p.error(f"{', '.join(given)} cannot change a resumed run (its config.yml holds them); give only --rounds")
    try:
        config = read_distill_config(args.out)
        if args.rounds is None:
            return config
        return distill_config.DistillConfig.from_dict({**config.to_dict(), "rounds": args.rounds})
    except (ValueError, FileNotFoundError) as error:
        p.error(str(error))


def distill_main(args: argparse.Namespace, p: argparse.ArgumentParser) -> None:
    """``python -m train --algo distill`` (or ``--resume`` of such a run); SIGINT or SIGTERM exits with 130 or 143.

    Args:
        args: The parsed options.
        p: Their parser, which reports the errors (and exits with status 2).
    """
    if args.algo not in (None, distill_config.ALGO):
        p.error(f"--algo {args.algo} differs from the run's {distill_config.ALGO}")
    given = [_option(name) for name in SB3_ONLY if getattr(args, name) is not None]
    if given:
        p.error(f"{', '.join(given)} belong to the SB3 algorithms; distill takes --rounds and --n-jobs instead")
    if args.eval_freq not in (None, 0):
        p.error("distill evaluates after every round; --eval-freq takes only 0 there (no held-out evaluation)")
    config = distill_resumed_config(args, p) if args.resume else distill_config_from_args(args, p)
    try:
        policy = distill(
            config, args.out, resume=args.resume, n_jobs=args.n_jobs or 1, progress_bar=not args.no_progress_bar
        )
    except (FileExistsError, FileNotFoundError) as error:
        p.error(str(error))
    except DistillInterruptedError as stopped:
        print(
            f"stopped by {stopped.signal_name} during {stopped.stage}"
            + (f"; saved {stopped.checkpoint}" if stopped.checkpoint is not None else "")
            + f"\ncontinue with: python -m train --out {shlex.quote(str(args.out))} --resume",
            file=sys.stderr,
        )
        sys.exit(stopped.exit_status)
    print(f"saved {policy} (play it with learned:{policy}); evaluations in {Path(args.out) / 'evaluations.csv'}")
