"""One training run and its directory.

``runs/NAME/`` holds:

- ``config.yml``: the resolved :class:`~train.config.TrainConfig` (seed included) and, under
  ``provenance``, the tactile_env, stable-baselines3 and torch versions, the git commit and the
  command line (each ``--resume`` appends its own to ``resumes``, once its checkpoint has loaded);
- ``model.zip``: the final model (``PPO.load`` / ``SAC.load``), a trusted file for resuming;
- ``policy.pt`` and ``policy.json``: the final policy in the format that runs no code when
  loaded (:mod:`agents.policy_file`), what :class:`agents.learned.LearnedAgent` should load;
- ``checkpoints/model_<steps>_steps.zip``: periodic checkpoints, one at the end, and one when
  SIGINT or SIGTERM stops the run; ``--resume`` continues the newest readable one;
- ``evaluations.npz`` / ``evaluations.csv``: the held-out curve (:class:`~train.callbacks.HeldOutEvalCallback`);
- ``monitor/env_<i>.monitor.csv``: every training episode's return, length and final RMSE.
"""

from __future__ import annotations

import shlex
import subprocess
import sys
from pathlib import Path

import stable_baselines3
import torch as th
import yaml
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv

import tactile_env
from agents.policy_file import save_policy
from tactile_env.disk_cache import write_atomically
from tactile_env.objects import expand_object_specs
from train.callbacks import HeldOutEvalCallback, StopOnSignal
from train.checkpoints import (
    FINAL_MODEL,
    CheckpointEvery,
    NothingToResumeError,
    checkpoint_path,
    checkpoints,
    load_newest_readable,
    resume_candidates,
    save_model,
)
from train.config import TrainConfig, algo_kwargs
from train.distill.config import DistillConfig
from train.envs import make_vec_env

#: The weights-only policy written beside model.zip.
FINAL_POLICY = "policy.pt"


class TrainingInterruptedError(Exception):
    """A run stopped by SIGINT or SIGTERM, after its model was saved as a checkpoint.

    Attributes:
        signal_name: "SIGINT" or "SIGTERM".
        exit_status: The shell's status for it, 128 + the signal number (130, 143).
        checkpoint: The checkpoint written.
        num_timesteps: The env steps it holds.
    """

    def __init__(self, signal_name: str, exit_status: int, checkpoint: Path, num_timesteps: int) -> None:
        super().__init__(f"{signal_name} after {num_timesteps} steps: saved {checkpoint}")
        self.signal_name = signal_name
        self.exit_status = exit_status
        self.checkpoint = checkpoint
        self.num_timesteps = num_timesteps


def git_commit(cwd: Path | None = None) -> str:
    """The commit of the source tree, for the provenance of a run.

    Args:
        cwd: Where to ask git; None is this package's folder.

    Returns:
        ``git rev-parse HEAD``, or "unknown" outside a git checkout (or without git).
    """
    cwd = cwd or Path(__file__).resolve().parent
    try:
        result = subprocess.run(["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return result.stdout.strip() if result.returncode == 0 and result.stdout.strip() else "unknown"


def provenance() -> dict[str, str]:
    """The versions of tactile_env, stable-baselines3 and torch, the git commit and the command line."""
    return {
        "tactile_env_version": str(tactile_env.__version__),
        "stable_baselines3_version": str(stable_baselines3.__version__),
        "torch_version": str(th.__version__),
        "git_commit": git_commit(),
        "command": shlex.join(getattr(sys, "orig_argv", sys.argv)),
    }


def write_config(out_dir: Path, config: TrainConfig | DistillConfig, resumed_from: Path | None = None) -> None:
    """Write ``config.yml``; a resume keeps the first provenance and appends its own to ``resumes``.

    Args:
        out_dir: The run directory.
        config: The run's config (an SB3 run's or a distillation run's).
        resumed_from: The checkpoint a resumed run continues; None for a fresh run.
    """
    path = out_dir / "config.yml"
    data = {**config.to_dict(), "provenance": provenance()}
    if resumed_from is not None and path.is_file():
        with path.open() as stream:
            previous = yaml.safe_load(stream)
        data["provenance"] = previous.get("provenance", {})
        data["resumes"] = [*previous.get("resumes", []), {**provenance(), "from": str(resumed_from)}]
    text = yaml.safe_dump(data, sort_keys=False)
    write_atomically(path, lambda stream: stream.write(text.encode()))


def read_config(out_dir: Path) -> TrainConfig:
    """The config a run directory was trained with.

    Args:
        out_dir: The run directory.

    Returns:
        Its ``config.yml``, checked as a :class:`~train.config.TrainConfig`.

    Raises:
        FileNotFoundError: ``out_dir`` holds no ``config.yml``.
    """
    path = Path(out_dir) / "config.yml"
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist: {out_dir} is not a run directory")
    with path.open() as stream:
        return TrainConfig.from_dict(yaml.safe_load(stream))


def whole_rollouts_notice(steps: int, n_steps: int | None, n_envs: int) -> str | None:
    """What an on-policy algorithm will really train for ``steps`` more env steps, if not exactly that.

    SB3's on-policy algorithms (PPO, A2C) collect whole rollouts of ``n_steps`` per env, so they
    train ``steps`` rounded up to a multiple of ``n_steps * n_envs``; off-policy ones (no
    ``n_steps``) train exactly ``steps``.

    Args:
        steps: the env steps asked for.
        n_steps: the rollout length per env, or None for an off-policy algorithm.
        n_envs: the number of envs.

    Returns:
        A sentence saying how many steps will be trained, or None when it is ``steps``.
    """
    if not n_steps:
        return None
    rollout = n_steps * n_envs
    trained = -(-steps // rollout) * rollout
    if trained == steps:
        return None
    return (
        f"--timesteps: {steps} more steps asked; the algorithm collects whole rollouts of {rollout} "
        f"steps ({n_steps} per env x {n_envs} envs), so it trains {trained}"
    )


def train(
    config: TrainConfig, out_dir: str | Path, *, resume: bool = False, progress_bar: bool = True, verbose: int = 1
) -> BaseAlgorithm:
    """Train (or, with ``resume``, continue up to ``config.timesteps``) and save into ``out_dir``.

    A fresh run refuses a directory that already holds a model or checkpoints. A resumed one
    loads the newest readable checkpoint (else ``model.zip``; each unreadable file is skipped
    with a warning that names it) and keeps its ``num_timesteps``; ``config.yml`` is written
    only once the model is built or loaded. SIGINT and SIGTERM stop the run at its next env
    step: the model is saved as a checkpoint and :class:`TrainingInterruptedError` raised.

    Args:
        config: The run's config.
        out_dir: The run directory.
        resume: Continue the run in ``out_dir`` instead of starting one.
        progress_bar: Show SB3's progress bar.
        verbose: 1 prints resumes, evaluations and stops; 0 is quiet.

    Returns:
        The trained model.

    Raises:
        NothingToResumeError: ``resume`` without a readable checkpoint or model.zip.
        FileExistsError: A fresh run into a directory that holds one.
        TrainingInterruptedError: SIGINT or SIGTERM, after the checkpoint is saved.
    """
    out_dir = Path(out_dir)
    candidates = resume_candidates(out_dir) if resume else []
    if resume and not candidates:
        raise NothingToResumeError(
            f"nothing to resume in {out_dir}: no {checkpoint_path(out_dir, 0).parent}/model_<steps>_steps.zip "
            f"and no {FINAL_MODEL}"
        )
    if not resume and ((out_dir / FINAL_MODEL).exists() or checkpoints(out_dir)):
        raise FileExistsError(f"{out_dir} already holds a run; pass --resume to continue it or choose another --out")
    out_dir.mkdir(parents=True, exist_ok=True)
    th.set_num_threads(config.torch_threads)

    with StopOnSignal(verbose) as stop:
        env = make_vec_env(
            expand_object_specs(config.objects),
            config.make_env_kwargs(),
            config.n_envs,
            out_dir / "monitor",
            append=resume,
        )
        try:
            if resume:
                model, start_from = load_newest_readable(config.algo_class, candidates, env=env, device="cpu")
                if verbose:
                    print(f"resuming from {start_from} at {model.num_timesteps} steps")
            else:
                model, start_from = config.algo_class(env=env, verbose=0, **algo_kwargs(config)), None
            write_config(out_dir, config, start_from)
            remaining = config.timesteps - model.num_timesteps
            if remaining > 0 and verbose:
                notice = whole_rollouts_notice(remaining, getattr(model, "n_steps", None), model.n_envs)
                if notice:
                    print(notice)
            if remaining > 0 and stop.signal_received_ is None:
                try:
                    model.learn(
                        total_timesteps=remaining,
                        callback=_callbacks(config, out_dir, verbose, stop),
                        reset_num_timesteps=not resume,
                        progress_bar=progress_bar,
                    )
                except Exception as error:
                    # Workers killed by the same signal (a SIGTERM to the process group) break the
                    # env; the model itself is intact, so it is still saved below.
                    if stop.signal_received_ is None:
                        raise
                    print(f"training ended by {type(error).__name__}: {error} after the signal", file=sys.stderr)
            elif remaining <= 0 and verbose:
                print(f"{model.num_timesteps} steps already trained; --timesteps {config.timesteps} asks for no more")
            if stop.signal_received_ is not None and model.num_timesteps < config.timesteps:
                # the steps of the rollout the signal cut short were never learned from: not counted
                model.num_timesteps = getattr(stop, "learned_timesteps_", model.num_timesteps)
                saved = save_model(model, checkpoint_path(out_dir, model.num_timesteps))
                raise TrainingInterruptedError(stop.signal_received_.name, stop.exit_status, saved, model.num_timesteps)
            save_model(model, checkpoint_path(out_dir, model.num_timesteps))
            save_model(model, out_dir / FINAL_MODEL)
            save_policy(model, out_dir / FINAL_POLICY)
        finally:
            _close(env, interrupted=stop.signal_received_ is not None)
    return model


def _close(env: VecEnv, interrupted: bool) -> None:
    try:
        env.close()
    except (OSError, EOFError):
        # After a signal, SubprocVecEnv workers may already be gone: nothing is left to close.
        if not interrupted:
            raise


def _callbacks(config: TrainConfig, out_dir: Path, verbose: int, stop: StopOnSignal) -> list[BaseCallback]:
    callbacks: list[BaseCallback] = [stop, CheckpointEvery(out_dir, config.checkpoint_interval_steps)]
    if config.eval_freq > 0 and config.eval_objects:
        callbacks.append(
            HeldOutEvalCallback(
                config.eval_objects, config.make_env_kwargs(), config.eval_freq, out_dir, config.seed, verbose, stop
            )
        )
    return callbacks
