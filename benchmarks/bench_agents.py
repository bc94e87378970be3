"""Median decision time of each agent at 10, 50, 100 and 150 contacts.

Contacts are synthetic: uniform random (x, y) over the workspace, z from a 50 mm x 40 mm x 30 mm
box on the table. A decision is one ``predict`` call on an observation built with
``tactile_env.observation.build_observation``. BLAS threads are limited to ``--blas-threads``
(default 1, the case of two benchmark workers sharing the two cores): through the GP agents'
``blas_threads`` parameter and, for the rest, threadpoolctl. Wall-clock time is the
figure; CPU time of the process is printed beside it, as it says how much of the wall-clock
time went to other processes on a shared machine.

``learned`` is the shipped explorer; ``learned:PATH`` any other (a distilled explorer's
``policy.pt``, an SB3 policy file or zip). A distilled explorer's decision is its input channels,
one forward pass of its net on one torch thread and an argmax (issue 9 asks for at most 10 ms at
150 contacts); repeated decisions on one observation choose other cells each time, as in an episode.

    python -m benchmarks.bench_agents [--repeats 30] [--blas-threads 1] [--agents gpr gpc learned:runs/NAME/policy.pt]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from threadpoolctl import threadpool_limits

import agents
from tactile_env.observation import build_observation
from tactile_env.workspace import Workspace

CONTACT_COUNTS = (10, 50, 100, 150)
MAX_CONTACTS = 150
BOX_M = (0.04, 0.09, 0.03, 0.07)  # x0, x1, y0, y1
BOX_HEIGHT_M = 0.03


def box_contacts_m(workspace: Workspace, n: int, rng: np.random.Generator) -> np.ndarray:
    """Contacts on a box standing on the table, at uniform random (x, y).

    Args:
        workspace: the workspace the (x, y) are drawn in.
        n: the number of contacts.
        rng: the generator of the draws.

    Returns:
        The contacts, (n, 3) [m].
    """
    xy = rng.uniform(workspace.low_xy_m, workspace.high_xy_m, size=(n, 2))
    x0, x1, y0, y1 = BOX_M
    inside = (xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)
    return np.column_stack([xy, np.where(inside, BOX_HEIGHT_M, 0.0)])


def median_decision_ms(agent: agents.Agent, obs: dict[str, np.ndarray], repeats: int) -> tuple[float, float]:
    """Median wall-clock and CPU time of one decision.

    Args:
        agent: the agent.
        obs: the observation it decides on.
        repeats: the decisions timed (after one warm-up).

    Returns:
        The wall-clock and the CPU time [ms].
    """
    agent.reset()
    agent.predict(obs)  # warm-up: caches, lazy imports
    wall, cpu = [], []
    for _ in range(repeats):
        start_wall, start_cpu = time.perf_counter(), time.process_time()
        agent.predict(obs)
        wall.append(time.perf_counter() - start_wall)
        cpu.append(time.process_time() - start_cpu)
    return 1e3 * float(np.median(wall)), 1e3 * float(np.median(cpu))


def reference_gemm_ms(repeats: int) -> float:
    """Median time of a (6400, 150) x (150, 150) float64 product [ms]: how busy the machine is."""
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(6400, 150)), rng.normal(size=(150, 150))
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        a @ b
        times.append(time.perf_counter() - start)
    return 1e3 * float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=30, help="timed decisions per cell (default 30)")
    parser.add_argument("--blas-threads", type=int, default=1, help="BLAS threads (default 1)")
    parser.add_argument(
        "--agents",
        nargs="+",
        default=["random", "grid", "gpr", "gpc", "gpc:authors_code", "learned"],
        help="agent specs: NAME, or NAME:ARG with ARG a preset (a model path for learned)",
    )
    args = parser.parse_args()

    workspace = Workspace()
    rng = np.random.default_rng(0)
    observations = {
        n: build_observation(box_contacts_m(workspace, n, rng), workspace, MAX_CONTACTS) for n in CONTACT_COUNTS
    }
    print(f"median decision time [ms], wall-clock (CPU), {args.repeats} decisions, {args.blas_threads} BLAS thread(s)")
    print(f"{'agent':<18}" + "".join(f"{f'n={n}':>16}" for n in CONTACT_COUNTS))
    with threadpool_limits(limits=args.blas_threads):
        for text in args.agents:
            spec = agents.AgentSpec.parse(text)
            params = {**spec.params(), "seed": 0}
            if "blas_threads" in params:  # the GP agents set the BLAS threads of their decisions themselves
                params["blas_threads"] = args.blas_threads
            agent = agents.make(spec.name, workspace, **params)
            cells = [median_decision_ms(agent, observations[n], args.repeats) for n in CONTACT_COUNTS]
            print(f"{text:<18}" + "".join(f"{f'{wall:.2f} ({cpu:.2f})':>16}" for wall, cpu in cells))
        print(f"reference (6400 x 150) x (150 x 150) float64 product: {reference_gemm_ms(args.repeats):.2f} ms")


if __name__ == "__main__":
    main()
