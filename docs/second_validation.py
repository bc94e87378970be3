"""Do the draws' validation scores agree with other train-family shapes? The figures of section 12.

The distilled draws of ``train/hyperparams/distill_more_data.yml`` are chosen on the validation
shapes (``random:1000-1009``, 4 runs: ``docs/explorer_more_data/validation.csv.gz``). Section 12 of
``docs/make_explorer_experiments.sh`` scored the draws of seeds 0 to 7 on other train-family
shapes, never trained or chosen on (``random:1010-1029``, 2 runs:
``docs/explorer_more_data/fit_candidates/second_validation.csv.gz``). This prints, for the draws
on both: each draw's score on both sets (the mean RMSE at 25/50/100/150 contacts [mm], as
``docs/selection_score.py`` computes it), the Spearman rank correlation between the two, how many
pairs the two sets pick the same draw of, and the mean second-set score of the draw the
validation picks, over all pairs and all triples (what ``python -m train.best_of_seeds`` would
ship). Run from the repository root: ``python docs/second_validation.py``.
"""

from __future__ import annotations

import itertools
import re
import sys
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

sys.path.insert(0, str(Path(__file__).resolve().parent))
from seed_pairs import SELECTION_CONTACTS, _rmse_by_agent  # a sibling script, found by the path above

DRAWS = Path("docs/explorer_more_data")
AGENT = re.compile(r"learned:docs/explorer_more_data/seed(\d+)_distilled\.pt")


def scores(path: Path) -> dict[int, float]:
    """Seed -> the draw's mean RMSE over the report counts and the episodes [mm], from a results file."""
    found = {}
    for agent, by_count in _rmse_by_agent(path, SELECTION_CONTACTS).items():
        match = AGENT.fullmatch(agent)
        if match is None:
            continue
        episodes = sorted(by_count[SELECTION_CONTACTS[0]])
        if any(sorted(by_count[c]) != episodes for c in SELECTION_CONTACTS):
            raise SystemExit(f"{path}: {agent} lacks a row at some count of {SELECTION_CONTACTS}")
        found[int(match.group(1))] = float(np.mean([[by_count[c][e] for c in SELECTION_CONTACTS] for e in episodes]))
    return found


def main() -> None:
    validation = scores(DRAWS / "validation.csv.gz")
    second = scores(DRAWS / "fit_candidates" / "second_validation.csv.gz")
    seeds = sorted(set(validation) & set(second))
    if len(seeds) < 3:
        raise SystemExit(f"need at least 3 draws scored on both sets, found seeds {seeds}")
    print("seed | validation (random:1000-1009 x 4) [mm] | random:1010-1029 x 2 [mm]")
    for seed in seeds:
        print(f"{seed} | {validation[seed]:.3f} | {second[seed]:.3f}")
    rho = spearmanr([validation[s] for s in seeds], [second[s] for s in seeds]).statistic
    print(f"Spearman rank correlation over {len(seeds)} draws: {rho:.2f}")
    pairs = list(itertools.combinations(seeds, 2))
    disagree = [p for p in pairs if min(p, key=validation.__getitem__) != min(p, key=second.__getitem__)]
    gaps = [max(abs(validation[a] - validation[b]), abs(second[a] - second[b])) for a, b in disagree]
    print(
        f"the two sets pick the same draw in {len(pairs) - len(disagree)} of {len(pairs)} pairs; "
        f"the others {disagree}, within {max(gaps, default=0.0):.3f} mm of each other on both sets"
    )
    for size in (2, 3):
        groups = list(itertools.combinations(seeds, size))
        picked = [second[min(g, key=validation.__getitem__)] for g in groups]
        print(f"the validation's pick of {size}: {np.mean(picked):.3f} mm on random:1010-1029, mean over {len(groups)}")


if __name__ == "__main__":
    main()
