"""The ``tactile-explore`` command: benchmark agents, run and show one episode, or a short demo."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from agents import AgentSpec, parse_agent_specs
from tactile_bench.env_kwargs import parse_env_kwargs
from tactile_bench.plots import plot_contact_locations, plot_rmse_curves
from tactile_bench.runner import Outcome, RunSpec, merge_results, plan, run_benchmark, run_file_problem, scan_kwargs
from tactile_bench.summary import load_curves, markdown_table, write_summary
from tactile_bench.video import run_and_show
from tactile_env.env import TactileExploreEnv
from tactile_env.ground_truth import cache_info, clear_cache, scan_object_spec
from tactile_env.objects import expand_object_specs, make_object
from tactile_env.validation import integer_argument
from tactile_env.workspace import Workspace

DEFAULT_AGENTS = "random,gpr,gpc"
PAPER_OBJECTS = "all"


def parse_objects(spec: str) -> list[str]:
    """The fixed objects of a comma-separated list (``all``: the six paper objects; ranges ``random:A-B``).

    Args:
        spec: the list, in the grammar of :func:`tactile_env.objects.expand_object_specs`.

    Returns:
        The object specs, in order.

    Raises:
        SystemExit: the list is malformed or names a whole family (``random``), whose shape
            would change every episode: every agent of a benchmark must meet the same objects.
    """
    try:
        return expand_object_specs(spec, allow_families=False)
    except ValueError as error:
        raise SystemExit(f"--objects: {error}") from error


def parse_agents(spec: str) -> list[str]:
    """The agent specs of a comma-separated list (``name`` or ``name:ARG``), checked against the registry.

    Args:
        spec: the list, in the grammar of :func:`agents.parse_agent_specs`.

    Returns:
        Each spec in its canonical spelling (``str`` of its :class:`agents.AgentSpec`).

    Raises:
        SystemExit: an empty list or entry, an unknown agent or preset.
    """
    try:
        return [str(agent) for agent in parse_agent_specs(spec)]
    except ValueError as error:
        raise SystemExit(str(error)) from error


def _env_workspace(env_kwargs: Mapping[str, Any]) -> Workspace:
    """The workspace of the env built from ``env_kwargs``: its ``workspace`` argument, else the env's default.

    Args:
        env_kwargs: the benchmark's env arguments (``--env-kwargs``).

    Returns:
        The workspace the runs' envs explore, without building one.
    """
    workspace = env_kwargs.get("workspace")
    return workspace if isinstance(workspace, Workspace) else Workspace()


def _check_objects_load(objects: Sequence[str], workspace: Workspace) -> None:
    """Fail before any run starts if an object spec is wrong (unknown name, missing or broken file).

    Args:
        objects: the object specs.
        workspace: the workspace the runs' envs build the objects for.

    Raises:
        SystemExit: an object cannot be built; the message names it.
    """
    for obj in objects:
        try:
            make_object(obj, workspace)
        except (ValueError, FileNotFoundError) as error:
            raise SystemExit(f"--objects: {error}") from error


def benchmark(
    objects: Sequence[str],
    agents: Sequence[str],
    *,
    out: Path,
    runs: int = 10,
    contacts: int = 150,
    jobs: int = 2,
    seed: int = 0,
    backend: str = "joblib",
    address: str | None = None,
    target_rmse_mm: float = 3.0,
    env_kwargs: Mapping[str, Any] | None = None,
    reference: str | None = "gpc",
) -> int:
    """Run every (object, agent, run) not yet done in ``out``, then write the results, summary and plots.

    Args:
        objects: the fixed object specs (as :func:`parse_objects` returns them).
        agents: the agent specs (as :func:`parse_agents` returns them).
        out: the output folder; the runs already in ``out/runs`` are kept and skipped.
        runs: runs per object and agent.
        contacts: the contact budget of every episode.
        jobs: parallel workers of the joblib backend.
        seed: the base seed; run k of an object has the same seed for every agent.
        backend: ``joblib`` or ``ray``.
        address: the Ray cluster for ``backend="ray"`` (None: start a local Ray).
        target_rmse_mm: the RMSE of the contacts- and robot-time-to-target columns [mm].
        env_kwargs: env arguments for every run (``--env-kwargs``).
        reference: the agent the paired p-values compare with; None or ``none``: no tests.

    Returns:
        The exit status: 0 if every run finished, 1 if one failed or none finished, 130 if interrupted.

    Raises:
        SystemExit: an object cannot be built (status 1), the env arguments fail on a real env or
            ``reference`` is not one of ``agents`` (status 2, a usage error).
    """
    env_kwargs = dict(env_kwargs or {})
    workspace = _env_workspace(env_kwargs)
    _check_objects_load(objects, workspace)
    _check_env_kwargs(env_kwargs, objects[0], contacts)
    reference = _checked_reference(reference, agents)
    specs = plan(objects, agents, runs, contacts, seed, env_kwargs)
    done_before = sum(run_file_problem(out / "runs" / s.file_name, s) is None for s in specs)
    print(f"{len(specs)} runs ({len(objects)} objects x {len(agents)} agents x {runs} runs, "
          f"{contacts} contacts); {done_before} already in {out}/runs, skipped", flush=True)  # fmt: skip
    bar = tqdm(total=len(specs) - done_before, unit="run", desc="benchmark", file=sys.stdout)
    failures: list[str] = []

    def progress(outcome: Outcome) -> None:
        bar.update(1)
        if outcome.error is not None:
            failures.append(f"{outcome.spec.object}/{outcome.spec.agent}/run {outcome.spec.run}")
            bar.set_postfix(failed=len(failures))

    def waiting(held: list[RunSpec]) -> None:
        bar.write(f"waiting for {len(held)} run(s) that another benchmark on {out} is doing (runs/*.lock)")

    started = time.perf_counter()
    try:
        counts = run_benchmark(
            specs, out, jobs=jobs, backend=backend, address=address, progress=progress, on_wait=waiting
        )
    except KeyboardInterrupt:
        bar.close()
        merge_results(specs, out)
        print(f"\ninterrupted: finished runs are kept in {out}/runs; run the same command again to resume")
        return 130
    bar.close()
    elapsed = time.perf_counter() - started
    print(f"done {counts['done']}, skipped {counts['skipped']}, failed {counts['failed']} in {elapsed:.1f} s")
    if failures:
        print(f"failed runs (tracebacks in {out}/errors.csv): {', '.join(failures)}")
    curves = load_curves(out / "results.csv", contacts=contacts)
    if not curves.rmse_mm:
        print("no finished runs to summarise")
        return 1
    summary = write_summary(curves, out, target_rmse_mm, reference if reference in curves.agents else None, env_kwargs)
    print()
    print(markdown_table(summary))
    plot_rmse_curves(curves, out / "rmse_curves.png")
    height_maps_m = _height_maps(curves.objects, env_kwargs, workspace)
    extent_m = (workspace.size_x_m, workspace.size_y_m)
    plot_contact_locations(curves, height_maps_m, extent_m, out / "contact_locations.png")
    print(f"results: {out}/results.csv; summary: {out}/summary.md, {out}/summary.json")
    print(f"plots: {out}/rmse_curves.png (paper Fig. 7), {out}/contact_locations.png (paper Fig. 8)")
    return 1 if failures else 0


def _usage_error(message: str) -> SystemExit:
    """A mistake in the command line: the message on stderr and exit status 2, as argparse does.

    Args:
        message: what was wrong, naming the option.

    Returns:
        The exception for the caller to raise.
    """
    print(f"tactile-explore: error: {message}", file=sys.stderr)
    return SystemExit(2)


def _parsed_env_kwargs(items: Sequence[str]) -> dict[str, Any]:
    """``--env-kwargs KEY=VALUE ...`` as a dict; a malformed item is a usage error.

    Args:
        items: the ``KEY=VALUE`` items.

    Returns:
        The env arguments.

    Raises:
        SystemExit: an item is not ``KEY=VALUE`` with a literal value, or names a reserved argument.
    """
    try:
        return parse_env_kwargs(items)
    except ValueError as error:
        raise _usage_error(f"--env-kwargs: {error}") from None


def _check_env_kwargs(env_kwargs: Mapping[str, Any], first_object: str, contacts: int) -> None:
    """Try the env arguments on a real env before any run starts.

    Args:
        env_kwargs: the env arguments.
        first_object: the benchmark's first object spec, which the env is built with.
        contacts: the contact budget.

    Raises:
        SystemExit: the env refuses the arguments (a usage error).
    """
    try:
        TactileExploreEnv(object=first_object, max_contacts=contacts, **env_kwargs).close()
    except (TypeError, ValueError) as error:
        raise _usage_error(f"--env-kwargs: {error}") from None


def _checked_reference(reference: str | None, agents: Sequence[str]) -> str | None:
    """The agent the p-values compare against; it must be one of ``--agents`` (``none``: no p-values).

    Args:
        reference: the ``--reference`` agent spec, ``none`` or None.
        agents: the benchmark's agent specs.

    Returns:
        The reference agent spec, or None for no tests (also when the default ``gpc`` is not benchmarked).

    Raises:
        SystemExit: ``reference`` is not one of ``agents`` (a usage error).
    """
    if reference is None or reference == "none":
        return None
    if reference not in agents:
        if reference == "gpc":  # the default, with a benchmark that leaves gpc out: no tests
            return None
        raise _usage_error(f"--reference {reference!r} is not one of --agents ({', '.join(agents)})")
    return reference


def _height_maps(objects: Sequence[str], env_kwargs: Mapping[str, Any], workspace: Workspace) -> dict[str, np.ndarray]:
    """Each object's benchmark surface, (N, N) [m], for the background of Fig. 8.

    Scanned as an env with the runs' arguments scans it after ``reset(seed=0)`` (from the disk
    cache, as a rule, where the runs left it), without building that env.

    Args:
        objects: the object specs.
        env_kwargs: the runs' env arguments.
        workspace: the runs' workspace, whose N x N query grid the surfaces lie on.

    Returns:
        The surfaces by object spec, x along the first axis.
    """
    n = workspace.query_grid_n
    return {obj: scan_object_spec(obj, seed=0, **scan_kwargs(env_kwargs)).surface_m.reshape(n, n) for obj in objects}


def _benchmark_command(args: argparse.Namespace) -> int:
    """``tactile-explore benchmark``: :func:`benchmark` with the command line's options.

    Args:
        args: the parsed options of the ``benchmark`` subcommand.

    Returns:
        :func:`benchmark`'s exit status.
    """
    objects, agents = parse_objects(args.objects), parse_agents(args.agents)
    return benchmark(
        objects,
        agents,
        out=Path(args.out),
        runs=args.runs,
        contacts=args.contacts,
        jobs=args.jobs,
        seed=args.seed,
        backend=args.backend,
        address=args.address,
        target_rmse_mm=args.target_rmse,
        env_kwargs=_parsed_env_kwargs(args.env_kwargs),
        reference=args.reference,
    )


def _run_command(args: argparse.Namespace) -> int:
    """``tactile-explore run``: one episode, its RMSE at a few contacts, and with ``--video`` a GIF.

    Args:
        args: the parsed options of the ``run`` subcommand.

    Returns:
        0.

    Raises:
        SystemExit: the agent spec or the object is wrong.
    """
    try:
        agent = AgentSpec.parse(args.agent)
    except ValueError as error:
        raise SystemExit(str(error)) from error
    _check_objects_load([args.object], _env_workspace({}))
    rows = run_and_show(agent, args.object, args.contacts, args.seed, args.video, args.frame_every)
    for row in rows:
        if row["step"] in (1, 10, 25, 50, 100, 150) or row["step"] == args.contacts:
            print(f"contact {row['step']:4d}: RMSE {row['rmse_mm']:6.2f} mm  on object {bool(row['on_object'])}")
    if args.video:
        print(f"video: {args.video}")
    return 0


def _demo_command(args: argparse.Namespace) -> int:
    """``tactile-explore demo``: a short version of the paper benchmark on two built-in objects.

    Args:
        args: the parsed options of the ``demo`` subcommand.

    Returns:
        :func:`benchmark`'s exit status.
    """
    print("demo: a short paper benchmark (2 objects x random, gpr, gpc x 3 runs x 100 contacts)")
    print(
        "the full protocol: tactile-explore benchmark --objects all --agents random,gpr,gpc --runs 10 --contacts 150\n"
    )
    return benchmark(
        parse_objects("arch,block"), parse_agents(DEFAULT_AGENTS), out=Path(args.out), runs=3, contacts=100, jobs=2
    )


def _cache_command(args: argparse.Namespace) -> int:
    """``tactile-explore cache``: show (or with ``--clear``, empty) the disk cache of benchmark scans.

    Args:
        args: the parsed options of the ``cache`` subcommand.

    Returns:
        0.
    """
    if args.clear:
        print(f"removed {clear_cache()} scan(s)")
    info = cache_info()
    print(
        f"{info['cache_dir']}: {info['n_files']} scan(s), {info['total_bytes'] / 1e6:.1f} MB of at most "
        f"{info['max_bytes'] / 1e6:.0f} MB (TACTILE_ENV_CACHE_MAX_BYTES; the least recently used go first)"
    )
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The command line: the ``benchmark``, ``run``, ``cache`` and ``demo`` subcommands.

    Returns:
        The parser; each subcommand sets ``handler`` to the function that runs it.
    """
    positive = integer_argument(1)
    parser = argparse.ArgumentParser(prog="tactile-explore", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)

    bench = commands.add_parser("benchmark", help="run every (object, agent, run) and write results, summary and plots")
    bench.add_argument(
        "--objects", default=PAPER_OBJECTS, help="comma-separated: built-in names, 'all', mesh files, random:SEED"
    )
    bench.add_argument(
        "--agents",
        default=DEFAULT_AGENTS,
        help="comma-separated: random, gpr, gpc, grid, oracle, learned:PATH, gpc:PRESET. "
        "learned:PATH loads a stable-baselines3 zip with pickle: load only files you trust",
    )
    bench.add_argument("--runs", type=positive, default=10)
    bench.add_argument("--contacts", type=positive, default=150)
    bench.add_argument("--jobs", type=positive, default=2)
    bench.add_argument(
        "--seed", type=int, default=0, help="base seed; run k of an object has the same seed for every agent"
    )
    bench.add_argument("--out", default="results")
    bench.add_argument("--backend", choices=("joblib", "ray"), default="joblib")
    bench.add_argument(
        "--address", default=None, help="Ray cluster address for --backend ray (default: start a local Ray)"
    )
    bench.add_argument(
        "--target-rmse", type=float, default=3.0, help="RMSE [mm] for the contacts/robot-time-to-target columns"
    )
    bench.add_argument(
        "--env-kwargs",
        nargs="+",
        default=[],
        metavar="KEY=VALUE",
        help="env arguments for every run, e.g. contact_noise_m=0.001 contact_report=fingertip random_pose=True "
        "(values are Python literals or bare words; recorded in each run's identity and in summary.json)",
    )
    bench.add_argument(
        "--reference",
        default="gpc",
        help="agent the paired Wilcoxon p-values compare every other agent with (default gpc; none: no tests)",
    )
    bench.set_defaults(handler=_benchmark_command)

    one = commands.add_parser("run", help="run one episode and show it")
    one.add_argument("--agent", default="gpc")
    one.add_argument("--object", default="arch")
    one.add_argument("--contacts", type=positive, default=150)
    one.add_argument("--seed", type=int, default=0)
    one.add_argument("--video", default=None, help="write a GIF of the episode here")
    one.add_argument("--frame-every", type=positive, default=1, help="one video frame every N contacts")
    one.set_defaults(handler=_run_command)

    stored = commands.add_parser("cache", help="the disk cache of benchmark scans: its folder, size and bound")
    stored.add_argument("--clear", action="store_true", help="remove every stored scan first")
    stored.set_defaults(handler=_cache_command)

    short = commands.add_parser("demo", help="a short version of the paper benchmark")
    short.add_argument("--out", default="results/demo")
    short.set_defaults(handler=_demo_command)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``tactile-explore`` command.

    Args:
        argv: the arguments after the program name; None for ``sys.argv[1:]``.

    Returns:
        The exit status of the subcommand.
    """
    args = build_parser().parse_args(argv)
    return args.handler(args)


if __name__ == "__main__":
    sys.exit(main())
