"""How often the better of two draws, chosen on validation, beats gpc on the held-out sets.

``python -m train.best_of_seeds --seeds 0 1`` distils two draws of
``train/hyperparams/distill_more_data.yml`` and ships the one of the lower validation score
(``make explorer-fast`` takes three, seeds 0 to 2). This
reads the draws already made (``docs/explorer_more_data/``: ``validation.csv.gz`` on the
validation shapes, ``<set>.csv.gz`` on each held-out set) and ``gpc``'s runs on the same episodes
(``docs/finetuned_<set>/results.csv.gz``), and prints:

- per draw: its validation score (the mean RMSE at 25/50/100/150 contacts, as
  ``docs/selection_score.py`` and ``train.best_of_seeds`` compute it) and its mean RMSE at 50 and
  150 contacts on every set, and whether it beats gpc, which here means the issue's goal: a mean
  RMSE below gpc's at 50 and at 150 contacts on every set;
- for the disjoint pairs (0, 1), (2, 3), ..., for every pair and for every triple: how often the
  draw the validation score picks (a tie: the first seed) beats gpc.

The held-out sets are read after the choice, never for it. Run:
``python docs/seed_pairs.py [--dir docs/explorer_more_data] [--sets paper_objects test_family unseen_meshes]``.
"""

from __future__ import annotations

import argparse
import csv
import gzip
import itertools
import re
from collections import defaultdict
from pathlib import Path

import numpy as np

SELECTION_CONTACTS = (25, 50, 100, 150)
REPORT_CONTACTS = (50, 150)
AGENT = re.compile(r"learned:.*/seed(\d+)_distilled\.pt")


def _rmse_by_agent(path: Path, contacts: tuple[int, ...]) -> dict[str, dict[int, dict[tuple[str, str], float]]]:
    """agent -> contact count -> (object, run) -> RMSE [mm], from a benchmark's results.csv(.gz)."""
    table: dict[str, dict[int, dict[tuple[str, str], float]]] = defaultdict(lambda: defaultdict(dict))
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt", newline="") as stream:
        for row in csv.DictReader(stream):
            step = int(row["step"])
            if step in contacts:
                table[row["agent"]][step][(row["object"], row["run"])] = float(row["rmse_mm"])
    return table


def _seed_of(agent: str) -> int | None:
    match = AGENT.fullmatch(agent)
    return int(match.group(1)) if match else None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dir", type=Path, default=Path("docs/explorer_more_data"), help="the draws' folder")
    parser.add_argument("--sets", nargs="+", default=["paper_objects", "test_family", "unseen_meshes"])
    args = parser.parse_args()

    validation: dict[int, float] = {}
    for agent, by_count in _rmse_by_agent(args.dir / "validation.csv.gz", SELECTION_CONTACTS).items():
        seed = _seed_of(agent)
        if seed is None:
            continue
        episodes = sorted(by_count[SELECTION_CONTACTS[0]])
        if any(sorted(by_count[c]) != episodes for c in SELECTION_CONTACTS):
            raise SystemExit(f"{agent}: the validation episodes lack a row at some count of {SELECTION_CONTACTS}")
        validation[seed] = float(np.mean([[by_count[c][e] for c in SELECTION_CONTACTS] for e in episodes]))

    means: dict[int, dict[str, tuple[float, ...]]] = defaultdict(dict)
    gpc: dict[str, tuple[float, ...]] = {}
    for set_name in args.sets:
        draws = _rmse_by_agent(args.dir / f"{set_name}.csv.gz", REPORT_CONTACTS)
        reference = _rmse_by_agent(Path(f"docs/finetuned_{set_name}/results.csv.gz"), REPORT_CONTACTS)["gpc"]
        for agent, by_count in draws.items():
            seed = _seed_of(agent)
            if seed is None:
                continue
            for c in REPORT_CONTACTS:
                if set(by_count[c]) != set(reference[c]):
                    raise SystemExit(f"{agent} on {set_name}: its episodes differ from gpc's at {c} contacts")
            means[seed][set_name] = tuple(float(np.mean(list(by_count[c].values()))) for c in REPORT_CONTACTS)
        gpc[set_name] = tuple(float(np.mean(list(reference[c].values()))) for c in REPORT_CONTACTS)

    seeds = sorted(s for s in validation if len(means[s]) == len(args.sets))
    missing = sorted(set(validation) - set(seeds))
    if missing:
        print(f"left out (not on every held-out set): seeds {missing}")

    def beats(seed: int) -> bool:
        return all(m < g for s in args.sets for m, g in zip(means[seed][s], gpc[s], strict=True))

    header = " | ".join(f"{s} @{'/@'.join(map(str, REPORT_CONTACTS))}" for s in args.sets)
    print(f"draw | validation [mm] | {header} | beats gpc")
    print(f"gpc | - | {' | '.join('/'.join(f'{v:.2f}' for v in gpc[s]) for s in args.sets)} | -")
    for seed in seeds:
        cells = " | ".join("/".join(f"{v:.2f}" for v in means[seed][s]) for s in args.sets)
        print(f"seed {seed} | {validation[seed]:.3f} | {cells} | {'yes' if beats(seed) else 'no'}")

    def pick(group: tuple[int, ...]) -> int:
        return min(group, key=lambda s: (validation[s], group.index(s)))

    disjoint = [tuple(seeds[k : k + 2]) for k in range(0, len(seeds) - 1, 2)]
    for name, groups, listed in (
        ("disjoint pairs", disjoint, True),
        ("all pairs", list(itertools.combinations(seeds, 2)), True),
        ("all triples", list(itertools.combinations(seeds, 3)), False),
    ):
        good = [group for group in groups if beats(pick(group))]
        picks = " (" + ", ".join(f"{group} -> {pick(group)}" for group in groups) + ")" if listed else ""
        print(f"{name}: the pick beats gpc in {len(good)} of {len(groups)}{picks}")
    single = [s for s in seeds if beats(s)]
    print(f"single draws: {len(single)} of {len(seeds)} beat gpc")


if __name__ == "__main__":
    main()
