"""The ``tactile-explore`` command: benchmark agents, run and show one episode, or a short demo."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

DEFAULT_AGENTS = "random,gpr,gpc"
PAPER_OBJECTS = "all"


def parse_objects(spec: str) -> list[str]:
    """Comma-separated object specs; ``all`` expands to the six paper objects."""
    from tactile_env.objects import expand_object_specs

    try:
        objects = expand_object_specs(spec)
    except ValueError as error:
        raise SystemExit(f"--objects: {error}") from error
    if "random" in objects or "random-test" in objects:
        raise SystemExit("a benchmark needs fixed objects: use random:SEED or random-test:SEED, not the whole family")
    return objects


def parse_agents(spec: str) -> list[str]:
    """Comma-separated agent specs (``name`` or ``name:ARG``), checked against the registry."""
    import agents

    names = [s.strip() for s in spec.split(",") if s.strip()]
    if not names:
        raise SystemExit(f"--agents must name at least one agent ({', '.join(agents.AGENT_NAMES)}), got {spec!r}")
    for name in names:
        base = name.partition(":")[0]
        if base not in agents.AGENTS:
            raise SystemExit(f"unknown agent {base!r}; agents: {', '.join(agents.AGENT_NAMES)}")
    return names


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def _check_objects_load(objects: Sequence[str]) -> None:
    """Fail before any run starts if an object spec is wrong (unknown name, missing or broken file)."""
    from tactile_env.objects import make_object
    from tactile_env.workspace import Workspace

    for obj in objects:
        try:
            make_object(obj, Workspace())
        except (ValueError, FileNotFoundError) as error:
            raise SystemExit(f"--objects: {error}") from error


def benchmark(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from tactile_bench.plots import plot_contact_locations, plot_rmse_curves
    from tactile_bench.runner import merge_results, plan, run_benchmark, run_file_problem
    from tactile_bench.summary import load_curves, markdown_table, write_summary

    objects, agent_specs = parse_objects(args.objects), parse_agents(args.agents)
    _check_objects_load(objects)
    env_kwargs = _checked_env_kwargs(getattr(args, "env_kwargs", None) or [], objects[0], args.contacts)
    reference = _checked_reference(getattr(args, "reference", "gpc"), agent_specs)
    out = Path(args.out)
    specs = plan(objects, agent_specs, args.runs, args.contacts, args.seed, env_kwargs)
    done_before = sum(run_file_problem(out / "runs" / s.file_name, s) is None for s in specs)
    print(f"{len(specs)} runs ({len(objects)} objects x {len(agent_specs)} agents x {args.runs} runs, "
          f"{args.contacts} contacts); {done_before} already in {out}/runs, skipped", flush=True)  # fmt: skip
    bar = tqdm(total=len(specs) - done_before, unit="run", desc="benchmark", file=sys.stdout)
    failures: list[str] = []

    def progress(outcome) -> None:
        bar.update(1)
        if outcome.error is not None:
            failures.append(f"{outcome.spec.object}/{outcome.spec.agent}/run {outcome.spec.run}")
            bar.set_postfix(failed=len(failures))

    def waiting(held) -> None:
        bar.write(f"waiting for {len(held)} run(s) that another benchmark on {out} is doing (runs/*.lock)")

    started = time.perf_counter()
    try:
        counts = run_benchmark(
            specs, out, jobs=args.jobs, backend=args.backend, address=args.address, progress=progress, on_wait=waiting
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
    curves = load_curves(out / "results.csv", contacts=args.contacts)
    if not curves.rmse_mm:
        print("no finished runs to summarise")
        return 1
    summary = write_summary(
        curves, out, args.target_rmse, reference if reference in curves.agents else None, env_kwargs
    )
    print()
    print(markdown_table(summary))
    plot_rmse_curves(curves, out / "rmse_curves.png")
    plot_contact_locations(curves, _height_maps(curves.objects, env_kwargs), _extent(), out / "contact_locations.png")
    print(f"results: {out}/results.csv; summary: {out}/summary.md, {out}/summary.json")
    print(f"plots: {out}/rmse_curves.png (paper Fig. 7), {out}/contact_locations.png (paper Fig. 8)")
    return 1 if failures else 0


def _usage_error(message: str) -> SystemExit:
    """A mistake in the command line: the message on stderr and exit status 2, as argparse does."""
    print(f"tactile-explore: error: {message}", file=sys.stderr)
    return SystemExit(2)


def _checked_env_kwargs(items: Sequence[str], first_object: str, contacts: int) -> dict:
    """``--env-kwargs`` parsed and tried on a real env before any run starts."""
    from tactile_bench.env_kwargs import parse_env_kwargs
    from tactile_env.env import TactileExploreEnv

    try:
        env_kwargs = parse_env_kwargs(items)
        TactileExploreEnv(object=first_object, max_contacts=contacts, **env_kwargs).close()
    except (TypeError, ValueError) as error:
        raise _usage_error(f"--env-kwargs: {error}") from None
    return env_kwargs


def _checked_reference(reference: str | None, agent_specs: Sequence[str]) -> str | None:
    """The agent the p-values compare against; it must be one of ``--agents`` (``none``: no p-values)."""
    if reference is None or reference == "none":
        return None
    if reference not in agent_specs:
        if reference == "gpc":  # the default, with a benchmark that leaves gpc out: no tests
            return None
        raise _usage_error(f"--reference {reference!r} is not one of --agents ({', '.join(agent_specs)})")
    return reference


def _extent() -> tuple[float, float]:
    from tactile_env.workspace import Workspace

    workspace = Workspace()
    return workspace.size_x_m, workspace.size_y_m


def _height_maps(objects: Sequence[str], env_kwargs: dict | None = None) -> dict:
    """Each object's benchmark surface, (N, N) [m], for the background of Fig. 8 (scanned as the runs' was)."""
    from tactile_env.env import TactileExploreEnv

    maps = {}
    for obj in objects:
        env = TactileExploreEnv(object=obj, max_contacts=1, **(env_kwargs or {}))
        env.reset(seed=0)
        n = env.workspace.query_grid_n
        maps[obj] = env.truth.surface_m.reshape(n, n)
        env.close()
    return maps


def run(args: argparse.Namespace) -> int:
    from tactile_bench.video import run_and_show

    parse_agents(args.agent)
    _check_objects_load([args.object])
    rows = run_and_show(args.agent, args.object, args.contacts, args.seed, args.video, args.frame_every)
    for row in rows:
        if row["step"] in (1, 10, 25, 50, 100, 150) or row["step"] == args.contacts:
            print(f"contact {row['step']:4d}: RMSE {row['rmse_mm']:6.2f} mm  on object {bool(row['on_object'])}")
    if args.video:
        print(f"video: {args.video}")
    return 0


def demo(args: argparse.Namespace) -> int:
    """A short version of the paper benchmark on two built-in objects."""
    print("demo: a short paper benchmark (2 objects x random, gpr, gpc x 3 runs x 100 contacts)")
    print(
        "the full protocol: tactile-explore benchmark --objects all --agents random,gpr,gpc --runs 10 --contacts 150\n"
    )
    namespace = argparse.Namespace(
        objects="arch,block", agents=DEFAULT_AGENTS, runs=3, contacts=100, jobs=2, out=args.out, seed=0,
        backend="joblib", address=None, target_rmse=3.0, env_kwargs=[], reference="gpc",
    )  # fmt: skip
    return benchmark(namespace)


def cache(args: argparse.Namespace) -> int:
    """Show (or with --clear, empty) the disk cache of benchmark scans."""
    from tactile_env.ground_truth import cache_info, clear_cache

    if args.clear:
        print(f"removed {clear_cache()} scan(s)")
    info = cache_info()
    print(
        f"{info['cache_dir']}: {info['n_files']} scan(s), {info['total_bytes'] / 1e6:.1f} MB of at most "
        f"{info['max_bytes'] / 1e6:.0f} MB (TACTILE_ENV_CACHE_MAX_BYTES; the least recently used go first)"
    )
    return 0


def build_parser() -> argparse.ArgumentParser:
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
    bench.add_argument("--runs", type=_positive, default=10)
    bench.add_argument("--contacts", type=_positive, default=150)
    bench.add_argument("--jobs", type=_positive, default=2)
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
    bench.set_defaults(handler=benchmark)

    one = commands.add_parser("run", help="run one episode and show it")
    one.add_argument("--agent", default="gpc")
    one.add_argument("--object", default="arch")
    one.add_argument("--contacts", type=_positive, default=150)
    one.add_argument("--seed", type=int, default=0)
    one.add_argument("--video", default=None, help="write a GIF of the episode here")
    one.add_argument("--frame-every", type=_positive, default=1, help="one video frame every N contacts")
    one.set_defaults(handler=run)

    stored = commands.add_parser("cache", help="the disk cache of benchmark scans: its folder, size and bound")
    stored.add_argument("--clear", action="store_true", help="remove every stored scan first")
    stored.set_defaults(handler=cache)

    short = commands.add_parser("demo", help="a short version of the paper benchmark")
    short.add_argument("--out", default="results/demo")
    short.set_defaults(handler=demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.handler(args)


if __name__ == "__main__":
    sys.exit(main())
