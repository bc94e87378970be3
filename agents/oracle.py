"""The oracle: a greedy explorer that may read the benchmark surface, to frame the curves from above."""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.base import Agent, check_integer
from tactile_env.reconstruction import IncrementalNaturalNeighbour, padding_points, rmse_mm


class OracleAgent(Agent):
    """Greedy one-step lookahead on the true error; the only agent that reads the ground truth.

    At each step it considers the ``n_candidates`` query-grid points where the current
    reconstruction is furthest from the benchmark surface, predicts the contact a tap there
    would give as the benchmark surface's height at that point, and picks the one whose
    insertion lowers the RMSE most. The prediction is made on its own copy of the
    reconstruction, so the env's state is never touched. Greedy choices are not provably
    optimal, so this is a strong reference rather than a bound in the strict sense.

    Arguments:
        env: the environment (the oracle reads ``env.unwrapped.truth.surface_m`` at every decision).
        seed: unused (the oracle is deterministic), kept for the common interface.
        n_candidates: how many of the largest-error grid points are tried per decision.
    """

    score_map = "gain_mm"

    def __init__(self, env: Any, *, seed: int | None = None, n_candidates: int = 24) -> None:
        if not hasattr(getattr(env, "unwrapped", None), "truth"):
            raise TypeError("the oracle reads the ground truth: construct it with the env, not a Workspace")
        super().__init__(env, seed=seed)
        check_integer("n_candidates", n_candidates, 1)
        self.env = env
        self.n_candidates = n_candidates

    def get_params(self) -> dict[str, Any]:
        return {"seed": self.seed, "n_candidates": self.n_candidates}

    def reset(self) -> None:
        super().reset()
        padding = padding_points(self.workspace.low_xy_m, self.workspace.high_xy_m)
        self.surface_ = IncrementalNaturalNeighbour(self.workspace.query_xy_m, padding, np.zeros(len(padding)))
        self.n_seen_ = 0

    def _next_xy_m(self, contacts_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        if not hasattr(self, "surface_") or len(contacts_m) < self.n_seen_:
            self.reset()
        for contact in contacts_m[self.n_seen_ :]:
            self.surface_.add(contact[:2], contact[2])
        self.n_seen_ = len(contacts_m)
        truth = self.env.unwrapped.truth.surface_m
        query = self.workspace.query_xy_m
        error = np.abs(self.surface_.values - truth)
        candidates = np.argsort(-error, kind="stable")[: self.n_candidates]
        before = rmse_mm(self.surface_.values, truth)
        gains = np.array([before - rmse_mm(self.surface_.values_with(query[c], truth[c]), truth) for c in candidates])
        n = self.workspace.query_grid_n
        gain_map = np.zeros(n * n)
        gain_map[candidates] = gains
        self.last_maps_ = {"gain_mm": gain_map.reshape(n, n)}
        return query[candidates[int(np.argmax(gains))]]
