"""One episode, shown frame by frame: the scene, the reconstruction, the agent's map and the next waypoint."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from agents import Agent, AgentSpec
from tactile_bench.figure_style import new_figure, rgb_pixels
from tactile_env.env import TactileExploreEnv


def run_and_show(agent_spec: AgentSpec, object_spec: str, contacts: int, seed: int, video: str | None,
                 frame_every: int = 1) -> list[dict[str, Any]]:  # fmt: skip
    """Run one episode; with ``video`` write a GIF of it.

    Args:
        agent_spec: the agent.
        object_spec: the object.
        contacts: the contact budget.
        seed: the seed of the env and of the agent.
        video: the GIF file to write; None for none.
        frame_every: one frame every this many contacts (and the first and last).

    Returns:
        One row per contact: ``step``, ``rmse_mm`` and ``on_object``.
    """
    env = TactileExploreEnv(object=object_spec, max_contacts=contacts, render_mode="rgb_array" if video else None,
                            image_size_px=320)  # fmt: skip
    frames, rows = [], []
    try:
        agent = agent_spec.make(env, seed)
        observation, info = env.reset(seed=seed)
        agent.reset()
        for step in range(1, contacts + 1):
            action, _ = agent.predict(observation)
            if video and (step % frame_every == 0 or step == 1):
                frames.append(_frame(env, agent, env.action_to_xy_m(action), step - 1, info["rmse_mm"]))
            observation, _, _, _, info = env.step(action)
            rows.append({"step": step, "rmse_mm": info["rmse_mm"], "on_object": info["on_object"]})
        if video:
            frames.append(_frame(env, agent, None, contacts, info["rmse_mm"]))
            _write_gif(frames, Path(video))
    finally:
        env.close()
    return rows


def _frame(
    env: TactileExploreEnv, agent: Agent, next_xy_m: np.ndarray | None, n_contacts: int, rmse_mm: float
) -> np.ndarray:
    """One frame: the rendered scene, the reconstruction [mm] and the agent's decision map, with the contacts.

    Args:
        env: the env, after ``n_contacts`` contacts.
        agent: the agent; its ``last_scores_`` (N, N), if it has them, is the decision map.
        next_xy_m: the next waypoint (x, y) [m], marked with a cross; None for none.
        n_contacts: the contacts so far.
        rmse_mm: the reconstruction's RMSE now [mm].

    Returns:
        The frame's pixels, (height, width, 3) uint8.
    """
    if env.truth is None:  # scanned at the first reset
        raise ValueError("the env has no ground truth before its first reset")
    n = env.workspace.query_grid_n
    extent = (0, 1000 * env.workspace.size_x_m, 0, 1000 * env.workspace.size_y_m)
    figure = new_figure(figsize=(11, 3.4))
    axes = figure.subplots(1, 3)
    axes[0].imshow(env.render())
    axes[0].set_title(f"scene: {n_contacts} contacts, RMSE {rmse_mm:.2f} mm", fontsize=9)
    axes[1].imshow(1000 * env.reconstruction_m.reshape(n, n).T, origin="lower", extent=extent, cmap="viridis",
                   vmin=0, vmax=1000 * max(env.truth.surface_m.max(), 1e-3))  # fmt: skip
    axes[1].set_title("reconstruction [mm]", fontsize=9)
    scores = getattr(agent, "last_scores_", None)
    if scores is not None:
        axes[2].imshow(np.asarray(scores).T, origin="lower", extent=extent, cmap="magma")
        axes[2].set_title(f"{type(agent).__name__}: the map it minimises or maximises", fontsize=9)
    else:
        axes[2].set_title(f"{type(agent).__name__}: no decision map", fontsize=9)
    for axis in axes[1:]:
        contacts = env.contacts_m
        if len(contacts):
            axis.scatter(1000 * contacts[:, 0], 1000 * contacts[:, 1], s=5, c="white", edgecolors="k", linewidths=0.3)
        if next_xy_m is not None:
            axis.scatter([1000 * next_xy_m[0]], [1000 * next_xy_m[1]], marker="x", s=60, c="red")
        axis.set_xlabel("x [mm]")
    axes[0].axis("off")
    figure.tight_layout()
    return rgb_pixels(figure)


def _write_gif(frames: list[np.ndarray], path: Path) -> None:
    """Write the frames as a looping GIF, 250 ms each.

    Args:
        frames: the frames, each (height, width, 3) uint8.
        path: the file to write; its folder is made if needed.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    images = [Image.fromarray(frame) for frame in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=250, loop=0)
