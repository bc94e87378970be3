"""Refit a two-round distillation run on its own shards, keeping the average of the last weights.

An experiment on the draw-to-draw spread of the distilled explorer (README, "Learned explorers"):
is a draw's net a noisy point of a constant-rate fit, which averaging the weights over the end of
each round's fit would steady? This replays the run's two fits exactly (the same initial weights,
batches and flips, from the run's config and its shards; the final weights are checked against the
run's ``models/round01.pt``) and also keeps the uniform average of the weights over the last
``--tail-steps`` gradient steps of each round, then writes that average after round 1 as a
distilled explorer. A proxy, not a recipe: the run's round-1 states were collected by its own
round-0 net, not by an averaged one.

Run from the repository root: ``python docs/tail_average_refit.py RUN_DIR OUT.pt [--tail-steps N]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from agents.acquisition import AcquisitionNet, save_model
from tactile_env.cells import CellGrid
from tactile_env.workspace import Workspace
from train.distill.collect import load_states
from train.distill.fit import fit_round, new_fit
from train.distill.layout import model_path
from train.distill.run import read_config

#: The rounds of the runs this replays (round 0 cloning, round 1 DAgger).
ROUNDS = (0, 1)


def refit_with_tail_average(
    run_dir: Path, tail_steps: int, torch_threads: int
) -> tuple[AcquisitionNet, AcquisitionNet]:
    """The run's round-1 net, refitted, and the average of its weights over each round's last ``tail_steps``.

    Raises:
        ValueError: the run has damaged shards, or its fit does not replay to its own round-1 weights.
    """
    config = read_config(run_dir)
    torch.set_num_threads(torch_threads)
    grid = CellGrid(Workspace(), config.n_cells)
    state = new_fit(config)
    total = [torch.zeros_like(p) for p in state.net.parameters()]
    n_averaged = 0
    for round_index in ROUNDS:
        episodes = [(q, e) for q in range(round_index + 1) for e in range(config.episodes_per_round)]
        pool, damaged = load_states(config, run_dir, episodes)
        if damaged:
            raise ValueError(f"{run_dir}: {len(damaged)} damaged shards; resume the run first")
        n_steps = config.steps_of_round(round_index)
        for tensor in total:
            tensor.zero_()
        n_averaged = 0

        def add_weights(n_steps: int = n_steps) -> None:
            nonlocal n_averaged
            if state.step > n_steps - tail_steps:
                with torch.no_grad():
                    for tensor, parameter in zip(total, state.net.parameters(), strict=True):
                        tensor.add_(parameter)
                n_averaged += 1

        fit_round(state, pool, config, round_index, grid, on_step=add_weights)
    recorded = torch.load(model_path(run_dir, ROUNDS[-1]), weights_only=True)
    if not all(torch.equal(recorded[name], value) for name, value in state.net.state_dict().items()):
        raise ValueError(f"{run_dir}: the refit does not give the run's round-{ROUNDS[-1]} weights")
    averaged = AcquisitionNet(**state.net.config)
    averaged.load_state_dict(state.net.state_dict())
    with torch.no_grad():
        for parameter, tensor in zip(averaged.parameters(), total, strict=True):
            parameter.copy_(tensor / n_averaged)
    return state.net, averaged.eval()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir", type=Path, help="a finished two-round run of python -m train --algo distill")
    parser.add_argument("out", type=Path, help="where to write the averaged net (NAME.pt, with NAME.json)")
    parser.add_argument("--tail-steps", type=int, default=1000, help="gradient steps averaged at the end of each round")
    parser.add_argument("--torch-threads", type=int, default=2, help="torch's threads (the run's own, for a replay)")
    args = parser.parse_args()
    if args.tail_steps < 1:
        parser.error(f"--tail-steps must be at least 1, got {args.tail_steps}")
    config = read_config(args.run_dir)
    shortest = min(config.steps_of_round(r) for r in ROUNDS)
    if args.tail_steps > shortest:
        parser.error(f"--tail-steps must be at most the shortest round's {shortest} steps, got {args.tail_steps}")
    _, averaged = refit_with_tail_average(args.run_dir, args.tail_steps, args.torch_threads)
    save_model(
        averaged,
        CellGrid(Workspace(), config.n_cells),
        args.out,
        distance_scale_cells=config.distance_scale_cells,
        n_random_initial=config.n_random_initial,
        training={
            "experiment": "docs/tail_average_refit.py",
            "run": str(args.run_dir),
            "tail_steps": args.tail_steps,
            "config": config.to_dict(),
        },
    )
    print(
        f"wrote {args.out}: {args.run_dir}'s round-1 weights, averaged over each round's last {args.tail_steps} steps"
    )


if __name__ == "__main__":
    main()
