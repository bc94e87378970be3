"""The ``tactile-explore`` command's plumbing: one grammar for agents and objects, the typed
benchmark function behind the command and the demo, the env's workspace, the figure setup."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image

from agents import AgentSpec
from tactile_bench import cli, runner
from tactile_bench.figure_style import SAVE_DPI, new_figure, rgb_pixels, save_figure
from tactile_bench.plots import benchmark_height_maps_m
from tactile_bench.video import run_and_show
from tactile_env.env import TactileExploreEnv
from tactile_env.workspace import Workspace


def test_agent_specs_follow_the_registry_grammar() -> None:
    assert cli.parse_agents(" gpc:authors_code , random") == ["gpc:authors_code", "random"]
    for bad, message in (("gpx", "unknown agent 'gpx'"), ("gpc:nope", "unknown preset"), ("random,,gpr", "comma")):
        with pytest.raises(cli.UsageError, match=f"--agents: .*{message}"):
            cli.parse_agents(bad)


def test_object_lists_expand_ranges_and_refuse_families() -> None:
    assert cli.parse_objects("arch,random:1-3") == ["arch", "random:1", "random:2", "random:3"]
    for family in ("random", "random-test"):
        with pytest.raises(cli.UsageError, match=f"--objects: .*{family}:SEED"):
            cli.parse_objects(family)


def test_the_run_command_refuses_a_bad_agent_before_any_env(monkeypatch, capsys) -> None:
    monkeypatch.setattr(cli, "run_and_show", lambda *args, **kwargs: pytest.fail("an episode ran"))
    with pytest.raises(SystemExit) as stopped:
        cli.main(["run", "--agent", "gpc:nope"])
    assert stopped.value.code == 2
    assert "--agent: unknown preset" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [
        ("--runs", "0", "must be a positive integer"),
        ("--jobs", "0", "must be a positive integer"),
        ("--contacts", "0", "must be an integer in [1, 10000]"),
        ("--contacts", "10001", "must be an integer in [1, 10000]"),  # the env's MAX_CONTACTS_LIMIT
    ],
)
def test_counts_out_of_range_are_usage_errors(option: str, value: str, message: str, capsys) -> None:
    with pytest.raises(SystemExit) as stopped:
        cli.main(["benchmark", option, value])
    assert stopped.value.code == 2
    assert message in capsys.readouterr().err


def test_the_demo_and_the_command_call_one_typed_benchmark(monkeypatch, tmp_path: Path) -> None:
    calls = []
    monkeypatch.setattr(cli, "benchmark", lambda objects, agents, **options: calls.append((objects, agents, options)))
    cli.main(["demo", "--out", str(tmp_path / "demo")])
    cli.main(["benchmark", "--objects", "arch", "--agents", "grid", "--out", str(tmp_path / "b"),
              "--env-kwargs", "contact_noise_m=0.001", "--reference", "none"])  # fmt: skip
    (demo_objects, demo_agents, demo), (objects, agents, command) = calls
    assert (demo_objects, demo_agents) == (["arch", "block"], ["random", "gpr", "gpc"])
    assert demo == {"out": tmp_path / "demo", "runs": 3, "contacts": 100, "jobs": 2}
    assert (objects, agents) == (["arch"], ["grid"])
    assert command == {
        "out": tmp_path / "b", "runs": 10, "contacts": 150, "jobs": 2, "seed": 0, "backend": "joblib",
        "address": None, "target_rmse_mm": 3.0, "env_kwargs": {"contact_noise_m": 0.001}, "reference": "none",
    }  # fmt: skip


def test_the_benchmark_workspace_is_the_envs() -> None:
    smaller = Workspace(size_x_m=0.1, size_y_m=0.08, query_grid_n=20)
    for env_kwargs in ({}, {"workspace": smaller}):
        env = TactileExploreEnv(object="arch", max_contacts=1, **env_kwargs)
        try:
            assert cli._env_workspace(env_kwargs) == env.workspace
        finally:
            env.close()


def test_only_the_scan_arguments_reach_the_scan() -> None:
    env_kwargs = {"contact_noise_m": 0.001, "random_pose": True, "contact_report": "fingertip", "taxel_noise": 0.1}
    assert runner.scan_kwargs(env_kwargs) == {"random_pose": True, "contact_report": "fingertip"}


def test_agent_files_are_the_learned_agents_only() -> None:
    assert runner.agent_files("gpc:authors_code") == []
    with pytest.raises(ValueError, match="unknown agent"):
        runner.agent_files("gpx")


def test_figures_are_drawn_by_agg_and_saved_at_one_resolution(tmp_path: Path) -> None:
    figure = new_figure(figsize=(2, 1))  # [in]
    figure.subplots().plot([0, 1], [1, 0])
    assert isinstance(figure.canvas, FigureCanvasAgg)
    with Image.open(save_figure(figure, tmp_path / "line.png")) as image:
        assert image.size == (2 * SAVE_DPI, 1 * SAVE_DPI)


def test_a_figure_is_drawn_into_rgb_pixels_only_on_its_agg_canvas() -> None:
    figure = new_figure(figsize=(2, 1), dpi=50)  # [in], [dots per inch]
    figure.subplots().plot([0, 1], [1, 0], color="red", linewidth=4, antialiased=False)
    pixels = rgb_pixels(figure)
    assert pixels.shape == (50, 100, 3) and pixels.dtype == np.uint8
    assert (pixels == [255, 0, 0]).all(axis=2).any()  # the red line is drawn
    with pytest.raises(TypeError, match="Agg canvas"):
        rgb_pixels(Figure())


def test_the_video_of_an_episode_is_a_gif_of_its_frames(tmp_path: Path) -> None:
    path = tmp_path / "episode.gif"
    rows = run_and_show(AgentSpec.parse("random"), "arch", 3, 0, str(path))
    assert [row["step"] for row in rows] == [1, 2, 3]
    with Image.open(path) as gif:
        assert gif.n_frames == 4  # one before each contact and the last


def test_the_pre_scan_reads_each_object_once_without_an_env(monkeypatch) -> None:
    scanned = []
    monkeypatch.setattr(runner, "TactileExploreEnv", lambda *args, **kwargs: pytest.fail("an env was built"))
    monkeypatch.setattr(runner, "scan_object_spec", lambda spec, **kwargs: scanned.append((spec, kwargs)))
    specs = runner.plan(["arch", "random:3"], ["random", "grid"], 2, 3, 0, {"contact_noise_m": 0.001})
    runner._prepare_ground_truths(specs)
    assert scanned == [("arch", {"seed": specs[0].seed}), ("random:3", {"seed": specs[4].seed})]
    scanned.clear()
    runner._prepare_ground_truths(runner.plan(["arch"], ["random"], 2, 3, 0, {"random_pose": True}))
    assert scanned == []  # each seed poses the object anew: nothing to share


def test_a_failing_pre_scan_is_left_to_the_runs(monkeypatch) -> None:
    def broken(spec: str, **kwargs: object) -> None:
        raise FileNotFoundError(spec)

    monkeypatch.setattr(runner, "scan_object_spec", broken)
    runner._prepare_ground_truths(runner.plan(["missing.obj"], ["random"], 1, 3, 0))


def test_the_figure_background_is_the_shown_runs_scan() -> None:
    # the seed poses the object; a coarse scan keeps the test fast
    env_kwargs = {"random_pose": True, "contact_noise_m": 0.001, "ground_truth_spacing_m": 0.02}
    seed = runner.run_seed(0, "arch", 0)  # run 0 of the benchmark, which Fig. 8 shows
    (height_m,) = benchmark_height_maps_m(["arch"], {"arch": seed}, env_kwargs).values()
    env = TactileExploreEnv(object="arch", max_contacts=1, **env_kwargs)
    try:
        env.reset(seed=seed)
        n = env.workspace.query_grid_n
        assert np.array_equal(height_m, env.truth.surface_m.reshape(n, n))
    finally:
        env.close()


def test_the_run_command_gives_its_env_kwargs_to_the_episode(monkeypatch, capsys) -> None:
    calls = []

    def episode(*args, **kwargs):
        calls.append((args, kwargs))
        return [{"step": 2, "rmse_mm": 1.0, "on_object": True}]

    monkeypatch.setattr(cli, "run_and_show", episode)
    argv = ["run", "--agent", "random", "--contacts", "2", "--env-kwargs", "contact_noise_m=0.001", "random_pose=True"]
    assert cli.main(argv) == 0
    ((args, kwargs),) = calls
    assert args == (AgentSpec("random"), "arch", 2, 0, None, 1)
    assert kwargs == {"env_kwargs": {"contact_noise_m": 0.001, "random_pose": True}}
    assert "contact    2: RMSE   1.00 mm" in capsys.readouterr().out
