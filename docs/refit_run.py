"""Refit a two-round distillation run on its own shards: averaged weights, or another fit seed.

Experiments on the draw-to-draw spread of the distilled explorer (docs/learned_explorer_experiments.md). A
draw differs from another in the states it collected (its episodes) and in its fits (the initial
weights, the held-out split, the batches and flips). This replays the run's two fits on its own
shards, from its config, and writes the net after round 1 as a distilled explorer, with one of
two changes:

- ``--tail-steps N``: the uniform average of the weights over the last N gradient steps of each
  round's fit (is a draw's net a noisy point of the constant-rate fit?);
- ``--fit-seed S``: the fits' randomness drawn from seed S instead of the run's (how much of the
  spread is the fit's, on the same states?).

With neither, the replay must give the run's own round-1 weights bit for bit, and so must the
last weights of a ``--tail-steps`` replay (both are checked). A proxy, not a recipe: the run's
round-1 states were collected by its own round-0 net, not by the replayed one.

Run from the repository root: ``python docs/refit_run.py RUN_DIR OUT.pt [--tail-steps N] [--fit-seed S]``.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import torch

from agents.acquisition import AcquisitionNet, save_model
from tactile_env.cells import CellGrid
from tactile_env.workspace import Workspace
from train.distill.collect import load_states
from train.distill.config import DistillConfig
from train.distill.fit import fit_round, new_fit
from train.distill.layout import model_path
from train.distill.run import read_config

#: The rounds of the runs this replays (round 0 cloning, round 1 DAgger).
ROUNDS = (0, 1)


def refit(run_dir: Path, tail_steps: int, fit_seed: int | None, torch_threads: int) -> AcquisitionNet:
    """The run's round-1 net refitted: its last weights, or (``tail_steps`` > 0) their average over each round's end.

    Args:
        run_dir: a finished two-round run folder.
        tail_steps: gradient steps averaged at the end of each round; 0 keeps the last weights.
        fit_seed: the seed of the fits' initial weights, split and batches; None: the run's.
        torch_threads: torch's threads (the run's own, for a bit-for-bit replay).

    Raises:
        ValueError: damaged shards, or a replay with the run's fit seed that does not give its weights.
    """
    config = read_config(run_dir)
    fit_config: DistillConfig = config if fit_seed is None else dataclasses.replace(config, seed=fit_seed)
    torch.set_num_threads(torch_threads)
    grid = CellGrid(Workspace(), config.n_cells)
    state = new_fit(fit_config)
    total = [torch.zeros_like(p) for p in state.net.parameters()]
    n_averaged = 0

    def add_weights() -> None:
        nonlocal n_averaged
        if tail_steps and state.step > fit_config.steps_of_round(state.round_index) - tail_steps:
            with torch.no_grad():
                for tensor, parameter in zip(total, state.net.parameters(), strict=True):
                    tensor.add_(parameter)
            n_averaged += 1

    for round_index in ROUNDS:
        # The shards carry the run's collection digest, so they are read with the run's own config.
        episodes = [(q, e) for q in range(round_index + 1) for e in range(config.episodes_per_round)]
        pool, damaged = load_states(config, run_dir, episodes)
        if damaged:
            raise ValueError(f"{run_dir}: {len(damaged)} damaged shards; resume the run first")
        for tensor in total:
            tensor.zero_()
        n_averaged = 0
        fit_round(state, pool, fit_config, round_index, grid, on_step=add_weights)
    if fit_seed is None or fit_seed == config.seed:
        recorded = torch.load(model_path(run_dir, ROUNDS[-1]), weights_only=True)
        if not all(torch.equal(recorded[name], value) for name, value in state.net.state_dict().items()):
            raise ValueError(f"{run_dir}: the replay does not give the run's round-{ROUNDS[-1]} weights")
    if not tail_steps:
        return state.net
    averaged = AcquisitionNet(**state.net.config)
    averaged.load_state_dict(state.net.state_dict())
    with torch.no_grad():
        for parameter, tensor in zip(averaged.parameters(), total, strict=True):
            parameter.copy_(tensor / n_averaged)
    return averaged.eval()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir", type=Path, help="a finished two-round run of python -m train --algo distill")
    parser.add_argument("out", type=Path, help="where to write the net (NAME.pt, with NAME.json)")
    parser.add_argument("--tail-steps", type=int, default=0, help="steps averaged at each round's end (0: none)")
    parser.add_argument("--fit-seed", type=int, default=None, help="the fits' seed (default: the run's)")
    parser.add_argument("--torch-threads", type=int, default=2, help="torch's threads (the run's own, for a replay)")
    args = parser.parse_args()
    config = read_config(args.run_dir)
    shortest = min(config.steps_of_round(r) for r in ROUNDS)
    if not 0 <= args.tail_steps <= shortest:
        parser.error(f"--tail-steps must be in [0, {shortest}] (the shortest round's steps), got {args.tail_steps}")
    if args.fit_seed is not None and args.fit_seed < 0:
        parser.error(f"--fit-seed must be a non-negative integer, got {args.fit_seed}")
    net = refit(args.run_dir, args.tail_steps, args.fit_seed, args.torch_threads)
    save_model(
        net,
        CellGrid(Workspace(), config.n_cells),
        args.out,
        distance_scale_cells=config.distance_scale_cells,
        n_random_initial=config.n_random_initial,
        training={
            "experiment": "docs/refit_run.py",
            "run": str(args.run_dir),
            "tail_steps": args.tail_steps,
            "fit_seed": config.seed if args.fit_seed is None else args.fit_seed,
            "config": config.to_dict(),
        },
    )
    print(f"wrote {args.out}: {args.run_dir} refitted (tail steps {args.tail_steps}, fit seed {args.fit_seed})")


if __name__ == "__main__":
    main()
