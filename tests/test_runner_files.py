"""The benchmark's files: damaged run files are rerun, writes are atomic and unique per writer,
runs are claimed, errors.csv is the latest attempt's, and a run's name follows its files' content."""

import csv
import fcntl
import math
import os
import re
import shutil
import subprocess
import sys
import threading
import time

import pytest

from tactile_bench import cli, runner
from tactile_bench.runner import (
    RESULT_COLUMNS,
    RunFileError,
    RunFileWarning,
    merge_results,
    plan,
    read_run_file,
    run_benchmark,
)
from tactile_bench.summary import load_curves, summarise

CONTACTS = 3


def _rows(path):
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def _without_timing(rows):
    return [{k: v for k, v in r.items() if k != "decision_ms"} for r in rows]


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished benchmark of 2 runs (arch, random, 3 contacts): (specs, its folder)."""
    out = tmp_path_factory.mktemp("finished")
    specs = plan(["arch"], ["random"], runs=2, contacts=CONTACTS, base_seed=0)
    assert run_benchmark(specs, out) == {"skipped": 0, "done": 2, "failed": 0}
    return specs, out


@pytest.fixture
def copy_of(finished, tmp_path):
    """A fresh copy of the finished benchmark, to damage: (specs, folder)."""
    specs, out = finished
    shutil.copytree(out, tmp_path / "out")
    return specs, tmp_path / "out"


def _truncate_at_line(text):
    return "".join(text.splitlines(keepends=True)[:-1])  # header and all rows but the last


def _truncate_mid_line(text):
    return text[:-7]  # the last number cut short, no line break


def _duplicate_rows(text):
    lines = text.splitlines(keepends=True)
    return "".join(lines + lines[1:])


@pytest.mark.parametrize(
    "damage, reason",
    [
        (_truncate_at_line, f"holds {CONTACTS - 1} rows, expected {CONTACTS}"),
        (_truncate_mid_line, "truncated"),
        (_duplicate_rows, f"holds {2 * CONTACTS} rows, expected {CONTACTS}"),
    ],
)
def test_a_damaged_run_file_is_rerun_with_a_warning_naming_it(copy_of, damage, reason):
    specs, out = copy_of
    path = out / "runs" / specs[0].file_name
    good = _rows(path)
    path.write_bytes(damage(path.read_bytes().decode()).encode())
    with pytest.warns(RunFileWarning, match=re.escape(str(path)) + ".*" + re.escape(reason)):
        counts = run_benchmark(specs, out)
    assert counts == {"skipped": 1, "done": 1, "failed": 0}
    assert _without_timing(_rows(path)) == _without_timing(good)
    assert (out / "runs" / (specs[0].file_name + ".damaged")).exists()  # moved aside, not counted
    assert len(_rows(out / "results.csv")) == 2 * CONTACTS
    curves = load_curves(out / "results.csv", contacts=CONTACTS)
    assert curves.rmse_mm[("arch", "random")].shape == (2, CONTACTS + 1)


def test_a_garbage_run_file_is_skipped_by_merge_and_rerun(copy_of):
    specs, out = copy_of
    path = out / "runs" / specs[1].file_name
    path.write_bytes(b"\xff\xfe\x00\x81 not a run \x00\x00")
    with pytest.warns(RunFileWarning, match=re.escape(str(path)) + ".*not UTF-8"):
        merge_results(specs, out)
    assert {r["run"] for r in _rows(out / "results.csv")} == {"0"}
    with pytest.warns(RunFileWarning, match=re.escape(str(path))):
        assert run_benchmark(specs, out) == {"skipped": 1, "done": 1, "failed": 0}
    assert {r["run"] for r in _rows(out / "results.csv")} == {"0", "1"}


def _replace_field(text, column, value):
    lines = text.splitlines(keepends=True)
    fields = lines[2].rstrip("\r\n").split(",")
    fields[RESULT_COLUMNS.index(column)] = value
    lines[2] = ",".join(fields) + "\r\n"
    return "".join(lines)


@pytest.mark.parametrize(
    "damage, reason",
    [
        (lambda text: text.replace("waypoint_y", "waypoint_z", 1), "has the columns"),
        (lambda text: _replace_field(text, "rmse_mm", "nan"), "rmse_mm 'nan', not a finite number"),
        (lambda text: _replace_field(text, "x", "inf"), "x 'inf', not a finite number"),
        (lambda text: _replace_field(text, "step", "1"), "row 2 has step '1'"),
        (lambda text: _replace_field(text, "agent", "grid"), "row 2 has agent 'grid', expected 'random'"),
        (lambda text: _replace_field(text, "seed", "7"), "row 2 has seed '7'"),
        (lambda text: _replace_field(text, "waypoint_y", "0,0"), "row 2 has 18 fields, expected 17"),
        (lambda text: "", "is empty"),
    ],
)
def test_read_run_file_names_the_file_and_what_is_wrong(finished, tmp_path, damage, reason):
    specs, out = finished
    text = (out / "runs" / specs[0].file_name).read_bytes().decode()
    assert len(read_run_file(out / "runs" / specs[0].file_name, specs[0])) == CONTACTS
    path = tmp_path / "damaged.csv"
    path.write_bytes(damage(text).encode())
    with pytest.raises(RunFileError, match=re.escape(str(path)) + ".*" + re.escape(reason)):
        read_run_file(path, specs[0])


def test_a_run_file_of_another_run_is_not_counted(copy_of):
    specs, out = copy_of
    shutil.copy(out / "runs" / specs[0].file_name, out / "runs" / specs[1].file_name)
    with pytest.warns(RunFileWarning, match="row 1 has run '0', expected '1'"):
        assert run_benchmark(specs, out)["done"] == 1
    assert {r["run"] for r in _rows(out / "results.csv")} == {"0", "1"}


def test_a_run_whose_rows_are_not_finite_fails_instead_of_being_written(tmp_path, monkeypatch):
    def nan_episode(spec):
        row = dict.fromkeys(RESULT_COLUMNS, 0.0) | {"object": spec.object, "agent": spec.agent, "run": spec.run}
        return [row | {"seed": spec.seed, "step": step, "rmse_mm": math.nan} for step in range(1, spec.contacts + 1)]

    monkeypatch.setattr(runner, "run_episode", nan_episode)
    specs = plan(["arch"], ["random"], runs=1, contacts=2, base_seed=0)
    assert run_benchmark(specs, tmp_path) == {"skipped": 0, "done": 0, "failed": 1}
    assert not (tmp_path / "runs" / specs[0].file_name).exists()
    assert "not a finite number" in _rows(tmp_path / "errors.csv")[0]["error"]


def _results_rows(runs):
    """results.csv rows of (run, steps) pairs of arch/random, every number finite."""
    rows = []
    for run, steps in runs:
        for step in steps:
            row = dict.fromkeys(RESULT_COLUMNS, "0.5")
            row.update(object="arch", agent="random", run=str(run), seed=str(100 + run), step=str(step))
            row.update(rmse_mm=str(10.0 - step + run), on_object="1", taps="1")
            rows.append(row)
    return rows


def _write_results(path, rows):
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=RESULT_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)


def test_summary_drops_partial_and_duplicated_runs_and_keeps_the_complete_ones(tmp_path):
    path = tmp_path / "results.csv"
    full = [1, 2, 3, 4]
    _write_results(path, _results_rows([(0, full), (1, full), (2, full), (3, [1, 2]), (4, full + full)]))
    with pytest.warns(RuntimeWarning) as caught:
        curves = load_curves(path, contacts=4)
    dropped = [str(w.message) for w in caught]
    assert len(dropped) == 2
    assert "(object 'arch', agent 'random', run 3)" in dropped[0] and "missing 3, 4" in dropped[0]
    assert "(object 'arch', agent 'random', run 4)" in dropped[1] and "repeated 1, 2, 3, 4" in dropped[1]
    assert curves.run_ids[("arch", "random")].tolist() == [0, 1, 2]
    assert curves.rmse_mm[("arch", "random")].shape == (3, 5)
    summary = summarise(curves, target_rmse_mm=3.0)
    assert summary["objects"]["arch"]["random"]["runs"] == 3
    assert "rmse_at_8_mean" not in summary["objects"]["arch"]["random"]  # no "8-contact" run
    # Without the budget, each run's own steps decide: the duplicated run is still dropped ...
    _write_results(path, _results_rows([(0, full), (1, full), (2, full), (4, full + full)]))
    with pytest.warns(RuntimeWarning, match="run 4"):
        assert load_curves(path).rmse_mm[("arch", "random")].shape == (3, 5)
    # ... and a partial run that looks complete on its own makes the lengths disagree.
    _write_results(path, _results_rows([(0, full), (1, full), (3, [1, 2])]))
    with pytest.raises(ValueError, match=r"2 contacts: \(object 'arch', agent 'random', run 3\).*pass contacts=N"):
        load_curves(path)


def test_summary_rejects_a_bad_budget_and_a_file_that_is_not_results(tmp_path):
    path = tmp_path / "results.csv"
    _write_results(path, _results_rows([(0, [1, 2])]))
    with pytest.raises(ValueError, match="contacts must be a positive integer"):
        load_curves(path, contacts=0)
    path.write_bytes(b"\xff\xfe garbage")
    with pytest.raises(ValueError, match="not UTF-8"):
        load_curves(path)
    path.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="lacks the column"):
        load_curves(path)


def _hammer(write, threads=4, times=30):
    """Call ``write`` from several threads at once; the exceptions they raised."""
    errors = []

    def write_many():
        try:
            for _ in range(times):
                write()
        except Exception as error:  # collected: an exception in a thread would be lost
            errors.append(error)

    workers = [threading.Thread(target=write_many) for _ in range(threads)]
    for worker in workers:
        worker.start()
    for worker in workers:
        worker.join()
    return errors


def test_concurrent_merges_into_one_results_csv_stay_valid(copy_of):
    specs, out = copy_of
    expected = (out / "results.csv").read_bytes()
    assert _hammer(lambda: merge_results(specs, out)) == []
    assert (out / "results.csv").read_bytes() == expected
    assert sorted(p.name for p in out.iterdir()) == ["results.csv", "runs"]  # no temporary file left


def test_concurrent_writers_of_one_run_file_stay_valid(copy_of):
    specs, out = copy_of
    path = out / "runs" / specs[0].file_name
    expected = path.read_bytes()
    rows = _rows(path)
    assert _hammer(lambda: runner._write_run_file(path, rows)) == []
    assert path.read_bytes() == expected
    assert sorted(p.name for p in path.parent.iterdir()) == sorted(s.file_name for s in specs)


_OTHER_BENCHMARK = """
import sys
from pathlib import Path
from tactile_bench.runner import plan, run_benchmark
counts = run_benchmark(plan(["arch"], ["random"], runs=4, contacts=3, base_seed=3), Path(sys.argv[1]))
print(counts["done"])
"""


def test_two_benchmarks_on_one_out_share_the_runs_and_both_write_every_result(tmp_path):
    specs = plan(["arch"], ["random"], runs=4, contacts=3, base_seed=3)
    other = subprocess.Popen([sys.executable, "-c", _OTHER_BENCHMARK, str(tmp_path)], stdout=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while not (tmp_path / "runs").exists():  # until its benchmark has started
            assert time.monotonic() < deadline and other.poll() is None
            time.sleep(0.01)
        counts = run_benchmark(specs, tmp_path)
        other_done = int(other.communicate(timeout=120)[0])
    finally:
        other.kill()
    assert other.returncode == 0
    assert counts["done"] + other_done == len(specs)  # each run done once, by one of the two
    assert counts["done"] + counts["skipped"] == len(specs)
    assert len(_rows(tmp_path / "results.csv")) == len(specs) * 3
    assert not list((tmp_path / "runs").glob("*.lock"))


@pytest.mark.parametrize("holder", ["finishes", "gives up"])
def test_a_run_claimed_by_another_benchmark_is_left_to_it_and_waited_for(finished, tmp_path, holder):
    _, source = finished
    specs = plan(["arch"], ["random"], runs=3, contacts=CONTACTS, base_seed=0)  # runs 0, 1 as in `finished`
    held = specs[0]
    out = tmp_path / "out"
    (out / "runs").mkdir(parents=True)
    lock = out / "runs" / held.file_name.replace(".csv", ".lock")
    fd = os.open(lock, os.O_RDWR | os.O_CREAT)  # what another benchmark's claim looks like
    fcntl.flock(fd, fcntl.LOCK_EX)
    waited = threading.Event()
    result = {}
    thread = threading.Thread(
        target=lambda: result.update(counts=run_benchmark(specs, out, on_wait=lambda runs: waited.set()))
    )
    thread.start()
    try:
        assert waited.wait(timeout=120)
        assert not (out / "runs" / held.file_name).exists()  # not redone while claimed
        assert all((out / "runs" / s.file_name).exists() for s in specs[1:])
        if holder == "finishes":
            shutil.copy(source / "runs" / held.file_name, out / "runs" / held.file_name)
    finally:
        lock.unlink()
        os.close(fd)
        thread.join(timeout=120)
    expected = {"finishes": {"skipped": 1, "done": 2}, "gives up": {"skipped": 0, "done": 3}}[holder]
    assert result["counts"] == expected | {"failed": 0}
    assert len(_rows(out / "results.csv")) == 3 * CONTACTS
    assert not lock.exists()


def test_a_lock_file_left_by_a_dead_benchmark_does_not_block_the_run(tmp_path):
    specs = plan(["arch"], ["random"], runs=1, contacts=2, base_seed=0)
    (tmp_path / "runs").mkdir()
    (tmp_path / "runs" / specs[0].file_name.replace(".csv", ".lock")).write_text("999999\n")  # no flock on it
    assert run_benchmark(specs, tmp_path) == {"skipped": 0, "done": 1, "failed": 0}


def test_errors_csv_describes_the_latest_attempt_only(tmp_path):
    failing = plan(["arch"], ["random", "learned:/nonexistent/model.zip"], runs=1, contacts=2, base_seed=0)
    for _ in range(2):
        assert run_benchmark(failing, tmp_path)["failed"] == 1
        errors = _rows(tmp_path / "errors.csv")
        assert [e["agent"] for e in errors] == ["learned:/nonexistent/model.zip"]
    assert run_benchmark(failing[:1], tmp_path) == {"skipped": 1, "done": 0, "failed": 0}
    assert not (tmp_path / "errors.csv").exists()


def _box_obj(path, height):
    """A closed box 60 x 40 x ``height`` (file units) as an OBJ file."""
    corners = [(x, y, z) for z in (0, height) for y in (0, 40) for x in (0, 60)]
    faces = [(1, 3, 4, 2), (5, 6, 8, 7), (1, 2, 6, 5), (3, 7, 8, 4), (1, 5, 7, 3), (2, 4, 8, 6)]
    lines = [f"v {x} {y} {z}" for x, y, z in corners]
    lines += [f"f {a} {b} {c}\nf {a} {c} {d}" for a, b, c, d in faces]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_a_mesh_file_edited_between_two_benchmarks_gives_a_new_run(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a relative spec: the seeds hash it, so they do not depend on tmp_path
    mesh = _box_obj(tmp_path / "box.obj", height=10)
    out = tmp_path / "out"
    first = plan(["box.obj"], ["random"], runs=1, contacts=2, base_seed=0)
    assert run_benchmark(first, out)["done"] == 1
    start_rmse = {r["start_rmse_mm"] for r in _rows(out / "results.csv")}
    _box_obj(mesh, height=25)
    second = plan(["box.obj"], ["random"], runs=1, contacts=2, base_seed=0)
    assert second[0].file_name != first[0].file_name
    assert run_benchmark(second, out) == {"skipped": 0, "done": 1, "failed": 0}
    assert {r["start_rmse_mm"] for r in _rows(out / "results.csv")}.isdisjoint(start_rmse)  # the new box's scan


def test_run_names_follow_the_content_of_urdf_meshes_and_model_files(tmp_path):
    _box_obj(tmp_path / "part.obj", height=10)
    urdf = tmp_path / "thing.urdf"
    urdf.write_text(
        '<robot name="thing"><link name="base"><collision><geometry><mesh filename="part.obj" scale="0.001"/>'
        "</geometry></collision></link></robot>"
    )
    (tmp_path / "run").mkdir()
    zip_model, weights, spec = (tmp_path / "run" / name for name in ("model.zip", "policy.pt", "policy.json"))
    for path in (zip_model, weights, spec):
        path.write_bytes(b"content 1")

    def names():
        return [plan([str(urdf)], [f"learned:{m}"], 1, 2, 0)[0].file_name for m in (zip_model, weights)]

    seen = [names()]
    assert names() == seen[0]  # the same content, the same names
    for edit in (
        lambda: _box_obj(tmp_path / "part.obj", height=11),
        lambda: zip_model.write_bytes(b"content 2"),
        lambda: (tmp_path / "run" / "config.yml").write_text("algo: ppo\n"),
        lambda: (tmp_path / "run" / "config.yml").write_text("algo: sac\n"),
        lambda: weights.write_bytes(b"content 2"),
        lambda: spec.write_bytes(b"content 2"),
        lambda: urdf.write_text(urdf.read_text().replace('scale="0.001"', 'scale="0.002"')),
    ):
        edit()
        seen.append(names())
    assert [len(set(column)) for column in zip(*seen, strict=True)] == [6, 5]  # which edits each agent reads
    assert len({name for pair in seen for name in pair}) == 11


def test_first_version_run_files_are_not_reused():
    # The names these settings had in the first version, whose runs had the mesh-cache bug and
    # GP agents without the border prior: a resume into an old --out must redo them.
    names = [s.file_name for s in plan(["arch", "block"], ["random", "gpc:authors_code"], 1, 5, 0)]
    first_version = {
        "arch__random__run000__333f2169a7.csv",
        "arch__gpc_authors_code__run000__333f2169a7.csv",
        "block__random__run000__12754a5443.csv",
        "block__gpc_authors_code__run000__12754a5443.csv",
    }
    assert len(names) == 4 and not set(names) & first_version
    assert all(s.content_hashes == () for s in plan(["arch", "random:3"], ["random"], 1, 5, 0))


def test_run_names_follow_the_agents_resolved_parameters_and_the_versions(monkeypatch):
    from tactile_bench import runner

    (default,) = plan(["arch"], ["gpc"], 1, 5, 0)
    (ablation,) = plan(["arch"], ["gpc:no_border_prior"], 1, 5, 0)
    assert "border_prior=True" in default.agent_params and "border_prior=False" in ablation.agent_params
    before = default.file_name
    monkeypatch.setattr(runner, "RESULTS_VERSION", runner.RESULTS_VERSION + 1)
    assert default.file_name != before
    with pytest.raises(ValueError, match="unknown preset"):
        plan(["arch"], ["gpc:nope"], 1, 5, 0)


def test_cli_benchmark_counts_only_valid_run_files_as_done(copy_of, capsys):
    specs, out = copy_of
    path = out / "runs" / specs[1].file_name
    path.write_bytes(_truncate_at_line(path.read_bytes().decode()).encode())
    argv = ["benchmark", "--objects", "arch", "--agents", "random", "--runs", "2", "--contacts", str(CONTACTS),
            "--jobs", "1", "--out", str(out)]  # fmt: skip
    with pytest.warns(RunFileWarning, match=re.escape(specs[1].file_name)):
        assert cli.main(argv) == 0
    printed = capsys.readouterr().out
    assert "1 already in" in printed and "done 1, skipped 1, failed 0" in printed
    assert "| arch | random | 2 |" in printed


def test_cli_help_warns_that_learned_models_are_unpickled(capsys):
    with pytest.raises(SystemExit):
        cli.main(["benchmark", "--help"])
    text = re.sub(r"-\s+", "-", " ".join(capsys.readouterr().out.split()))
    assert "learned:PATH loads a stable-baselines3 zip with pickle: load only files you trust" in text


def test_plan_hashes_each_file_once(tmp_path, monkeypatch):
    mesh = _box_obj(tmp_path / "box.obj", height=10)
    hashed = []
    real = runner._sha256
    monkeypatch.setattr(runner, "_sha256", lambda path: hashed.append(path) or real(path))
    specs = plan([str(mesh), "arch"], ["random", "grid"], runs=5, contacts=2, base_seed=0)
    assert hashed == [mesh]
    assert all(s.content_hashes == ((str(mesh), real(mesh)),) for s in specs if s.object == str(mesh))


def test_a_bare_learned_agent_is_the_shipped_policy_and_its_files_are_hashed():
    from agents.learned import SHIPPED_POLICY
    from tactile_bench.runner import agent_files

    assert agent_files("learned") == [SHIPPED_POLICY.with_suffix(".pt"), SHIPPED_POLICY.with_suffix(".json")]
    (spec,) = plan(["arch"], ["learned"], 1, 2, 0)
    assert {path for path, _ in spec.content_hashes} == {str(p) for p in agent_files("learned")}
