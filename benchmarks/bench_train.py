"""Training throughput of PPO on TactileExplore-v0, in env steps per second, with 1 and 2 envs.

For each object spec and number of envs: the median over ``--repeats`` runs of
``model.learn(timesteps)`` (train/hyperparams/ppo.yml, the tactile extractor, one torch
thread, no callbacks), and of stepping the same vectorised envs with random actions, no
learner (what the simulation alone allows). The ground-truth cache is a fresh temporary
folder: a fixed object ("arch") has its scan computed once, before the timing; "random"
scans a new shape at every reset, which is what training on the procedural family costs
(the time of one such reset is printed first). Run: ``python benchmarks/bench_train.py``
(about ten minutes on two cores).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np
import torch as th
from stable_baselines3 import PPO

from tactile_env.env import TactileExploreEnv
from tactile_env.objects import FAMILY_SPECS, expand_object_specs
from tactile_env.validation import integer_argument
from train.config import algo_kwargs, resolve
from train.envs import make_vec_env


def learn_steps_per_s(objects: str, n_envs: int, timesteps: int, max_contacts: int, seed: int) -> float:
    """Env steps per second of ``PPO.learn`` with ppo.yml.

    Args:
        objects: The training objects (an object list).
        n_envs: Parallel envs.
        timesteps: Env steps to learn from.
        max_contacts: Contacts per episode.
        seed: Seed of the model and the envs.

    Returns:
        Env steps (all envs together) per second of wall clock.
    """
    config = resolve("ppo", objects=objects, max_contacts=max_contacts, n_envs=n_envs, timesteps=timesteps, seed=seed)
    env = make_vec_env(expand_object_specs(objects), config.make_env_kwargs(), n_envs)
    try:
        model = PPO(env=env, **algo_kwargs(config))
        start = time.perf_counter()
        model.learn(total_timesteps=timesteps)
        return model.num_timesteps / (time.perf_counter() - start)
    finally:
        env.close()


def env_steps_per_s(objects: str, n_envs: int, timesteps: int, max_contacts: int, seed: int) -> float:
    """Env steps per second of the same vectorised envs, stepped with random actions (no learner).

    Args:
        objects: The objects (an object list).
        n_envs: Parallel envs.
        timesteps: Env steps to take, rounded up to a multiple of ``n_envs``.
        max_contacts: Contacts per episode.
        seed: Seed of the envs and the actions.

    Returns:
        Env steps (all envs together) per second of wall clock.
    """
    env = make_vec_env(expand_object_specs(objects), {"max_contacts": max_contacts}, n_envs)
    try:
        env.seed(seed)
        env.reset()
        rng = np.random.default_rng(seed)
        n_calls = -(-timesteps // n_envs)
        start = time.perf_counter()
        for _ in range(n_calls):
            env.step(rng.uniform(-1.0, 1.0, size=(n_envs, 2)).astype(np.float32))
        return n_calls * n_envs / (time.perf_counter() - start)
    finally:
        env.close()


def new_shape_reset_s(seed: int) -> float:
    """Seconds of a reset that draws (and scans) a new procedural shape.

    Args:
        seed: The reset's seed, which picks the shape.

    Returns:
        The reset's wall-clock time [s].
    """
    env = TactileExploreEnv(object="random", max_contacts=1)
    start = time.perf_counter()
    env.reset(seed=seed)
    elapsed = time.perf_counter() - start
    env.close()
    return elapsed


def warm_up(objects: str) -> None:
    """Scan the ground truth of each fixed object into the cache, so that no timing includes it.

    Args:
        objects: An object list; the families (a new shape every reset) are skipped.
    """
    for spec in expand_object_specs(objects):
        if spec not in FAMILY_SPECS:
            env = TactileExploreEnv(object=spec, max_contacts=1)
            env.reset(seed=0)
            env.close()


def main() -> None:
    """Parse the options and print the figures, with a fresh ground-truth cache."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--objects", default="arch,random", help="object specs to measure, comma-separated")
    parser.add_argument("--n-envs", default="1,2", help="numbers of envs, comma-separated")
    parser.add_argument("--timesteps", type=integer_argument(minimum=1), default=2048, help="env steps per run")
    parser.add_argument("--max-contacts", type=integer_argument(minimum=1), default=150)
    parser.add_argument("--repeats", type=integer_argument(minimum=1), default=3)
    args = parser.parse_args()
    th.set_num_threads(1)
    # A fresh cache (inherited by the SubprocVecEnv workers): shapes scanned earlier do not count.
    with tempfile.TemporaryDirectory(prefix="bench_train_cache_") as cache_dir:
        os.environ["TACTILE_ENV_CACHE_DIR"] = cache_dir
        measure(args)


def measure(args: argparse.Namespace) -> None:
    """Print the figures of the module docstring.

    Args:
        args: The parsed options of :func:`main`.
    """
    resets = [new_shape_reset_s(10_000 + seed) for seed in range(args.repeats)]
    print(f"reset with a new procedural shape (its ground-truth scan): median {np.median(resets):.2f} s")
    print(f"PPO, train/hyperparams/ppo.yml, {args.timesteps} steps per run, max_contacts={args.max_contacts}, "
          f"median of {args.repeats} runs, torch threads 1")  # fmt: skip
    print(f"{'object':>8}  {'n_envs':>6}  {'learn [steps/s]':>15}  {'envs only [steps/s]':>19}")
    for objects in expand_object_specs(args.objects):
        warm_up(objects)
        for n_envs in (int(n) for n in args.n_envs.split(",")):
            # Seeds differ between runs (and env i of a run gets seed + i): no run meets a shape scanned before.
            settings = (objects, n_envs, args.timesteps, args.max_contacts)
            seeds = [1000 * n_envs + 10 * repeat for repeat in range(args.repeats)]
            learn = [learn_steps_per_s(*settings, seed) for seed in seeds]
            envs = [env_steps_per_s(*settings, 500 + seed) for seed in seeds]
            print(f"{objects:>8}  {n_envs:>6}  {np.median(learn):15.1f}  {np.median(envs):19.1f}", flush=True)


if __name__ == "__main__":
    main()
