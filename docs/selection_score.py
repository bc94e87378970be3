"""The validation score the shipped explorer is chosen by: the mean RMSE at 25, 50, 100 and 150 contacts.

Reads the ``results.csv`` of ``tactile-explore benchmark`` runs on the validation shapes
(``random:1000-1009``, train-family shapes outside every training pool) and prints, per agent, the
mean over its episodes and the four counts. With ``--paired A=B`` (repeatable) it also compares
agent B with agent A episode by episode (the same object and run): on how many B scores lower, and
the two-sided Wilcoxon signed-rank p-value. Run: ``python docs/selection_score.py RESULTS.csv...
[--paired A=B]``.
"""

from __future__ import annotations

import argparse
import csv
from collections import defaultdict

import numpy as np
from scipy.stats import wilcoxon

REPORT_CONTACTS = (25, 50, 100, 150)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("results", nargs="+", help="results.csv files of benchmark runs")
    parser.add_argument(
        "--paired", action="append", default=[], metavar="A=B", help="compare agent B with agent A, episode by episode"
    )
    args = parser.parse_args()
    pairs = [tuple(text.split("=", 1)) for text in args.paired]
    if any(len(pair) != 2 or not all(pair) for pair in pairs):
        parser.error(f"--paired takes A=B (two agent names), got {args.paired}")
    episodes: dict[tuple[str, str, str], dict[int, float]] = defaultdict(dict)
    for path in args.results:
        with open(path, newline="") as stream:
            for row in csv.DictReader(stream):
                if int(row["step"]) in REPORT_CONTACTS:
                    episodes[(row["agent"], row["object"], row["run"])][int(row["step"])] = float(row["rmse_mm"])
    incomplete = [key for key, rmse in episodes.items() if len(rmse) != len(REPORT_CONTACTS)]
    if incomplete:
        first = incomplete[0]
        raise SystemExit(f"{len(incomplete)} episodes lack a row at some count of {REPORT_CONTACTS}, e.g. {first}")
    by_agent: dict[str, dict[tuple[str, str], float]] = defaultdict(dict)
    for (agent, obj, run), rmse in episodes.items():
        by_agent[agent][(obj, run)] = float(np.mean(list(rmse.values())))
    for agent, scores in sorted(by_agent.items(), key=lambda item: np.mean(list(item[1].values()))):
        print(f"{agent}: {np.mean(list(scores.values())):.3f} mm over {len(scores)} episodes")
    for reference, other in pairs:
        missing = [name for name in (reference, other) if name not in by_agent]
        if missing:
            raise SystemExit(f"--paired names agents without episodes: {missing}; the agents are {sorted(by_agent)}")
        if set(by_agent[reference]) != set(by_agent[other]):
            raise SystemExit(f"--paired {reference}={other}: the two agents were not run on the same episodes")
        keys = sorted(by_agent[reference])
        a = np.array([by_agent[reference][k] for k in keys])
        b = np.array([by_agent[other][k] for k in keys])
        p_value = wilcoxon(a, b).pvalue
        lower = int((b < a).sum())
        print(f"{other} against {reference}: lower on {lower} of {len(keys)} episodes, Wilcoxon p = {p_value:.2g}")


if __name__ == "__main__":
    main()
