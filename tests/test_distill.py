"""python -m train --algo distill: a tiny run end to end, --resume (a damaged shard redone, a DAgger round
added, the worker count irrelevant), a fit stopped by SIGTERM and resumed, shards and configs read as untrusted,
the objects kept apart, the selection on validation shapes only."""

import itertools
import os
import shutil
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

import agents
from agents.acquisition import load_model
from tactile_bench import runner
from tactile_bench.runner import run_seed
from tactile_env.cells import CellGrid
from tactile_env.env import TactileExploreEnv
from tactile_env.workspace import Workspace
from train.cli import main
from train.distill import collect as collect_module
from train.distill import evaluate as evaluation
from train.distill import layout
from train.distill.collect import load_states
from train.distill.config import DEFAULT_CONFIG_FILE, DistillConfig, resolve
from train.distill.evaluate import HELDOUT, VALIDATION, selection_score
from train.distill.fit import fit_round, load_checkpoint, new_fit, save_checkpoint
from train.distill.plot import round_curves
from train.distill.run import read_config, select_round
from train.distill.shards import DamagedShardError, load_shard
from train.plot import main as plot_main

MAX_CONTACTS = 8
#: The shipped file with a tiny schedule: 2 episodes of 8 contacts, a net of width 2, 5 steps, scans at 1 cm.
TINY = {
    "env_kwargs": {"object": "random:0-3", "max_contacts": MAX_CONTACTS, "ground_truth_spacing_m": 0.01},
    "rounds": 1,
    "episodes_per_round": 2,
    "width": 2,
    "dilations": [2],
    "steps_per_round": [5],
    "batch_size": 4,
    "validation_objects": "random:1000",
    "validation_runs": 1,
    "eval_runs": 1,
}


def _yaml(path: Path, **changes) -> Path:
    data = yaml.safe_load(DEFAULT_CONFIG_FILE.read_text())
    data["TactileExplore-v0"].update({**TINY, **changes})
    path.write_text(yaml.safe_dump(data))
    return path


def _argv(out: Path, conf: Path, *extra: str) -> list[str]:
    return ["--algo", "distill", "--config", str(conf), "--out", str(out), "--eval-objects", "random-test:0",
            "--no-progress-bar", *extra]  # fmt: skip


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("distill")
    out = base / "tiny"
    main(_argv(out, _yaml(base / "tiny.yml")))
    return out


def _shard_arrays(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as archive:
        return {key: archive[key] for key in archive.files}


def test_a_run_directory_holds_shards_checkpoints_models_evaluations_and_the_policy(run_dir):
    config = read_config(run_dir)
    assert config.algo == "distill" and config.seed == 0 and config.eval_objects == ("random-test:0",)
    assert [layout.shard_path(run_dir, 0, e).is_file() for e in range(2)] == [True, True]
    assert [path.name for _, _, path in layout.checkpoints(run_dir)] == ["round00_step000005.pt"]
    header = (run_dir / "evaluations.csv").read_text().splitlines()[0]
    assert header == "round,set,object,run,seed,rmse_mm_8,start_rmse_mm,median_decision_ms"
    rows = (run_dir / "evaluations.csv").read_text().splitlines()[1:]
    assert sorted(row.split(",")[1:3] for row in rows) == [[HELDOUT, "random-test:0"], [VALIDATION, "random:1000"]]
    rounds = yaml.safe_load((run_dir / "rounds.json").read_text())
    assert rounds["0"]["states"] > 0 and rounds["0"]["label_ms_per_state"] > 0 and "heldout_rmse_mm" in rounds["0"]
    policy = run_dir / "policy.pt"
    assert policy.read_bytes() == layout.model_path(run_dir, 0).read_bytes()
    assert load_model(policy).description["training"]["round"] == 0
    env = TactileExploreEnv(object="arch", max_contacts=MAX_CONTACTS, ground_truth_spacing_m=0.01)
    observation, _ = env.reset(seed=0)
    agent = agents.AgentSpec.parse(f"learned:{policy}").make(env, seed=0)
    for _ in range(3):
        action, _ = agent.predict(observation)
        observation, *_ = env.step(action)
    assert agent.algo_ == "distill"
    env.close()


def test_resume_redoes_a_damaged_shard_and_adds_a_dagger_round_with_two_workers(run_dir, tmp_path):
    out = tmp_path / "resumed"
    shutil.copytree(run_dir, out)
    damaged = layout.shard_path(out, 0, 1)
    original = _shard_arrays(damaged)
    damaged.write_bytes(b"not an npz")
    with pytest.warns(UserWarning, match=r"episode001\.npz is damaged"):
        main(["--out", str(out), "--resume", "--rounds", "2", "--n-jobs", "2", "--no-progress-bar"])
    redone = _shard_arrays(damaged)  # collected again by a worker of two, first by the only one
    assert redone.keys() == original.keys()
    for key in original:
        np.testing.assert_array_equal(redone[key], original[key])
    assert layout.model_path(out, 1).is_file() and layout.shard_path(out, 1, 1).is_file()
    config = yaml.safe_load((out / "config.yml").read_text())
    assert config["rounds"] == 2 and len(config["resumes"]) == 1
    evaluations = yaml.safe_load((out / "evaluations.json").read_text())
    assert {row["round"] for row in evaluations["rows"]} == {0, 1}
    assert evaluations["selected_round"] in (0, 1)


def test_a_fit_stopped_part_way_goes_on_from_its_checkpoint_as_if_never_stopped(run_dir, tmp_path):
    config = DistillConfig.from_dict({**read_config(run_dir).to_dict(), "steps_per_round": [6]})
    grid = CellGrid(Workspace(), config.n_cells)
    pool, damaged = load_states(config, run_dir, [(0, 0), (0, 1)])
    assert not damaged
    whole = new_fit(config)
    assert fit_round(whole, pool, config, 0, grid) is not None
    stopped = new_fit(config)
    assert fit_round(stopped, pool, config, 0, grid, should_stop=lambda: stopped.step >= 3) is None
    resumed = load_checkpoint(save_checkpoint(tmp_path / "round00_step000003.pt", stopped), config)
    assert (resumed.round_index, resumed.step) == (0, 3)
    assert fit_round(resumed, pool, config, 0, grid) is not None
    for name, tensor in whole.net.state_dict().items():
        torch.testing.assert_close(resumed.net.state_dict()[name], tensor, rtol=0, atol=0)
    assert resumed.losses == whole.losses


def test_sigterm_saves_the_fit_and_exits_143(tmp_path, capsys):
    out = tmp_path / "stopped"
    conf = _yaml(tmp_path / "long.yml", steps_per_round=[100_000], validation_objects="", validation_runs=0)

    def terminate_once_the_fit_runs() -> None:
        deadline = time.monotonic() + 120
        while not layout.shard_path(out, 0, 1).is_file() and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)
        os.kill(os.getpid(), signal.SIGTERM)

    killer = threading.Thread(target=terminate_once_the_fit_runs, daemon=True)
    killer.start()
    with pytest.raises(SystemExit) as stopped:
        main(_argv(out, conf, "--eval-freq", "0"))
    killer.join()
    assert stopped.value.code == 143
    assert "continue with: python -m train --out" in capsys.readouterr().err
    [(round_index, step, path)] = layout.checkpoints(out)
    assert round_index == 0 and 0 < step < 100_000
    assert load_checkpoint(path, read_config(out)).step == step


def test_a_shard_is_read_as_untrusted(run_dir, tmp_path):
    config = read_config(run_dir)
    source = layout.shard_path(run_dir, 0, 0)
    kwargs = {"n_cells": 40, "digest": config.collection_digest(), "round_index": 0, "episode": 0, "max_contacts": 8}
    assert load_shard(source, **kwargs)["target"].dtype == np.float32
    arrays = _shard_arrays(source)
    for change, message in [
        ({"target": np.full_like(arrays["target"], np.nan)}, "non-finite"),
        ({"target": arrays["target"].astype(np.float64)}, "float32"),
        ({"features": arrays["features"][:, :5]}, "shape"),
        ({"features": arrays["features"] + 9}, "range"),
        ({"digest": np.array("another run")}, "another configuration"),
        ({"episode": np.array(3)}, "episode must be 0"),
        ({"step": arrays["step"] + 100}, "steps must lie"),
    ]:
        path = tmp_path / "shard.npz"
        np.savez(path, **{**arrays, **change})
        with pytest.raises(DamagedShardError, match=message):
            load_shard(path, **kwargs)
    np.savez(tmp_path / "pickled.npz", **arrays, extra=np.array([object()], dtype=object))
    with pytest.raises(DamagedShardError, match=r"not a readable npz|arrays"):
        load_shard(tmp_path / "pickled.npz", **kwargs)


def test_training_validation_and_held_out_objects_are_kept_apart(tmp_path):
    conf = _yaml(tmp_path / "c.yml")
    assert resolve(config_file=conf).validation_objects == ("random:1000",)
    for kwargs, message in [
        ({"objects": "arch"}, "train-family shapes random:K only"),
        ({"objects": "random"}, "fixed"),
        ({"objects": "random-test:0-3"}, "train-family shapes random:K only"),
        ({"objects": "random:999-1000"}, "must not be trained on"),
        ({"eval_objects": ("random:2",)}, "held out"),
    ]:
        with pytest.raises(ValueError, match=message):
            resolve(config_file=conf, **kwargs)
    with pytest.raises(ValueError, match="unknown key"):
        resolve(config_file=_yaml(tmp_path / "d.yml", surprise=1))
    with pytest.raises(ValueError, match=r"max_contacts must be an integer in \[1, 10000\], got 20000"):
        resolve(config_file=conf, max_contacts=20000)


def test_the_cosine_schedule_anneals_each_rounds_fit_and_a_stopped_fit_resumes_on_it(run_dir, tmp_path):
    config = DistillConfig.from_dict(
        {**read_config(run_dir).to_dict(), "steps_per_round": [8, 4], "learning_rate_schedule": "cosine"}
    )
    rates = [config.learning_rate_at(0, k) for k in range(8)]
    assert rates[0] == config.learning_rate and rates[4] == pytest.approx(config.learning_rate / 2, rel=1e-12)
    assert all(later < earlier for earlier, later in itertools.pairwise(rates))
    assert config.learning_rate_at(1, 2) == pytest.approx(config.learning_rate / 2, rel=1e-12)  # restarts per round
    constant = read_config(run_dir)
    assert constant.learning_rate_schedule == "constant"
    assert {constant.learning_rate_at(1, k) for k in range(5)} == {constant.learning_rate}
    grid = CellGrid(Workspace(), config.n_cells)
    pool, _ = load_states(config, run_dir, [(0, 0), (0, 1)])
    seen = []
    whole = new_fit(config)
    assert fit_round(whole, pool, config, 0, grid, on_step=lambda: seen.append(whole.optimizer.param_groups[0]["lr"]))
    assert seen == rates
    stopped = new_fit(config)
    assert fit_round(stopped, pool, config, 0, grid, should_stop=lambda: stopped.step >= 3) is None
    resumed = load_checkpoint(save_checkpoint(tmp_path / "round00_step000003.pt", stopped), config)
    assert fit_round(resumed, pool, config, 0, grid) is not None
    for name, tensor in whole.net.state_dict().items():
        torch.testing.assert_close(resumed.net.state_dict()[name], tensor, rtol=0, atol=0)
    # And the schedule changes the weights: the constant rate's fit of the same states differs.
    flat_config = DistillConfig.from_dict({**config.to_dict(), "learning_rate_schedule": "constant"})
    flat = new_fit(flat_config)
    assert fit_round(flat, pool, flat_config, 0, grid) is not None
    assert any(not torch.equal(flat.net.state_dict()[k], v) for k, v in whole.net.state_dict().items())


def test_the_collection_scans_by_the_training_scan_method_and_the_evaluations_by_the_envs_default(run_dir, monkeypatch):
    taps = read_config(run_dir)
    assert taps.training_scan_method == "taps"
    config = DistillConfig.from_dict({**taps.to_dict(), "training_scan_method": "height_field"})
    assert config.collection_digest() != taps.collection_digest()  # its shards are another run's
    made = []

    def recording(where):
        def make(*args, **kwargs):
            made.append((where, kwargs.get("scan_method", "taps")))
            return TactileExploreEnv(*args, **kwargs)

        return make

    monkeypatch.setattr(collect_module, "TactileExploreEnv", recording("collection"))
    monkeypatch.setattr(runner, "TactileExploreEnv", recording("evaluation"))
    arrays, _ = collect_module.collect_episode(config, 0, 0, None)
    assert len(arrays["target"]) > 0
    row = evaluation._episode(run_dir / "policy.pt", "random:1000", 0, config, VALIDATION, 0)
    assert row["set"] == VALIDATION
    assert made == [("collection", "height_field"), ("evaluation", "taps")]
    data = taps.to_dict()
    del data["training_scan_method"]
    assert DistillConfig.from_dict(data).collection_digest() == taps.collection_digest()
    with pytest.raises(ValueError, match="training_scan_method"):
        DistillConfig.from_dict({**data, "training_scan_method": "rays"})
    with pytest.raises(ValueError, match="without object, max_contacts and scan_method"):
        DistillConfig.from_dict({**data, "env_kwargs": {"scan_method": "height_field"}})


def test_a_run_made_before_the_schedule_was_a_field_reads_as_a_constant_rate(run_dir):
    data = read_config(run_dir).to_dict()
    del data["learning_rate_schedule"]
    assert DistillConfig.from_dict(data).learning_rate_schedule == "constant"
    with pytest.raises(ValueError, match="learning_rate_schedule"):
        DistillConfig.from_dict({**data, "learning_rate_schedule": "linear"})


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--timesteps", "5"], "--timesteps belong to the SB3"),
        (["--eval-freq", "5"], "takes only 0"),
        (["--objects", "arch"], "train-family"),
    ],
)
def test_bad_distill_arguments_are_usage_errors(tmp_path, capsys, extra, message):
    with pytest.raises(SystemExit) as error:
        main(_argv(tmp_path / "run", _yaml(tmp_path / "c.yml"), *extra))
    assert error.value.code == 2 and message in capsys.readouterr().err


def test_a_run_is_not_overwritten_and_a_resume_changes_only_its_rounds(run_dir, tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(_argv(run_dir, _yaml(tmp_path / "c.yml")))
    assert "already holds a run" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--out", str(run_dir), "--resume", "--seed", "3"])
    assert "--seed cannot change a resumed run" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--algo", "ppo", "--out", str(tmp_path / "p"), "--n-jobs", "2"])
    assert "--n-jobs belong to --algo distill" in capsys.readouterr().err


def test_the_round_shipped_is_chosen_on_validation_rows_only(run_dir):
    config = DistillConfig.from_dict({**read_config(run_dir).to_dict(), "rounds": 2})

    def row(round_index, set_name, rmse_mm):
        return {"round": round_index, "set": set_name, "rmse_mm_8": rmse_mm}

    rows = [row(0, VALIDATION, 2.0), row(1, VALIDATION, 1.0), row(0, HELDOUT, 0.1), row(1, HELDOUT, 9.0)]
    assert select_round(rows, config) == 1
    assert select_round([r for r in rows if r["set"] == HELDOUT], config) == 1  # no validation: the last round
    with pytest.raises(ValueError, match="validation episodes only"):
        selection_score(rows, config)


def test_the_training_curve_of_a_distill_run_has_its_rounds_and_refuses_the_sb3_csv(run_dir, tmp_path, capsys):
    curves = round_curves(run_dir / "evaluations.csv")
    rows = (run_dir / "evaluations.csv").read_text().splitlines()[1:]
    validation = [r for r in rows if f",{VALIDATION}," in r]
    assert set(curves) <= {VALIDATION, HELDOUT} and curves[VALIDATION]
    counts, rmse_mm = curves[VALIDATION][0]
    assert list(counts) == [MAX_CONTACTS] and len(rmse_mm) == 1 and np.isfinite(rmse_mm).all()
    first_round = [float(r.split(",")[5]) for r in validation if r.startswith("0,")]
    assert rmse_mm[0] == pytest.approx(np.mean(first_round))
    png = tmp_path / "curve.png"
    plot_main([str(run_dir), "--png", str(png)])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(SystemExit) as exit_info:
        plot_main([str(run_dir), "--csv", str(tmp_path / "x.csv")])
    assert exit_info.value.code == 2 and "a distill run has rounds" in capsys.readouterr().err


def test_runs_of_every_seed_are_evaluated_on_the_benchmarks_default_episodes(monkeypatch, tmp_path):
    config = resolve(config_file=_yaml(tmp_path / "tiny.yml", validation_runs=2), seed=3, eval_objects=("arch",))
    seeds = []

    def fake_episode(spec):
        seeds.append((spec.object, spec.run, spec.seed))
        return [{"rmse_mm": 1.0, "start_rmse_mm": 2.0, "decision_ms": 0.1}] * config.max_contacts

    monkeypatch.setattr(evaluation, "run_episode", fake_episode)
    rows = list(evaluation.evaluate(tmp_path / "round00.pt", config, 0, n_jobs=1))
    expected = [("random:1000", 0), ("random:1000", 1), ("arch", 0)]
    assert sorted(seeds) == sorted((obj, run, run_seed(0, obj, run)) for obj, run in expected)
    assert sorted(row["seed"] for row in rows) == sorted(seed for _, _, seed in seeds)
