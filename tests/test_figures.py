"""The figures: Fig. 7 and Fig. 8 of the benchmark, the episode's video frames, the training curve,
the tables' n = 1 cells and the video file check; each drawn from a tiny synthetic result and
checked on its matplotlib objects (labels, units, colourbars, legends, titles, limits)."""

from __future__ import annotations

import csv
import importlib
import json
from pathlib import Path

import numpy as np
import pytest
from matplotlib.contour import ContourSet
from matplotlib.figure import Figure
from PIL import Image

import tactile_bench.video as video
from agents import AgentSpec, make
from agents.base import Agent, ScoreMapInfo
from agents.gpc import GPCAgent
from agents.gpr import GPRAgent
from agents.oracle import OracleAgent
from agents.registry import AGENTS, PATH_AGENT
from tactile_bench.figure_style import HEIGHT_CMAP, series_colours
from tactile_bench.plots import (
    BAND_POINTS,
    band_contacts,
    contact_locations_figure,
    mean_confidence_band,
    rmse_curves_figure,
)
from tactile_bench.statistics import bootstrap_ci
from tactile_bench.summary import Curves, markdown_table, summarise
from tactile_env.env import TactileExploreEnv
from tactile_env.workspace import Workspace
from train.plot import evaluation_title, is_training_object, training_curve_figure

MESH = "meshes/mug.obj"
SIZE_MM = (130.0, 100.0)


def tiny_curves(runs: dict[str, int], contacts: int = 5, objects: tuple[str, ...] = ("arch", MESH)) -> Curves:
    """Curves of ``runs[agent]`` runs per object, RMSE falling from 10 mm, contacts on a diagonal."""
    rng = np.random.default_rng(0)
    keys = [(obj, agent) for obj in objects for agent in runs]
    rmse = {}
    for obj, agent in keys:
        n = runs[agent]
        rmse[(obj, agent)] = 10.0 / (1.0 + np.arange(contacts + 1)) + rng.uniform(0.0, 1.0, (n, contacts + 1))
        rmse[(obj, agent)][:, 0] = 10.0
    diagonal_m = np.column_stack([np.linspace(0.01, 0.12, contacts), np.linspace(0.01, 0.09, contacts)])
    return Curves(
        rmse_mm=rmse,
        on_object={key: np.ones((runs[key[1]], contacts), dtype=int) for key in keys},
        total_time_s={key: np.cumsum(np.ones((runs[key[1]], contacts)), axis=1) for key in keys},
        decision_ms={key: np.ones((runs[key[1]], contacts)) for key in keys},
        contacts_xy={key: [diagonal_m + 0.001 * r for r in range(runs[key[1]])] for key in keys},
        objects=list(objects),
        agents=list(runs),
        run_ids={key: np.arange(runs[key[1]]) for key in keys},
    )


def panels(figure: Figure) -> list:
    """The figure's panels, without its colourbars' axes."""
    return [axis for axis in figure.axes if axis.get_label() != "<colorbar>"]


# Fig. 7


def test_the_rmse_curves_have_one_legend_for_the_figure_and_state_band_and_n() -> None:
    figure = rmse_curves_figure(tiny_curves({"random": 3, "gpc": 3}))
    axes = [axis for axis in panels(figure) if axis.axison]
    assert [axis.get_title() for axis in axes] == [
        "arch (n = 3 runs)",
        "mug (n = 3 runs)",  # a mesh file by its stem
        "average over objects (n = 3 runs)",
    ]
    assert all(axis.get_legend() is None for axis in axes)
    (legend,) = figure.legends
    assert [text.get_text() for text in legend.get_texts()] == ["random", "gpc"]
    assert "95 % confidence interval of the mean" in figure.get_suptitle()
    assert axes[0].get_ylabel() == "RMSE [mm]"
    assert all(axis.get_xlabel() == "contacts" for axis in axes)
    for axis in axes:
        assert len(axis.get_lines()) == 2 and len(axis.collections) == 2  # a line and a band per agent
    colours = series_colours(["random", "gpc"])
    for axis in axes:  # an agent has one colour in every panel
        assert [tuple(line.get_color()) for line in axis.get_lines()] == [colours["random"], colours["gpc"]]


def test_a_single_run_has_no_band_and_an_agent_missing_a_panel_keeps_its_colour() -> None:
    curves = tiny_curves({"random": 1, "gpc": 2})
    for table in (curves.rmse_mm, curves.on_object, curves.total_time_s, curves.decision_ms, curves.contacts_xy,
                  curves.run_ids):  # fmt: skip
        del table[(MESH, "random")]  # random did not finish on the mug
    figure = rmse_curves_figure(curves)
    arch, mug, average = [axis for axis in panels(figure) if axis.axison]
    assert len(arch.get_lines()) == 2 and len(arch.collections) == 1  # the single run of random has no band
    assert arch.get_title() == "arch (n = 1-2 runs)"
    (gpc_line,) = mug.get_lines()
    assert tuple(gpc_line.get_color()) == series_colours(["random", "gpc"])["gpc"]
    assert len(average.get_lines()) == 1  # random has no average without the mug


def test_the_band_is_the_bootstrap_interval_of_the_tables_at_spread_contact_counts() -> None:
    assert band_contacts(151).tolist()[:3] == [0, 2, 4] and band_contacts(151)[-1] == 150
    assert len(band_contacts(1001)) == BAND_POINTS and band_contacts(4).tolist() == [0, 1, 2, 3]
    rmse = tiny_curves({"gpc": 4}).rmse_mm[("arch", "gpc")]
    band = mean_confidence_band(rmse)
    assert band is not None
    columns, low, high = band
    assert columns.tolist() == list(range(6))
    assert (low[0], high[0]) == (10.0, 10.0)  # every run starts at 10 mm
    assert (low[3], high[3]) == bootstrap_ci(rmse[:, 3])
    assert mean_confidence_band(rmse[:1]) is None


# Fig. 8


def test_the_contact_locations_have_mm_axes_a_height_colourbar_the_outline_and_the_run() -> None:
    curves = tiny_curves({"random": 2, "gpc": 1})
    height_m = np.zeros((80, 80))
    height_m[20:60, 20:60] = 0.030  # a 30 mm block
    figure = contact_locations_figure(curves, {"arch": height_m, MESH: height_m}, (0.130, 0.100), run=1,
                                      seeds={"arch": 11, MESH: 12})  # fmt: skip
    grid = np.array(panels(figure)).reshape(2, 2)
    assert [axis.get_title() for axis in grid.ravel()] == [
        "arch · random\nrun 1, seed 11",
        "arch · gpc\nrun 1, seed 11",
        "mug · random\nrun 1, seed 12",
        "mug · gpc\nrun 1, seed 12",
    ]
    assert "run 1" in figure.get_suptitle()
    assert [axis.get_xlabel() for axis in grid[-1]] == ["x [mm]", "x [mm]"]
    assert [axis.get_ylabel() for axis in grid[:, 0]] == ["y [mm]", "y [mm]"]
    for axis in grid.ravel():
        assert axis.get_xlim() == (0.0, 130.0) and axis.get_ylim() == (0.0, 100.0)
        assert len(axis.get_xticks()) > 2 and len(axis.get_yticks()) > 2
        (image,) = axis.get_images()
        assert image.get_cmap().name == HEIGHT_CMAP and image.get_clim() == (0.0, 30.0)
        assert any(isinstance(item, ContourSet) for item in axis.collections)  # the outline
    (colourbar,) = [axis for axis in figure.axes if axis.get_label() == "<colorbar>"]  # one scale for all
    assert colourbar.get_ylabel() == "height of the benchmark surface [mm]"
    scatter = next(item for item in grid[0, 0].collections if not isinstance(item, ContourSet))
    np.testing.assert_allclose(scatter.get_offsets(), 1000 * curves.contacts_xy[("arch", "random")][1])
    # gpc has no run 1: its panel says so instead of showing another run's contacts
    assert [text.get_text() for text in grid[0, 1].texts] == ["run 1 not finished"]


# Video


def test_the_video_path_is_checked_before_the_episode(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    for bad in ("run.avi", "run", "run.png"):
        with pytest.raises(ValueError, match=r"\.gif or an \.mp4"):
            video.check_video_path(bad)
    folder = tmp_path / "folder.gif"
    folder.mkdir()
    with pytest.raises(ValueError, match="folder"):
        video.check_video_path(folder)
    video.check_video_path(tmp_path / "run.gif")
    video.check_video_path("RUN.GIF")
    monkeypatch.setattr(video, "TactileExploreEnv", lambda **kwargs: pytest.fail("an env was built"))
    with pytest.raises(ValueError, match="mp4"):
        video.run_and_show(AgentSpec.parse("random"), "arch", 3, 0, str(tmp_path / "run.webm"))


def test_an_mp4_is_allowed_when_ffmpeg_is_there(tmp_path: Path) -> None:
    pytest.importorskip("imageio")
    pytest.importorskip("imageio_ffmpeg")
    video.check_video_path(tmp_path / "run.mp4")


def test_an_mp4_without_imageio_or_ffmpeg_is_refused_with_the_install_hint(monkeypatch: pytest.MonkeyPatch) -> None:
    real_import = importlib.import_module

    def without(missing: str) -> object:
        def import_module(name: str, package: str | None = None) -> object:
            if name.partition(".")[0] == missing:
                raise ModuleNotFoundError(f"No module named {missing!r}", name=missing)
            return real_import(name, package)

        return import_module

    for missing in ("imageio", "imageio_ffmpeg"):
        monkeypatch.setattr(video.importlib, "import_module", without(missing))
        with pytest.raises(ValueError, match=rf"needs {missing}: pip install \"tactile-explore\[video\]\""):
            video.check_video_path("run.mp4")
    monkeypatch.setattr(video.importlib, "import_module", real_import)
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")

    def no_ffmpeg() -> str:
        raise RuntimeError("No ffmpeg exe could be found")

    monkeypatch.setattr(imageio_ffmpeg, "get_ffmpeg_exe", no_ffmpeg)
    with pytest.raises(ValueError, match="ffmpeg executable"):
        video.check_video_path("run.mp4")
    video.check_video_path("run.gif")  # a GIF needs neither


def test_frames_are_written_as_gif_and_mp4(tmp_path: Path) -> None:
    frames = [np.full((34, 50, 3), 40 * k, dtype=np.uint8) for k in range(3)]
    video.write_video(frames, tmp_path / "a" / "run.gif")
    with Image.open(tmp_path / "a" / "run.gif") as gif:
        assert gif.n_frames == 3 and gif.size == (50, 34)
    pytest.importorskip("imageio_ffmpeg")
    imageio_v2 = pytest.importorskip("imageio.v2")
    video.write_video(frames, tmp_path / "run.mp4")
    reader = imageio_v2.get_reader(tmp_path / "run.mp4")
    try:
        assert reader.count_frames() == 3
        assert reader.get_meta_data()["size"] == (64, 48)  # padded to H.264's 16-pixel blocks
    finally:
        reader.close()


class _Scored(Agent):
    """An agent with a score map but no description of it."""

    score_map = "score"

    def _next_xy_m(self, contacts_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return self._uniform_xy_m(rng)


def test_the_decision_map_is_titled_in_plain_words_from_the_agent() -> None:
    workspace = Workspace()
    assert video.decision_map_title(GPRAgent(workspace)) == "GP variance: next = max"
    assert video.decision_map_title(GPCAgent(workspace)).endswith(": next = min")
    assert OracleAgent.score_map_info == ScoreMapInfo("RMSE gain of each candidate", "max", "mm")
    assert video.decision_map_title(_Scored(workspace)) == "_Scored: decision map 'score'"  # neutral
    assert video.decision_map_title(make("random", workspace)) == "RandomAgent: no decision map"
    for name, cls in AGENTS.items():  # every fixed agent with a map describes it
        if cls.score_map is not None and name != PATH_AGENT:
            assert cls.score_map_info is not None and cls.score_map_info.next_at in ("max", "min"), name


@pytest.fixture(scope="module")
def frame_env():
    # a coarse scan and a tiny render keep it fast
    env = TactileExploreEnv(object="arch", max_contacts=4, render_mode="rgb_array", image_size_px=32,
                            ground_truth_spacing_m=0.02)  # fmt: skip
    yield env
    env.close()


def _frame_panels(figure: Figure) -> tuple:
    scene, reconstruction, decision = panels(figure)
    return scene, reconstruction, decision


def test_frame_0_has_fixed_workspace_limits_labels_and_a_height_colourbar(frame_env: TactileExploreEnv) -> None:
    agent = GPRAgent(frame_env, seed=0)
    observation, info = frame_env.reset(seed=0)
    agent.reset()
    action, _ = agent.predict(observation)  # a random first waypoint: no map yet
    figure = video.draw_frame(frame_env, agent, frame_env.action_to_xy_m(action), 0, info["rmse_mm"])
    scene, reconstruction, decision = _frame_panels(figure)
    assert scene.get_title() == f"scene: 0 contacts, RMSE {info['rmse_mm']:.2f} mm"
    for axis in (reconstruction, decision):
        assert axis.get_xlim() == (0.0, 130.0) and axis.get_ylim() == (0.0, 100.0)  # not autoscaled to the cross
        assert (axis.get_xlabel(), axis.get_ylabel()) == ("x [mm]", "y [mm]")
    colourbar = reconstruction.get_images()[0].colorbar
    assert colourbar is not None and colourbar.ax.get_ylabel() == "height [mm]"
    assert decision.get_title() == "GP variance: next = max"
    assert decision.get_images() == []
    assert video.rgb_pixels(figure).shape == (340, 1100, 3)


def test_a_frame_with_a_map_has_its_colourbar_in_the_maps_unit(frame_env: TactileExploreEnv) -> None:
    agent = GPRAgent(frame_env, seed=0, n_random_initial=1)
    observation, info = frame_env.reset(seed=0)
    agent.reset()
    for _ in range(2):
        action, _ = agent.predict(observation)
        observation, _, _, _, info = frame_env.step(action)
    action, _ = agent.predict(observation)
    figure = video.draw_frame(frame_env, agent, frame_env.action_to_xy_m(action), 2, info["rmse_mm"])
    decision = _frame_panels(figure)[2]
    (image,) = decision.get_images()
    assert image.colorbar is not None and image.colorbar.ax.get_ylabel() == "GP variance [mm²]"
    np.testing.assert_allclose(image.get_array(), 1e6 * agent.last_scores_.T)  # m² shown in mm²
    assert decision.get_xlim() == (0.0, 130.0) and decision.get_ylim() == (0.0, 100.0)
    assert video.rgb_pixels(figure).shape == (340, 1100, 3)  # every frame has one size


# Training curve


def _write_run(run_dir: Path, objects: str | None, eval_objects: list[str]) -> Path:
    (run_dir / "monitor").mkdir(parents=True)
    with (run_dir / "monitor" / "0.monitor.csv").open("w", newline="") as stream:
        stream.write('#{"t_start": 0}\n')
        writer = csv.writer(stream)
        writer.writerow(["r", "l", "t", "rmse_mm", "start_rmse_mm"])
        writer.writerows([[1.0, 4, 0.1, 3.0, 9.0], [2.0, 4, 0.2, 2.5, 9.0]])
    (run_dir / "evaluations.csv").write_text("timesteps,mean_final_rmse_mm\n0,8.0\n8,7.0\n")
    if objects is not None:
        (run_dir / "config.yml").write_text(json.dumps({"objects": objects, "eval_objects": eval_objects}))
    return run_dir


def test_an_evaluation_object_is_a_training_object_by_name_or_by_family() -> None:
    assert is_training_object("arch", ["arch", "wave"])
    assert is_training_object("random:3", ["random"])  # a shape of the family trained on
    assert not is_training_object("random-test:3", ["random"])
    assert not is_training_object("random:3", ["random:0", "random:1"])
    assert not is_training_object("arch", ["random"])


@pytest.mark.parametrize(
    "objects, eval_objects, title",
    [
        ("random:0-39", ["random-test:0", "arch"], "held-out objects"),
        ("arch", ["arch"], "training objects"),
        ("random", ["random:3", "arch"], "evaluation objects, 1 of 2 trained on"),
        (None, ["arch"], "evaluation objects"),  # no config.yml: nothing is claimed
    ],
)
def test_the_training_curve_says_held_out_only_for_held_out_objects(
    tmp_path: Path, objects: str | None, eval_objects: list[str], title: str
) -> None:
    run_dir = _write_run(tmp_path / "run", objects, eval_objects)
    assert evaluation_title(run_dir) == title
    left, right = training_curve_figure(run_dir).axes
    assert right.get_title() == f"{title} (deterministic)"
    assert (left.get_ylabel(), right.get_ylabel()) == ("final RMSE [mm]", "mean final RMSE [mm]")


# Tables


def test_the_tables_say_n_a_where_one_run_has_no_spread() -> None:
    curves = tiny_curves({"random": 1}, contacts=30, objects=("arch",))  # RMSE at 25 and 30 contacts
    table = markdown_table(summarise(curves, target_rmse_mm=3.0))
    main, intervals = [line for line in table.splitlines() if line.startswith("| arch | random |")]
    assert "± 0.00" not in table
    assert main.split(" | ")[3:5] == [f"{curves.rmse_mm[('arch', 'random')][0, n]:.2f} ± n/a" for n in (25, 30)]
    assert intervals.split(" | ")[2:] == ["n/a", "n/a |"]
