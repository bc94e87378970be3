"""One episode, shown frame by frame: the scene, the reconstruction, the agent's map and the next waypoint.

A frame has three panels: the rendered scene; the reconstruction with a colourbar in mm, on the
colour scale of the benchmark surface (0 to its top) and with that surface's outline; and the
agent's decision map (``last_maps_[score_map]``) titled in plain words from the agent's
:class:`~agents.base.ScoreMapInfo` (``"GP variance: next = max"``), with its unit on the
colourbar. Both maps have x and y in mm and the workspace as fixed limits, from the first frame
on. The contacts so far are white dots, the next waypoint a red cross.

The video is a GIF (Pillow, always installed) or an MP4 (imageio with its ffmpeg plugin, the
``video`` extra: ``pip install "tactile-explore[video]"``). :func:`check_video_path` refuses any
other file, or an MP4 without imageio and ffmpeg, before an episode is run.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.cm import ScalarMappable
from matplotlib.figure import Figure
from PIL import Image

from agents import Agent, AgentSpec
from agents.base import ScoreMapInfo
from tactile_bench.figure_style import (
    SCORE_CMAP,
    SMALL_FONTSIZE,
    TITLE_FONTSIZE,
    add_colourbar,
    draw_height_map,
    draw_outline,
    grid_extent_mm,
    new_figure,
    rgb_pixels,
    workspace_axes,
)
from tactile_env.env import TactileExploreEnv

#: The video formats, by file suffix.
VIDEO_SUFFIXES = (".gif", ".mp4")

#: How to install what an MP4 needs.
VIDEO_EXTRA_HINT = 'pip install "tactile-explore[video]" (imageio and imageio-ffmpeg)'

#: How long each frame is shown [s].
FRAME_DURATION_S = 0.25

#: The frame size [in] and resolution [dots per inch]: 1100 x 340 pixels.
FRAME_SIZE_IN = (11.0, 3.4)
FRAME_DPI = 100

#: An MP4's frame sides are padded to a multiple of this (H.264's macroblock) [pixels].
MP4_BLOCK_PX = 16


def check_video_path(path: str | Path) -> None:
    """Refuse a video file that :func:`run_and_show` could not write, before an episode is run.

    Args:
        path: the video file: ``.gif``, or ``.mp4`` with imageio and imageio-ffmpeg installed.

    Raises:
        ValueError: another suffix, a folder, or an MP4 without imageio, imageio-ffmpeg or an
            ffmpeg executable; the message says what is allowed and how to install it.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise ValueError(f"the video must be a .gif or an .mp4 file, got {str(path)!r}; .mp4 needs {VIDEO_EXTRA_HINT}")
    if path.is_dir():
        raise ValueError(f"the video {str(path)!r} is a folder; name a .gif or .mp4 file")
    if suffix == ".mp4":
        _mp4_writer_modules()


def _mp4_writer_modules() -> tuple[Any, Any]:
    """imageio's v2 API and imageio-ffmpeg, with an ffmpeg executable found.

    Returns:
        The modules ``imageio.v2`` and ``imageio_ffmpeg``.

    Raises:
        ValueError: one is missing, or imageio-ffmpeg finds no ffmpeg.
    """
    # imageio and imageio-ffmpeg come with the optional video extra: imported only for an MP4
    try:
        imageio_v2 = importlib.import_module("imageio.v2")
        imageio_ffmpeg = importlib.import_module("imageio_ffmpeg")
    except ImportError as error:
        missing = error.name or "imageio"
        raise ValueError(f"writing an .mp4 needs {missing}: {VIDEO_EXTRA_HINT}; or write a .gif") from None
    try:
        imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError as error:
        raise ValueError(
            f"writing an .mp4 needs an ffmpeg executable, and imageio-ffmpeg found none ({error}); "
            f"{VIDEO_EXTRA_HINT} ships one, or set IMAGEIO_FFMPEG_EXE; or write a .gif"
        ) from None
    return imageio_v2, imageio_ffmpeg


def run_and_show(
    agent_spec: AgentSpec,
    object_spec: str,
    contacts: int,
    seed: int,
    video: str | Path | None,
    frame_every: int = 1,
    *,
    env_kwargs: Mapping[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """Run one episode; with ``video`` write it as a GIF or an MP4.

    Args:
        agent_spec: the agent.
        object_spec: the object.
        contacts: the contact budget.
        seed: the seed of the env and of the agent.
        video: the ``.gif`` or ``.mp4`` file to write; None for none.
        frame_every: one frame every this many contacts (and the first and last).
        env_kwargs: further env arguments (``--env-kwargs``); the scene is rendered at 320 pixels
            unless they set ``image_size_px``.

    Returns:
        One row per contact: ``step``, ``rmse_mm`` and ``on_object``.

    Raises:
        ValueError: ``video`` is refused by :func:`check_video_path` (before the episode starts).
    """
    if video is not None:
        check_video_path(video)
    env = TactileExploreEnv(**{"image_size_px": 320, **(env_kwargs or {})}, object=object_spec, max_contacts=contacts,
                            render_mode="rgb_array" if video else None)  # fmt: skip
    frames, rows = [], []
    try:
        agent = agent_spec.make(env, seed)
        observation, info = env.reset(seed=seed)
        agent.reset()
        for step in range(1, contacts + 1):
            action, _ = agent.predict(observation)
            if video and (step % frame_every == 0 or step == 1):
                frames.append(rgb_pixels(draw_frame(env, agent, env.action_to_xy_m(action), step - 1, info["rmse_mm"])))
            observation, _, _, _, info = env.step(action)
            rows.append({"step": step, "rmse_mm": info["rmse_mm"], "on_object": info["on_object"]})
        if video:
            frames.append(rgb_pixels(draw_frame(env, agent, None, contacts, info["rmse_mm"])))
            write_video(frames, Path(video))
    finally:
        env.close()
    return rows


def deciding_agent(agent: Agent) -> Agent:
    """The agent whose maps stand behind the decisions: a learned agent's inner explorer if it has one.

    Args:
        agent: the agent of the episode.

    Returns:
        ``agent.policy_`` when that is an :class:`~agents.Agent` (a distilled explorer), else ``agent``.
    """
    inner = getattr(agent, "policy_", None)
    return inner if isinstance(inner, Agent) else agent


def decision_map_title(agent: Agent) -> str:
    """The title of the decision-map panel, in plain words: ``"GP variance: next = max"``.

    An agent without a :class:`~agents.base.ScoreMapInfo` gets a neutral title that names its
    class and map, and one without a map says so.

    Args:
        agent: the agent whose map is shown (see :func:`deciding_agent`).

    Returns:
        The title.
    """
    info = getattr(agent, "score_map_info", None)
    if isinstance(info, ScoreMapInfo):
        return f"{info.label}: next = {info.next_at}"
    name = type(agent).__name__
    score_map = getattr(agent, "score_map", None)
    return f"{name}: decision map {score_map!r}" if score_map else f"{name}: no decision map"


def _colourbar_label(info: ScoreMapInfo | None) -> str:
    """The decision map's colourbar label, with its unit (``[1]`` for a dimensionless map)."""
    if info is None:
        return "score (as the agent gives it)"
    return f"{info.label} [{info.unit or '1'}]"


def draw_frame(env: TactileExploreEnv, agent: Agent, next_xy_m: np.ndarray | None, n_contacts: int,
               rmse_mm: float) -> Figure:  # fmt: skip
    """One frame: the rendered scene, the reconstruction [mm] and the agent's decision map, with the contacts.

    Args:
        env: the env, after ``n_contacts`` contacts.
        agent: the agent; its ``last_scores_`` (N, N), if it has them, is the decision map.
        next_xy_m: the next waypoint (x, y) [m], marked with a cross; None for none.
        n_contacts: the contacts so far.
        rmse_mm: the reconstruction's RMSE now [mm].

    Returns:
        The frame, a figure of :data:`FRAME_SIZE_IN` at :data:`FRAME_DPI` (draw it with
        :func:`tactile_bench.figure_style.rgb_pixels`).

    Raises:
        ValueError: the env has not been reset (it has no benchmark surface yet).
    """
    if env.truth is None:  # scanned at the first reset
        raise ValueError("the env has no ground truth before its first reset")
    n = env.workspace.query_grid_n
    size_mm = (1000 * env.workspace.size_x_m, 1000 * env.workspace.size_y_m)
    truth_mm = 1000 * env.truth.surface_m.reshape(n, n)
    figure = new_figure(figsize=FRAME_SIZE_IN, dpi=FRAME_DPI, layout="constrained")
    scene, reconstruction, decision = figure.subplots(1, 3, width_ratios=(1.0, 1.25, 1.25))
    scene.imshow(env.render())
    scene.set_title(f"scene: {n_contacts} contacts, RMSE {rmse_mm:.2f} mm", fontsize=TITLE_FONTSIZE)
    scene.axis("off")
    image = draw_height_map(reconstruction, 1000 * env.reconstruction_m.reshape(n, n), size_mm, float(truth_mm.max()))
    draw_outline(reconstruction, truth_mm, size_mm)
    reconstruction.set_title("reconstruction (white: the object's outline)", fontsize=TITLE_FONTSIZE)
    add_colourbar(figure, image, reconstruction, "height [mm]")
    shown = deciding_agent(agent)
    info = getattr(shown, "score_map_info", None)
    info = info if isinstance(info, ScoreMapInfo) else None
    scores = shown.last_scores_
    title = decision_map_title(shown)
    if scores is not None and np.size(scores):
        values = np.asarray(scores, dtype=float) * (info.to_unit if info is not None else 1.0)
        score_image = decision.imshow(values.T, origin="lower", extent=grid_extent_mm(size_mm, values.shape),
                                      cmap=SCORE_CMAP, interpolation="nearest")  # fmt: skip
        add_colourbar(figure, score_image, decision, _colourbar_label(info))
    else:
        decision.set_facecolor("0.9")
        decision.text(0.5, 0.5, "no map for this decision\n(a random or fixed waypoint)", transform=decision.transAxes,
                      ha="center", va="center", fontsize=SMALL_FONTSIZE)  # fmt: skip
        # the same room as a frame with a map, so every frame has the same layout
        add_colourbar(figure, ScalarMappable(cmap=SCORE_CMAP), decision, _colourbar_label(info)).ax.set_visible(False)
    decision.set_title(title, fontsize=TITLE_FONTSIZE)
    for axis in (reconstruction, decision):
        _draw_contacts(axis, env.contacts_m, next_xy_m)
        workspace_axes(axis, size_mm)
        axis.tick_params(labelsize=SMALL_FONTSIZE)
    return figure


def _draw_contacts(axis: Axes, contacts_m: np.ndarray, next_xy_m: np.ndarray | None) -> None:
    """The contacts so far (white dots) and the next waypoint (a red cross) on a map panel."""
    if len(contacts_m):
        axis.scatter(1000 * contacts_m[:, 0], 1000 * contacts_m[:, 1], s=6, c="white", edgecolors="k", linewidths=0.3)
    if next_xy_m is not None:
        axis.scatter([1000 * next_xy_m[0]], [1000 * next_xy_m[1]], marker="x", s=60, c="red", linewidths=1.5)


def write_video(frames: list[np.ndarray], path: Path) -> None:
    """Write the frames as a looping GIF or an MP4 (by the suffix), :data:`FRAME_DURATION_S` each.

    Args:
        frames: the frames, each (height, width, 3) uint8, all of one size.
        path: the ``.gif`` or ``.mp4`` file; its folder is made if needed.

    Raises:
        ValueError: a path :func:`check_video_path` refuses.
    """
    check_video_path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".gif":
        images = [Image.fromarray(frame) for frame in frames]
        images[0].save(path, save_all=True, append_images=images[1:], duration=round(1000 * FRAME_DURATION_S),
                       loop=0)  # fmt: skip
        return
    imageio_v2, _ = _mp4_writer_modules()
    imageio_v2.mimwrite(path, [_padded(frame, MP4_BLOCK_PX) for frame in frames], format="FFMPEG",
                        fps=1.0 / FRAME_DURATION_S, codec="libx264", pixelformat="yuv420p",
                        macro_block_size=MP4_BLOCK_PX)  # fmt: skip


def _padded(frame: np.ndarray, block_px: int) -> np.ndarray:
    """``frame`` with white rows and columns added at the bottom and right up to multiples of ``block_px``."""
    height, width = frame.shape[:2]
    pad = ((0, -height % block_px), (0, -width % block_px), (0, 0))
    return np.pad(frame, pad, constant_values=255)


__all__ = [
    "VIDEO_SUFFIXES",
    "check_video_path",
    "deciding_agent",
    "decision_map_title",
    "draw_frame",
    "run_and_show",
    "write_video",
]
