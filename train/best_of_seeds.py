"""The best of several distillation draws: ``python -m train.best_of_seeds --seeds 0 1 --out DIR``.

Why: a distillation's explorer depends on its draw (its seed) more than on most of its
settings. Ten draws of ``train/hyperparams/distill_more_data.yml`` scored 1.147 to 1.503 mm on
the validation shapes (gpc 1.323), and five of them beat gpc at 50 and 150 contacts on every
held-out set; the better of two by this module's choice did in 35 of the 45 pairs, the best of
three in 110 of the 120 triples (README,
"Learned explorers"; ``docs/seed_pairs.py``). Choosing among draws on the validation shapes
is the same model selection a run already makes among its rounds (:mod:`train.distill.evaluate`);
the held-out sets are never read for it.

What it does, in ``DIR``:

1. one distillation per seed, ``DIR/seed<S>``, the run folder ``python -m train --algo distill
   --seed S`` makes, one seed after another; a folder that already holds a run of the same config
   is resumed (a finished one costs seconds), one of another config is refused;
2. each run's ``policy.pt`` played on its config's validation shapes, ``validation_runs`` episodes
   each: the benchmark's episodes, so ``tactile-explore benchmark --objects random:1000-1009
   --runs 4`` gives the same RMSE for the same net. The score is
   :func:`train.distill.evaluate.selection_score`, the mean RMSE at 25/50/100/150 contacts [mm];
3. the policy of the lowest score (a tie: the seed given first) copied to ``DIR/policy.pt`` and
   ``.json``, what ``learned:DIR/policy.pt`` plays. ``DIR/selection.json`` records every seed's
   score, its policy's SHA-256 and the seed chosen; ``DIR/selection.csv`` holds the episodes. A
   seed's score is reused from ``selection.json`` while its policy's hash and the episodes match,
   so running the same command again after an interruption redoes only what is missing.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import hashlib
import io
import json
import math
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tqdm import tqdm

from tactile_env.disk_cache import write_atomically
from tactile_env.objects import expand_object_specs
from tactile_env.validation import integer_argument
from train.cli import object_list
from train.config import DEFAULT_EVAL_OBJECTS
from train.distill import layout
from train.distill.config import DistillConfig, resolve
from train.distill.evaluate import csv_columns, evaluate, selection_score
from train.distill.run import DistillInterruptedError, copy_file, distill, read_config, write_json

SELECTION_JSON = "selection.json"
SELECTION_CSV = "selection.csv"
#: Episodes per validation shape unless ``--validation-runs`` says otherwise: the four of every
#: choice the README reports (``docs/make_explorer_experiments.sh``).
DEFAULT_VALIDATION_RUNS = 4
#: The config field a seed's folder may differ in from the command's: the file's path is only
#: where the settings were read from (the same file may be named by another path).
_ALLOWED_DIFFERENCES = frozenset({"config_file"})


def seed_dir(out_dir: str | Path, seed: int) -> Path:
    """The distillation run of one seed: ``DIR/seed<S>``."""
    return Path(out_dir) / f"seed{seed}"


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _read_selection(out_dir: Path) -> dict[str, Any]:
    """The scores recorded so far, by seed (a missing or unreadable file: none, all are scored again)."""
    try:
        data = json.loads((out_dir / SELECTION_JSON).read_text())
    except (FileNotFoundError, ValueError):
        return {}
    seeds = data.get("seeds") if isinstance(data, dict) else None
    return seeds if isinstance(seeds, dict) else {}


def check_seeds(seeds: Sequence[int]) -> tuple[int, ...]:
    """The seeds as given, checked: at least one, each a non-negative integer, none repeated.

    Raises:
        ValueError: the message says which rule a seed breaks.
    """
    if not seeds:
        raise ValueError("give at least one seed")
    bad = [s for s in seeds if isinstance(s, bool) or not isinstance(s, int) or s < 0]
    if bad:
        raise ValueError(f"seeds must be non-negative integers, got {bad}")
    repeated = sorted({s for s in seeds if list(seeds).count(s) > 1})
    if repeated:
        raise ValueError(f"each seed may be given once; repeated: {repeated}")
    return tuple(seeds)


def _run_of_seed(config: DistillConfig, out_dir: Path, n_jobs: int, progress_bar: bool) -> Path:
    """Distil ``config`` (its seed) into its folder, resuming a run found there; returns its ``policy.pt``.

    Raises:
        ValueError: the folder holds a run of another config (the differing fields are named).
        DistillInterruptedError: SIGINT or SIGTERM, after what was finished is saved.
    """
    folder = seed_dir(out_dir, config.seed)
    resume = (folder / layout.CONFIG_FILE).is_file()
    if resume:
        stored = read_config(folder).to_dict()
        wanted = config.to_dict()
        differing = sorted(
            k for k in wanted.keys() | stored.keys() if stored.get(k) != wanted.get(k) and k not in _ALLOWED_DIFFERENCES
        )
        if differing:
            raise ValueError(
                f"{folder} holds a run of another config (it differs in {', '.join(differing)}); "
                "give the same --config and --torch-threads as before, or another --out"
            )
        config = DistillConfig.from_dict(stored)
    return distill(config, folder, resume=resume, n_jobs=n_jobs, progress_bar=progress_bar)


def _validation_rows(
    policy: Path, config: DistillConfig, validation_runs: int, n_jobs: int, progress_bar: bool
) -> list[dict[str, Any]]:
    """The episodes of ``policy`` on the config's validation shapes, ``validation_runs`` each, by (object, run)."""
    scoring = dataclasses.replace(config, validation_runs=validation_runs, eval_objects=())
    n = len(scoring.validation_objects) * validation_runs
    rows = []
    with tqdm(total=n, desc=f"seed {config.seed}: validation", disable=not progress_bar) as bar:
        for row in evaluate(policy, scoring, round_index=-1, n_jobs=n_jobs):
            rows.append({key: value for key, value in row.items() if key != "round"})
            bar.update()
    order = {spec: k for k, spec in enumerate(scoring.validation_objects)}
    return sorted(rows, key=lambda row: (order[row["object"]], row["run"]))


def _recorded_score(
    entry: Any, digest: str, episodes: dict[str, Any], config: DistillConfig
) -> tuple[list[dict[str, Any]] | None, float]:
    """A seed's rows and score from ``selection.json``, if made for this policy and these episodes.

    The file is read as untrusted: an entry of another policy or other episodes, or one whose
    rows do not give a score, is (None, NaN), and the seed is scored again.
    """
    if not isinstance(entry, dict) or entry.get("policy_sha256") != digest or entry.get("episodes") != episodes:
        return None, float("nan")
    rows = entry.get("rows")
    expected = len(episodes["validation_objects"]) * episodes["validation_runs"]
    if not isinstance(rows, list) or len(rows) != expected or not all(isinstance(row, dict) for row in rows):
        return None, float("nan")
    try:
        score = selection_score(rows, config)
    except (KeyError, TypeError, ValueError):
        return None, float("nan")
    return (rows, score) if math.isfinite(score) else (None, float("nan"))


def best_of_seeds(
    config: DistillConfig,
    seeds: Sequence[int],
    out_dir: str | Path,
    *,
    validation_runs: int = DEFAULT_VALIDATION_RUNS,
    n_jobs: int = 1,
    progress_bar: bool = True,
) -> tuple[int, dict[int, float]]:
    """Distil ``config`` once per seed, score each on the validation shapes, ship the best (module docstring).

    Args:
        config: the runs' config; its own seed is replaced by each of ``seeds``.
        seeds: the draws, distinct non-negative integers; a tie goes to the one given first.
        out_dir: the folder of the runs (``seed<S>/``), the selection files and the shipped policy.
        validation_runs: episodes per validation shape (at least 1).
        n_jobs: joblib workers of each run's collection and evaluation, and of the scoring.
        progress_bar: tqdm bars.

    Returns:
        The seed chosen, and every seed's validation score [mm].

    Raises:
        ValueError: bad seeds or runs, a config without validation shapes, or a seed's folder that
            holds a run of another config.
        DistillInterruptedError: SIGINT or SIGTERM during a run, after what was finished is saved.
    """
    seeds = check_seeds(seeds)
    if isinstance(validation_runs, bool) or not isinstance(validation_runs, int) or validation_runs < 1:
        raise ValueError(f"validation_runs must be an integer >= 1, got {validation_runs!r}")
    if not config.validation_objects:
        raise ValueError("the config has no validation_objects: the draws are chosen on them, so it needs some")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    recorded = _read_selection(out_dir)
    entries: dict[str, Any] = {}
    rows: list[dict[str, Any]] = []
    episodes = {"validation_objects": list(config.validation_objects), "validation_runs": validation_runs}
    for k, seed in enumerate(seeds):
        seed_config = dataclasses.replace(config, seed=seed)
        if progress_bar:
            tqdm.write(f"seed {seed} ({k + 1} of {len(seeds)}): {seed_dir(out_dir, seed)}")
        policy = _run_of_seed(seed_config, out_dir, n_jobs, progress_bar)
        digest = _sha256(policy)
        seed_rows, score = _recorded_score(recorded.get(str(seed)), digest, episodes, seed_config)
        if seed_rows is None:
            seed_rows = _validation_rows(policy, seed_config, validation_runs, n_jobs, progress_bar)
            score = selection_score(seed_rows, seed_config)
        entries[str(seed)] = {
            "run": str(seed_dir(out_dir, seed)),
            "policy_sha256": digest,
            "episodes": episodes,
            "validation_score_mm": score,
            "rows": seed_rows,
        }
        # written after every seed: an interrupted command keeps the scores already made
        write_json(out_dir / SELECTION_JSON, {"seeds": {**recorded, **entries}, "selected_seed": None})
        rows += [{"distill_seed": seed, **row} for row in seed_rows]
    scores = {seed: float(entries[str(seed)]["validation_score_mm"]) for seed in seeds}
    chosen = min(seeds, key=lambda seed: (scores[seed], seeds.index(seed)))
    source = seed_dir(out_dir, chosen) / layout.FINAL_POLICY
    for suffix in (".pt", ".json"):
        copy_file(source.with_suffix(suffix), (out_dir / layout.FINAL_POLICY).with_suffix(suffix))
    _write_csv(out_dir / SELECTION_CSV, rows, config)
    write_json(
        out_dir / SELECTION_JSON,
        {
            "seeds": entries,
            "selected_seed": chosen,
            "policy": str(out_dir / layout.FINAL_POLICY),
            "score": "the mean RMSE at the report contact counts over the validation episodes [mm]",
        },
    )
    return chosen, scores


def _write_csv(path: Path, rows: Sequence[dict[str, Any]], config: DistillConfig) -> None:
    columns = ["distill_seed", *(c for c in csv_columns(config) if c != "round")]
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=columns, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    payload = text.getvalue().encode()
    write_atomically(path, lambda stream: stream.write(payload))


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m train.best_of_seeds",
        description="Distil one explorer per seed (python -m train --algo distill), score each on the config's "
        "validation shapes, and ship the best as OUT/policy.pt.",
        epilog="Example: python -m train.best_of_seeds --config train/hyperparams/distill_more_data.yml "
        "--seeds 0 1 2 --n-jobs 2 --torch-threads 2 --out runs/distill_fast. Run the same command again to "
        "continue after an interruption.",
    )
    p.add_argument(
        "--seeds",
        nargs="+",
        type=integer_argument(minimum=0),
        required=True,
        help="the draws, distinct non-negative integers (a tie goes to the one given first)",
    )
    p.add_argument("--out", required=True, help="the folder of the runs (OUT/seed<S>), the selection and the policy")
    p.add_argument("--config", help="the distill hyperparameter YAML (default train/hyperparams/distill.yml)")
    p.add_argument(
        "--validation-runs",
        type=integer_argument(minimum=1),
        default=DEFAULT_VALIDATION_RUNS,
        help=f"episodes per validation shape of the choice (default {DEFAULT_VALIDATION_RUNS})",
    )
    p.add_argument(
        "--eval-objects",
        type=object_list,
        default=",".join(DEFAULT_EVAL_OBJECTS),
        help="held-out objects each run reports after every round, never chosen on (default: random-test:0-4 "
        "and the six paper objects)",
    )
    p.add_argument(
        "--n-jobs", type=integer_argument(minimum=1), default=1, help="joblib workers (default 1; results do not "
        "depend on it)",
    )  # fmt: skip
    p.add_argument(
        "--torch-threads",
        type=integer_argument(minimum=1),
        default=1,
        help="torch threads of each run's fit (default 1; the weights depend on it)",
    )
    p.add_argument("--no-progress-bar", action="store_true", help="no progress bars (logs, CI)")
    return p


def main(argv: Sequence[str] | None = None) -> None:
    """The command line; SIGINT or SIGTERM during a run exits with 130 or 143 after saving."""
    p = _parser()
    args = p.parse_args(argv)
    try:
        seeds = check_seeds(args.seeds)
        config = resolve(
            config_file=args.config,
            eval_objects=tuple(expand_object_specs(args.eval_objects)),
            torch_threads=args.torch_threads,
        )
        chosen, scores = best_of_seeds(
            config,
            seeds,
            args.out,
            validation_runs=args.validation_runs,
            n_jobs=args.n_jobs,
            progress_bar=not args.no_progress_bar,
        )
    except (ValueError, FileNotFoundError) as error:
        p.error(str(error))
    except DistillInterruptedError as stopped:
        command = shlex.join(["python", "-m", "train.best_of_seeds", *(sys.argv[1:] if argv is None else argv)])
        print(f"stopped by {stopped.signal_name} during {stopped.stage}\ncontinue with: {command}", file=sys.stderr)
        sys.exit(stopped.exit_status)
    for seed in seeds:
        mark = "  <- shipped" if seed == chosen else ""
        print(f"seed {seed}: validation score {scores[seed]:.3f} mm{mark}")
    print(f"saved {Path(args.out) / layout.FINAL_POLICY} (seed {chosen}; play it with learned:{args.out}/policy.pt)")


if __name__ == "__main__":
    main()
