"""The fit of a round: Huber regression of the label maps, and the checkpoints of the fit's state.

Each round trains on the states of every round so far (the DAgger aggregate), starting from the
previous round's weights and Adam state: ``steps_of_round(r)`` steps of ``batch_size`` states drawn
without replacement from the pool, less a held-out ``val_fraction`` whose loss is reported. The
loss is the Huber loss (``smooth_l1``, transition ``huber_beta_mm``) between the net's scores and
the contact-aware labels over every cell [mm]. Each batch is mirrored along x and/or y with
probability 1/2 each: a mirrored state is a state of the mirrored object, whose labels are the
mirrored labels (the finger, the pad and the workspace are symmetric under both mirrors, not under
a transpose: the workspace is 130 x 100 mm); the coordinate channels are restored, since they say
where a cell is. Step k of round r draws its batch and flips from a generator of its own
(``run_generator(seed, "batch", r, k)``), so a fit resumed from a checkpoint goes on as it would have.

**Checkpoints** (``checkpoints/round<RR>_step<SSSSSS>.pt``): the net's and Adam's state dicts, the
round, the steps done and the losses so far, written by :func:`torch.save` (whole or not at all) and
read with ``weights_only=True``, then checked (:func:`load_checkpoint`). One is written at the end
of every round's fit, and one when SIGINT or SIGTERM stops a fit.
"""

from __future__ import annotations

import io
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional

from agents.acquisition import AcquisitionNet
from tactile_env.cells import CellGrid
from tactile_env.disk_cache import write_atomically
from train.distill.config import DistillConfig, run_generator

CHECKPOINT_FORMAT = "tactile-explore-distill-checkpoint"
CHECKPOINT_VERSION = 1
_CHECKPOINT_KEYS = frozenset({"format", "format_version", "round", "step", "net", "optimizer", "losses"})


@dataclass
class FitState:
    """Where a run's fit stands.

    Attributes:
        net: the net being trained.
        optimizer: its Adam optimizer.
        round_index: the round of the last step done (-1 before any).
        step: the steps done in that round.
        losses: the training loss of each of those steps.
    """

    net: AcquisitionNet
    optimizer: torch.optim.Optimizer
    round_index: int
    step: int
    losses: list[float]


def new_fit(config: DistillConfig) -> FitState:
    """A fresh net, its initial weights drawn from torch's generator seeded with the run's seed
    (in a fork of it: the caller's stream is left alone), and its optimizer."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(config.seed)
        net = AcquisitionNet(width=config.width, dilations=config.dilations)
    return FitState(net, torch.optim.Adam(net.parameters(), lr=config.learning_rate), -1, 0, [])


def save_checkpoint(path: Path, state: FitState) -> Path:
    """Write the fit's state to ``path`` (module docstring); returns ``path``."""
    data = {
        "format": CHECKPOINT_FORMAT,
        "format_version": CHECKPOINT_VERSION,
        "round": state.round_index,
        "step": state.step,
        "net": {k: v.detach().cpu().contiguous().clone() for k, v in state.net.state_dict().items()},
        "optimizer": state.optimizer.state_dict(),
        "losses": [float(v) for v in state.losses],
    }
    buffer = io.BytesIO()
    torch.save(data, buffer)
    payload = buffer.getvalue()
    write_atomically(path, lambda stream: stream.write(payload))
    return path


def load_checkpoint(path: Path, config: DistillConfig) -> FitState:
    """A checkpoint read back as untrusted: its keys, the net's weights (names, shapes, finite) and Adam's state.

    Raises:
        ValueError: the file is damaged or does not fit the config's net; the message names it.
    """
    try:
        data = torch.load(io.BytesIO(path.read_bytes()), map_location="cpu", weights_only=True)
    except Exception as error:  # weights_only refuses pickled objects; a damaged file fails in many ways
        raise ValueError(f"checkpoint {path} is unreadable: {type(error).__name__}: {error}") from None
    if not isinstance(data, dict) or set(data) != _CHECKPOINT_KEYS or data["format"] != CHECKPOINT_FORMAT:
        raise ValueError(f"checkpoint {path} is not a {CHECKPOINT_FORMAT} file")
    if data["format_version"] != CHECKPOINT_VERSION or not all(type(data[k]) is int for k in ("round", "step")):
        raise ValueError(f"checkpoint {path}: expected version {CHECKPOINT_VERSION} with integer round and step")
    losses = data["losses"]
    if not isinstance(losses, list) or len(losses) != data["step"] or not all(isinstance(v, float) for v in losses):
        raise ValueError(f"checkpoint {path}: losses must be one float per step")
    state = new_fit(config)
    weights = data["net"]
    if not isinstance(weights, dict) or not all(
        isinstance(v, torch.Tensor) and bool(torch.isfinite(v).all()) for v in weights.values()
    ):
        raise ValueError(f"checkpoint {path}: the net's weights must be finite tensors")
    try:
        state.net.load_state_dict(weights, strict=True)
        state.optimizer.load_state_dict(data["optimizer"])
    except (RuntimeError, ValueError, KeyError, TypeError) as error:
        raise ValueError(f"checkpoint {path} does not fit the config's net: {error}") from None
    state.round_index, state.step, state.losses = data["round"], data["step"], list(losses)
    return state


def flip_batch(
    x: torch.Tensor, y: torch.Tensor, flip_x: bool, flip_y: bool, grid: CellGrid
) -> tuple[torch.Tensor, torch.Tensor]:
    """Mirror inputs (B, 6, n, n) and labels (B, n, n) along x and/or y, the coordinate channels restored."""
    dims = [d for d, flip in ((-2, flip_x), (-1, flip_y)) if flip]
    if not dims:
        return x, y
    x = torch.flip(x, dims)
    y = torch.flip(y, dims)
    x[:, 3:5] = torch.from_numpy(np.moveaxis(grid.centres_action, -1, 0)).to(x.dtype)
    return x, y


def huber_loss(scores: torch.Tensor, target: torch.Tensor, config: DistillConfig) -> torch.Tensor:
    """The Huber loss of scores against labels, both (B, n, n) [mm], averaged over cells and states."""
    return functional.smooth_l1_loss(scores, target, beta=config.huber_beta_mm)


def _set_memory_format(net: AcquisitionNet, memory_format: torch.memory_format) -> None:
    # Module.to takes memory_format (it converts the 4-d weights), which its type stubs do not list.
    net.to(memory_format=memory_format)  # type: ignore[call-overload]


@dataclass(frozen=True)
class FitStats:
    """A round's fit.

    Attributes:
        n_states: the states of the pool.
        n_validation: of which held out.
        train_loss: the mean training loss of the last 100 steps.
        validation_loss: the loss on the held-out states at the end (NaN without any).
    """

    n_states: int
    n_validation: int
    train_loss: float
    validation_loss: float


def fit_round(
    state: FitState,
    pool: Mapping[str, np.ndarray],
    config: DistillConfig,
    round_index: int,
    grid: CellGrid,
    *,
    should_stop: Callable[[], bool] = lambda: False,
    on_step: Callable[[], object] = lambda: None,
) -> FitStats | None:
    """Train round ``round_index`` on ``pool`` from ``state`` (a fresh round, or one a checkpoint left part-way).

    Args:
        state: the fit's state; updated in place (``round_index``, ``step``, ``losses``).
        pool: the states of every round so far, ``features`` and ``target`` as the shards hold them.
        config: the run's config.
        round_index: the round.
        grid: the cell grid.
        should_stop: polled before each step: True returns at once, with the state part-way.
        on_step: called after each step (a progress bar).

    Returns:
        The round's statistics; None when stopped before its last step.

    Raises:
        ValueError: fewer than 2 states in the pool.
    """
    if state.round_index != round_index:
        state.round_index, state.step, state.losses = round_index, 0, []
    n = len(pool["target"])
    if n < 2:
        raise ValueError(f"round {round_index} has {n} labelled states; at least 2 are needed to fit")
    order = run_generator(config.seed, "split", round_index).permutation(n)
    n_val = min(n - 1, int(config.val_fraction * n))
    val, train = order[:n_val], order[n_val:]
    batch = min(config.batch_size, len(train))
    x_all = torch.from_numpy(np.ascontiguousarray(pool["features"]))
    y_all = torch.from_numpy(np.ascontiguousarray(pool["target"], dtype=np.float32))
    net = state.net
    memory_format = torch.channels_last if config.channels_last else torch.contiguous_format
    _set_memory_format(net, memory_format)
    net.train()
    try:
        while state.step < config.steps_of_round(round_index):
            if should_stop():
                return None
            rng = run_generator(config.seed, "batch", round_index, state.step)
            idx = torch.from_numpy(rng.choice(train, batch, replace=False))
            x, y = flip_batch(x_all[idx].float(), y_all[idx], bool(rng.random() < 0.5), bool(rng.random() < 0.5), grid)
            loss = huber_loss(net(x.contiguous(memory_format=memory_format)), y, config)
            for group in state.optimizer.param_groups:
                group["lr"] = config.learning_rate_at(round_index, state.step)
            state.optimizer.zero_grad()
            loss.backward()
            state.optimizer.step()
            state.losses.append(float(loss.item()))
            state.step += 1
            on_step()
    finally:
        _set_memory_format(net, torch.contiguous_format)
        net.eval()
    validation_loss = float("nan")
    if n_val:
        with torch.inference_mode():
            scores = torch.cat([net(x_all[val[k : k + 256]].float()) for k in range(0, n_val, 256)])
            validation_loss = float(huber_loss(scores, y_all[val], config))
    return FitStats(n, n_val, float(np.mean(state.losses[-100:])), validation_loss)
