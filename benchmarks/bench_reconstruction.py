"""Speed of the incremental reconstruction: Bowyer-Watson insertion against a qhull rebuild per site.

Both paths get the same site sequences (random contacts in the workspace with the table prior),
one add of each in turn, so that a loaded machine slows both alike; the figures are medians over
the adds just before each checkpoint of every episode. The rebuild path is the fallback that
:class:`tactile_env.reconstruction.IncrementalNaturalNeighbour` keeps for the sites Bowyer-Watson
cannot take, run for every site. Run: ``python benchmarks/bench_reconstruction.py``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from tactile_env.reconstruction import IncrementalNaturalNeighbour, _TriangulationGeometry
from tactile_env.surface_estimate import table_prior_xy_m
from tactile_env.workspace import Workspace

CHECKPOINTS = (10, 50, 150)
#: The adds timed at each checkpoint: the last this many up to it.
WINDOW = 5


class RebuildEverySite(IncrementalNaturalNeighbour):
    """The reconstruction as it was before Bowyer-Watson: qhull rebuilds the triangulation at every add."""

    def _inserted(self, old: _TriangulationGeometry) -> None:
        return None


def _ms(start_s: float) -> float:
    return 1000.0 * (time.perf_counter() - start_s)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--episodes", type=int, default=10)
    args = parser.parse_args()
    workspace = Workspace()
    prior_xy_m = table_prior_xy_m(workspace)
    prior_z_m = np.zeros(len(prior_xy_m))
    paths = {
        "rebuild": RebuildEverySite(workspace.query_xy_m, prior_xy_m, prior_z_m),
        "bowyer-watson": IncrementalNaturalNeighbour(workspace.query_xy_m, prior_xy_m, prior_z_m),
    }
    parts = ("add", "values_with")
    # (path, part, checkpoint) -> times [ms]
    times: dict[tuple[str, str, int], list[float]] = {
        (path, part, n): [] for path in paths for part in parts for n in CHECKPOINTS
    }
    resets: dict[str, list[float]] = {path: [] for path in paths}
    worst_difference_m = 0.0
    span_m = workspace.high_xy_m - workspace.low_xy_m
    for episode in range(args.episodes):
        rng = np.random.default_rng(episode)
        sites_m = workspace.low_xy_m + rng.uniform(size=(max(CHECKPOINTS), 2)) * span_m
        heights_m = rng.uniform(0.0, 0.04, size=max(CHECKPOINTS))
        probe_m = workspace.low_xy_m + rng.uniform(size=2) * span_m  # the what-if site, the oracle's use
        for k in range(max(CHECKPOINTS)):
            checkpoint = next((n for n in CHECKPOINTS if n - WINDOW <= k < n), None)
            for path, surface in paths.items():
                start_s = time.perf_counter()
                surface.values_with(probe_m, 0.01)
                values_with_ms = _ms(start_s)
                start_s = time.perf_counter()
                surface.add(sites_m[k], heights_m[k])
                add_ms = _ms(start_s)
                if checkpoint is not None:
                    times[path, "add", checkpoint].append(add_ms)
                    times[path, "values_with", checkpoint].append(values_with_ms)
        worst_difference_m = max(
            worst_difference_m, float(np.max(np.abs(paths["rebuild"].values - paths["bowyer-watson"].values)))
        )
        for path, surface in paths.items():
            start_s = time.perf_counter()
            surface.reset()
            resets[path].append(_ms(start_s))
    print(f"median time [ms] over {args.episodes} episodes x the {WINDOW} adds up to each checkpoint")
    print("contacts  part         rebuild  bowyer-watson  speed-up")
    for n in CHECKPOINTS:
        for part in parts:
            old_ms, new_ms = (float(np.median(times[path, part, n])) for path in paths)
            print(f"{n:8d}  {part:11s}  {old_ms:7.3f}  {new_ms:13.3f}  {old_ms / new_ms:7.1f}x")
    old_reset_ms, new_reset_ms = (float(np.median(resets[path])) for path in paths)
    print(f"reset: rebuild {old_reset_ms:.4f} ms, bowyer-watson {new_reset_ms:.4f} ms")
    print(f"largest difference between the two surfaces: {worst_difference_m:.2e} m")


if __name__ == "__main__":
    main()
