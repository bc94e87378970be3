"""The training curve of a run: ``python -m train.plot runs/NAME [--png PATH] [--csv PATH]``.

A distillation run (``--algo distill``) gets its own figure, its rounds' evaluations
(:mod:`train.distill.plot`), and no CSV. For the SB3 algorithms:

Writes a CSV of the training episodes (from ``monitor/*.monitor.csv``: env steps so far,
return, final and start RMSE [mm]) and a PNG with two panels: the final RMSE of the training
episodes (moving mean) and the mean final RMSE on the evaluation objects (``evaluations.csv``),
both against env steps. The evaluation panel says "held-out objects" only when none of the
evaluation objects of the run's ``config.yml`` is a training object (:func:`evaluation_title`).
"""

from __future__ import annotations

import argparse
import csv
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import yaml
from matplotlib.figure import Figure

from tactile_bench.figure_style import new_figure, save_figure
from tactile_env.objects import FAMILY_SPECS, expand_object_specs
from train.distill.config import ALGO as DISTILL_ALGO
from train.distill.plot import distill_curve_figure
from train.distill.run import run_algo

EPISODE_COLUMNS = ("timesteps", "return_mm", "final_rmse_mm", "start_rmse_mm")


def training_episodes(run_dir: Path) -> np.ndarray:
    """The training episodes of all envs, by env steps.

    The envs of a VecEnv step together, so an episode of env i that ends after s steps of env i
    ends after n_envs * s steps in all. Episodes cut short by an interruption leave no row, so
    after a resume the figure runs slightly behind the true count.

    Args:
        run_dir: The run directory (its ``monitor/*.monitor.csv`` are read).

    Returns:
        Shape (n_episodes, 4), the columns of :data:`EPISODE_COLUMNS`, sorted by env steps.
    """
    paths = sorted((Path(run_dir) / "monitor").glob("*.monitor.csv"))
    tables = []
    for path in paths:
        with path.open() as stream:
            stream.readline()  # Monitor's JSON header
            reader = csv.DictReader(stream)
            # Runs started before the info keys had units logged "rmse" and "start_rmse".
            suffix = "_mm" if "rmse_mm" in (reader.fieldnames or ()) else ""
            rows = [
                (int(r["l"]), float(r["r"]), float(r["rmse" + suffix]), float(r["start_rmse" + suffix])) for r in reader
            ]
        if rows:
            table = np.array(rows, dtype=float)
            tables.append(np.column_stack([len(paths) * np.cumsum(table[:, 0]), table[:, 1:]]))
    if not tables:
        return np.zeros((0, len(EPISODE_COLUMNS)))
    episodes = np.vstack(tables)
    return episodes[np.argsort(episodes[:, 0], kind="stable")]


def evaluation_curve(run_dir: Path) -> tuple[np.ndarray, np.ndarray]:
    """The evaluations of a run (deterministic episodes on its evaluation objects).

    Args:
        run_dir: The run directory (its ``evaluations.csv`` is read).

    Returns:
        Env steps and the mean final RMSE [mm] of each evaluation, each shape (n_evals,).
    """
    with (Path(run_dir) / "evaluations.csv").open() as stream:
        rows = list(csv.DictReader(stream))
    return np.array([int(r["timesteps"]) for r in rows]), np.array([float(r["mean_final_rmse_mm"]) for r in rows])


def is_training_object(spec: str, training_specs: Sequence[str]) -> bool:
    """Whether an evaluation object is one the run trained on.

    It is if it is one of the training specs, or a fixed shape ``FAMILY:K`` of a family
    (``random``, ``random-test``) that the run drew its training shapes from.

    Args:
        spec: an evaluation object spec.
        training_specs: the run's training object specs, expanded (:func:`expand_object_specs`).

    Returns:
        True if the run may have trained on ``spec``.
    """
    if spec in training_specs:
        return True
    family, _, index = spec.partition(":")
    return family in FAMILY_SPECS and family in training_specs and index.isdigit()


def evaluation_title(run_dir: Path) -> str:
    """The title of the evaluation panel, from the run's ``config.yml`` (``objects``, ``eval_objects``).

    Args:
        run_dir: The run directory.

    Returns:
        ``"held-out objects"`` when no evaluation object is a training object, ``"training
        objects"`` when all are, ``"evaluation objects, k of n trained on"`` in between, and
        ``"evaluation objects"`` when ``config.yml`` is missing or does not say.
    """
    path = Path(run_dir) / "config.yml"
    try:
        config = yaml.safe_load(path.read_text(encoding="utf-8"))
        training = expand_object_specs(config["objects"])
        evaluated = expand_object_specs(list(config["eval_objects"]))
    except (OSError, UnicodeDecodeError, yaml.YAMLError, KeyError, TypeError, ValueError):
        return "evaluation objects"  # a run's file is read as untrusted: a damaged one only loses the word
    trained_on = sum(is_training_object(spec, training) for spec in evaluated)
    if trained_on == 0:
        return "held-out objects"
    if trained_on == len(evaluated):
        return "training objects"
    return f"evaluation objects, {trained_on} of {len(evaluated)} trained on"


def write_episodes_csv(episodes: np.ndarray, path: Path) -> None:
    """Write :func:`training_episodes`' table as a CSV with the header :data:`EPISODE_COLUMNS`.

    Args:
        episodes: Shape (n_episodes, 4).
        path: The CSV to write.
    """
    with path.open("w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(EPISODE_COLUMNS)
        for timesteps, *values in episodes:
            writer.writerow([int(timesteps), *(f"{value:.4f}" for value in values)])


def training_curve_figure(run_dir: Path, window: int = 20) -> Figure:
    """The two panels of the module docstring.

    Args:
        run_dir: The run directory.
        window: Episodes of the moving mean of the training panel.

    Returns:
        The figure (:func:`plot` saves it).
    """
    episodes = training_episodes(run_dir)
    steps, evaluated = evaluation_curve(run_dir)
    figure = new_figure(figsize=(10, 3.8), layout="constrained")
    left, right = figure.subplots(1, 2)
    if len(episodes):
        left.plot(episodes[:, 0], episodes[:, 2], ".", ms=3, alpha=0.4, color="tab:blue", label="one episode")
        if len(episodes) >= window:
            moving = np.convolve(episodes[:, 2], np.ones(window) / window, mode="valid")
            left.plot(episodes[window - 1 :, 0], moving, color="tab:blue", label=f"moving mean of {window}")
        left.legend()
    left.set(xlabel="env steps", ylabel="final RMSE [mm]", title="training episodes")
    right.plot(steps, evaluated, "o-", color="tab:orange")
    right.set(xlabel="env steps", ylabel="mean final RMSE [mm]", title=f"{evaluation_title(run_dir)} (deterministic)")
    for axis in (left, right):
        axis.grid(alpha=0.3)
    return figure


def plot(run_dir: Path, png_path: Path, window: int = 20) -> None:
    """Draw :func:`training_curve_figure` into a PNG.

    Args:
        run_dir: The run directory.
        png_path: The PNG to write.
        window: Episodes of the moving mean of the training panel.
    """
    save_figure(training_curve_figure(run_dir, window), png_path)


def main(argv: Sequence[str] | None = None) -> None:
    """Write the CSV and the PNG of a run; a run without evaluations is a usage error.

    Args:
        argv: The command-line arguments; None reads ``sys.argv``.
    """
    parser = argparse.ArgumentParser(prog="python -m train.plot", description=__doc__)
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--png", type=Path, help="default RUN_DIR/training_curve.png")
    parser.add_argument("--csv", type=Path, help="default RUN_DIR/training_episodes.csv")
    args = parser.parse_args(argv)
    if not (args.run_dir / "evaluations.csv").is_file():
        if (args.run_dir / "selection.json").is_file():  # python -m train.best_of_seeds: one run per seed
            runs = ", ".join(sorted(str(p.parent) for p in args.run_dir.glob("seed*/evaluations.csv")))
            parser.error(f"{args.run_dir} holds a choice among seeds; plot one of its runs: {runs or 'none yet'}")
        parser.error(f"{args.run_dir} has no evaluations.csv (was it trained with --eval-freq 0?)")
    if run_algo(args.run_dir) == DISTILL_ALGO:
        if args.csv is not None:
            parser.error("--csv writes SB3 training episodes; a distill run has rounds (its evaluations.csv)")
        save_figure(distill_curve_figure(args.run_dir), args.png or args.run_dir / "training_curve.png")
        return
    write_episodes_csv(training_episodes(args.run_dir), args.csv or args.run_dir / "training_episodes.csv")
    plot(args.run_dir, args.png or args.run_dir / "training_curve.png")


if __name__ == "__main__":
    main()
