"""The benchmark runner: CSV schema, shared seeds, resume after interruption, failures, Ray, CLI errors."""

import csv
import json
import sys

import numpy as np
import pytest

from tactile_bench import cli, runner
from tactile_bench.runner import RESULT_COLUMNS, plan, run_benchmark
from tactile_bench.summary import load_curves, summarise


def _rows(path):
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def test_results_csv_schema_and_shared_seeds(tmp_path):
    specs = plan(["arch"], ["random", "grid"], runs=2, contacts=5, base_seed=0)
    assert {s.seed for s in specs if s.run == 0} == {specs[0].seed}  # every agent meets the same episode
    assert specs[0].seed != next(s for s in specs if s.run == 1).seed
    counts = run_benchmark(specs, tmp_path, jobs=1)
    assert counts == {"skipped": 0, "done": 4, "failed": 0}
    with (tmp_path / "results.csv").open(newline="") as handle:
        header = next(csv.reader(handle))
    assert tuple(header) == RESULT_COLUMNS
    rows = _rows(tmp_path / "results.csv")
    assert len(rows) == 4 * 5
    assert [int(r["step"]) for r in rows[:5]] == [1, 2, 3, 4, 5]
    for row in rows:
        assert float(row["rmse_mm"]) >= 0 and row["on_object"] in ("0", "1") and int(row["taps"]) >= 1
    curves = load_curves(tmp_path / "results.csv")
    summary = summarise(curves, target_rmse_mm=3.0)
    assert set(summary["objects"]) == {"arch", "average"}
    assert summary["objects"]["arch"]["random"]["runs"] == 2
    random_arch = summary["objects"]["arch"]["random"]
    assert random_arch["robot_time_total_s_mean"] == pytest.approx(
        np.mean(
            [
                sum(float(r["robot_time_s"]) for r in rows if r["agent"] == "random" and r["run"] == str(k))
                for k in (0, 1)
            ]
        )
    )
    assert summary["objects"]["average"]["random"]["robot_time_total_s_mean"] == pytest.approx(
        random_arch["robot_time_total_s_mean"]
    )


def test_interrupted_benchmark_resumes_without_losing_finished_runs(tmp_path):
    specs = plan(["arch"], ["random"], runs=3, contacts=4, base_seed=1)

    def interrupt(outcome):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_benchmark(specs, tmp_path, jobs=1, progress=interrupt)
    finished = list((tmp_path / "runs").glob("*.csv"))
    assert len(finished) == 1
    first_content = finished[0].read_text()
    counts = run_benchmark(specs, tmp_path, jobs=1)
    assert counts == {"skipped": 1, "done": 2, "failed": 0}
    assert finished[0].read_text() == first_content
    assert len(_rows(tmp_path / "results.csv")) == 3 * 4


def test_a_failing_run_is_reported_and_the_others_kept(tmp_path):
    specs = plan(["arch"], ["random", "learned:/nonexistent/model.zip"], runs=1, contacts=3, base_seed=0)
    counts = run_benchmark(specs, tmp_path, jobs=1)
    assert counts["done"] == 1 and counts["failed"] == 1
    errors = _rows(tmp_path / "errors.csv")
    assert errors[0]["agent"] == "learned:/nonexistent/model.zip" and "Error" in errors[0]["error"]
    assert {r["agent"] for r in _rows(tmp_path / "results.csv")} == {"random"}


def test_joblib_and_serial_runs_give_the_same_results(tmp_path):
    specs = plan(["block"], ["random", "gpr"], runs=1, contacts=6, base_seed=2)
    run_benchmark(specs, tmp_path / "serial", jobs=1)
    run_benchmark(specs, tmp_path / "parallel", jobs=2)
    drop = ("decision_ms",)
    serial = [{k: v for k, v in r.items() if k not in drop} for r in _rows(tmp_path / "serial" / "results.csv")]
    parallel = [{k: v for k, v in r.items() if k not in drop} for r in _rows(tmp_path / "parallel" / "results.csv")]
    assert serial == parallel


@pytest.mark.slow  # starting ray takes about 12 s; the optional backend, kept out of the default run
def test_ray_backend_runs_the_same_function(tmp_path):
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=1, include_dashboard=False, ignore_reinit_error=True, log_to_driver=False)
    try:
        specs = plan(["arch"], ["random"], runs=2, contacts=3, base_seed=0)
        counts = run_benchmark(specs, tmp_path, backend="ray")
        assert counts["done"] == 2
        assert len(_rows(tmp_path / "results.csv")) == 6
    finally:
        ray.shutdown()


def test_cli_benchmark_writes_summary_and_plots(tmp_path, capsys):
    out = tmp_path / "out"
    code = cli.main(["benchmark", "--objects", "arch", "--agents", "random,grid", "--runs", "1", "--contacts", "4",
                     "--jobs", "1", "--out", str(out)])  # fmt: skip
    assert code == 0
    printed = capsys.readouterr().out
    assert "| arch | random |" in printed
    for name in ("results.csv", "summary.json", "summary.md", "rmse_curves.png", "contact_locations.png"):
        assert (out / name).exists(), name
    summary = json.loads((out / "summary.json").read_text())
    assert summary["objects"]["arch"]["grid"]["runs"] == 1


@pytest.mark.parametrize(
    "argv, message",
    [
        (["benchmark", "--agents", "gpx"], "unknown agent 'gpx'"),
        (["benchmark", "--objects", "teapot"], "teapot"),
        (["benchmark", "--objects", "random"], "random:SEED"),
    ],
)
def test_cli_rejects_bad_specs_with_a_clear_message(argv, message, capsys):
    with pytest.raises(SystemExit) as stopped:
        cli.main(argv)
    assert stopped.value.code == 2  # a usage error, as argparse's own
    assert message in capsys.readouterr().err


def test_resume_never_reuses_runs_made_with_other_settings(tmp_path):
    run_benchmark(plan(["arch"], ["random"], runs=1, contacts=3, base_seed=0), tmp_path, jobs=1)
    counts = run_benchmark(plan(["arch"], ["random"], runs=1, contacts=5, base_seed=0), tmp_path, jobs=1)
    assert counts == {"skipped": 0, "done": 1, "failed": 0}
    counts = run_benchmark(plan(["arch"], ["random"], runs=1, contacts=5, base_seed=9), tmp_path, jobs=1)
    assert counts["done"] == 1
    assert len(_rows(tmp_path / "results.csv")) == 5


class _FakeRay:
    """Just enough of Ray for the runner: a task runs when submitted, and the most tasks in flight is recorded."""

    def __init__(self):
        self.initialised = False
        self.in_flight = 0
        self.most_in_flight = 0

    def is_initialized(self):
        return self.initialised

    def init(self, **kwargs):
        self.initialised = True

    def shutdown(self):
        self.initialised = False

    def remote(self, num_cpus):
        ray = self

        def wrap(function):
            class Task:
                @staticmethod
                def remote(spec):
                    ray.in_flight += 1
                    ray.most_in_flight = max(ray.most_in_flight, ray.in_flight)
                    return function(spec)  # the result stands for its object ref

            return Task

        return wrap

    def wait(self, pending, num_returns):
        self.in_flight -= 1
        return pending[:1], pending[1:]

    def get(self, ref):
        return ref


@pytest.mark.parametrize("jobs", [1, 3])
def test_ray_runs_at_most_jobs_at_once_and_reads_the_specs_as_it_starts_them(monkeypatch, jobs):
    ray = _FakeRay()
    monkeypatch.setitem(sys.modules, "ray", ray)
    monkeypatch.setattr(runner, "_guarded", lambda spec: runner.Outcome(spec, [], None, 0.0))
    specs = plan(["arch"], ["random"], runs=7, contacts=2, base_seed=0)
    drawn = []

    def reading():
        for spec in specs:
            drawn.append(spec)
            yield spec

    outcomes = []
    for outcome in runner.execute(reading(), jobs, backend="ray"):
        outcomes.append((outcome, len(drawn)))
    assert sorted(o.spec.run for o, _ in outcomes) == list(range(7))
    assert ray.most_in_flight == jobs
    assert outcomes[0][1] == jobs + 1  # the first outcome comes when one more run has started, not all seven
    assert not ray.initialised  # the Ray it started is shut down
