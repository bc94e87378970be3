"""A draw that chooses among several fits of each round's states: the experiment, from a finished run.

Experiments on the draw-to-draw spread of the distilled explorer (docs/learned_explorer_experiments.md).
Section 11 of ``docs/make_explorer_experiments.sh`` found that refits of one draw's states with
other fit seeds spread about as widely as whole draws. This tries the recipe that suggests: in
every round, fit ``K`` candidates on the same states, from the same start, with ``K`` fit seeds
(the initial weights of round 0, the held-out split, the batches and the flips), score each on the
run's own validation episodes (``validation_objects`` x ``validation_runs``, as the run scores its
rounds), keep the lowest, and collect the next round with it. At the end the kept round of the
lower score ships, as the run picks its round.

It starts from a finished two-round run of ``python -m train --algo distill`` (seed s) and reuses
what the run already made, so that candidate 0 is the run itself:

- candidate 0 of a round has fit seed s, the run's own. In round 0 it is the run's round 0 (its
  checkpoint and its validation rows); in round 1, when round 0 kept candidate 0, it is the run's
  round 1 (the states then are the run's own);
- candidate c >= 1 has fit seed ``FIT_SEED_BASE + 100 s + c``;
- when round 0 keeps a candidate other than 0, round 1's episodes are collected again (the run's
  episodes, the student the kept candidate) into ``OUT/shards/round01``.

Each candidate's model goes to ``OUT/models/round<RR>_fit<C>.pt``, its fit seed, validation rows,
score and times to ``OUT/candidates.json``, the net shipped to ``OUT/policy.pt``; a rerun skips the
candidates and shards already there. Run from the repository root:
``python docs/fit_candidates.py RUN_DIR OUT_DIR [--candidates K] [--n-jobs 2] [--torch-threads 2]``.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from agents.acquisition import save_model
from tactile_env.cells import CellGrid
from tactile_env.workspace import Workspace
from train.distill.collect import collect, load_states
from train.distill.config import DistillConfig
from train.distill.evaluate import VALIDATION, evaluate, selection_score
from train.distill.fit import FitState, fit_round, load_checkpoint, new_fit, save_checkpoint
from train.distill.layout import checkpoint_path, model_path, shard_path
from train.distill.run import copy_file, read_config, write_json

#: The rounds of the runs this starts from (round 0 cloning, round 1 DAgger).
ROUNDS = (0, 1)
#: Fit seeds of candidates c >= 1 of a run of seed s: FIT_SEED_BASE + 100 s + c (none of the runs' seeds).
FIT_SEED_BASE = 10_000
RECORD_FILE = "candidates.json"


def fit_seed(run_seed: int, candidate: int) -> int:
    """The fit seed of a candidate (module docstring)."""
    return run_seed if candidate == 0 else FIT_SEED_BASE + 100 * run_seed + candidate


def _copy_state(state: FitState, config: DistillConfig) -> FitState:
    """An independent copy of a fit's state (net and Adam), to start a candidate from."""
    fresh = new_fit(config)
    fresh.net.load_state_dict(copy.deepcopy(state.net.state_dict()))
    fresh.optimizer.load_state_dict(copy.deepcopy(state.optimizer.state_dict()))
    fresh.round_index, fresh.step, fresh.losses = state.round_index, state.step, list(state.losses)
    return fresh


class Experiment:
    """The candidates of one run (module docstring)."""

    def __init__(self, run_dir: Path, out_dir: Path, n_candidates: int, n_jobs: int) -> None:
        self.run_dir, self.out_dir = run_dir, out_dir
        self.config = read_config(run_dir)
        if self.config.rounds != len(ROUNDS):
            raise ValueError(f"{run_dir} has {self.config.rounds} rounds; this replays runs of {len(ROUNDS)}")
        # The candidates are scored on the validation episodes only: the held-out sets play no part.
        self.scoring_config = dataclasses.replace(self.config, eval_objects=(), eval_runs=0)
        self.n_candidates, self.n_jobs = n_candidates, n_jobs
        self.grid = CellGrid(Workspace(), self.config.n_cells)
        path = out_dir / RECORD_FILE
        self.record: dict[str, Any] = json.loads(path.read_text()) if path.is_file() else {"run": str(run_dir)}
        run_rows = json.loads((run_dir / "evaluations.json").read_text())["rows"]
        self.run_rows = {r: [x for x in run_rows if x["round"] == r and x["set"] == VALIDATION] for r in ROUNDS}

    def save(self) -> None:
        write_json(self.out_dir / RECORD_FILE, self.record)

    def candidate_path(self, round_index: int, candidate: int) -> Path:
        return self.out_dir / "models" / f"round{round_index:02d}_fit{candidate}.pt"

    def pool(self, round_index: int, round0_kept: int) -> dict[str, Any]:
        """The states of rounds 0..round_index: the run's, or round 1's collected again for another student."""
        episodes = range(self.config.episodes_per_round)
        parts = []
        for q in range(round_index + 1):
            source = self.run_dir if q == 0 or round0_kept == 0 else self.out_dir
            states, damaged = load_states(self.config, source, [(q, e) for e in episodes])
            if damaged:
                raise ValueError(f"{source}: {len(damaged)} damaged shards of round {q}")
            parts.append(states)
        return {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}

    def collect_round1(self, student: Path) -> None:
        """Round 1's episodes into ``OUT/shards/round01``, the student ``student`` (skips those there).

        Raises:
            ValueError: the shards there were collected with another student (a rerun with another
                ``--candidates`` that keeps another round-0 fit); use another folder.
        """
        if self.record.setdefault("round1_student", student.name) != student.name:
            raise ValueError(
                f"{self.out_dir}: round 1 was collected with {self.record['round1_student']}, not {student.name}"
            )
        self.save()
        copy_file(student, model_path(self.out_dir, 0))
        copy_file(student.with_suffix(".json"), model_path(self.out_dir, 0).with_suffix(".json"))
        missing = [
            (1, e) for e in range(self.config.episodes_per_round) if not shard_path(self.out_dir, 1, e).is_file()
        ]
        started = time.perf_counter()
        for _ in collect(self.config, self.out_dir, missing, self.n_jobs):
            pass
        if missing:
            self.record["round1_collect_wall_s"] = time.perf_counter() - started
            self.save()

    def candidate(
        self, round_index: int, c: int, start: FitState | None, round0_kept: int
    ) -> tuple[FitState, dict[str, Any]]:
        """Candidate ``c`` of a round: its fit's state and its entry (fit seed, score, rows, times)."""
        key = f"round{round_index}_fit{c}"
        entries = self.record.setdefault("candidates", {})
        config = dataclasses.replace(self.config, seed=fit_seed(self.config.seed, c))
        n_steps = self.config.steps_of_round(round_index)
        own = c == 0 and (round_index == 0 or round0_kept == 0)
        end_checkpoint = self.out_dir / "checkpoints" / f"{key}.pt"
        if own:
            state = load_checkpoint(checkpoint_path(self.run_dir, round_index, n_steps), self.config)
        elif end_checkpoint.is_file():
            state = load_checkpoint(end_checkpoint, config)
        else:
            state = new_fit(config) if start is None else _copy_state(start, config)
            started = time.perf_counter()
            fit_round(state, self.pool(round_index, round0_kept), config, round_index, self.grid)
            entries[key] = {"fit_wall_s": time.perf_counter() - started}
            save_checkpoint(end_checkpoint, state)
        entry = entries.setdefault(key, {})
        if "score_mm" not in entry:
            model = self.candidate_path(round_index, c)
            if own:
                copy_file(model_path(self.run_dir, round_index), model)
                copy_file(model_path(self.run_dir, round_index).with_suffix(".json"), model.with_suffix(".json"))
                rows = self.run_rows[round_index]
            else:
                save_model(
                    state.net,
                    self.grid,
                    model,
                    distance_scale_cells=self.config.distance_scale_cells,
                    n_random_initial=self.config.n_random_initial,
                    training={"experiment": "docs/fit_candidates.py", "run": str(self.run_dir), "round": round_index,
                              "fit_seed": config.seed, "config": self.config.to_dict()},
                )  # fmt: skip
                started = time.perf_counter()
                rows = list(evaluate(model, self.scoring_config, round_index, self.n_jobs))
                entry["evaluate_wall_s"] = time.perf_counter() - started
            entry.update(
                fit_seed=config.seed,
                reused_from_run=own,
                score_mm=selection_score(rows, self.config),
                rows=sorted(rows, key=lambda x: (x["object"], x["run"])),
            )
            self.save()
        print(f"round {round_index} candidate {c} (fit seed {config.seed}): {entry['score_mm']:.3f} mm", flush=True)
        return state, entry

    def run(self) -> Path:
        kept: dict[int, tuple[int, FitState, float]] = {}
        for round_index in ROUNDS:
            start = None if round_index == 0 else kept[0][1]
            round0_kept = kept[0][0] if round_index else 0
            if round_index == 1 and round0_kept != 0:
                self.collect_round1(self.candidate_path(0, round0_kept))
            scored = [self.candidate(round_index, c, start, round0_kept) for c in range(self.n_candidates)]
            best = min(range(self.n_candidates), key=lambda c: scored[c][1]["score_mm"])
            kept[round_index] = (best, scored[best][0], scored[best][1]["score_mm"])
        shipped = min(ROUNDS, key=lambda r: kept[r][2])
        source = self.candidate_path(shipped, kept[shipped][0])
        target = self.out_dir / "policy.pt"
        for suffix in (".pt", ".json"):
            copy_file(source.with_suffix(suffix), target.with_suffix(suffix))
        self.record.update(
            kept={str(r): kept[r][0] for r in ROUNDS},
            shipped_round=shipped,
            shipped=str(source),
            n_candidates=self.n_candidates,
        )
        self.save()
        print(f"shipped {source} ({kept[shipped][2]:.3f} mm on the run's own validation)", flush=True)
        return target


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir", type=Path, help="a finished two-round run of python -m train --algo distill")
    parser.add_argument("out_dir", type=Path, help="the experiment's folder (a rerun continues it)")
    parser.add_argument("--candidates", type=int, default=2, help="fits per round (at least 2)")
    parser.add_argument("--n-jobs", type=int, default=2, help="joblib workers for collection and scoring")
    parser.add_argument("--torch-threads", type=int, default=2, help="torch's threads for the fits")
    args = parser.parse_args()
    if args.candidates < 2:
        parser.error(f"--candidates must be at least 2, got {args.candidates}")
    torch.set_num_threads(args.torch_threads)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    Experiment(args.run_dir, args.out_dir, args.candidates, args.n_jobs).run()


if __name__ == "__main__":
    main()
