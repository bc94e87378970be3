"""The oracle: a greedy explorer that may read the benchmark scan, to frame the curves from above."""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from agents.base import Agent, ScoreMapInfo
from tactile_env.surface_estimate import SurfaceEstimate
from tactile_env.validation import check_integer
from tactile_env.workspace import scan_grid_xy_m


class OracleAgent(Agent):
    """Greedy one-step lookahead on the true error; the only agent that reads the ground truth.

    Its waypoints are the nodes of the benchmark scan (the 2.5 mm grid), because for those the
    scan already holds the contact a tap gives, exactly (taps are deterministic and noise-free
    there). At each step it ranks the nodes by how far the current reconstruction is from their
    contact's height, tries the ``n_candidates`` worst on its own surface estimate with
    :meth:`tactile_env.surface_estimate.SurfaceEstimate.rmse_if_added_mm` (the env's state is
    never touched), and picks the one that lowers the RMSE most. Greedy
    choices are not provably optimal, so this is a strong reference rather than a strict bound;
    with contact noise or a random pose its predictions are no longer exact.

    Args:
        env: the environment (the oracle reads ``env.unwrapped.truth`` at every decision).
        seed: unused (the oracle is deterministic), kept for the common interface.
        n_candidates: how many of the worst-fitting scan nodes are tried per decision.

    Attributes:
        surface_: the oracle's own :class:`~tactile_env.surface_estimate.SurfaceEstimate` of the
            contacts it has seen, scored against the env's benchmark surface.
        n_seen_: how many contacts of the episode ``surface_`` holds.
        last_maps_: ``"gain_mm"``, the RMSE reduction [mm] of each candidate tried, at its query
            cell (0 elsewhere).
    """

    score_map = "gain_mm"
    score_map_info = ScoreMapInfo("RMSE gain of each candidate", "max", "mm")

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
        self.surface_ = SurfaceEstimate(self.workspace)
        self.n_seen_ = 0

    def _next_xy_m(self, contacts_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        if not hasattr(self, "surface_") or len(contacts_m) < self.n_seen_:
            self.reset()
        truth = self.env.unwrapped.truth
        self.surface_.benchmark_m = truth.surface_m
        for contact in contacts_m[self.n_seen_ :]:
            self.surface_.add(contact)
        self.n_seen_ = len(contacts_m)
        nodes_m = scan_grid_xy_m(self.workspace, truth.spacing_m)
        scan_contacts_m = truth.grid_contacts_m
        # Rank the nodes by the misfit at the query point nearest to the contact each would add.
        n = self.workspace.query_grid_n
        cell = np.rint(scan_contacts_m[:, :2] / self.workspace.high_xy_m * (n - 1)).astype(int)
        np.clip(cell, 0, n - 1, out=cell)
        misfit = np.abs(self.surface_.values_m[cell[:, 0] * n + cell[:, 1]] - scan_contacts_m[:, 2])
        if len(contacts_m):
            # A node whose contact is already in the cloud cannot help (observations hold float32).
            distance, _ = cKDTree(contacts_m[:, :2]).query(scan_contacts_m[:, :2])
            misfit[distance < 1e-5] = -np.inf
        candidates = np.argsort(-misfit, kind="stable")[: self.n_candidates]
        gains = self.surface_.rmse_mm - self.surface_.rmse_if_added_mm(scan_contacts_m[candidates])
        gain_map = np.zeros(n * n)
        gain_map[cell[candidates, 0] * n + cell[candidates, 1]] = gains
        self.last_maps_ = {"gain_mm": gain_map.reshape(n, n)}
        return nodes_m[candidates[int(np.argmax(gains))]]
