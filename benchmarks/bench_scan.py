"""Cost of a never-seen shape: its benchmark scan, in env steps at 150 contacts, measured in one run.

For each of ``--shapes`` procedural shapes no process has scanned (a fresh cache folder), the
height-field scan (``scan_object_spec(..., scan_method="height_field")``: the shape built, its
mesh scanned, the surface interpolated and stored) is timed, and between two scans the last
``--late-steps`` steps of an episode of ``--contacts`` random waypoints on a fixed object (the
steps that bring the contacts from ``contacts - late_steps + 1`` to ``contacts``), so that both
see the same machine. Prints the medians and their ratio (and the means': taps on the object
cost several times those on the table, so the median step is the cheaper one), then the same for
a few per-tap scans (the benchmark's default) and for a whole env reset to a new shape with
``scan_method="height_field"``.

Run: ``python benchmarks/bench_scan.py``.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np

from tactile_env import ground_truth
from tactile_env.env import TactileExploreEnv

#: Procedural shapes are taken from this number on, far from those the tests and examples use.
FIRST_SHAPE = 50_000


def late_step_times_ms(env: TactileExploreEnv, seed: int, contacts: int, late_steps: int) -> list[float]:
    """Times [ms] of the last ``late_steps`` steps of one episode of ``contacts`` random waypoints.

    Args:
        env: the env, on its fixed object.
        seed: seeds the reset and the waypoints.
        contacts: the episode's contacts.
        late_steps: how many of the last steps are timed.

    Returns:
        One time per timed step [ms].
    """
    actions = np.random.default_rng(seed).uniform(-1.0, 1.0, size=(contacts, 2)).astype(np.float32)
    env.reset(seed=seed)
    times = []
    for k, action in enumerate(actions, start=1):
        start = time.perf_counter()
        env.step(action)
        if k > contacts - late_steps:
            times.append(1000.0 * (time.perf_counter() - start))
    return times


def scan_ms(spec: str, scan_method: str) -> float:
    """Time [ms] of one uncached scan of ``spec`` by ``scan_method`` (the caches are emptied first)."""
    ground_truth.clear_cache()
    start = time.perf_counter()
    ground_truth.scan_object_spec(spec, scan_method=scan_method)
    return 1000.0 * (time.perf_counter() - start)


def new_shape_reset_ms(shapes: int, first: int) -> list[float]:
    """Times [ms] of env resets that each draw a new procedural shape, with the height-field scan."""
    env = TactileExploreEnv(object=f"random:{first}", scan_method="height_field", max_contacts=150)
    env.reset(seed=0)
    times = []
    for k in range(shapes):
        ground_truth.clear_cache()
        start = time.perf_counter()
        env.reset(options={"object": f"random:{first + 1 + k}"})
        times.append(1000.0 * (time.perf_counter() - start))
    env.close()
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--shapes", type=int, default=20, help="new procedural shapes scanned")
    parser.add_argument("--object", default="arch", help="the fixed object of the timed steps")
    parser.add_argument("--contacts", type=int, default=150)
    parser.add_argument("--late-steps", type=int, default=10, help="steps timed at the end of each episode")
    parser.add_argument("--tap-scans", type=int, default=3, help="per-tap scans timed, for comparison")
    args = parser.parse_args()
    # Every scan of this run goes to a folder of its own, so that none is found cached.
    os.environ["TACTILE_ENV_CACHE_DIR"] = tempfile.mkdtemp(prefix="bench_scan_")
    env = TactileExploreEnv(object=args.object, max_contacts=args.contacts)
    env.reset(seed=0)  # scans the fixed object before anything is timed
    late_step_times_ms(env, 0, args.contacts, args.late_steps)  # warm-up
    scans, steps = [], []
    for k in range(args.shapes):
        scans.append(scan_ms(f"random:{FIRST_SHAPE + k}", "height_field"))
        steps += late_step_times_ms(env, 1 + k, args.contacts, args.late_steps)
    scan, step = float(np.median(scans)), float(np.median(steps))
    scan_mean, step_mean = float(np.mean(scans)), float(np.mean(steps))
    print(
        f"height-field scan of a new procedural shape: median {scan:.1f} ms (mean {scan_mean:.1f}) over"
        f" {args.shapes} shapes"
    )
    print(
        f"env step at {args.contacts - args.late_steps + 1}-{args.contacts} contacts on {args.object}: "
        f"median {step:.2f} ms (mean {step_mean:.2f}) over {len(steps)} steps"
    )
    # Medians are the measure; the means are what a run of many scans and steps pays.
    print(
        f"ratio: one new-shape scan costs {scan / step:.1f} env steps by the medians"
        f" ({scan_mean / step_mean:.1f} by the means)"
    )
    if args.tap_scans:
        taps = [scan_ms(f"random:{FIRST_SHAPE + args.shapes + k}", "taps") for k in range(args.tap_scans)]
        tap = float(np.median(taps))
        print(f"per-tap scan (the default) of a new shape: median {tap:.0f} ms, {tap / step:.0f} env steps")
    resets = new_shape_reset_ms(max(3, args.shapes // 4), FIRST_SHAPE + 2 * args.shapes)
    reset = float(np.median(resets))
    print(
        f'env reset to a new shape with scan_method="height_field" (mesh, pybullet body, finger surface, '
        f"scan): median {reset:.1f} ms, {reset / step:.1f} env steps"
    )
    env.close()


if __name__ == "__main__":
    main()
