"""Callbacks of a training run: stopping on SIGINT/SIGTERM, torch's threads per phase, and evaluation
on held-out objects."""

from __future__ import annotations

import csv
import signal
import sys
import threading
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback

import tactile_env
from train.config import ENV_ID

#: The signals that stop a training run cleanly (Ctrl-C, and what schedulers and ``kill`` send).
STOP_SIGNALS: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGTERM)


class StopOnSignal(BaseCallback):
    """Ends training at the next env step once SIGINT or SIGTERM has arrived.

    Used as a context manager, it replaces the handlers of :data:`STOP_SIGNALS` (in the main
    thread only, where Python runs signal handlers) by one that only notes the signal, and
    restores the previous handlers on exit. The training loop then stops at its next step, and
    the caller saves the model: at most the rollout under way is lost, never an update. A second
    signal raises KeyboardInterrupt at once, for a run that should die without saving.

    Args:
        verbose: 1 says on stderr, once, that a signal stops the run; 0 is quiet.

    Attributes:
        signal_received_: The first signal received (a :class:`signal.Signals`), else None.
        learned_timesteps_: The model's step count when the rollout under way began: the steps
            its weights have learned from (the rollout a signal cuts short is never learned).
    """

    def __init__(self, verbose: int = 1) -> None:
        super().__init__(verbose)
        self.signal_received_: signal.Signals | None = None
        self._previous: dict[signal.Signals, Any] = {}
        self._reported = False

    @property
    def exit_status(self) -> int:
        """The shell's status for a process ended by the signal received: 130 for SIGINT, 143 for SIGTERM.

        Raises:
            ValueError: No signal has been received.
        """
        if self.signal_received_ is None:
            raise ValueError("no signal has been received")
        return 128 + int(self.signal_received_)

    def __enter__(self) -> StopOnSignal:
        if threading.current_thread() is threading.main_thread():
            for signum in STOP_SIGNALS:
                self._previous[signum] = signal.signal(signum, self._note)
        return self

    def __exit__(self, *exc_info: object) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous = {}

    def _note(self, signum: int, frame: object) -> None:
        # No printing here: the handler may interrupt a write to the same stream (the progress bar).
        if self.signal_received_ is not None:
            raise KeyboardInterrupt(f"second {signal.Signals(signum).name}: stopped without saving")
        self.signal_received_ = signal.Signals(signum)

    def _on_training_start(self) -> None:
        self.learned_timesteps_ = self.model.num_timesteps

    def _on_rollout_start(self) -> None:
        self.learned_timesteps_ = self.model.num_timesteps

    def _on_step(self) -> bool:
        if self.signal_received_ is None:
            return True
        if self.verbose and not self._reported:
            print(
                f"{self.signal_received_.name} at {self.num_timesteps} steps: stopping and saving a checkpoint "
                "(send it again to stop without saving)",
                file=sys.stderr,
                flush=True,
            )
            self._reported = True
        return False


#: observation -> action (2,), e.g. ``lambda obs: model.predict(obs, deterministic=True)[0]``.
Policy = Callable[[dict[str, np.ndarray]], np.ndarray]


class UpdateThreads(BaseCallback):
    """Torch runs on one thread while the rollout is collected and on ``update_threads`` during
    the update that follows it.

    During a rollout the env workers (one process each) use the cores and the learner only runs
    the policy on a few observations; during the update nothing else runs, and the gradient steps
    of a convolutional net take about half the time on two threads (168 against 69-87 ms a step of
    the acquisition net here). The rollout's thread count stays one, so a rollout's floats, given
    the weights, do not depend on ``update_threads``; the update's floats do (the reductions are
    split by thread), so the run records it.

    Args:
        update_threads: torch's threads during each update (at least 1).
    """

    def __init__(self, update_threads: int) -> None:
        super().__init__()
        if update_threads < 1:
            raise ValueError(f"update_threads must be at least 1, got {update_threads}")
        self.update_threads = int(update_threads)

    def _on_training_start(self) -> None:
        torch.set_num_threads(1)

    def _on_rollout_start(self) -> None:
        torch.set_num_threads(1)

    def _on_rollout_end(self) -> None:
        torch.set_num_threads(self.update_threads)

    def _on_step(self) -> bool:
        return True


def final_rmse_mm(policy: Policy, env: gym.Env, objects: Sequence[str], seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Run one full episode per object and score it.

    The env is reset with ``options={"object": spec}`` and ``seed`` for every object, so the
    figures of two policies (or two checkpoints) are comparable episode by episode.

    Args:
        policy: Observation -> action (2,).
        env: A TactileExplore-v0 env.
        objects: Object specs of the env, one episode each.
        seed: The reset seed of every episode.

    Returns:
        The final and the start RMSE of each episode [mm], shapes (n_objects,).
    """
    final = np.empty(len(objects))
    start = np.empty(len(objects))
    for k, spec in enumerate(objects):
        obs, info = env.reset(seed=seed, options={"object": spec})
        start[k] = info["start_rmse_mm"]
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(policy(obs))
            done = terminated or truncated
        final[k] = info["rmse_mm"]
    return final, start


class HeldOutEvalCallback(BaseCallback):
    """Every ``eval_freq`` env steps, the deterministic policy's final RMSE on held-out objects.

    Writes ``evaluations.npz`` (``timesteps`` (n_evals,), ``final_rmse`` (n_evals, n_objects)
    [mm], ``start_rmse`` (n_objects,) [mm], ``objects``) and ``evaluations.csv`` (one row per
    evaluation: timesteps, the mean final RMSE, then one column per object) into ``out_dir``.
    An existing history there is continued (a resumed run), up to the
    model's ``num_timesteps``. The policy is evaluated when
    training starts (if the history is empty) and when it ends, so the curve has both ends;
    once ``stop`` has received a signal no evaluation starts, so that the run exits quickly.

    Args:
        objects: Env object specs never trained on (test-family shapes, the paper's objects).
        env_kwargs: Keyword arguments of the evaluation env (those of the training envs).
        eval_freq: Env steps (all envs together) between evaluations.
        out_dir: The run directory.
        seed: The seed of every evaluation episode.
        verbose: 1 prints each evaluation's mean; 0 is quiet.
        stop: The run's :class:`StopOnSignal`, if any.

    Raises:
        ValueError: ``objects`` is empty.

    Attributes:
        timesteps_: the env steps of each evaluation so far.
        final_rmse_: the final RMSE of each evaluation so far, (n_objects,) each [mm].
    """

    def __init__(
        self,
        objects: Sequence[str],
        env_kwargs: Mapping[str, Any],
        eval_freq: int,
        out_dir: Path,
        seed: int = 0,
        verbose: int = 1,
        stop: StopOnSignal | None = None,
    ) -> None:
        super().__init__(verbose)
        if not objects:
            raise ValueError("HeldOutEvalCallback needs at least one evaluation object")
        self.objects = tuple(objects)
        self.env_kwargs = dict(env_kwargs)
        self.eval_freq = int(eval_freq)
        self.out_dir = Path(out_dir)
        self.seed = seed
        self.stop = stop
        self.timesteps_: list[int] = []
        self.final_rmse_: list[np.ndarray] = []

    @property
    def npz_path(self) -> Path:
        """The history of the evaluations, ``out_dir/evaluations.npz``."""
        return self.out_dir / "evaluations.npz"

    @property
    def csv_path(self) -> Path:
        """The same as a table, ``out_dir/evaluations.csv``."""
        return self.out_dir / "evaluations.csv"

    def _init_callback(self) -> None:
        tactile_env.register_envs()
        self._env = gym.make(ENV_ID, object=self.objects[0], **self.env_kwargs)
        if self.npz_path.exists():
            with np.load(self.npz_path) as data:
                if tuple(data["objects"]) != self.objects:
                    raise ValueError(f"{self.npz_path} holds evaluations on other objects: {list(data['objects'])}")
                # A run resumed from an earlier checkpoint forgets what came after that checkpoint.
                kept = data["timesteps"] <= self.model.num_timesteps
                self.timesteps_ = [int(t) for t in data["timesteps"][kept]]
                self.final_rmse_ = list(data["final_rmse"][kept])

    def _stopping(self) -> bool:
        return self.stop is not None and self.stop.signal_received_ is not None

    def _on_training_start(self) -> None:
        if not self.timesteps_ and not self._stopping():
            self.evaluate()
        self._next_eval = (self.num_timesteps // self.eval_freq + 1) * self.eval_freq

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next_eval and not self._stopping():
            self.evaluate()
            self._next_eval = (self.num_timesteps // self.eval_freq + 1) * self.eval_freq
        return True

    def _on_training_end(self) -> None:
        if (not self.timesteps_ or self.timesteps_[-1] != self.num_timesteps) and not self._stopping():
            self.evaluate()
        self._env.close()

    def evaluate(self) -> float:
        """Evaluate now and append the result to the history and the files.

        Returns:
            The mean final RMSE over the objects [mm].
        """
        final, start = final_rmse_mm(
            lambda obs: self.model.predict(obs, deterministic=True)[0], self._env, self.objects, self.seed
        )
        self.timesteps_.append(int(self.num_timesteps))
        self.final_rmse_.append(final)
        mean = float(np.mean(final))
        self.logger.record("eval/mean_final_rmse_mm", mean)
        if self.verbose:
            print(f"eval at {self.num_timesteps} steps: mean final RMSE {mean:.3f} mm over {len(self.objects)} objects")
        self._write(start)
        return mean

    def _write(self, start_rmse_mm: np.ndarray) -> None:
        self.out_dir.mkdir(parents=True, exist_ok=True)
        final = np.array(self.final_rmse_)
        np.savez(
            self.npz_path,
            timesteps=np.array(self.timesteps_),
            final_rmse=final,
            start_rmse=start_rmse_mm,
            objects=np.array(self.objects),
        )
        with self.csv_path.open("w", newline="") as stream:
            writer = csv.writer(stream)
            writer.writerow(["timesteps", "mean_final_rmse_mm", *self.objects])
            for timesteps, row in zip(self.timesteps_, final, strict=True):
                writer.writerow([timesteps, f"{row.mean():.4f}", *(f"{value:.4f}" for value in row)])
