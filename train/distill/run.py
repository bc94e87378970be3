"""One distillation run and its directory: collect, fit, evaluate, round after round; resume; select.

Round r (see :mod:`train.distill`):

1. **collect** the episodes of round r (:mod:`train.distill.collect`; the student of a DAgger
   round is ``models/round<r-1>.pt``) into their shards, skipping those already there;
2. **fit** the net on the states of rounds 0..r (:mod:`train.distill.fit`), from the previous
   round's weights and Adam state; checkpoint at the end; write ``models/round<RR>.pt``;
3. **evaluate** that model on the validation shapes and the held-out objects
   (:mod:`train.distill.evaluate`); the rows go to ``evaluations.json`` and ``evaluations.csv``.

At the end the round with the lowest validation score is copied to ``policy.pt`` / ``policy.json``
(the last round when there are no validation shapes); the held-out figures play no part in it.

A resumed run (``--resume``) reads ``config.yml`` (only ``--rounds`` may change it), continues
from the newest readable checkpoint (each unreadable one is skipped with a warning that names
it), collects only the episodes without a usable shard, and evaluates only the rounds without
rows. Every stage is idempotent: a round is done once its checkpoint at the last step is there,
its model written and its rows recorded. SIGINT or SIGTERM stops the run at the next episode or
gradient step: a fit part-way is checkpointed, and :class:`DistillInterruptedError` raised.
"""

from __future__ import annotations

import csv
import io
import json
import math
import time
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml
from tqdm import tqdm

from agents.acquisition import load_model, n_parameters, save_model
from tactile_env.cells import CellGrid
from tactile_env.disk_cache import write_atomically
from tactile_env.workspace import Workspace
from train.callbacks import StopOnSignal
from train.distill import layout
from train.distill.collect import EpisodeStats, collect, load_states
from train.distill.config import ALGO, DistillConfig
from train.distill.evaluate import HELDOUT, VALIDATION, csv_columns, evaluate, n_episodes, selection_score, summary
from train.distill.fit import FitState, fit_round, load_checkpoint, new_fit, save_checkpoint
from train.distill.layout import checkpoint_path, model_path
from train.run import write_config

#: What ``selected_round`` in ``evaluations.json`` means.
SELECTION_RULE = (
    "the round of the lowest mean RMSE over the report counts on the validation objects (train-family "
    "shapes never trained on); the held-out objects are not used"
)


class DistillInterruptedError(Exception):
    """A run stopped by SIGINT or SIGTERM; whatever was finished is on disk.

    Attributes:
        signal_name: "SIGINT" or "SIGTERM".
        exit_status: the shell's status for it, 130 or 143.
        stage: what it stopped, e.g. "round 1: fit at step 300".
        checkpoint: the checkpoint written, None if it stopped outside a fit.
    """

    def __init__(self, signal_name: str, exit_status: int, stage: str, checkpoint: Path | None) -> None:
        saved = f"; saved {checkpoint}" if checkpoint is not None else ""
        super().__init__(f"{signal_name} during {stage}{saved}")
        self.signal_name = signal_name
        self.exit_status = exit_status
        self.stage = stage
        self.checkpoint = checkpoint


def run_algo(out_dir: str | Path) -> str | None:
    """The ``algo`` in a run directory's ``config.yml`` (None without one, or without that key)."""
    path = Path(out_dir) / layout.CONFIG_FILE
    if not path.is_file():
        return None
    with path.open() as stream:
        data = yaml.safe_load(stream)
    return str(data["algo"]) if isinstance(data, dict) and "algo" in data else None


def read_config(out_dir: str | Path) -> DistillConfig:
    """The config of a distillation run directory.

    Raises:
        FileNotFoundError: ``out_dir`` holds no ``config.yml``.
        ValueError: it is not a distillation run's, or it is damaged.
    """
    path = Path(out_dir) / layout.CONFIG_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist: {out_dir} is not a run directory")
    with path.open() as stream:
        data = yaml.safe_load(stream)
    if not isinstance(data, dict) or data.get("algo") != ALGO:
        raise ValueError(f"{path} is not the config of a distill run")
    return DistillConfig.from_dict(data)


def write_json(path: Path, data: Any) -> None:
    """Write ``data`` as indented JSON to ``path``, whole or not at all."""
    text = json.dumps(data, indent=2, allow_nan=True) + "\n"
    write_atomically(path, lambda stream: stream.write(text.encode()))


def _read_json(path: Path, what: str) -> Any:
    """The JSON at ``path``, or None if it is missing or unreadable (then with a warning)."""
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        warnings.warn(f"{path} is unreadable ({error}); its {what} are recomputed", stacklevel=3)
        return None


def _read_rows(out_dir: Path, config: DistillConfig) -> list[dict[str, Any]]:
    """The evaluation rows of ``evaluations.json``, read as untrusted: a bad row discards the file's rows."""
    data = _read_json(out_dir / layout.EVALUATIONS_JSON, "evaluations")
    rows = data.get("rows") if isinstance(data, dict) else None
    if rows is None:
        return []
    columns = csv_columns(config)
    numbers = [c for c in columns if c.startswith("rmse_mm_")] + ["start_rmse_mm", "median_decision_ms"]

    def valid(row: Any) -> bool:
        return (
            isinstance(row, dict)
            and set(row) == set(columns)
            and type(row["round"]) is int
            and row["set"] in (VALIDATION, HELDOUT)
            and all(isinstance(row[c], int | float) and math.isfinite(row[c]) for c in numbers)
        )

    if not isinstance(rows, list) or not all(valid(row) for row in rows):
        warnings.warn(
            f"{out_dir / layout.EVALUATIONS_JSON} holds malformed rows; the rounds are evaluated again", stacklevel=3
        )
        return []
    return rows


def _write_evaluations(out_dir: Path, config: DistillConfig, rows: Sequence[dict[str, Any]]) -> int | None:
    """Write ``evaluations.json`` and ``.csv`` from the rows; returns the selected round (None without rows)."""
    rounds: dict[str, Any] = {}
    for r in sorted({row["round"] for row in rows}):
        validation = [row for row in rows if row["round"] == r and row["set"] == VALIDATION]
        heldout = [row for row in rows if row["round"] == r and row["set"] == HELDOUT]
        rounds[str(r)] = {
            VALIDATION: {**summary(validation, config), "selection_score_mm": selection_score(validation, config)},
            HELDOUT: summary(heldout, config),
        }
    selected = select_round(rows, config)
    ordered = sorted(rows, key=lambda row: (row["round"], row["set"] != VALIDATION, row["object"], row["run"]))
    data = {
        "report_contacts": list(config.report_contacts),
        "selection_rule": SELECTION_RULE,
        "selected_round": selected,
        "rounds": rounds,
        "rows": ordered,
    }
    write_json(out_dir / layout.EVALUATIONS_JSON, data)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=csv_columns(config), lineterminator="\n")
    writer.writeheader()
    writer.writerows(ordered)
    text = buffer.getvalue()
    write_atomically(out_dir / layout.EVALUATIONS_CSV, lambda stream: stream.write(text.encode()))
    return selected


def select_round(rows: Sequence[dict[str, Any]], config: DistillConfig) -> int | None:
    """The round to ship: the lowest validation score among the config's rounds (the first on a tie);
    the last round evaluated when there is no validation row; None without rows."""
    evaluated = sorted({row["round"] for row in rows if row["round"] < config.rounds})
    if not evaluated:
        return None
    scores = {
        r: selection_score([x for x in rows if x["round"] == r and x["set"] == VALIDATION], config) for r in evaluated
    }
    scored = [r for r in evaluated if not math.isnan(scores[r])]
    if not scored:
        return evaluated[-1]
    return min(scored, key=lambda r: scores[r])


def _newest_readable_fit(out_dir: Path, config: DistillConfig) -> tuple[FitState, Path | None]:
    for round_index, step, path in layout.checkpoints(out_dir):
        try:
            state = load_checkpoint(path, config)
        except ValueError as error:
            warnings.warn(f"skipped unreadable checkpoint: {error}", stacklevel=3)
            continue
        if (state.round_index, state.step) != (round_index, step):
            held = f"round {state.round_index} step {state.step}"
            warnings.warn(f"skipped checkpoint {path}: it holds {held}", stacklevel=3)
            continue
        return state, path
    return new_fit(config), None


def copy_file(source: Path, target: Path) -> None:
    """Copy ``source`` to ``target``, which is replaced whole or not at all."""
    payload = source.read_bytes()
    write_atomically(target, lambda stream: stream.write(payload))


@contextmanager
def _bar(total: int, description: str, enabled: bool, initial: int = 0) -> Iterator[tqdm]:
    bar = tqdm(total=total, initial=initial, desc=description, unit="", disable=not enabled, dynamic_ncols=True)
    try:
        yield bar
    finally:
        bar.close()


class _Run:
    """The state of one invocation of :func:`distill` (see the module docstring)."""

    def __init__(self, config: DistillConfig, out_dir: Path, n_jobs: int, progress_bar: bool, verbose: int) -> None:
        self.config = config
        self.out_dir = out_dir
        self.n_jobs = n_jobs
        self.progress_bar = progress_bar
        self.verbose = verbose
        self.grid = CellGrid(Workspace(), config.n_cells)
        records = _read_json(out_dir / layout.ROUNDS_FILE, "records")
        self.records: dict[str, dict[str, Any]] = records if isinstance(records, dict) else {}
        self.rows = _read_rows(out_dir, config)

    def say(self, text: str) -> None:
        if self.verbose:
            tqdm.write(text)

    def record(self, round_index: int, **entries: Any) -> None:
        """Add entries to the round's record in ``rounds.json`` (the figures of the invocation that did the work)."""
        self.records.setdefault(str(round_index), {"round": round_index}).update(entries)
        write_json(self.out_dir / layout.ROUNDS_FILE, self.records)

    def stopped(self, stop: StopOnSignal, stage: str, checkpoint: Path | None = None) -> DistillInterruptedError:
        assert stop.signal_received_ is not None
        return DistillInterruptedError(stop.signal_received_.name, stop.exit_status, stage, checkpoint)

    # -- collect -------------------------------------------------------------------------------

    def collect(self, episodes: Sequence[tuple[int, int]], stop: StopOnSignal, stage: str) -> list[EpisodeStats]:
        done: list[EpisodeStats] = []
        if not episodes:
            return done
        with _bar(len(episodes), f"{stage}: collect episodes", self.progress_bar) as bar:
            try:
                for stats in collect(
                    self.config, self.out_dir, episodes, self.n_jobs, lambda: stop.signal_received_ is not None
                ):
                    done.append(stats)
                    bar.update()
            except Exception:
                # workers killed by the same signal (Ctrl-C reaches the whole process group) break the pool
                if stop.signal_received_ is None:
                    raise
        if stop.signal_received_ is not None:
            raise self.stopped(stop, f"{stage}: collection ({len(done)} of {len(episodes)} episodes saved)")
        return done

    def pool(self, round_index: int, stop: StopOnSignal) -> dict[str, np.ndarray]:
        """The states of rounds 0..round_index, each missing or damaged shard collected (again)."""
        stage = f"round {round_index}"
        episodes = [(q, e) for q in range(round_index + 1) for e in range(self.config.episodes_per_round)]
        missing = [(q, e) for q, e in episodes if not layout.shard_path(self.out_dir, q, e).is_file()]
        started = time.perf_counter()
        collected = self.collect(missing, stop, stage)
        states, damaged = load_states(self.config, self.out_dir, episodes)
        if damaged:
            collected += self.collect(damaged, stop, f"{stage} (damaged shards)")
            states, still = load_states(self.config, self.out_dir, episodes)
            if still:
                names = ", ".join(str(layout.shard_path(self.out_dir, q, e)) for q, e in still[:3])
                raise RuntimeError(f"shards stay damaged after collecting them again ({names}); is the disk full?")
        if collected:
            mine = [s for s in collected if s.round_index == round_index]
            n_new = sum(s.n_states for s in mine)
            self.record(
                round_index,
                episodes_collected=len(mine),
                states=n_new,
                collect_wall_s=time.perf_counter() - started,
                episode_wall_s_median=float(np.median([s.seconds for s in mine])) if mine else None,
                label_ms_per_state=1e3 * sum(s.label_seconds for s in mine) / max(1, n_new),
                collect_cpu_ms_per_state=1e3 * sum(s.seconds for s in mine) / max(1, n_new),
            )
        return states

    # -- fit -----------------------------------------------------------------------------------

    def fit(self, state: FitState, round_index: int, stop: StopOnSignal) -> None:
        pool = self.pool(round_index, stop)
        n_steps = self.config.steps_of_round(round_index)
        initial = state.step if state.round_index == round_index else 0
        started = time.perf_counter()
        with _bar(n_steps, f"round {round_index}: fit", self.progress_bar, initial) as bar:
            stats = fit_round(
                state,
                pool,
                self.config,
                round_index,
                self.grid,
                should_stop=lambda: stop.signal_received_ is not None,
                on_step=bar.update,
            )
        if stats is None:
            saved = save_checkpoint(checkpoint_path(self.out_dir, round_index, state.step), state)
            raise self.stopped(stop, f"round {round_index}: fit at step {state.step} of {n_steps}", saved)
        save_checkpoint(checkpoint_path(self.out_dir, round_index, n_steps), state)
        self.record(
            round_index,
            pool_states=stats.n_states,
            fit_wall_s=time.perf_counter() - started,
            steps=n_steps,
            train_loss=stats.train_loss,
            validation_loss=stats.validation_loss,
        )
        self.say(
            f"round {round_index}: {stats.n_states} states, train loss {stats.train_loss:.4f}, "
            f"held-out states' loss {stats.validation_loss:.4f}"
        )

    def write_model(self, round_index: int, state: FitState, fitted_now: bool) -> Path:
        """``models/round<RR>.pt``: written from a fit just done; else kept if it loads, else rewritten from the
        fit's state at the round's end (its checkpoint if the fit is past it)."""
        path = model_path(self.out_dir, round_index)
        if not fitted_now:
            try:
                load_model(path)
                return path
            except (FileNotFoundError, ValueError):
                pass
        n_steps = self.config.steps_of_round(round_index)
        if (state.round_index, state.step) != (round_index, n_steps):
            end = checkpoint_path(self.out_dir, round_index, n_steps)
            try:
                state = load_checkpoint(end, self.config)
            except (FileNotFoundError, ValueError) as error:
                raise RuntimeError(
                    f"the model of round {round_index} ({path}) is missing or damaged, and so is its checkpoint: "
                    f"{error}; start the run again"
                ) from None
        return save_model(
            state.net,
            self.grid,
            path,
            distance_scale_cells=self.config.distance_scale_cells,
            n_random_initial=self.config.n_random_initial,
            training={"round": round_index, "steps": n_steps, "config": self.config.to_dict()},
        )

    # -- evaluate ------------------------------------------------------------------------------

    def evaluate(self, round_index: int, model: Path, stop: StopOnSignal) -> None:
        if any(row["round"] == round_index for row in self.rows) or not n_episodes(self.config):
            return
        new: list[dict[str, Any]] = []
        started = time.perf_counter()
        with _bar(n_episodes(self.config), f"round {round_index}: evaluate", self.progress_bar) as bar:
            try:
                for row in evaluate(
                    model, self.config, round_index, self.n_jobs, lambda: stop.signal_received_ is not None
                ):
                    new.append(row)
                    bar.update()
            except Exception:
                if stop.signal_received_ is None:
                    raise
        if stop.signal_received_ is not None:
            raise self.stopped(stop, f"round {round_index}: evaluation (it is done again on --resume)")
        self.rows += new
        _write_evaluations(self.out_dir, self.config, self.rows)
        validation = [row for row in new if row["set"] == VALIDATION]
        heldout = summary([row for row in new if row["set"] == HELDOUT], self.config).get("rmse_mm", {})
        self.record(
            round_index,
            evaluate_wall_s=time.perf_counter() - started,
            validation_score_mm=selection_score(validation, self.config),
            heldout_rmse_mm=heldout,
        )
        figures = ", ".join(f"{v:.2f} @{c}" for c, v in heldout.items())
        self.say(
            f"round {round_index}: validation score {selection_score(validation, self.config):.3f} mm; "
            f"held-out RMSE [mm] {figures or 'not evaluated'}"
        )

    def ship(self) -> Path:
        selected = _write_evaluations(self.out_dir, self.config, self.rows)
        selected = self.config.rounds - 1 if selected is None else selected
        source = model_path(self.out_dir, selected)
        target = self.out_dir / layout.FINAL_POLICY
        for suffix in (".pt", ".json"):
            copy_file(source.with_suffix(suffix), target.with_suffix(suffix))
        model = load_model(target)
        self.say(
            f"saved {target} (round {selected}, {n_parameters(model.net)} parameters, {target.stat().st_size} bytes)"
        )
        return target


def distill(
    config: DistillConfig,
    out_dir: str | Path,
    *,
    resume: bool = False,
    n_jobs: int = 1,
    progress_bar: bool = True,
    verbose: int = 1,
) -> Path:
    """Run (or, with ``resume``, continue) the distillation of ``config`` into ``out_dir`` (module docstring).

    Args:
        config: the run's config.
        out_dir: the run directory.
        resume: continue the run in ``out_dir``; else ``out_dir`` must not hold a run.
        n_jobs: joblib workers for collection and evaluation (the result does not depend on it).
        progress_bar: tqdm bars for collection, fit and evaluation.
        verbose: 1 prints each round's losses and figures; 0 is quiet.

    Returns:
        ``out_dir/policy.pt``, the explorer shipped.

    Raises:
        FileExistsError: a fresh run into a directory that holds one.
        FileNotFoundError: ``resume`` without a run in ``out_dir``.
        DistillInterruptedError: SIGINT or SIGTERM, after what was finished is saved.
        RuntimeError: a shard or a model that stays damaged.
    """
    out_dir = Path(out_dir)
    if resume and not (out_dir / layout.CONFIG_FILE).is_file():
        raise FileNotFoundError(f"nothing to resume in {out_dir}: no {layout.CONFIG_FILE}")
    if not resume and any(
        (out_dir / name).exists() for name in (layout.CONFIG_FILE, layout.SHARD_DIR, layout.MODEL_DIR)
    ):
        raise FileExistsError(f"{out_dir} already holds a run; pass --resume to continue it or choose another --out")
    out_dir.mkdir(parents=True, exist_ok=True)
    previous_threads = torch.get_num_threads()
    torch.set_num_threads(config.torch_threads)
    try:
        with StopOnSignal(verbose) as stop:
            run = _Run(config, out_dir, n_jobs, progress_bar, verbose)
            state, start_from = _newest_readable_fit(out_dir, config) if resume else (new_fit(config), None)
            write_config(out_dir, config, (start_from or out_dir) if resume else None)
            if start_from is not None:
                run.say(f"resuming from {start_from} (round {state.round_index}, step {state.step})")
            for round_index in range(config.rounds):
                n_steps = config.steps_of_round(round_index)
                fitted_now = (state.round_index, state.step) < (round_index, n_steps)
                if fitted_now:
                    run.fit(state, round_index, stop)
                model = run.write_model(round_index, state, fitted_now)
                run.evaluate(round_index, model, stop)
            return run.ship()
    finally:
        torch.set_num_threads(previous_threads)
