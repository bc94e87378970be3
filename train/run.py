"""One training run and its directory.

``runs/NAME/`` holds:

- ``config.yml``: the resolved :class:`~train.config.TrainConfig` (seed included) and, under
  ``provenance``, the tactile_env, stable-baselines3 and torch versions, the git commit and the
  command line (each ``--resume`` appends its own to ``resumes``);
- ``model.zip``: the final model (``PPO.load`` / ``SAC.load``, or :class:`agents.learned.LearnedAgent`);
- ``checkpoints/model_<steps>_steps.zip``: periodic checkpoints, the last of which ``--resume`` continues;
- ``evaluations.npz`` / ``evaluations.csv``: the held-out curve (:class:`~train.callbacks.HeldOutEvalCallback`);
- ``monitor/env_<i>.monitor.csv``: every training episode's return, length and final RMSE.
"""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import stable_baselines3
import torch as th
import yaml
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback

import tactile_env
from train.callbacks import HeldOutEvalCallback
from train.config import TrainConfig, algo_kwargs, object_specs
from train.envs import make_vec_env

CHECKPOINT_PREFIX = "model"
_CHECKPOINT = re.compile(rf"{CHECKPOINT_PREFIX}_(\d+)_steps\.zip")


def git_commit(cwd: Path | None = None) -> str:
    """``git rev-parse HEAD`` of the source tree, or "unknown" outside a git checkout."""
    cwd = cwd or Path(__file__).resolve().parent
    try:
        result = subprocess.run(["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return result.stdout.strip() if result.returncode == 0 and result.stdout.strip() else "unknown"


def provenance() -> dict[str, str]:
    return {
        "tactile_env_version": str(tactile_env.__version__),
        "stable_baselines3_version": str(stable_baselines3.__version__),
        "torch_version": str(th.__version__),
        "git_commit": git_commit(),
        "command": shlex.join(getattr(sys, "orig_argv", sys.argv)),
    }


def write_config(out_dir: Path, config: TrainConfig, resumed_from: Path | None = None) -> None:
    """Write ``config.yml``; a resume keeps the first provenance and appends its own to ``resumes``."""
    path = out_dir / "config.yml"
    data = {**config.to_dict(), "provenance": provenance()}
    if resumed_from is not None and path.is_file():
        with path.open() as stream:
            previous = yaml.safe_load(stream)
        data["provenance"] = previous.get("provenance", {})
        data["resumes"] = [*previous.get("resumes", []), {**provenance(), "from": str(resumed_from)}]
    with path.open("w") as stream:
        yaml.safe_dump(data, stream, sort_keys=False)


def read_config(out_dir: Path) -> TrainConfig:
    """The config a run directory was trained with."""
    path = Path(out_dir) / "config.yml"
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist: {out_dir} is not a run directory")
    with path.open() as stream:
        return TrainConfig.from_dict(yaml.safe_load(stream))


def latest_checkpoint(out_dir: Path) -> Path | None:
    """The checkpoint of ``out_dir`` with the most steps, or None."""
    found = [
        (int(m.group(1)), p)
        for p in (Path(out_dir) / "checkpoints").glob("*.zip")
        if (m := _CHECKPOINT.fullmatch(p.name))
    ]
    return max(found)[1] if found else None


def train(
    config: TrainConfig, out_dir: str | Path, *, resume: bool = False, progress_bar: bool = True, verbose: int = 1
) -> BaseAlgorithm:
    """Train (or, with ``resume``, continue up to ``config.timesteps``) and save into ``out_dir``.

    A fresh run refuses a directory that already holds a model or checkpoints; a resumed one
    loads the latest checkpoint (else ``model.zip``) and keeps its ``num_timesteps``.
    """
    out_dir = Path(out_dir)
    start_from = None
    if resume:
        final = out_dir / "model.zip"
        start_from = latest_checkpoint(out_dir) or (final if final.is_file() else None)
        if start_from is None:
            raise FileNotFoundError(f"nothing to resume in {out_dir}: no checkpoints/*.zip and no model.zip")
    elif (out_dir / "model.zip").exists() or latest_checkpoint(out_dir) is not None:
        raise FileExistsError(f"{out_dir} already holds a run; pass --resume to continue it or choose another --out")
    out_dir.mkdir(parents=True, exist_ok=True)
    th.set_num_threads(config.torch_threads)
    write_config(out_dir, config, start_from)

    env = make_vec_env(
        object_specs(config.objects), config.make_env_kwargs(), config.n_envs, out_dir / "monitor", append=resume
    )
    try:
        if start_from is None:
            model = config.algo_class(env=env, verbose=0, **algo_kwargs(config))
        else:
            model = config.algo_class.load(start_from, env=env, device="cpu")
            if verbose:
                print(f"resuming from {start_from} at {model.num_timesteps} steps")
        remaining = config.timesteps - model.num_timesteps
        if remaining > 0:
            model.learn(
                total_timesteps=remaining,
                callback=_callbacks(config, out_dir, verbose),
                reset_num_timesteps=start_from is None,
                progress_bar=progress_bar,
            )
        elif verbose:
            print(f"{model.num_timesteps} steps already trained; --timesteps {config.timesteps} asks for no more")
        model.save(out_dir / "model.zip")
    finally:
        env.close()
    return model


def _callbacks(config: TrainConfig, out_dir: Path, verbose: int) -> list[BaseCallback]:
    # CheckpointCallback counts calls of env.step(), each of n_envs env steps.
    callbacks: list[BaseCallback] = [
        CheckpointCallback(
            save_freq=max(config.checkpoint_freq // config.n_envs, 1),
            save_path=str(out_dir / "checkpoints"),
            name_prefix=CHECKPOINT_PREFIX,
        )
    ]
    if config.eval_freq > 0 and config.eval_objects:
        callbacks.append(
            HeldOutEvalCallback(
                config.eval_objects, config.make_env_kwargs(), config.eval_freq, out_dir, config.seed, verbose
            )
        )
    return callbacks
