"""The validation score the shipped explorer is chosen by: the mean RMSE at 25, 50, 100 and 150 contacts.

Reads the ``results.csv`` of ``tactile-explore benchmark`` runs on the validation shapes
(``random:1000-1009``, train-family shapes outside every training pool) and prints, per agent, the
mean over its episodes and the four counts. Run: ``python docs/selection_score.py RESULTS.csv...``.
"""

from __future__ import annotations

import argparse
import csv
from collections import defaultdict

import numpy as np

REPORT_CONTACTS = (25, 50, 100, 150)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("results", nargs="+", help="results.csv files of benchmark runs")
    args = parser.parse_args()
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
    by_agent: dict[str, list[float]] = defaultdict(list)
    for (agent, _, _), rmse in episodes.items():
        by_agent[agent].append(float(np.mean(list(rmse.values()))))
    for agent, scores in sorted(by_agent.items(), key=lambda item: np.mean(item[1])):
        print(f"{agent}: {np.mean(scores):.3f} mm over {len(scores)} episodes")


if __name__ == "__main__":
    main()
