"""Running (object, agent, run) episodes: one function per run, executed serially, by joblib or by Ray.

Every finished run is written atomically to its own CSV file under ``OUT/runs/``; a re-run
into the same folder skips the runs whose file exists, so an interrupted benchmark loses
at most the runs in flight. A run that raises is recorded in ``OUT/errors.csv`` and the
others go on. ``OUT/results.csv`` is the concatenation of all run files.
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import time
import traceback
import zlib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

RESULT_COLUMNS = (
    "object", "agent", "run", "seed", "step", "x", "y", "z", "rmse_mm", "start_rmse_mm", "on_object", "taps",
    "robot_time_s", "total_robot_time_s", "decision_ms", "waypoint_x", "waypoint_y",
)  # fmt: skip


@dataclass(frozen=True)
class RunSpec:
    """One episode of the benchmark.

    The seed depends on the object, the run index and the base seed, not on the agent, so
    every agent meets the same episode (the same procedural shape, pose and noise).
    """

    object: str
    agent: str
    run: int
    seed: int
    contacts: int
    env_kwargs: dict[str, Any] = field(default_factory=dict)

    @property
    def file_name(self) -> str:
        """Names everything the run's rows depend on, so a resume never reuses a run made otherwise."""
        safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in f"{self.object}__{self.agent}")
        settings = json.dumps({"seed": self.seed, "contacts": self.contacts, "env": self.env_kwargs}, sort_keys=True)
        digest = hashlib.sha1(settings.encode()).hexdigest()[:10]
        return f"{safe}__run{self.run:03d}__{digest}.csv"


def run_seed(base_seed: int, object_spec: str, run: int) -> int:
    """The seed of run ``run`` on ``object_spec``, the same for every agent."""
    sequence = np.random.SeedSequence([base_seed, zlib.crc32(object_spec.encode()), run])
    return int(sequence.generate_state(1)[0])


def plan(objects: Sequence[str], agents: Sequence[str], runs: int, contacts: int, base_seed: int,
         env_kwargs: dict[str, Any] | None = None) -> list[RunSpec]:  # fmt: skip
    """Every (object, agent, run) of a benchmark, in a fixed order."""
    return [
        RunSpec(obj, agent, run, run_seed(base_seed, obj, run), contacts, dict(env_kwargs or {}))
        for obj in objects
        for run in range(runs)
        for agent in agents
    ]


def make_agent(agent_spec: str, env: Any, seed: int):
    """``name`` or ``name:ARG``: ARG is a model path for ``learned``, a preset name for the others."""
    import agents

    name, _, argument = agent_spec.partition(":")
    if name == "learned":
        if not argument:
            raise ValueError("the learned agent needs a model path: learned:PATH/model.zip")
        return agents.make(name, env, seed=seed, path=argument)
    return agents.make(name, env, seed=seed, preset=argument or None)


def run_episode(spec: RunSpec) -> list[dict[str, Any]]:
    """Run one episode and return its rows (one per contact, columns :data:`RESULT_COLUMNS`)."""
    from threadpoolctl import threadpool_limits

    import tactile_env  # noqa: F401 - registers the env id
    from tactile_env.env import TactileExploreEnv

    # Parallel workers share the cores: one BLAS thread each.
    with threadpool_limits(limits=1):
        env = TactileExploreEnv(object=spec.object, max_contacts=spec.contacts, **spec.env_kwargs)
        try:
            agent = make_agent(spec.agent, env, spec.seed)
            observation, info = env.reset(seed=spec.seed)
            agent.reset()
            start_rmse = info["rmse"]
            rows = []
            for step in range(1, spec.contacts + 1):
                started = time.perf_counter()
                action, _ = agent.predict(observation, deterministic=True)
                decision_ms = 1000.0 * (time.perf_counter() - started)
                observation, _, _, _, info = env.step(action)
                rows.append(
                    {
                        "object": spec.object, "agent": spec.agent, "run": spec.run, "seed": spec.seed, "step": step,
                        "x": info["contact"][0], "y": info["contact"][1], "z": info["contact"][2],
                        "rmse_mm": info["rmse"], "start_rmse_mm": start_rmse, "on_object": int(info["on_object"]),
                        "taps": info["taps"], "robot_time_s": info["robot_time"],
                        "total_robot_time_s": info["total_robot_time"], "decision_ms": decision_ms,
                        "waypoint_x": info["waypoint"][0], "waypoint_y": info["waypoint"][1],
                    }
                )  # fmt: skip
            return rows
        finally:
            env.close()


@dataclass
class Outcome:
    spec: RunSpec
    rows: list[dict[str, Any]] | None
    error: str | None
    seconds: float


def _guarded(spec: RunSpec) -> Outcome:
    started = time.perf_counter()
    try:
        return Outcome(spec, run_episode(spec), None, time.perf_counter() - started)
    except Exception:
        return Outcome(spec, None, traceback.format_exc(), time.perf_counter() - started)


def execute(
    specs: Sequence[RunSpec], jobs: int, backend: str = "joblib", address: str | None = None
) -> Iterator[Outcome]:
    """Run the specs and yield their outcomes as they finish (in any order)."""
    if backend == "ray":
        yield from _execute_ray(specs, address)
    elif jobs == 1 or len(specs) <= 1:
        for spec in specs:
            yield _guarded(spec)
    else:
        from joblib import Parallel, delayed

        yield from Parallel(n_jobs=jobs, return_as="generator_unordered")(delayed(_guarded)(s) for s in specs)


def _execute_ray(specs: Sequence[RunSpec], address: str | None) -> Iterator[Outcome]:
    try:
        import ray
    except ImportError as error:
        raise RuntimeError("the ray backend needs Ray: pip install 'tactile-explore[ray]'") from error
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(address=address, ignore_reinit_error=True, log_to_driver=False)
    remote = ray.remote(num_cpus=1)(_guarded)
    pending = [remote.remote(spec) for spec in specs]
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])
    finally:
        if started_here:
            ray.shutdown()


def run_benchmark(
    specs: Sequence[RunSpec],
    out: Path,
    jobs: int = 1,
    backend: str = "joblib",
    address: str | None = None,
    progress: Callable[[Outcome], None] | None = None,
) -> dict[str, int]:
    """Run the specs not yet done in ``out``; returns counts of done, skipped and failed runs."""
    run_dir = out / "runs"
    run_dir.mkdir(parents=True, exist_ok=True)
    todo = [s for s in specs if not (run_dir / s.file_name).exists()]
    counts = {"skipped": len(specs) - len(todo), "done": 0, "failed": 0}
    if backend == "joblib" and jobs > 1:
        _prepare_ground_truths(todo)
    for outcome in execute(todo, jobs, backend, address):
        if outcome.rows is not None:
            _write_rows_atomically(run_dir / outcome.spec.file_name, outcome.rows)
            counts["done"] += 1
        else:
            _append_error(out / "errors.csv", outcome)
            counts["failed"] += 1
        if progress is not None:
            progress(outcome)
    merge_results(specs, out)
    return counts


def _prepare_ground_truths(specs: Sequence[RunSpec]) -> None:
    """Scan each object once here, so parallel workers read its ground truth from the disk cache
    instead of all scanning the same object at the same time. Errors are left to the runs."""
    from tactile_env.env import TactileExploreEnv

    seen = set()
    for spec in specs:
        key = (spec.object, tuple(sorted(spec.env_kwargs.items())))
        if key in seen or spec.env_kwargs.get("random_pose"):
            continue
        seen.add(key)
        try:
            env = TactileExploreEnv(object=spec.object, max_contacts=1, **spec.env_kwargs)
        except Exception:  # the run itself reports the error
            continue
        try:
            env.reset(seed=spec.seed)
        finally:
            env.close()


def merge_results(specs: Sequence[RunSpec], out: Path) -> Path:
    """Write ``out/results.csv`` from the run files of ``specs`` that exist, in plan order."""
    path = out / "results.csv"
    temporary = path.with_suffix(".csv.tmp")
    with temporary.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=RESULT_COLUMNS)
        writer.writeheader()
        for spec in specs:
            run_file = out / "runs" / spec.file_name
            if run_file.exists():
                with run_file.open(newline="") as run_handle:
                    writer.writerows(csv.DictReader(run_handle))
    os.replace(temporary, path)
    return path


def _write_rows_atomically(path: Path, rows: list[dict[str, Any]]) -> None:
    temporary = path.with_suffix(".tmp")
    with temporary.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=RESULT_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    os.replace(temporary, path)


def _append_error(path: Path, outcome: Outcome) -> None:
    new = not path.exists()
    with path.open("a", newline="") as handle:
        writer = csv.writer(handle)
        if new:
            writer.writerow(["object", "agent", "run", "seed", "error"])
        spec = outcome.spec
        writer.writerow([spec.object, spec.agent, spec.run, spec.seed, outcome.error])


def spec_dicts(specs: Sequence[RunSpec]) -> list[dict[str, Any]]:
    return [asdict(s) for s in specs]
