"""``tactile-explore benchmark --env-kwargs`` and ``--reference``: parsed safely, checked before any run."""

from __future__ import annotations

import json

import pytest

from tactile_bench.cli import main
from tactile_bench.env_kwargs import parse_env_kwargs


def test_env_kwargs_are_literals_or_bare_words() -> None:
    parsed = parse_env_kwargs(["contact_noise_m=0.001", "random_pose=True", "contact_report=fingertip", "x='a b'"])
    assert parsed == {"contact_noise_m": 0.001, "random_pose": True, "contact_report": "fingertip", "x": "a b"}


@pytest.mark.parametrize(
    ("items", "message"),
    [
        (["noise"], "KEY=VALUE"),
        (["max_contacts=3"], "max_contacts is set by --contacts"),
        (["object=arch"], "object is set by --objects"),
        (["a=1", "a=2"], "given twice"),
        (["a=__import__('os').system('true')"], "literal or a bare word"),
    ],
)
def test_bad_env_kwargs_are_refused(items: list[str], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        parse_env_kwargs(items)


@pytest.mark.parametrize(
    "items",
    [["contact_noise_m=-1"], ["no_such_argument=1"], ["contact_noise_m=__import__('os')"]],
)
def test_a_bad_env_kwarg_stops_the_benchmark_before_any_run(tmp_path, capsys, items: list[str]) -> None:
    with pytest.raises(SystemExit) as stopped:
        main(["benchmark", "--objects", "arch", "--agents", "random", "--runs", "1", "--contacts", "2",
              "--jobs", "1", "--out", str(tmp_path), "--env-kwargs", *items])  # fmt: skip
    assert stopped.value.code == 2
    assert "--env-kwargs" in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()


def test_a_reference_outside_the_agents_is_a_usage_error(tmp_path, capsys) -> None:
    with pytest.raises(SystemExit) as stopped:
        main(["benchmark", "--objects", "arch", "--agents", "random", "--runs", "1", "--contacts", "2",
              "--jobs", "1", "--out", str(tmp_path), "--reference", "gpr"])  # fmt: skip
    assert stopped.value.code == 2
    assert "--reference" in capsys.readouterr().err


def test_env_kwargs_enter_the_run_identity_and_the_summary(tmp_path) -> None:
    common = ["benchmark", "--objects", "arch", "--agents", "random,grid", "--runs", "2", "--contacts", "3",
              "--jobs", "1", "--reference", "grid"]  # fmt: skip
    assert main([*common, "--out", str(tmp_path / "plain")]) == 0
    assert main([*common, "--out", str(tmp_path / "noisy"), "--env-kwargs", "contact_noise_m=0.002"]) == 0
    plain = {p.name for p in (tmp_path / "plain" / "runs").glob("*.csv")}
    noisy = {p.name for p in (tmp_path / "noisy" / "runs").glob("*.csv")}
    assert len(plain) == len(noisy) == 4 and not plain & noisy
    summary = json.loads((tmp_path / "noisy" / "summary.json").read_text())
    assert summary["env_kwargs"] == {"contact_noise_m": 0.002}
    assert summary["reference_agent"] == "grid"
    assert "rmse_at_3_p_vs_reference" in summary["objects"]["arch"]["random"]


def test_cache_command_reports_and_clears_the_scans(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.setenv("TACTILE_ENV_CACHE_DIR", str(tmp_path))
    (tmp_path / "ground_truth_0123.npz").write_bytes(b"x" * 1000)
    assert main(["cache"]) == 0
    assert "1 scan(s)" in capsys.readouterr().out
    assert main(["cache", "--clear"]) == 0
    out = capsys.readouterr().out
    assert "removed 1 scan(s)" in out and "0 scan(s)" in out
    assert not list(tmp_path.glob("ground_truth_*.npz"))
