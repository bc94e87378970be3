"""Labelled states on disk: one npz shard per collected episode, ``shards/round<RR>/episode<EEE>.npz``.

A shard holds, for the S states kept of one episode:

- ``features``: the net's input channels (:func:`agents.acquisition.acquisition_channels`),
  float16 (S, 6, n, n) (half the size of float32; the channels need no more);
- ``target``: the contact-aware labels (:mod:`tactile_env.privileged_labels`), float32 (S, n, n) [mm];
- ``shape``: the training shape K (``random:K``) of the episode, int32 (S,); ``step``: the
  state's contact count, int32 (S,);
- ``digest``: :meth:`~train.distill.config.DistillConfig.collection_digest` of the config that
  collected it, ``round`` and ``episode``: where it belongs.

Each shard is written whole or not at all (:func:`tactile_env.disk_cache.write_atomically`), by
the worker that collected the episode, so a stopped collection keeps every finished episode.
A shard is read back as untrusted (:func:`load_shard`): not an npz, pickled objects (it is read
with ``allow_pickle=False``), a missing or extra array, a wrong dtype or shape, a non-finite
value, a channel or label out of its range, or another run's digest make it a
:class:`DamagedShardError`, and the run collects that episode again (the same states: every
episode has its own seed).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from tactile_env.cells import CHANNEL_HIGH, CHANNEL_LOW, N_CHANNELS
from tactile_env.disk_cache import write_atomically

#: The per-state arrays of a shard and their dtypes.
STATE_ARRAYS: dict[str, type[np.generic]] = {
    "features": np.float16,
    "target": np.float32,
    "shape": np.int32,
    "step": np.int32,
}
_META = ("digest", "round", "episode")
#: Slack on the channels' ranges for float16 rounding.
_RANGE_SLACK = 1e-2


class DamagedShardError(ValueError):
    """A shard that cannot be used: unreadable, malformed, or from another run."""


def empty_states(n_cells: int) -> dict[str, np.ndarray]:
    """The per-state arrays of no state, for ``n_cells`` cells per side."""
    return {
        "features": np.zeros((0, N_CHANNELS, n_cells, n_cells), np.float16),
        "target": np.zeros((0, n_cells, n_cells), np.float32),
        "shape": np.zeros(0, np.int32),
        "step": np.zeros(0, np.int32),
    }


def save_shard(path: Path, states: Mapping[str, np.ndarray], digest: str, round_index: int, episode: int) -> None:
    """Write a shard (module docstring).

    Args:
        path: the file (:func:`train.distill.layout.shard_path`).
        states: the arrays of :data:`STATE_ARRAYS`, cast to their dtypes here.
        digest: the collecting config's digest.
        round_index: its round.
        episode: its episode.
    """
    # Any: numpy's stubs read a dict of arrays unpacked into savez as possibly its allow_pickle flag
    arrays: dict[str, Any] = {key: np.asarray(states[key], dtype=dtype) for key, dtype in STATE_ARRAYS.items()}
    arrays.update(digest=np.array(digest), round=np.array(round_index), episode=np.array(episode))
    write_atomically(path, lambda stream: np.savez_compressed(stream, **arrays))


def load_shard(
    path: Path, *, n_cells: int, digest: str, round_index: int, episode: int, max_contacts: int
) -> dict[str, np.ndarray]:
    """A shard read back as untrusted (module docstring).

    Args:
        path: the file.
        n_cells: cells per side the run uses.
        digest: the run's collection digest.
        round_index: the round it must belong to.
        episode: the episode it must belong to.
        max_contacts: the run's budget (steps lie below it).

    Returns:
        The per-state arrays of :data:`STATE_ARRAYS`.

    Raises:
        DamagedShardError: the shard cannot be used; the message names it and says why.
    """

    def damaged(reason: str) -> DamagedShardError:
        return DamagedShardError(f"shard {path} is damaged: {reason}")

    try:
        with np.load(path, allow_pickle=False) as archive:
            data = {key: archive[key] for key in archive.files}
    except FileNotFoundError:
        raise
    except Exception as error:  # a damaged npz fails in many ways: BadZipFile, ValueError, EOFError, ...
        raise damaged(f"not a readable npz ({type(error).__name__}: {error})") from None
    expected = set(STATE_ARRAYS) | set(_META)
    if set(data) != expected:
        raise damaged(f"arrays {sorted(data)}, expected {sorted(expected)}")
    if data["digest"].shape != () or str(data["digest"]) != digest:
        raise damaged("collected by another configuration (its digest differs)")
    for key, wanted in (("round", round_index), ("episode", episode)):
        if data[key].shape != () or not np.issubdtype(data[key].dtype, np.integer) or int(data[key]) != wanted:
            raise damaged(f"{key} must be {wanted}")
    n_states = len(data["target"]) if data["target"].ndim else -1
    shapes = {
        "features": (n_states, N_CHANNELS, n_cells, n_cells),
        "target": (n_states, n_cells, n_cells),
        "shape": (n_states,),
        "step": (n_states,),
    }
    for key, dtype in STATE_ARRAYS.items():
        if data[key].dtype != dtype or data[key].shape != shapes[key]:
            raise damaged(
                f"{key} must be {np.dtype(dtype)} of shape {shapes[key]}, got {data[key].dtype} {data[key].shape}"
            )
    if not (np.all(np.isfinite(data["features"])) and np.all(np.isfinite(data["target"]))):
        raise damaged("features or target hold non-finite values")
    features = data["features"].astype(np.float32)
    low = CHANNEL_LOW[None, :, None, None] - _RANGE_SLACK
    high = CHANNEL_HIGH[None, :, None, None] + _RANGE_SLACK
    if np.any(features < low) or np.any(features > high):
        raise damaged("a feature lies outside its channel's range")
    if np.any(data["target"] < 0.0):
        raise damaged("a label is negative (they are RMS errors)")
    if np.any(data["step"] < 0) or np.any(data["step"] >= max_contacts) or np.any(data["shape"] < 0):
        raise damaged(f"steps must lie in [0, {max_contacts}) and shapes be >= 0")
    return {key: data[key] for key in STATE_ARRAYS}
