"""The command line checks the whole plan before the first run; a mistake is a usage error, exit status 2."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from agents import AGENT_NAMES
from tactile_bench import cli

WEDGE = str(Path(__file__).parent / "data" / "wedge.obj")


@pytest.fixture
def no_runs(monkeypatch):
    """Fail the test if a benchmark or an episode starts."""
    monkeypatch.setattr(cli, "run_benchmark", lambda *args, **kwargs: pytest.fail("the benchmark started"))
    monkeypatch.setattr(cli, "run_and_show", lambda *args, **kwargs: pytest.fail("the episode started"))


def _usage_error(argv: list[str], capsys) -> str:
    """The message of the usage error that ``tactile-explore ARGV`` stops with."""
    with pytest.raises(SystemExit) as stopped:
        cli.main(argv)
    assert stopped.value.code == 2
    err = capsys.readouterr().err
    command = argv[0]
    assert err.startswith(f"usage: tactile-explore {command}")  # as argparse reports its own mistakes
    (message,) = re.findall(rf"^tactile-explore {command}: error: (.*)$", err, flags=re.MULTILINE)
    return message


def _benchmark(tmp_path: Path, *options: str) -> list[str]:
    return ["benchmark", "--runs", "1", "--contacts", "3", "--jobs", "1", "--out", str(tmp_path / "out"), *options]


@pytest.mark.parametrize(
    ("options", "expected"),
    [
        (["--objects", "teapot"], "--objects: unknown object 'teapot'"),
        (["--objects", "arch,missing.obj"], "--objects: .*missing.obj"),
        (["--objects", "random"], "--objects: .*random:SEED"),
        (["--agents", "gpx"], "--agents: unknown agent 'gpx'"),
        (["--agents", "random,gpc:foo"], "--agents: unknown preset 'foo'"),
        (["--agents", "random,"], "--agents: an agent list"),
        (["--agents", "learned:{tmp}/missing.zip"], "--agents: learned:.*missing.zip .*no model at"),
        (["--agents", "learned:{tmp}/missing.pt"], "--agents: learned:.*missing.pt .*no policy file"),
        (["--agents", "learned:{tmp}/damaged.pt"], "--agents: learned:.*damaged.pt .*not a JSON description"),
        (["--agents", "learned:{tmp}/model.onnx"], "--agents: learned:.*model.onnx .*path must name a policy"),
        (["--env-kwargs", "contact_noise_m=-1"], "--env-kwargs: contact_noise_m must be a finite number >= 0"),
        (["--env-kwargs", "no_such_argument=1"], "--env-kwargs: .*no_such_argument"),
        (["--env-kwargs", "contact_report=elbow"], "--env-kwargs: .*contact_report"),
        (["--env-kwargs", "noise"], "--env-kwargs takes KEY=VALUE"),
        (["--env-kwargs", "x=__import__('os')"], "--env-kwargs: the value of x must be a Python literal"),
        (["--env-kwargs", "max_contacts=3"], "--env-kwargs: max_contacts is set by --contacts"),
        # the env is built on arch; the scale fails on the mesh, which loads with the default arguments
        (["--objects", f"arch,{WEDGE}", "--env-kwargs", "mesh_scale=10.0"], "--env-kwargs: object .*wedge.obj: mesh"),
        (["--agents", "random", "--reference", "gpr"], "--reference 'gpr' is not one of --agents"),
    ],
)
def test_a_mistake_in_the_benchmark_plan_stops_it_before_any_run(
    tmp_path: Path, capsys, no_runs, options: list[str], expected: str
) -> None:
    (tmp_path / "damaged.pt").write_bytes(b"not weights")
    (tmp_path / "damaged.json").write_text("{not json", encoding="utf-8")
    options = [option.replace("{tmp}", str(tmp_path)) for option in options]
    assert re.search(expected, _usage_error(_benchmark(tmp_path, *options), capsys))
    assert not (tmp_path / "out").exists()  # no runs folder, no results


def test_a_policy_trained_for_one_budget_is_refused_for_another_before_any_run(tmp_path: Path, capsys, no_runs) -> None:
    pytest.importorskip("stable_baselines3")  # the train extra loads the policy
    ppo = "learned:agents/policies/ppo_tactile.pt"  # an SB3 policy: its observation fixes max_contacts=150
    message = _usage_error(_benchmark(tmp_path, "--agents", f"random,{ppo}", "--contacts", "30"), capsys)
    assert f"--agents: {ppo} (with --contacts 30)" in message and "max_contacts=150" in message
    assert not (tmp_path / "out").exists()
    message = _usage_error(["run", "--agent", ppo, "--contacts", "30"], capsys)
    assert f"--agent: {ppo} (with --contacts 30)" in message and "max_contacts=150" in message


def test_the_shipped_explorer_passes_the_checks_for_any_budget() -> None:
    # The distilled explorer reads maps and the budget used, not a max_contacts-long table.
    pytest.importorskip("torch")
    cli.check_plan(["arch"], ["learned"], 30, {})


def test_a_plan_that_is_right_passes_the_checks(tmp_path: Path) -> None:
    # every kind of object and agent spec, and env arguments that apply to every object
    cli.check_plan(["arch", "random:3", WEDGE], ["random", "gpc:authors_code", "oracle"], 5, {"contact_noise_m": 0.001})
    cli.check_plan(["random-test"], ["grid"], 5, {"random_pose": True}, objects_option="--object")


def test_the_shipped_explorer_passes_the_checks_for_its_training_budget() -> None:
    pytest.importorskip("torch")
    cli.check_plan(["arch"], ["learned"], 150, {})


@pytest.mark.parametrize(
    ("options", "expected"),
    [
        (["--video", "{tmp}/episode.avi"], "--video: the video must be a .gif or an .mp4 file, got .*episode.avi"),
        (["--video", "{tmp}/episode"], "--video: the video must be a .gif or an .mp4 file"),
        (["--video", "{tmp}/folder.gif"], "--video: .*folder.gif' is a folder"),
        (["--object", "teapot"], "--object: unknown object 'teapot'"),
        (["--agent", "gpc:foo"], "--agent: unknown preset 'foo'"),
        (["--agent", "learned:{tmp}/missing.zip"], "--agent: learned:.*missing.zip .*no model at"),
        (["--env-kwargs", "contact_noise_m=-1"], "--env-kwargs: contact_noise_m must be a finite number >= 0"),
        (["--env-kwargs", "render_mode=human"], "--env-kwargs: render_mode is set by run --video"),
        (["--contacts", "0"], "argument --contacts: must be an integer in"),
    ],
)
def test_a_mistake_in_the_run_command_stops_it_before_the_episode(
    tmp_path: Path, capsys, no_runs, options: list[str], expected: str
) -> None:
    (tmp_path / "folder.gif").mkdir()
    options = [option.replace("{tmp}", str(tmp_path)) for option in options]
    assert re.search(expected, _usage_error(["run", "--contacts", "3", *options], capsys))
    assert [path.name for path in tmp_path.iterdir()] == ["folder.gif"]  # no video written


def _command_parsers() -> dict[str, argparse.ArgumentParser]:
    parser = cli.build_parser()
    minimal = {"benchmark": [], "run": [], "cache": [], "demo": []}
    return {name: parser.parse_args([name, *argv]).command_parser for name, argv in minimal.items()}


def _flat(text: str) -> str:
    """Help text on one line, as written (argparse wraps it, and breaks words at hyphens)."""
    return re.sub(r"-\s+", "-", " ".join(text.split()))


def test_every_option_has_help_with_its_default() -> None:
    for name, parser in _command_parsers().items():
        assert issubclass(parser.formatter_class, argparse.ArgumentDefaultsHelpFormatter), name
        text = _flat(parser.format_help())
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            assert action.help, f"{name} {action.option_strings} has no help"
            assert f"(default: {action.default})" in text or f"(default: {action.default!r})" in text, (
                name,
                action.option_strings,
            )
    benchmark = _flat(_command_parsers()["benchmark"].format_help())
    for shown in ("runs per object and agent (default: 10)", "(default: 150)", "(default: 2)", "(default: results)"):
        assert shown in benchmark


def test_the_help_is_plain_text_and_lists_the_agents() -> None:
    top = cli.build_parser().format_help()
    assert "``" not in top and ":func:" not in top
    for parser in _command_parsers().values():
        assert "``" not in parser.format_help()
    (agent,) = (action for action in _command_parsers()["run"]._actions if "--agent" in action.option_strings)
    for name in AGENT_NAMES:
        assert re.search(rf"\b{name}\b", agent.help or ""), name
    assert "gpc:authors_code" in (agent.help or "")


def test_the_help_says_that_ray_runs_jobs_at_once() -> None:
    assert "with --backend ray the Ray tasks in flight" in _flat(_command_parsers()["benchmark"].format_help())
