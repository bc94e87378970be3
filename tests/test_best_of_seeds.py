"""python -m train.best_of_seeds: a tiny distillation per seed, the choice on validation shapes, reuse, refusals."""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import os
import shlex
import shutil
import signal
import threading
import time
from pathlib import Path

import pytest

import train.best_of_seeds as best
from tests.test_distill import _yaml
from train.distill import layout
from train.distill.config import resolve
from train.distill.evaluate import selection_score
from train.plot import main as plot_main

SEEDS = (1, 0)


def _tiny_config(tmp_path: Path, **changes):
    return resolve(config_file=_yaml(tmp_path / "tiny.yml", validation_runs=1, **changes), eval_objects=())


@pytest.fixture(scope="module")
def selection_dir(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("best_of_seeds")
    best.best_of_seeds(_tiny_config(base), SEEDS, base / "out", validation_runs=2, progress_bar=False)
    return base / "out"


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_each_seed_has_its_run_and_the_lowest_validation_score_is_shipped(selection_dir):
    selection = json.loads((selection_dir / best.SELECTION_JSON).read_text())
    scores = {int(seed): entry["validation_score_mm"] for seed, entry in selection["seeds"].items()}
    assert sorted(scores) == sorted(SEEDS)
    chosen = min(SEEDS, key=lambda seed: (scores[seed], SEEDS.index(seed)))
    assert selection["selected_seed"] == chosen
    for suffix in (".pt", ".json"):
        shipped = (selection_dir / "policy").with_suffix(suffix)
        assert shipped.read_bytes() == (selection_dir / f"seed{chosen}" / "policy").with_suffix(suffix).read_bytes()
    for seed in SEEDS:
        config = json.loads((selection_dir / f"seed{seed}" / "policy.json").read_text())["training"]["config"]
        assert config["seed"] == seed
        assert selection["seeds"][str(seed)]["policy_sha256"] == _sha256(selection_dir / f"seed{seed}" / "policy.pt")


def test_the_scores_are_the_mean_of_the_episodes_in_the_csv(selection_dir, tmp_path):
    config = _tiny_config(tmp_path)
    with open(selection_dir / best.SELECTION_CSV, newline="") as stream:
        rows = list(csv.DictReader(stream))
    selection = json.loads((selection_dir / best.SELECTION_JSON).read_text())
    for seed in SEEDS:
        mine = [row for row in rows if int(row["distill_seed"]) == seed]
        assert [(row["object"], int(row["run"])) for row in mine] == [("random:1000", 0), ("random:1000", 1)]
        as_rows = [
            {"set": "validation", **{key: float(value) for key, value in row.items() if key.startswith("rmse_mm_")}}
            for row in mine
        ]
        assert selection["seeds"][str(seed)]["validation_score_mm"] == pytest.approx(
            selection_score(as_rows, config), rel=1e-12
        )


def test_the_same_command_again_reuses_the_runs_and_the_scores(selection_dir, tmp_path, monkeypatch):
    def no_scoring(*args, **kwargs):
        raise AssertionError("a score recorded for the same policy and episodes was made again")

    def no_fit(*args, **kwargs):
        raise AssertionError("a finished run was fitted again")

    monkeypatch.setattr(best, "_validation_rows", no_scoring)
    monkeypatch.setattr("train.distill.run.fit_round", no_fit)
    before = json.loads((selection_dir / best.SELECTION_JSON).read_text())
    chosen, scores = best.best_of_seeds(
        _tiny_config(tmp_path), SEEDS, selection_dir, validation_runs=2, progress_bar=False
    )
    assert chosen == before["selected_seed"]
    assert scores == {int(s): e["validation_score_mm"] for s, e in before["seeds"].items()}


@pytest.mark.parametrize(("rmse_of_seed", "expected"), [({1: 1.0, 0: 1.0}, 1), ({1: 1.5, 0: 1.2}, 0)])
def test_more_validation_runs_score_again_and_the_lowest_score_or_the_first_seed_of_a_tie_ships(
    selection_dir, tmp_path, monkeypatch, rmse_of_seed, expected
):
    calls = []

    def rows(policy, config, validation_runs, n_jobs, progress_bar):
        calls.append(config.seed)
        rmse = rmse_of_seed[config.seed]
        return [{"set": "validation", **{f"rmse_mm_{c}": rmse for c in config.report_contacts}}] * validation_runs

    monkeypatch.setattr(best, "_validation_rows", rows)
    copy = shutil.copytree(selection_dir, tmp_path / "copy")
    chosen, scores = best.best_of_seeds(_tiny_config(tmp_path), SEEDS, copy, validation_runs=3, progress_bar=False)
    assert calls == list(SEEDS)
    assert scores == rmse_of_seed
    assert chosen == expected
    assert (copy / "policy.pt").read_bytes() == (copy / f"seed{expected}" / "policy.pt").read_bytes()
    assert json.loads((copy / best.SELECTION_JSON).read_text())["selected_seed"] == expected


def test_a_seeds_folder_holding_a_run_of_another_config_is_refused(selection_dir, tmp_path):
    other = _tiny_config(tmp_path, learning_rate=1e-3)
    with pytest.raises(ValueError, match="differs in learning_rate"):
        best.best_of_seeds(other, SEEDS, selection_dir, progress_bar=False)


@pytest.mark.parametrize(
    ("seeds", "message"),
    [((), "at least one seed"), ((0, 2, 0), r"repeated: \[0\]"), ((-1,), "non-negative")],
)
def test_bad_seeds_are_refused(seeds, message, tmp_path):
    with pytest.raises(ValueError, match=message):
        best.best_of_seeds(_tiny_config(tmp_path), seeds, tmp_path / "out", progress_bar=False)
    assert not (tmp_path / "out").exists()


def test_a_config_without_validation_shapes_or_runs_is_refused(tmp_path):
    config = dataclasses.replace(_tiny_config(tmp_path), validation_objects=())
    with pytest.raises(ValueError, match="no validation_objects"):
        best.best_of_seeds(config, (0,), tmp_path / "out", progress_bar=False)
    with pytest.raises(ValueError, match="validation_runs must be an integer >= 1"):
        best.best_of_seeds(_tiny_config(tmp_path), (0,), tmp_path / "out", validation_runs=0, progress_bar=False)


def test_the_command_line_reports_bad_seeds_as_usage_errors(tmp_path, capsys):
    with pytest.raises(SystemExit) as stopped:
        best.main(["--seeds", "3", "3", "--out", str(tmp_path / "out"), "--no-progress-bar"])
    assert stopped.value.code == 2
    assert "repeated: [3]" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        best.main(["--seeds", "x", "--out", str(tmp_path / "out")])
    assert "--seeds" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_the_command_line_ships_the_chosen_seed_and_prints_every_score(tmp_path, capsys):
    conf = _yaml(tmp_path / "tiny.yml", validation_runs=1)
    out = tmp_path / "out"
    best.main(["--config", str(conf), "--seeds", "2", "--validation-runs", "1", "--eval-objects", "random-test:0",
               "--out", str(out), "--no-progress-bar"])  # fmt: skip
    printed = capsys.readouterr().out
    score = json.loads((out / best.SELECTION_JSON).read_text())["seeds"]["2"]["validation_score_mm"]
    assert f"seed 2: validation score {score:.3f} mm  <- shipped" in printed
    assert f"saved {out / 'policy.pt'} (seed 2" in printed
    with open(out / "seed2" / "evaluations.csv", newline="") as stream:
        evaluated = {row["object"] for row in csv.DictReader(stream)}
    assert evaluated == {"random:1000", "random-test:0"}


def test_sigterm_during_a_seeds_fit_saves_it_and_says_how_to_continue(tmp_path, capsys):
    out = tmp_path / "out"
    conf = _yaml(tmp_path / "long.yml", steps_per_round=[100_000], validation_runs=1)

    def terminate_once_the_fit_runs() -> None:
        deadline = time.monotonic() + 120
        while not layout.shard_path(out / "seed4", 0, 1).is_file() and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)
        os.kill(os.getpid(), signal.SIGTERM)

    argv = ["--config", str(conf), "--seeds", "4", "5", "--eval-objects", "random-test:0", "--out", str(out),
            "--no-progress-bar"]  # fmt: skip
    killer = threading.Thread(target=terminate_once_the_fit_runs, daemon=True)
    killer.start()
    with pytest.raises(SystemExit) as stopped:
        best.main(argv)
    killer.join()
    assert stopped.value.code == 143
    assert f"continue with: python -m train.best_of_seeds {shlex.join(argv)}" in capsys.readouterr().err
    [(round_index, step, _)] = layout.checkpoints(out / "seed4")
    assert round_index == 0 and 0 < step < 100_000
    assert not (out / "seed5").exists() and not (out / "policy.pt").exists()


def test_a_damaged_record_in_selection_json_is_scored_again(selection_dir, tmp_path, monkeypatch):
    copy = shutil.copytree(selection_dir, tmp_path / "copy")
    selection = json.loads((copy / best.SELECTION_JSON).read_text())
    selection["seeds"]["1"]["rows"] = [{"set": "validation"}, {"set": "validation"}]  # no RMSE columns
    selection["seeds"]["0"]["rows"] = "not rows"
    (copy / best.SELECTION_JSON).write_text(json.dumps(selection))
    scored = []
    original = best._validation_rows

    def recording(policy, config, *args):
        scored.append(config.seed)
        return original(policy, config, *args)

    monkeypatch.setattr(best, "_validation_rows", recording)
    _, scores = best.best_of_seeds(_tiny_config(tmp_path), SEEDS, copy, validation_runs=2, progress_bar=False)
    assert scored == list(SEEDS)
    before = json.loads((selection_dir / best.SELECTION_JSON).read_text())["seeds"]
    assert scores == {int(s): e["validation_score_mm"] for s, e in before.items()}


def test_the_training_curve_of_a_choice_among_seeds_points_at_its_runs(selection_dir, capsys):
    with pytest.raises(SystemExit) as stopped:
        plot_main([str(selection_dir)])
    assert stopped.value.code == 2
    assert f"plot one of its runs: {selection_dir / 'seed0'}, {selection_dir / 'seed1'}" in capsys.readouterr().err
