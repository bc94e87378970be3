"""Collection of labelled states: episodes acted by the teacher, the student or random cells, each labelled.

**The behaviours** (the prototype's schedule). Every episode plays on one training shape, drawn
uniformly, and picks its cells among those neither holding a contact nor chosen before:

- with probability ``random_episode_prob`` it acts at uniform random cells throughout;
- otherwise, in round 0 (behaviour cloning) each step is the teacher's with probability beta,
  beta ~ U(``beta_range``) per episode, else a random cell; in DAgger rounds (1, 2, ...) each
  step is the teacher's with probability ``dagger_teacher_prob``, else the student's (the net of
  the previous round), so the states visited are those the student's own choices lead to;
- the first ``n_random_initial`` contacts are at random cells.

The teacher is the argmax of the contact-aware target (:mod:`tactile_env.privileged_labels`) over
the free cells. One state in every ``keep_every`` steps (from a random offset) is kept with its
label, the target of the whole cell grid: the student learns the map, not only its argmax.

**Seeds.** Episode e of round r draws everything (its shape, the env's seed, its behaviour, its
random cells) from a generator of its own (:func:`~train.distill.config.run_generator`
``(seed, "episode", r, e)``), and runs in an env of its own with one torch
and one BLAS thread: what is collected does not depend on the number of workers (``--n-jobs``) or
their order. Collection runs in parallel with joblib, each finished episode written to its shard
by its worker (:mod:`train.distill.shards`).
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from joblib import Parallel, delayed
from threadpoolctl import threadpool_limits

from agents.acquisition import AcquisitionNet, acquisition_channels, best_cell, cell_scores, load_model
from tactile_env.env import TactileExploreEnv
from tactile_env.privileged_labels import PrivilegedLabels
from train.distill.config import DistillConfig, run_generator, train_family_shape
from train.distill.layout import model_path, shard_path
from train.distill.shards import DamagedShardError, empty_states, load_shard, save_shard

#: Who acts at a step.
TEACHER, STUDENT, RANDOM = "teacher", "student", "random"


@dataclass(frozen=True)
class EpisodeStats:
    """What collecting one episode cost.

    Attributes:
        round_index: its round.
        episode: its index in the round.
        n_states: the states kept.
        seconds: wall-clock time of the episode, env construction and scan included [s].
        label_seconds: of which computing labels [s].
    """

    round_index: int
    episode: int
    n_states: int
    seconds: float
    label_seconds: float


def collect_episode(
    config: DistillConfig, round_index: int, episode: int, student: AcquisitionNet | None
) -> tuple[dict[str, np.ndarray], EpisodeStats]:
    """Play and label one episode (module docstring).

    Args:
        config: the run's config.
        round_index: the round (0: cloning; the student must then be None).
        episode: the episode's index in the round.
        student: the previous round's net, for DAgger rounds.

    Returns:
        The per-state arrays of a shard and the episode's costs.
    """
    started = time.perf_counter()
    label_seconds = 0.0
    rng = run_generator(config.seed, "episode", round_index, episode)
    objects = config.training_objects
    spec = objects[int(rng.integers(len(objects)))]
    env = TactileExploreEnv(
        object=spec, max_contacts=config.max_contacts, scan_method=config.training_scan_method, **config.env_kwargs
    )
    try:
        obs, _ = env.reset(seed=int(rng.integers(2**31)))
        labels = PrivilegedLabels(env, config.n_cells)
        grid = labels.grid
        chosen = np.zeros((grid.n_cells, grid.n_cells), dtype=bool)
        if rng.random() < config.random_episode_prob:
            p_teacher, p_student = 0.0, 0.0
        elif student is None:
            p_teacher, p_student = float(rng.uniform(*config.beta_range)), 0.0
        else:
            p_teacher, p_student = config.dagger_teacher_prob, 1.0 - config.dagger_teacher_prob
        offset = int(rng.integers(config.keep_every))
        kept: dict[str, list[np.ndarray | int]] = {"features": [], "target": [], "step": []}
        for step in range(config.max_contacts):
            excluded = (grid.max_pool(obs["maps"][1]) > 0) | chosen
            keep = step >= config.n_random_initial and step % config.keep_every == offset
            u = rng.random()
            if step < config.n_random_initial:
                acts = RANDOM
            else:
                acts = TEACHER if u < p_teacher else STUDENT if u < p_teacher + p_student else RANDOM
            target = None
            if keep or acts == TEACHER:
                t = time.perf_counter()
                target = labels.target_mm(config.sigma_query)
                label_seconds += time.perf_counter() - t
            channels = None
            if keep or acts == STUDENT:
                channels = acquisition_channels(obs["maps"], obs["budget_left"], grid, config.distance_scale_cells)
            if keep:
                assert target is not None and channels is not None
                kept["features"].append(channels.astype(np.float16))
                kept["target"].append(target)
                kept["step"].append(step)
            if acts == TEACHER:
                assert target is not None
                a, b = best_cell(target, excluded)
            elif acts == STUDENT:
                assert student is not None and channels is not None
                a, b = best_cell(cell_scores(student, channels), excluded)
            else:
                free = np.flatnonzero(~excluded.ravel())
                a, b = divmod(int(rng.choice(free if len(free) else np.arange(excluded.size))), grid.n_cells)
            chosen[a, b] = True
            obs, _, _, _, _ = env.step(grid.centres_action[a, b])
    finally:
        env.close()
    n_states = len(kept["step"])
    states = empty_states(config.n_cells)
    if n_states:
        states = {
            "features": np.stack(kept["features"]),
            "target": np.stack(kept["target"]),
            "shape": np.full(n_states, train_family_shape(spec), dtype=np.int32),
            "step": np.array(kept["step"], dtype=np.int32),
        }
    stats = EpisodeStats(round_index, episode, n_states, time.perf_counter() - started, label_seconds)
    return states, stats


def student_path(out_dir: str | Path, round_index: int) -> Path | None:
    """The student of round ``round_index``'s DAgger rollouts: the model of the round before; None in round 0."""
    return None if round_index == 0 else model_path(out_dir, round_index - 1)


def _collect_to_shard(config: DistillConfig, out_dir: Path, round_index: int, episode: int) -> EpisodeStats:
    """A worker's task: collect one episode into its shard, with one torch and one BLAS thread."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with threadpool_limits(limits=1):
            path = student_path(out_dir, round_index)
            student = None if path is None else load_model(path).net
            states, stats = collect_episode(config, round_index, episode, student)
        save_shard(shard_path(out_dir, round_index, episode), states, config.collection_digest(), round_index, episode)
        return stats
    finally:
        torch.set_num_threads(previous)


def collect(
    config: DistillConfig,
    out_dir: Path,
    episodes: Sequence[tuple[int, int]],
    n_jobs: int,
    should_stop: Callable[[], bool] = lambda: False,
) -> Iterator[EpisodeStats]:
    """Collect the episodes ``(round, episode)`` into their shards, ``n_jobs`` at a time.

    Args:
        config: the run's config.
        out_dir: the run directory.
        episodes: the episodes to collect (a DAgger round's student, the model of the round
            before, must be in ``out_dir``).
        n_jobs: joblib workers (1: in this process).
        should_stop: polled after each episode: True stops the collection (the episodes under way
            in other workers are abandoned; those finished are in their shards).

    Yields:
        The costs of each episode, as they finish (in any order).
    """
    if not episodes:
        return
    tasks = (delayed(_collect_to_shard)(config, out_dir, r, e) for r, e in episodes)
    for stats in Parallel(n_jobs=n_jobs, return_as="generator_unordered")(tasks):
        yield stats
        if should_stop():
            return


def load_states(
    config: DistillConfig, out_dir: Path, episodes: Sequence[tuple[int, int]]
) -> tuple[dict[str, np.ndarray], list[tuple[int, int]]]:
    """The states of the episodes' shards, concatenated in the order given, and the episodes whose shard is damaged.

    A damaged or missing shard is reported (a warning names it and says why) and left out.

    Returns:
        The per-state arrays, and the ``(round, episode)`` of every shard left out.
    """
    parts, damaged = [], []
    for r, e in episodes:
        path = shard_path(out_dir, r, e)
        try:
            parts.append(
                load_shard(
                    path,
                    n_cells=config.n_cells,
                    digest=config.collection_digest(),
                    round_index=r,
                    episode=e,
                    max_contacts=config.max_contacts,
                )
            )
        except (DamagedShardError, FileNotFoundError) as error:
            warnings.warn(f"{error}; its episode is collected again", stacklevel=2)
            damaged.append((r, e))
    states = empty_states(config.n_cells)
    if parts:
        states = {key: np.concatenate([part[key] for part in parts]) for key in states}
    return states, damaged
