"""Speed of TactileExplore-v0: one step split into its parts, construction and reset.

A step "at n contacts" is one of the ``--window`` steps that bring the contacts to n - window + 1
... n, over several episodes of random waypoints; the medians and means of those steps are printed.
The mean is the one that sets the throughput (steps per second): taps that meet the object cost
several times the taps on the table, so the median alone flatters it.
Run: ``python benchmarks/bench_env.py``.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

from tactile_env.env import TactileExploreEnv
from tactile_env.reconstruction import rmse_mm
from tactile_env.surface_estimate import reconstruct_m

CHECKPOINTS = (10, 50, 150)
ResultT = TypeVar("ResultT")


def _timed(function: Callable[..., ResultT], *args: Any) -> tuple[ResultT, float]:
    """``function(*args)`` and the time it took [ms]."""
    start = time.perf_counter()
    result = function(*args)
    return result, 1000.0 * (time.perf_counter() - start)


def step_breakdown(object_name: str, episodes: int, window: int) -> dict[str, dict[int, list[float]]]:
    """Per checkpoint: times [ms] of tap, estimate update, RMSE alone, whole env.step, full recomputation.

    The estimate update (``SurfaceEstimate.add``) is the incremental reconstruction and the RMSE
    after it; the RMSE alone is timed beside it, so the reconstruction's share is the difference.
    Every part but the full recomputation is timed at each of the ``window`` steps up to a
    checkpoint; the full recomputation (tens of ms) at the checkpoint itself.

    Args:
        object_name: the object.
        episodes: the episodes timed.
        window: the steps timed up to each checkpoint.

    Returns:
        By part, then by checkpoint (contacts), the times [ms].
    """
    parts = ("tap", "estimate", "rmse", "step", "full_recompute")
    times: dict[str, dict[int, list[float]]] = {part: {n: [] for n in CHECKPOINTS} for part in parts}
    env = TactileExploreEnv(object=object_name, max_contacts=max(CHECKPOINTS))
    workspace = env.workspace
    for episode in range(episodes):
        actions = np.random.default_rng(episode).uniform(-1, 1, size=(max(CHECKPOINTS), 2)).astype(np.float32)
        # The whole step, on one episode ...
        env.reset(seed=episode)
        for k, action in enumerate(actions, start=1):
            _, step_ms = _timed(env.step, action)
            checkpoint = _checkpoint_of(k, window)
            if checkpoint is not None:
                times["step"][checkpoint].append(step_ms)
        # ... then its parts, called as env.step calls them, on the same episode again (second,
        # so that the whole step is timed without the replay's warm caches).
        env.reset(seed=episode)
        assert env.truth is not None  # scanned by the reset
        finger, estimate, truth = env._finger, env._estimate, env.truth.surface_m
        contacts = []
        for k, action in enumerate(actions, start=1):
            result, tap_ms = _timed(finger.tap, workspace.action_to_xy_m(action))
            _, estimate_ms = _timed(estimate.add, result.contact_m)
            _, rmse_ms = _timed(rmse_mm, estimate.values_m, truth)
            contacts.append(result.contact_m)
            checkpoint = _checkpoint_of(k, window)
            if checkpoint is not None:
                times["tap"][checkpoint].append(tap_ms)
                times["estimate"][checkpoint].append(estimate_ms)
                times["rmse"][checkpoint].append(rmse_ms)
            if k in CHECKPOINTS:
                _, full_ms = _timed(reconstruct_m, workspace, np.array(contacts))
                times["full_recompute"][k].append(full_ms)
    env.close()
    return times


def _checkpoint_of(step: int, window: int) -> int | None:
    """The checkpoint whose window holds the step that brings the contacts to ``step``; None for none."""
    return next((n for n in CHECKPOINTS if n - window < step <= n), None)


def construction_and_reset(object_name: str, repeats: int) -> tuple[list[float], list[float], float]:
    """Times of env construction, of reset with the ground truth cached, and of the first reset.

    Args:
        object_name: the object.
        repeats: the constructions and resets timed.

    Returns:
        The construction times, the cached reset times, and the first construction and reset together [ms].
    """
    first_env, first_ms = _timed(TactileExploreEnv, object_name)
    _, first_reset_ms = _timed(first_env.reset)
    first_env.close()
    constructions, resets = [], []
    for seed in range(repeats):
        env, ms = _timed(TactileExploreEnv, object_name)
        constructions.append(ms)
        env.reset(seed=seed)
        for _ in range(5):
            env.step(env.action_space.sample())
        _, ms = _timed(env.reset)
        resets.append(ms)
        env.close()
    return constructions, resets, first_ms + first_reset_ms


def switching_resets(object_names: tuple[str, str], repeats: int) -> list[float]:
    """Times of resets that change the object, both ground truths already cached.

    Args:
        object_names: the two objects, alternated.
        repeats: the resets timed.

    Returns:
        The times [ms].
    """
    env = TactileExploreEnv(object_names[0])
    for name in object_names:
        env.reset(options={"object": name})
    times = []
    for k in range(repeats):
        _, ms = _timed(lambda name=object_names[k % 2]: env.reset(options={"object": name}))
        times.append(ms)
    env.close()
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--object", default="arch")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--window", type=int, default=10, help="steps timed up to each checkpoint")
    args = parser.parse_args()
    if not 1 <= args.window <= min(b - a for a, b in zip((0, *CHECKPOINTS), CHECKPOINTS, strict=False)):
        parser.error(f"--window must be between 1 and {CHECKPOINTS[0]} (the checkpoints' windows must not overlap)")
    constructions, resets, first_ms = construction_and_reset(args.object, 10)
    print(f"object {args.object}: first construction + reset (ground truth from disk or computed) {first_ms:.0f} ms")
    print(f"env construction: median {np.median(constructions):.1f} ms")
    print(f"reset (ground truth cached): median {np.median(resets):.1f} ms")
    switching = switching_resets((args.object, "block" if args.object != "block" else "arch"), 10)
    print(f"reset to another object (both ground truths cached): median {np.median(switching):.1f} ms")
    times = step_breakdown(args.object, args.episodes, args.window)
    print(
        f"\nstep time [ms] at the {args.window} steps up to each count of contacts, {args.episodes} episodes"
        " of random waypoints: median (mean)"
    )
    print("contacts           step            tap   estimate (reconstruction + rmse)    rmse  | full recomputation")
    for n in CHECKPOINTS:
        cells = {part: f"{np.median(values[n]):6.2f} ({np.mean(values[n]):5.2f})" for part, values in times.items()}
        print(
            f"{n:8d}  {cells['step']:>13s}  {cells['tap']:>13s}  {cells['estimate']:>33s}  {cells['rmse']:>13s}"
            f"  | {np.median(times['full_recompute'][n]):6.2f}"
        )
    last = max(CHECKPOINTS)
    step_ms = times["step"][last]
    print(
        f"\nsteps per second at {last - args.window + 1}-{last} contacts (one core): {1000.0 / np.mean(step_ms):.0f}"
        f" from the mean step ({1000.0 / np.median(step_ms):.0f} from the median)"
    )


if __name__ == "__main__":
    main()
