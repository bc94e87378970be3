"""The ``tactile-explore`` command: benchmark agents, run and show one episode, or a short demo.

The whole plan is checked before the first run (:func:`check_plan`): every object loads, every
agent spec resolves (a learned agent's model loads and takes observations of ``--contacts``
contacts), the env accepts ``--env-kwargs`` and ``--video`` names a file it can write. A mistake
is a :class:`UsageError`, which :func:`main` reports as argparse reports its own: the usage and
the message on stderr, exit status 2.
"""

from __future__ import annotations

import argparse
import inspect
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from agents import AGENT_NAMES, AgentSpec, agent_class, parse_agent_specs
from agents.registry import PATH_AGENT
from tactile_bench.env_kwargs import parse_env_kwargs
from tactile_bench.plots import draw_benchmark_figures
from tactile_bench.runner import Outcome, RunSpec, merge_results, plan, run_benchmark, run_file_problem
from tactile_bench.summary import load_curves, markdown_table, write_summary
from tactile_bench.video import VIDEO_SUFFIXES, check_video_path, run_and_show
from tactile_env.env import MAX_CONTACTS_LIMIT, TactileExploreEnv
from tactile_env.ground_truth import cache_info, clear_cache
from tactile_env.object_source import ObjectSource
from tactile_env.objects import expand_object_specs
from tactile_env.observation import build_observation
from tactile_env.validation import integer_argument
from tactile_env.workspace import Workspace

DEFAULT_AGENTS = "random,gpr,gpc"
PAPER_OBJECTS = "all"


class UsageError(ValueError):
    """A mistake in the command line, found before any run; the message names the option.

    :func:`main` reports it as argparse reports its own mistakes: the subcommand's usage and the
    message on stderr, exit status 2.
    """


def parse_objects(spec: str) -> list[str]:
    """The fixed objects of a comma-separated list (``all``: the six paper objects; ranges ``random:A-B``).

    Args:
        spec: the list, in the grammar of :func:`tactile_env.objects.expand_object_specs`.

    Returns:
        The object specs, in order.

    Raises:
        UsageError: the list is malformed or names a whole family (``random``), whose shape
            would change every episode: every agent of a benchmark must meet the same objects.
    """
    try:
        return expand_object_specs(spec, allow_families=False)
    except ValueError as error:
        raise UsageError(f"--objects: {error}") from None


def parse_agents(spec: str) -> list[str]:
    """The agent specs of a comma-separated list (``name`` or ``name:ARG``), checked against the registry.

    Args:
        spec: the list, in the grammar of :func:`agents.parse_agent_specs`.

    Returns:
        Each spec in its canonical spelling (``str`` of its :class:`agents.AgentSpec`).

    Raises:
        UsageError: an empty list or entry, an unknown agent or preset.
    """
    try:
        return [str(agent) for agent in parse_agent_specs(spec)]
    except ValueError as error:
        raise UsageError(f"--agents: {error}") from None


def check_plan(
    objects: Sequence[str],
    agents: Sequence[str],
    contacts: int,
    env_kwargs: Mapping[str, Any],
    *,
    objects_option: str = "--objects",
    agents_option: str = "--agents",
) -> None:
    """Check everything the runs will need, so that a mistake stops the command before the first run.

    In this order: every object loads as the runs' envs load it; the env takes ``env_kwargs``
    with ``contacts`` (built once, on the first object) and every object loads with them; every
    agent spec resolves, and a learned agent's model loads and decides on the first observation
    of a ``contacts``-contact episode (so a model trained with another ``max_contacts`` is refused).

    Args:
        objects: the object specs (at least one).
        agents: the agent specs.
        contacts: the contact budget of every episode.
        env_kwargs: the env arguments of every run.
        objects_option: the option that gave the objects, for the messages.
        agents_option: the option that gave the agents, for the messages.

    Raises:
        UsageError: the first mistake found; the message names the option (``objects_option``,
            ``--env-kwargs``, ``agents_option``).
    """
    workspace = _env_workspace(env_kwargs)
    _check_objects_load(objects, workspace, objects_option)
    _check_env_kwargs(env_kwargs, objects, contacts, workspace)
    _check_agents_load(agents, contacts, workspace, agents_option)


def _env_workspace(env_kwargs: Mapping[str, Any]) -> Workspace:
    """The workspace of the env built from ``env_kwargs``: its ``workspace`` argument, else the env's default.

    Args:
        env_kwargs: the benchmark's env arguments (``--env-kwargs``).

    Returns:
        The workspace the runs' envs explore, without building one.
    """
    workspace = env_kwargs.get("workspace")
    return workspace if isinstance(workspace, Workspace) else Workspace()


def _check_objects_load(objects: Sequence[str], workspace: Workspace, option: str = "--objects") -> None:
    """Fail before any run starts if an object spec is wrong (unknown name, missing or broken file).

    Each object is loaded as an env with the default arguments loads it (an
    :class:`~tactile_env.object_source.ObjectSource`: a fixed object is built, a family's name checked).

    Args:
        objects: the object specs.
        workspace: the workspace the runs' envs build the objects for.
        option: the option that gave the objects, for the message.

    Raises:
        UsageError: an object cannot be built; the message names it.
    """
    for obj in objects:
        try:
            ObjectSource(obj, workspace)
        except (TypeError, ValueError, FileNotFoundError) as error:
            raise UsageError(f"{option}: {error}") from None


def _check_env_kwargs(
    env_kwargs: Mapping[str, Any], objects: Sequence[str], contacts: int, workspace: Workspace
) -> None:
    """Try the env arguments on a real env before any run starts, and every object with them.

    The env is built on the first object; the env arguments that decide how an object loads
    (``fit_mesh``, ``mesh_scale``, ...: the keyword arguments of
    :class:`~tactile_env.object_source.ObjectSource`, which the env passes on) are then tried on
    each other object, without building an env.

    Args:
        env_kwargs: the env arguments.
        objects: the object specs, each of which loads with the env's default arguments.
        contacts: the contact budget.
        workspace: the env's workspace.

    Raises:
        UsageError: the env or an object refuses the arguments.
    """
    try:
        TactileExploreEnv(object=objects[0], max_contacts=contacts, **env_kwargs).close()
    except (TypeError, ValueError, FileNotFoundError, RuntimeError) as error:
        raise UsageError(f"--env-kwargs: {error}") from None
    loading = inspect.signature(ObjectSource).parameters
    object_kwargs = {key: value for key, value in env_kwargs.items() if key in loading and key != "workspace"}
    if not object_kwargs:
        return
    for obj in objects[1:]:
        try:
            ObjectSource(obj, workspace, **object_kwargs)
        except (TypeError, ValueError, FileNotFoundError) as error:
            raise UsageError(f"--env-kwargs: object {obj}: {error}") from None


def _check_agents_load(agents: Sequence[str], contacts: int, workspace: Workspace, option: str = "--agents") -> None:
    """Resolve every agent spec; a learned agent also loads its model and decides once.

    A learned agent loads its model at its first decision: it is built here, reset, and asked
    for the first action of an episode of ``contacts`` contacts (the observation of
    :func:`tactile_env.observation.build_observation` with no contact, the one ``reset`` gives
    before the first tap), which refuses a model trained with another ``max_contacts``.

    Args:
        agents: the agent specs.
        contacts: the contact budget of every episode.
        workspace: the runs' workspace.
        option: the option that gave the agents, for the messages.

    Raises:
        UsageError: an unknown agent or preset, or a model that is missing, does not load or
            was trained for another budget.
    """
    first_observation = build_observation(np.zeros((0, 3)), workspace, contacts)
    for text in agents:
        try:
            spec = AgentSpec.parse(text)
        except (TypeError, ValueError) as error:
            raise UsageError(f"{option}: {error}") from None
        if spec.name != PATH_AGENT:
            continue
        # A model file is read as untrusted: whatever makes it fail to load (a missing or damaged
        # file, a missing train extra, another budget) is a mistake in the command line.
        try:
            agent = spec.make(workspace, seed=0)
            agent.reset()
            agent.predict(first_observation)
        except Exception as error:
            raise UsageError(f"{option}: {text} (with --contacts {contacts}): {error}") from None


def _check_video_path(path: str | None) -> None:
    """Fail before the episode if ``run --video`` names a file that cannot be written.

    Args:
        path: the ``--video`` file; None for no video.

    Raises:
        UsageError: :func:`tactile_bench.video.check_video_path` refuses it (another suffix than
            .gif or .mp4, a folder, an .mp4 without the video extra).
    """
    if path is None:
        return
    try:
        check_video_path(path)
    except ValueError as error:
        raise UsageError(f"--video: {error}") from None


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
    """Check the plan, run every (object, agent, run) not yet done in ``out``, write results, summary and plots.

    Args:
        objects: the fixed object specs (as :func:`parse_objects` returns them).
        agents: the agent specs (as :func:`parse_agents` returns them).
        out: the output folder; the runs already in ``out/runs`` are kept and skipped.
        runs: runs per object and agent.
        contacts: the contact budget of every episode.
        jobs: runs at once: joblib worker processes, or Ray tasks in flight.
        seed: the base seed; run k of an object has the same seed for every agent.
        backend: ``joblib`` or ``ray``.
        address: the Ray cluster for ``backend="ray"`` (None: start a local Ray).
        target_rmse_mm: the RMSE of the contacts- and robot-time-to-target columns [mm].
        env_kwargs: env arguments for every run (``--env-kwargs``).
        reference: the agent the paired p-values compare with; None or ``none``: no tests.

    Returns:
        The exit status: 0 if every run finished, 1 if one failed or none finished, 130 if interrupted.

    Raises:
        UsageError: before any run, ``reference`` is not one of ``agents`` or :func:`check_plan` fails.
    """
    env_kwargs = dict(env_kwargs or {})
    reference = _checked_reference(reference, agents)
    check_plan(objects, agents, contacts, env_kwargs)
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
    draw_benchmark_figures(curves, out, env_kwargs, base_seed=seed)
    print(f"results: {out}/results.csv; summary: {out}/summary.md, {out}/summary.json")
    print(f"plots: {out}/rmse_curves.png (paper Fig. 7), {out}/contact_locations.png (paper Fig. 8)")
    return 1 if failures else 0


def _parsed_env_kwargs(items: Sequence[str]) -> dict[str, Any]:
    """``--env-kwargs KEY=VALUE ...`` as a dict; a malformed item is a usage error.

    Args:
        items: the ``KEY=VALUE`` items.

    Returns:
        The env arguments.

    Raises:
        UsageError: an item is not ``KEY=VALUE`` with a literal value, or names a reserved argument.
    """
    try:
        return parse_env_kwargs(items)
    except ValueError as error:
        raise UsageError(str(error)) from None


def _checked_reference(reference: str | None, agents: Sequence[str]) -> str | None:
    """The agent the p-values compare against; it must be one of ``--agents`` (``none``: no p-values).

    Args:
        reference: the ``--reference`` agent spec, ``none`` or None.
        agents: the benchmark's agent specs.

    Returns:
        The reference agent spec, or None for no tests (also when the default ``gpc`` is not benchmarked).

    Raises:
        UsageError: ``reference`` is not one of ``agents``.
    """
    if reference is None or reference == "none":
        return None
    if reference not in agents:
        if reference == "gpc":  # the default, with a benchmark that leaves gpc out: no tests
            return None
        raise UsageError(f"--reference {reference!r} is not one of --agents ({', '.join(agents)})")
    return reference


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
    """``tactile-explore run``: one episode, its RMSE at a few contacts, and with ``--video`` an animation.

    Args:
        args: the parsed options of the ``run`` subcommand.

    Returns:
        0.

    Raises:
        UsageError: before the episode, the agent, the object, the env arguments or the video path is wrong.
    """
    env_kwargs = _parsed_env_kwargs(args.env_kwargs)
    _check_video_path(args.video)
    check_plan(
        [args.object], [args.agent], args.contacts, env_kwargs, objects_option="--object", agents_option="--agent"
    )
    agent = AgentSpec.parse(args.agent)
    rows = run_and_show(
        agent, args.object, args.contacts, args.seed, args.video, args.frame_every, env_kwargs=env_kwargs
    )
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


DESCRIPTION = """\
Active tactile exploration on TactileExplore-v0: benchmark exploration agents (the paper's
GP classification, GP regression and random policies, a raster scan, an oracle, learned
explorers), run and show one episode, or run a short demo.

The whole plan is checked before the first run: every object loads, every agent spec resolves
(a learned model loads and was trained for --contacts), the env accepts --env-kwargs, and
--video names a file type that can be written. A mistake is a usage error (exit status 2)."""

EPILOG = """\
exit status: 0 every run finished; 1 a run failed, or none finished; 2 a usage error (nothing
was run); 130 interrupted (finished runs are kept: run the same command again to resume)."""


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Every option's default after its help; descriptions and epilogs as written, paragraphs kept."""


def _agents_help() -> str:
    """The agent names and presets of the registry, for the help of ``--agents`` and ``--agent``."""
    presets = [f"{name}:{preset}" for name in AGENT_NAMES for preset in agent_class(name).presets]
    return (
        f"agents: {', '.join(AGENT_NAMES)}; presets: {', '.join(presets)}; "
        "learned:PATH plays a trained model (NAME.pt with NAME.json beside it, or a stable-baselines3 .zip; "
        "learned alone: the shipped policy). learned:PATH loads a stable-baselines3 zip with pickle: "
        "load only files you trust"
    )


def _add_env_kwargs(parser: argparse.ArgumentParser, what: str) -> None:
    """The ``--env-kwargs KEY=VALUE ...`` option, the same for ``benchmark`` and ``run``.

    Args:
        parser: the subcommand's parser.
        what: which envs take the arguments and where they are recorded, for the help.
    """
    parser.add_argument(
        "--env-kwargs",
        nargs="+",
        default=[],
        metavar="KEY=VALUE",
        help="env arguments, e.g. contact_noise_m=0.001 contact_report=fingertip random_pose=True: Python literals "
        f"or bare words, read without running code and checked on a real env before anything runs; {what}",
    )


def build_parser() -> argparse.ArgumentParser:
    """The command line: the ``benchmark``, ``run``, ``cache`` and ``demo`` subcommands.

    Returns:
        The parser; each subcommand sets ``handler`` to the function that runs it and
        ``command_parser`` to its own parser, which reports a :class:`UsageError`.
    """
    positive = integer_argument(1)
    contacts = integer_argument(1, MAX_CONTACTS_LIMIT)
    parser = argparse.ArgumentParser(
        prog="tactile-explore", description=DESCRIPTION, epilog=EPILOG, formatter_class=_HelpFormatter
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def add_command(name: str, summary: str, description: str, epilog: str | None = EPILOG) -> argparse.ArgumentParser:
        command = commands.add_parser(
            name, help=summary, description=description, epilog=epilog, formatter_class=_HelpFormatter
        )
        command.set_defaults(command_parser=command)
        return command

    bench = add_command(
        "benchmark",
        "run every (object, agent, run) and write results, summary and plots",
        "Run every (object, agent, run) not yet done in --out, then write results.csv, summary.md,\n"
        "summary.json, rmse_curves.png (paper Fig. 7) and contact_locations.png (paper Fig. 8).\n"
        "Run k of an object has the same seed for every agent. An interrupted benchmark resumes:\n"
        "the runs already in OUT/runs are kept and skipped.",
    )
    bench.add_argument(
        "--objects",
        default=PAPER_OBJECTS,
        help="comma-separated object specs: built-in names (arch, sawtooth, wave, ridge, block, rounded_block), "
        "all (those six), mesh files (.obj, .stl, .urdf), random:K or random:A-B (fixed procedural shapes; the "
        "families random and random-test are refused, since every agent must meet the same objects)",
    )
    bench.add_argument("--agents", default=DEFAULT_AGENTS, help=f"comma-separated agent specs. {_agents_help()}")
    bench.add_argument("--runs", type=positive, default=10, help="runs per object and agent")
    bench.add_argument("--contacts", type=contacts, default=150, help="contact budget of every episode")
    bench.add_argument(
        "--jobs",
        type=positive,
        default=2,
        help="runs at once: joblib worker processes, or with --backend ray the Ray tasks in flight "
        "(1 with joblib: one run after the other, in this process)",
    )
    bench.add_argument(
        "--seed", type=int, default=0, help="base seed; run k of an object has the same seed for every agent"
    )
    bench.add_argument("--out", default="results", help="output folder (OUT/runs holds one file per finished run)")
    bench.add_argument(
        "--backend",
        choices=("joblib", "ray"),
        default="joblib",
        help="joblib: worker processes on this machine; ray: Ray tasks, one CPU each (needs the ray extra)",
    )
    bench.add_argument("--address", default=None, help="Ray cluster address for --backend ray; None starts a local Ray")
    bench.add_argument(
        "--target-rmse", type=float, default=3.0, help="RMSE [mm] of the contacts- and robot-time-to-target columns"
    )
    _add_env_kwargs(bench, "for every run, recorded in its identity and in summary.json")
    bench.add_argument(
        "--reference",
        default="gpc",
        help="agent the paired Wilcoxon p-values compare every other agent with, one of --agents "
        "(none: no tests; the default gpc, when not benchmarked, means none)",
    )
    bench.set_defaults(handler=_benchmark_command)

    one = add_command(
        "run",
        "run one episode and show it",
        "Run one episode, print its RMSE at a few contacts and, with --video, write it as an animation\n"
        "(the scene, the reconstruction and the agent's decision map, frame by frame).",
        epilog="exit status: 0 the episode ran; 2 a usage error (nothing was run).",
    )
    one.add_argument("--agent", default="gpc", help=f"agent spec. {_agents_help()}")
    one.add_argument(
        "--object",
        default="arch",
        help="object spec: a built-in name, a mesh file, random or random-test (a new shape every episode), random:K",
    )
    one.add_argument("--contacts", type=contacts, default=150, help="contact budget of the episode")
    one.add_argument("--seed", type=int, default=0, help="seed of the env and of the agent")
    one.add_argument(
        "--video",
        default=None,
        help=f"write the episode as an animation to this file, ending in {' or '.join(VIDEO_SUFFIXES)} "
        "(.mp4 needs the video extra: imageio and imageio-ffmpeg)",
    )
    one.add_argument("--frame-every", type=positive, default=1, help="one video frame every N contacts")
    _add_env_kwargs(one, "for the episode's env")
    one.set_defaults(handler=_run_command)

    stored = add_command(
        "cache",
        "the disk cache of benchmark scans: its folder, size and bound",
        "Show the disk cache of benchmark scans (TACTILE_ENV_CACHE_DIR): its folder, size and bound\n"
        "(TACTILE_ENV_CACHE_MAX_BYTES; the least recently used scans go first).",
        epilog=None,
    )
    stored.add_argument("--clear", action="store_true", help="remove every stored scan first")
    stored.set_defaults(handler=_cache_command)

    short = add_command(
        "demo",
        "a short version of the paper benchmark",
        "A short version of the paper benchmark: arch and block x random, gpr, gpc x 3 runs x 100 contacts.",
    )
    short.add_argument("--out", default="results/demo", help="output folder")
    short.set_defaults(handler=_demo_command)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``tactile-explore`` command.

    Args:
        argv: the arguments after the program name; None for ``sys.argv[1:]``.

    Returns:
        The exit status of the subcommand.

    Raises:
        SystemExit: status 2 for a mistake in the command line (argparse's, or a :class:`UsageError`
            of the subcommand: its usage and the message on stderr), 0 after ``--help``.
    """
    args = build_parser().parse_args(argv)
    try:
        return args.handler(args)
    except UsageError as error:
        command_parser: argparse.ArgumentParser = args.command_parser
        command_parser.error(str(error))


if __name__ == "__main__":
    sys.exit(main())
