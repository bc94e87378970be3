"""Running (object, agent, run) episodes: one function per run, executed serially, by joblib or by Ray.

Every finished run is written atomically to its own CSV file under ``OUT/runs/``; a re-run
into the same folder skips the runs whose file holds a complete, valid run (see
:func:`read_run_file`), so an interrupted benchmark loses at most the runs in flight. A
damaged or partial run file is moved aside to ``NAME.csv.damaged`` with a
:class:`RunFileWarning` and the run is done again. ``OUT/results.csv`` is the concatenation of
the valid run files of the plan, in plan order.

A run's file name (:attr:`RunSpec.file_name`) hashes everything its rows depend on: the seed,
the contact budget, the env's arguments, and the SHA-256 of every mesh and model file it reads.

Several benchmarks may share one ``OUT``: a run in progress is claimed by an exclusive
``flock`` on ``OUT/runs/NAME.lock`` held by the benchmark running it, which the kernel releases
if that process dies. Another benchmark skips claimed runs, waits for them at the end, and
takes over those that were not finished. Every file is written under a temporary name unique
to its writer (pid and a random UUID) and then renamed over the target in one step.

A run that raises is recorded in ``OUT/errors.csv``, which describes the latest benchmark only
(it is removed when that benchmark had no failure), and the others go on.
"""

from __future__ import annotations

import contextlib
import csv
import enum
import hashlib
import io
import itertools
import json
import math
import os
import sys
import time
import traceback
import uuid
import warnings
import xml.etree.ElementTree as ET
import zlib
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final, Literal, TextIO

import numpy as np
from joblib import Parallel, delayed
from threadpoolctl import threadpool_limits

from agents import AgentSpec
from agents.learned import policy_files
from tactile_env.env import TactileExploreEnv
from tactile_env.ground_truth import GROUND_TRUTH_VERSION, SCAN_KWARGS, scan_object_spec
from tactile_env.objects import MESH_SUFFIXES

if sys.platform == "win32":  # no flock, so runs are not claimed (each benchmark does all of its own)
    fcntl = None
else:
    import fcntl

RESULT_COLUMNS = (
    "object", "agent", "run", "seed", "step", "x", "y", "z", "rmse_mm", "start_rmse_mm", "on_object", "taps",
    "robot_time_s", "total_robot_time_s", "decision_ms", "waypoint_x", "waypoint_y",
)  # fmt: skip

#: Bump when what a run's rows mean changes without a change of its settings (the env's tapping
#: or reward, an agent's behaviour behind the same parameters): older run files are then not reused.
#: 2: the mesh-cache fix and the GP agents' border prior.
RESULTS_VERSION = 2


@dataclass(frozen=True)
class RunSpec:
    """One episode of the benchmark.

    The seed depends on the object, the run index and the base seed, not on the agent, so
    every agent meets the same episode (the same procedural shape, pose and noise).

    Attributes:
        object: the object spec.
        agent: the agent spec (``name`` or ``name:ARG``).
        run: the run index.
        seed: the episode's seed, :func:`run_seed`; the agent is seeded with it too.
        contacts: the contact budget.
        env_kwargs: the env's arguments besides the object and the budget.
        content_hashes: (path, SHA-256 hex digest) of every file the run reads: the object's
            mesh file (and, for a .urdf, the collision meshes it names) and the learned agent's
            model and configs. :func:`plan` fills it in; built-in objects and agents read none.
        agent_params: the agent's resolved parameters, :func:`agent_description`.
    """

    object: str
    agent: str
    run: int
    seed: int
    contacts: int
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    content_hashes: tuple[tuple[str, str], ...] = ()
    agent_params: str = ""

    @property
    def file_name(self) -> str:
        """Names everything the run's rows depend on, so a resume never reuses a run made otherwise.

        That is the seed, the budget, the env arguments, the agent's resolved parameters (so a
        changed default is a new run), the files read, and the versions of the results and of
        the benchmark scans.
        """
        safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in f"{self.object}__{self.agent}")
        settings: dict[str, Any] = {
            "seed": self.seed,
            "contacts": self.contacts,
            "env": self.env_kwargs,
            "agent": self.agent_params,
            "files": dict(self.content_hashes),
            "versions": {"results": RESULTS_VERSION, "ground_truth": GROUND_TRUTH_VERSION},
        }
        digest = hashlib.sha1(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:10]
        return f"{safe}__run{self.run:03d}__{digest}.csv"


def run_seed(base_seed: int, object_spec: str, run: int) -> int:
    """The seed of run ``run`` on ``object_spec``, the same for every agent.

    Args:
        base_seed: the benchmark's base seed.
        object_spec: the object.
        run: the run index.

    Returns:
        A 32-bit seed drawn from a ``SeedSequence`` of the three.
    """
    sequence = np.random.SeedSequence([base_seed, zlib.crc32(object_spec.encode()), run])
    return int(sequence.generate_state(1)[0])


def plan(objects: Sequence[str], agents: Sequence[str], runs: int, contacts: int, base_seed: int,
         env_kwargs: dict[str, Any] | None = None) -> list[RunSpec]:  # fmt: skip
    """Every (object, agent, run) of a benchmark, in a fixed order.

    The files each object and agent reads are hashed here, once per object and agent.

    Args:
        objects: the object specs.
        agents: the agent specs (``name`` or ``name:ARG``).
        runs: runs per object and agent.
        contacts: the contact budget of every episode.
        base_seed: the base seed of :func:`run_seed`.
        env_kwargs: env arguments for every run.

    Returns:
        The runs, by object, then run, then agent.

    Raises:
        ValueError: an unknown agent or preset.
    """
    object_hashes = {obj: _content_hashes(object_files(obj)) for obj in dict.fromkeys(objects)}
    agent_hashes = {agent: _content_hashes(agent_files(agent)) for agent in dict.fromkeys(agents)}
    agent_params = {agent: agent_description(agent) for agent in dict.fromkeys(agents)}
    return [
        RunSpec(
            obj,
            agent,
            run,
            run_seed(base_seed, obj, run),
            contacts,
            dict(env_kwargs or {}),
            object_hashes[obj] + agent_hashes[agent],
            agent_params[agent],
        )
        for obj in objects
        for run in range(runs)
        for agent in agents
    ]


def agent_description(agent_spec: str) -> str:
    """The resolved parameters of a fixed agent spec (``repr`` of the agent: defaults and preset).

    Args:
        agent_spec: ``name`` or ``name:ARG``.

    Returns:
        ``Class(param=value, ...)``; empty for ``learned``, whose policy files are hashed instead.

    Raises:
        ValueError: an unknown agent or preset, here before any run.
    """
    return AgentSpec.parse(agent_spec).description()


def object_files(object_spec: str) -> list[Path]:
    """The files an object spec makes the env read: a mesh file, and for a .urdf the collision
    meshes it names (resolved as ``tactile_env.objects`` does: relative to the URDF's folder).

    Args:
        object_spec: the object.

    Returns:
        The files; none for a built-in or procedural object. A URDF that cannot be parsed
        contributes only itself; the run reports the error.
    """
    path = Path(os.fspath(object_spec).strip())
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        return []
    files = [path]
    if suffix == ".urdf":
        try:
            root = ET.parse(path).getroot()
        except (OSError, ET.ParseError):
            return files
        for mesh in root.findall("link/collision/geometry/mesh"):
            filename = mesh.get("filename") or ""
            if filename and ("://" not in filename or filename.startswith("file://")):
                files.append(path.parent / filename.removeprefix("file://"))
    return files


def agent_files(agent_spec: str) -> list[Path]:
    """The files an agent spec makes the agent read.

    Args:
        agent_spec: ``name`` or ``name:ARG``.

    Returns:
        For ``learned`` (``learned:PATH``) the policy's files, :func:`agents.learned.policy_files`;
        none for the other agents.

    Raises:
        ValueError: an unknown agent or preset.
    """
    spec = AgentSpec.parse(agent_spec)
    return policy_files(spec.argument) if spec.name == "learned" else []


def _content_hashes(paths: Sequence[Path]) -> tuple[tuple[str, str], ...]:
    """(path, SHA-256) of each file that exists; a missing file fails its run, which reports it.

    Args:
        paths: the files.

    Returns:
        (path, hex digest) pairs, in order, each path once.
    """
    hashes = {}
    for path in paths:
        try:
            hashes[str(path)] = _sha256(path)
        except (FileNotFoundError, IsADirectoryError, NotADirectoryError):
            continue
    return tuple(hashes.items())


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def run_episode(spec: RunSpec) -> list[dict[str, Any]]:
    """Run one episode.

    Args:
        spec: the run.

    Returns:
        Its rows, one per contact, with the columns :data:`RESULT_COLUMNS`.
    """
    # Parallel workers share the cores: one BLAS thread each.
    with threadpool_limits(limits=1):
        env = TactileExploreEnv(object=spec.object, max_contacts=spec.contacts, **spec.env_kwargs)
        try:
            agent = AgentSpec.parse(spec.agent).make(env, spec.seed)
            observation, info = env.reset(seed=spec.seed)
            agent.reset()
            start_rmse_mm = info["start_rmse_mm"]
            rows = []
            for step in range(1, spec.contacts + 1):
                started = time.perf_counter()
                action, _ = agent.predict(observation, deterministic=True)
                decision_ms = 1000.0 * (time.perf_counter() - started)
                observation, _, _, _, info = env.step(action)
                rows.append(
                    {
                        "object": spec.object, "agent": spec.agent, "run": spec.run, "seed": spec.seed, "step": step,
                        "x": info["contact_m"][0], "y": info["contact_m"][1], "z": info["contact_m"][2],
                        "rmse_mm": info["rmse_mm"], "start_rmse_mm": start_rmse_mm,
                        "on_object": int(info["on_object"]), "taps": info["taps"], "robot_time_s": info["robot_time_s"],
                        "total_robot_time_s": info["total_robot_time_s"], "decision_ms": decision_ms,
                        "waypoint_x": info["waypoint_m"][0], "waypoint_y": info["waypoint_m"][1],
                    }
                )  # fmt: skip
            return rows
        finally:
            env.close()


@dataclass
class Outcome:
    """How one run ended.

    Attributes:
        spec: the run.
        rows: its rows (as :func:`run_episode` returns them), None if it failed.
        error: the traceback of a failed run, None if it finished.
        seconds: its wall-clock time [s].
    """

    spec: RunSpec
    rows: list[dict[str, Any]] | None
    error: str | None
    seconds: float


def _guarded(spec: RunSpec) -> Outcome:
    """:func:`run_episode`, with an exception caught into the outcome, so that the other runs go on."""
    started = time.perf_counter()
    try:
        return Outcome(spec, run_episode(spec), None, time.perf_counter() - started)
    except Exception:
        return Outcome(spec, None, traceback.format_exc(), time.perf_counter() - started)


def execute(
    specs: Iterable[RunSpec], jobs: int, backend: str = "joblib", address: str | None = None
) -> Iterator[Outcome]:
    """Run the specs and yield their outcomes as they finish (in any order).

    ``specs`` is read as runs are started: serially one by one, by joblib a few (2 x ``jobs``)
    ahead of the workers, by Ray one as each of the ``jobs`` runs in flight finishes.

    Args:
        specs: the runs.
        jobs: runs at once: joblib worker processes (1: serially, in this process), or Ray tasks in flight.
        backend: ``joblib`` or ``ray``.
        address: the Ray cluster for ``backend="ray"`` (None: start a local Ray).

    Yields:
        The outcome of each run.
    """
    if backend == "ray":
        yield from _execute_ray(specs, jobs, address)
    elif jobs == 1:
        for spec in specs:
            yield _guarded(spec)
    else:
        yield from Parallel(n_jobs=jobs, return_as="generator_unordered")(delayed(_guarded)(s) for s in specs)


def _execute_ray(specs: Iterable[RunSpec], jobs: int, address: str | None) -> Iterator[Outcome]:
    """The outcomes of ``specs`` run as Ray tasks, one CPU each, at most ``jobs`` at once, in the order they finish.

    A run is submitted when one in flight finishes, so that ``specs`` is read (and each run
    claimed, see :func:`run_benchmark`) only as it starts, as with joblib.
    """
    try:
        import ray  # the optional ray extra: imported only when its backend is asked for
    except ImportError as error:
        raise RuntimeError("the ray backend needs Ray: pip install 'tactile-explore[ray]'") from error
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(address=address, ignore_reinit_error=True, log_to_driver=False)
    remote = ray.remote(num_cpus=1)(_guarded)
    waiting = iter(specs)
    pending = [remote.remote(spec) for spec in itertools.islice(waiting, jobs)]
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            pending.extend(remote.remote(spec) for spec in itertools.islice(waiting, 1))
            yield ray.get(done[0])
    finally:
        if started_here:
            ray.shutdown()


#: How often a benchmark looks again at runs that another benchmark on the same OUT is doing [s].
CLAIM_POLL_S = 0.5


def run_benchmark(
    specs: Sequence[RunSpec],
    out: Path,
    jobs: int = 1,
    backend: str = "joblib",
    address: str | None = None,
    progress: Callable[[Outcome], None] | None = None,
    on_wait: Callable[[list[RunSpec]], None] | None = None,
) -> dict[str, int]:
    """Run the specs not yet done in ``out``; returns counts of done, skipped and failed runs.

    "skipped" counts the runs found complete, including those another benchmark on the same
    ``out`` finished meanwhile. Runs that another benchmark has claimed are left to it; once
    this benchmark's own runs are done it waits for them (``on_wait`` is called with them each
    time it starts waiting) and runs those that were given up unfinished.

    Args:
        specs: the runs, as :func:`plan` makes them.
        out: the output folder (``out/runs``, ``out/results.csv``, ``out/errors.csv``).
        jobs: runs at once: joblib worker processes, or Ray tasks in flight.
        backend: ``joblib`` or ``ray``.
        address: the Ray cluster for ``backend="ray"`` (None: start a local Ray).
        progress: called with each outcome as it comes.
        on_wait: called with the runs another benchmark holds, each time this one starts waiting for them.

    Returns:
        Counts of the runs ``done``, ``skipped`` and ``failed``.
    """
    run_dir = out / "runs"
    run_dir.mkdir(parents=True, exist_ok=True)
    errors_path = out / "errors.csv"
    counts = {"skipped": 0, "done": 0, "failed": 0}
    failures: list[Outcome] = []
    _write_errors(errors_path, failures)  # errors.csv describes this benchmark only
    pending = list(specs)
    claims: dict[str, _Claim] = {}  # by run file name
    announced: list[RunSpec] = []

    def claimed(candidates: list[RunSpec], held_elsewhere: list[RunSpec]) -> Iterator[RunSpec]:
        """The candidates this benchmark claims, each claimed only as it is about to start, so
        that another benchmark on ``out`` can take the ones not started yet."""
        for spec in candidates:
            taken = _take(spec, run_dir)
            if taken is _DONE:
                counts["skipped"] += 1
            elif taken is None:
                held_elsewhere.append(spec)
            else:
                claims[spec.file_name] = taken
                yield spec

    try:
        while pending:
            candidates = []
            for spec in pending:
                if run_file_problem(run_dir / spec.file_name, spec) is None:
                    counts["skipped"] += 1
                else:
                    candidates.append(spec)
            if backend == "joblib" and jobs > 1:
                _prepare_ground_truths(candidates)
            held_elsewhere: list[RunSpec] = []
            started = 0
            workers = jobs if len(candidates) > 1 else 1  # no process pool for a single run
            for outcome in execute(claimed(candidates, held_elsewhere), workers, backend, address):
                started += 1
                outcome = _checked(outcome)
                if outcome.rows is not None:
                    _write_run_file(run_dir / outcome.spec.file_name, outcome.rows)
                    counts["done"] += 1
                else:
                    failures.append(outcome)
                    _write_errors(errors_path, failures)
                    counts["failed"] += 1
                claims.pop(outcome.spec.file_name).release()
                if progress is not None:
                    progress(outcome)
            if held_elsewhere and not started:
                if on_wait is not None and held_elsewhere != announced:
                    on_wait(held_elsewhere)
                    announced = held_elsewhere
                time.sleep(CLAIM_POLL_S)
            pending = held_elsewhere
    finally:
        for claim in list(claims.values()):
            claim.release()
        _write_errors(errors_path, failures)
    merge_results(specs, out)
    return counts


class RunFileWarning(RuntimeWarning):
    """A run file under ``OUT/runs/`` is damaged or incomplete: it is not counted (and is rerun)."""


class RunFileError(ValueError):
    """A run file does not hold a complete, valid run of its spec; the message names the file and why."""


class _Done(enum.Enum):
    """What :func:`_take` returns for a run whose file is already complete."""

    DONE = "done"


_DONE: Final = _Done.DONE


def _take(spec: RunSpec, run_dir: Path) -> _Claim | Literal[_Done.DONE] | None:
    """_DONE if the run's file is complete, None if another benchmark holds the run, else our claim."""
    path = run_dir / spec.file_name
    if run_file_problem(path, spec) is None:
        return _DONE
    claim = _Claim.take(path.with_suffix(".lock"))
    if claim is None:
        return None
    problem = run_file_problem(path, spec)  # again: its holder may have finished it just before we claimed it
    if problem is None:
        claim.release()
        return _DONE
    if path.exists():
        aside = path.with_name(path.name + ".damaged")
        warnings.warn(f"{problem}; moved to {aside.name} and rerun", RunFileWarning, stacklevel=3)
        os.replace(path, aside)
    return claim


class _Claim:
    """An exclusive flock on ``runs/NAME.lock``: the kernel drops it when the holder exits, however it exits."""

    def __init__(self, path: Path, fd: int | None) -> None:
        self.path = path
        self.fd = fd

    @classmethod
    def take(cls, path: Path) -> _Claim | None:
        """The claim on ``path``, or None if another process holds it."""
        if fcntl is None:
            return cls(path, None)
        for _ in range(10):
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                return None
            # The holder deletes the lock file before it lets go: if it did so after we opened it,
            # we hold a lock on a deleted file and must claim the one now at the path instead.
            try:
                current = os.stat(path)
            except FileNotFoundError:
                current = None
            opened = os.fstat(fd)
            if current is not None and (current.st_dev, current.st_ino) == (opened.st_dev, opened.st_ino):
                os.ftruncate(fd, 0)
                os.write(fd, f"{os.getpid()}\n".encode())  # for people: which process runs it
                return cls(path, fd)
            os.close(fd)
        return None

    def release(self) -> None:
        """Delete the lock file, then let go of the lock (in that order: see :meth:`take`)."""
        if self.fd is None:
            return
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()
        os.close(self.fd)
        self.fd = None


def _checked(outcome: Outcome) -> Outcome:
    """The outcome, or a failure if its rows would not make a valid run file (a NaN, a missing step)."""
    if outcome.rows is None:
        return outcome
    try:
        _parse_run_table(_csv_text(outcome.rows), outcome.spec)
    except ValueError as error:
        message = f"RunFileError: the run's rows would not make a valid run file: it {error}\n"
        return Outcome(outcome.spec, None, message, outcome.seconds)
    return outcome


def scan_kwargs(env_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """The env arguments the benchmark scan depends on (:data:`tactile_env.ground_truth.SCAN_KWARGS`).

    Args:
        env_kwargs: a run's env arguments.

    Returns:
        Those of them that :func:`tactile_env.ground_truth.scan_object_spec` takes.
    """
    return {key: value for key, value in env_kwargs.items() if key in SCAN_KWARGS}


def _prepare_ground_truths(specs: Sequence[RunSpec]) -> None:
    """Scan each object once here, so parallel workers read its ground truth from the disk cache
    instead of all scanning the same object at the same time. Errors are left to the runs.

    A run with a random pose is not scanned here: each of its seeds poses the object anew.

    Args:
        specs: the runs about to start.
    """
    seen = set()
    for spec in specs:
        scan = scan_kwargs(spec.env_kwargs)
        key = (spec.object, tuple(sorted(scan.items())))
        if key in seen or scan.get("random_pose"):
            continue
        seen.add(key)
        with contextlib.suppress(Exception):  # the run itself reports the error
            scan_object_spec(spec.object, seed=spec.seed, **scan)


def merge_results(specs: Sequence[RunSpec], out: Path) -> Path:
    """Write ``out/results.csv`` from the valid run files of ``specs``, in plan order.

    A missing run file is left out; a damaged one is left out with a :class:`RunFileWarning`.

    Args:
        specs: the benchmark's runs.
        out: the output folder.

    Returns:
        The path of ``results.csv``.
    """
    path = out / "results.csv"
    with _atomic_open(path) as handle:
        writer = csv.writer(handle)
        writer.writerow(RESULT_COLUMNS)
        for spec in specs:
            try:
                rows = read_run_file(out / "runs" / spec.file_name, spec)
            except FileNotFoundError:
                continue
            except RunFileError as error:
                warnings.warn(f"{error}; left out of {path}", RunFileWarning, stacklevel=2)
                continue
            writer.writerows(rows)
    return path


def read_run_file(path: Path, spec: RunSpec) -> list[list[str]]:
    """The data rows of a complete, valid run file of ``spec``, as written (strings).

    Valid means: UTF-8 CSV; the header is exactly :data:`RESULT_COLUMNS`; exactly
    ``spec.contacts`` rows of as many fields; steps 1..N in order, each once; object, agent,
    run and seed those of ``spec``; every other field a finite number.

    Args:
        path: the run file.
        spec: the run it should hold.

    Returns:
        The data rows, as lists of strings.

    Raises:
        FileNotFoundError: there is no file at ``path``.
        RunFileError: the file is unreadable or not valid; the message names it and says why.
    """
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise
    except OSError as error:
        raise RunFileError(f"run file {path} cannot be read: {error}") from error
    try:
        return _parse_run_table(data.decode("utf-8"), spec)
    except UnicodeDecodeError as error:
        raise RunFileError(f"run file {path} is not UTF-8 text (byte {error.start}: {error.reason})") from error
    except ValueError as error:
        raise RunFileError(f"run file {path} {error}") from error


def run_file_problem(path: Path, spec: RunSpec) -> str | None:
    """Why ``path`` does not hold a complete, valid run of ``spec``.

    Args:
        path: the run file.
        spec: the run it should hold.

    Returns:
        None if it does, else the reason, naming the file.
    """
    try:
        read_run_file(path, spec)
    except FileNotFoundError:
        return f"run file {path} does not exist"
    except RunFileError as error:
        return str(error)
    return None


_IDENTITY_COLUMNS = ("object", "agent", "run", "seed")


def _parse_run_table(text: str, spec: RunSpec) -> list[list[str]]:
    """The rows of a run file's text; ValueError saying what is wrong (the caller names the file)."""
    try:
        table = list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error as error:
        raise ValueError(f"is not CSV: {error}") from error
    if not table:
        raise ValueError("is empty")
    if not text.endswith("\n"):  # every row ends with a line break: the last one was cut off
        raise ValueError("does not end with a line break (truncated)")
    header, rows = tuple(table[0]), table[1:]
    if header != RESULT_COLUMNS:
        raise ValueError(f"has the columns {_short(header)}, expected {', '.join(RESULT_COLUMNS)}")
    if len(rows) != spec.contacts:
        raise ValueError(f"holds {len(rows)} rows, expected {spec.contacts} (one per contact)")
    expected = dict(zip(_IDENTITY_COLUMNS, (spec.object, spec.agent, str(spec.run), str(spec.seed)), strict=True))
    for number, row in enumerate(rows, start=1):
        if len(row) != len(RESULT_COLUMNS):
            raise ValueError(f"row {number} has {len(row)} fields, expected {len(RESULT_COLUMNS)}")
        values = dict(zip(RESULT_COLUMNS, row, strict=True))
        for column, value in expected.items():
            if values[column] != value:
                raise ValueError(f"row {number} has {column} {_short(values[column])}, expected {value!r}")
        for column in RESULT_COLUMNS[len(_IDENTITY_COLUMNS) :]:
            try:
                finite = math.isfinite(float(values[column]))
            except ValueError:
                finite = False
            if not finite:
                raise ValueError(f"row {number} has {column} {_short(values[column])}, not a finite number")
        if values["step"] != str(number):
            raise ValueError(
                f"row {number} has step {_short(values['step'])}: steps must be 1..{spec.contacts} in order, once each"
            )
    return rows


def _short(value: Any, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _csv_text(rows: list[dict[str, Any]]) -> str:
    """A run file's text, exactly as csv writes it (the bytes of existing run files stay the same)."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=RESULT_COLUMNS)
    writer.writeheader()
    writer.writerows(rows)
    return buffer.getvalue()


def _write_run_file(path: Path, rows: list[dict[str, Any]]) -> None:
    with _atomic_open(path) as handle:
        handle.write(_csv_text(rows))


@contextlib.contextmanager
def _atomic_open(path: Path) -> Iterator[TextIO]:
    """A text handle whose content replaces ``path`` in one step when the block ends without error.

    The temporary file's name is unique to this writer (pid and a random UUID), so concurrent
    writers of one path, in threads or processes, never write into each other's file.
    """
    temporary = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex}.tmp")
    try:
        with temporary.open("x", encoding="utf-8", newline="") as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def _write_errors(path: Path, failures: Sequence[Outcome]) -> None:
    """errors.csv with one row per failed run of this benchmark; removed when there is none."""
    if not failures:
        path.unlink(missing_ok=True)
        return
    with _atomic_open(path) as handle:
        writer = csv.writer(handle)
        writer.writerow(["object", "agent", "run", "seed", "error"])
        for outcome in failures:
            spec = outcome.spec
            writer.writerow([spec.object, spec.agent, spec.run, spec.seed, outcome.error])
