"""The distilled explorer: observation -> one score per cell -> the best cell not yet sampled (issue 9).

From the observation alone (``maps`` and ``budget_left``, :mod:`tactile_env.observation`) it
builds six channels on a :class:`~tactile_env.cells.CellGrid` (40 x 40 cells of 2 x 2 query
points by default), a small fully convolutional U-Net (:class:`AcquisitionNet`) scores every
cell, and the waypoint is the centre of the best-scoring cell that neither holds a contact nor
was chosen before in the episode (:func:`best_cell`). The net is trained by distillation
(``python -m train --algo distill``, :mod:`train.distill`) to regress the contact-aware local
error of the reconstruction (:mod:`tactile_env.privileged_labels`), so a score reads as "how wrong
the surface is where a tap here would land" [mm].

**Input** (:func:`acquisition_channels`): the channels of :func:`tactile_env.cells.cell_channels`,
except channel 2, the distance to the nearest sampled cell, which is divided by
``distance_scale_cells`` instead of ``n_cells`` (then capped at 2, and 2 before the first contact):
with the probe's 4 cells the distances of a late episode, 1 to 4 cells, span [0.25, 1] instead of
crowding near 0 (the prototype's d4 against d40 runs, both cloned from the same states, scored
better with 4 at every contact count on its dev shapes). With ``distance_scale_cells = n_cells`` the
channels are :func:`~tactile_env.cells.cell_channels`' to the bit.

**Model files** hold data only, and are read as untrusted:

- ``NAME.pt``: the net's ``state_dict``, written by :func:`torch.save` and read with
  ``torch.load(..., weights_only=True)``, which builds tensors and plain containers only;
- ``NAME.json``: ``format`` (:data:`FORMAT`; :class:`agents.learned.LearnedAgent` tells a distilled
  explorer from an SB3 policy file by it), ``format_version``, the architecture, the cell grid, the
  input's ``distance_scale_cells``, ``n_random_initial``, the query grid it was trained on, the
  SHA-256 and size of ``NAME.pt``, the versions that wrote it and a free ``training`` record.

:func:`load_model` checks every field of the JSON, refuses weights over :data:`MAX_MODEL_BYTES`
(2 MB) or whose digest differs, and requires the weights to match the rebuilt net in names,
shapes and dtype and to be finite.

Needs the optional ``train`` extra (torch): :mod:`agents` does not import this module;
:class:`agents.learned.LearnedAgent` does, when it loads a distilled explorer.
"""

from __future__ import annotations

import hashlib
import io
import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from scipy.ndimage import distance_transform_edt
from torch import nn
from torch.nn import functional

import tactile_env
from agents.base import Agent, EnvLike, ScoreMapInfo
from agents.policy_paths import config_path
from tactile_env.cells import DISTANCE_CAP, N_CHANNELS, CellGrid, cell_channels
from tactile_env.disk_cache import write_atomically
from tactile_env.validation import check_integer, check_number
from tactile_env.workspace import Workspace

FORMAT = "tactile-explore-acquisition"
FORMAT_VERSION = 1
#: The largest weights file written or read (issue 9: the shipped file holds at most 2 MB) [bytes].
MAX_MODEL_BYTES = 2 * 1024 * 1024
#: The widths and dilations a model file may ask for (width 128 is ~4.6 M parameters, over 2 MB).
WIDTH_RANGE = (1, 128)
DILATION_RANGE = (1, 16)
MAX_DILATIONS = 8
#: The range of ``distance_scale_cells`` [cells].
DISTANCE_SCALE_RANGE_CELLS = (0.5, 1000.0)
_JSON_KEYS = frozenset(
    {
        "format",
        "format_version",
        "architecture",
        "n_cells",
        "distance_scale_cells",
        "n_random_initial",
        "query_grid_n",
        "weights_sha256",
        "weights_bytes",
        "versions",
        "training",
    }
)


# -- input ------------------------------------------------------------------------------------


def acquisition_channels(
    maps: np.ndarray, budget_left: float | np.ndarray, grid: CellGrid, distance_scale_cells: float
) -> np.ndarray:
    """The net's input for one observation (module docstring), float32 (6, n_cells, n_cells).

    Args:
        maps: the observation's ``maps``, uint8 (2, N, N).
        budget_left: the observation's ``budget_left``, a fraction in [0, 1].
        grid: the cell grid.
        distance_scale_cells: the divisor of channel 2 [cells].

    Returns:
        The channels, index [c, a, b] = channel c of cell [a, b].
    """
    channels = cell_channels(maps, budget_left, grid)
    if distance_scale_cells != grid.n_cells:
        sampled = channels[1] > 0.5
        if sampled.any():
            # the prototype's expression, so that its nets read the same numbers
            channels[2] = np.minimum(distance_transform_edt(~sampled) / distance_scale_cells, DISTANCE_CAP)
    return channels


# -- the net ----------------------------------------------------------------------------------


def _conv(c_in: int, c_out: int, dilation: int = 1) -> nn.Conv2d:
    return nn.Conv2d(c_in, c_out, 3, padding=dilation, dilation=dilation)


class AcquisitionNet(nn.Module):
    """A small U-Net: channels (B, 6, n, n) -> scores (B, n, n) [mm]; n must be divisible by 4.

    Two 3 x 3 convolutions of ``width`` channels at n x n, two of ``2 * width`` at n/2, dilated ones
    (``dilations``) of ``2 * width`` at n/4 for a receptive field over the whole workspace, then
    the way back up with skip connections by concatenation and a 1 x 1 head; ReLU throughout.
    With width 16 and dilations (2, 4): 72,561 parameters, 0.3 MB of float32 weights.

    Args:
        in_channels: input channels (6).
        width: channels at full resolution.
        dilations: the dilation of each convolution at n/4.

    Attributes:
        config: the arguments as plain data, what a model file's ``architecture`` holds.
    """

    def __init__(self, in_channels: int = N_CHANNELS, width: int = 16, dilations: tuple[int, ...] = (2, 4)) -> None:
        super().__init__()
        self.config = {"in_channels": int(in_channels), "width": int(width), "dilations": [int(d) for d in dilations]}
        w, w2 = width, 2 * width
        self.enc1 = nn.ModuleList([_conv(in_channels, w), _conv(w, w)])
        self.enc2 = nn.ModuleList([_conv(w, w2), _conv(w2, w2)])
        self.bottom = nn.ModuleList([_conv(w2, w2, d) for d in dilations])
        self.dec2 = nn.ModuleList([_conv(2 * w2, w2), _conv(w2, w2)])
        self.dec1 = nn.ModuleList([_conv(w2 + w, w), _conv(w, w)])
        self.head = nn.Conv2d(w, 1, 1)

    @staticmethod
    def _run(layers: nn.ModuleList, x: torch.Tensor) -> torch.Tensor:
        for layer in layers:
            x = functional.relu(layer(x))
        return x

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Scores (B, n, n) of input channels (B, 6, n, n)."""
        e1 = self._run(self.enc1, x)
        e2 = self._run(self.enc2, functional.max_pool2d(e1, 2))
        b = self._run(self.bottom, functional.max_pool2d(e2, 2))
        d2 = self._run(self.dec2, torch.cat([functional.interpolate(b, scale_factor=2.0, mode="nearest"), e2], dim=1))
        d1 = self._run(self.dec1, torch.cat([functional.interpolate(d2, scale_factor=2.0, mode="nearest"), e1], dim=1))
        return self.head(d1)[:, 0]


def n_parameters(net: nn.Module) -> int:
    """The number of parameters of ``net``."""
    return sum(p.numel() for p in net.parameters())


def cell_scores(net: AcquisitionNet, channels: np.ndarray) -> np.ndarray:
    """The net's score of every cell for one input (:func:`acquisition_channels`), (n, n) [mm].

    It runs on one torch thread (the caller's setting is restored after): one 40 x 40 map gains
    nothing from more, and on a busy machine OpenMP's threads waiting for one another made a
    decision 10 to 40 times slower (100 ms instead of 3 with two threads on two loaded cores).
    The input is channels-last, as :func:`load_model` lays out the weights: 30 % less CPU per
    decision than the default layout (4.2 against 3.0 ms for the default net, one thread).
    """
    previous = torch.get_num_threads()
    if previous != 1:
        torch.set_num_threads(1)
    try:
        with torch.inference_mode():
            x = torch.from_numpy(channels)[None].contiguous(memory_format=torch.channels_last)
            return net(x)[0].numpy()
    finally:
        if previous != 1:
            torch.set_num_threads(previous)


def channels_last(net: AcquisitionNet) -> AcquisitionNet:
    """``net`` with its 4-d weights in the channels-last layout (in place), the faster one on CPU."""
    # Module.to takes memory_format (it converts the 4-d weights), which its type stubs do not list.
    return net.to(memory_format=torch.channels_last)  # type: ignore[call-overload]


# -- model files ------------------------------------------------------------------------------


@dataclass(frozen=True)
class LoadedModel:
    """A model read by :func:`load_model`.

    Attributes:
        net: the net, on the CPU, in evaluation mode, its weights channels-last (:func:`channels_last`).
        n_cells: cells per side of its grid.
        distance_scale_cells: the divisor of its input's channel 2 [cells].
        n_random_initial: the contacts at random cells an episode starts with, as it was trained.
        query_grid_n: the query grid it was trained on (points per side).
        description: the JSON content.
    """

    net: AcquisitionNet
    n_cells: int
    distance_scale_cells: float
    n_random_initial: int
    query_grid_n: int
    description: Mapping[str, Any]


def save_model(
    net: AcquisitionNet,
    grid: CellGrid,
    path: str | Path,
    *,
    distance_scale_cells: float,
    n_random_initial: int,
    training: Mapping[str, Any] | None = None,
) -> Path:
    """Write ``NAME.pt`` (the state_dict) and ``NAME.json`` (module docstring), each whole or not at all.

    The pair is read back with :func:`load_model` before this returns.

    Args:
        net: the net.
        grid: its cell grid.
        path: ``NAME.pt`` (or ``NAME.json``).
        distance_scale_cells: the divisor of its input's channel 2 [cells].
        n_random_initial: the contacts at random cells an episode starts with.
        training: plain JSON data on how it was trained (round, config, run), kept as it is.

    Returns:
        The path of ``NAME.pt``.

    Raises:
        ValueError: the weights exceed :data:`MAX_MODEL_BYTES`, or a bad argument.
        RuntimeError: the files written do not read back as ``net``.
    """
    path = _weights_path(path)
    state = {name: tensor.detach().cpu().contiguous().clone() for name, tensor in net.state_dict().items()}
    buffer = io.BytesIO()
    torch.save(state, buffer)
    payload = buffer.getvalue()
    if len(payload) > MAX_MODEL_BYTES:
        raise ValueError(f"the weights of {path} take {len(payload)} bytes, more than the {MAX_MODEL_BYTES} allowed")
    description = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "architecture": net.config,
        "n_cells": grid.n_cells,
        "distance_scale_cells": check_number("distance_scale_cells", distance_scale_cells, strictly_positive=True),
        "n_random_initial": check_integer("n_random_initial", n_random_initial, 0),
        "query_grid_n": grid.workspace.query_grid_n,
        "weights_sha256": hashlib.sha256(payload).hexdigest(),
        "weights_bytes": len(payload),
        "versions": {"tactile_env": str(tactile_env.__version__), "torch": str(torch.__version__)},
        "training": dict(training or {}),
    }
    text = json.dumps(description, indent=2, sort_keys=True, allow_nan=False) + "\n"
    write_atomically(path, lambda stream: stream.write(payload))
    write_atomically(config_path(path), lambda stream: stream.write(text.encode()))
    reread = load_model(path).net.state_dict()
    if reread.keys() != state.keys() or not all(torch.equal(reread[k], state[k]) for k in state):
        raise RuntimeError(f"{path} does not read back as the net")
    return path


def read_description(path: str | Path) -> dict[str, Any]:
    """The checked JSON of a model pair (``NAME.pt`` or ``NAME.json``), without reading the weights.

    Raises:
        FileNotFoundError: ``NAME.json`` is missing.
        ValueError: it is not a valid description (the message names the file and the field).
    """
    where = config_path(_weights_path(path))
    if not where.is_file():
        raise FileNotFoundError(f"no model description {where} (a distilled explorer is NAME.pt beside NAME.json)")
    try:
        description = json.loads(where.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{where} is not a JSON model description: {error}") from None
    _check_description(description, where)
    return description


def _check_description(description: Any, where: Path) -> None:
    def fail(message: str) -> ValueError:
        return ValueError(f"{where}: {message}")

    def integer(value: Any, low: int, high: int) -> bool:
        return type(value) is int and low <= value <= high

    if not isinstance(description, dict):
        raise fail("expected a JSON object")
    if description.get("format") != FORMAT or description.get("format_version") != FORMAT_VERSION:
        found = f"{description.get('format')!r} version {description.get('format_version')!r}"
        raise fail(f"expected format {FORMAT!r} version {FORMAT_VERSION}, got {found}")
    missing, unknown = sorted(_JSON_KEYS - set(description)), sorted(set(description) - _JSON_KEYS)
    if missing or unknown:
        raise fail(f"missing field(s) {missing}, unknown field(s) {unknown}")
    arch = description["architecture"]
    if not isinstance(arch, dict) or set(arch) != {"in_channels", "width", "dilations"}:
        raise fail("architecture must give exactly in_channels, width and dilations")
    if arch["in_channels"] != N_CHANNELS or type(arch["in_channels"]) is not int:
        raise fail(f"architecture.in_channels must be {N_CHANNELS}, got {arch['in_channels']!r}")
    if not integer(arch["width"], *WIDTH_RANGE):
        raise fail(f"architecture.width must be an integer in {list(WIDTH_RANGE)}, got {arch['width']!r}")
    dilations = arch["dilations"]
    if not isinstance(dilations, list) or not 1 <= len(dilations) <= MAX_DILATIONS:
        raise fail(f"architecture.dilations must be a list of 1 to {MAX_DILATIONS} integers, got {dilations!r}")
    if not all(integer(d, *DILATION_RANGE) for d in dilations):
        raise fail(f"architecture.dilations must be integers in {list(DILATION_RANGE)}, got {dilations!r}")
    n_cells = description["n_cells"]
    if not integer(n_cells, 4, 10_000) or n_cells % 4:
        raise fail(f"n_cells must be a multiple of 4 (the net pools twice), got {n_cells!r}")
    query_grid_n = description["query_grid_n"]
    if not integer(query_grid_n, 2, 100_000) or query_grid_n % n_cells:
        raise fail(f"query_grid_n must be a multiple of n_cells = {n_cells}, got {query_grid_n!r}")
    scale = description["distance_scale_cells"]
    low, high = DISTANCE_SCALE_RANGE_CELLS
    if type(scale) not in (int, float) or not low <= scale <= high:
        raise fail(f"distance_scale_cells must be a number in [{low}, {high}], got {scale!r}")
    if not integer(description["n_random_initial"], 0, 10_000):
        raise fail(f"n_random_initial must be an integer >= 0, got {description['n_random_initial']!r}")
    digest = description["weights_sha256"]
    if not isinstance(digest, str) or len(digest) != 64:
        raise fail("weights_sha256 must be the hex SHA-256 of the .pt file")
    if not integer(description["weights_bytes"], 1, MAX_MODEL_BYTES):
        raise fail(f"weights_bytes must be an integer in [1, {MAX_MODEL_BYTES}], got {description['weights_bytes']!r}")
    if not isinstance(description["versions"], dict) or not isinstance(description["training"], dict):
        raise fail("versions and training must be JSON objects")


def load_model(path: str | Path) -> LoadedModel:
    """The model of ``NAME.pt`` and ``NAME.json``; no code of the files runs.

    Args:
        path: ``NAME.pt`` or ``NAME.json``.

    Returns:
        The net and its settings.

    Raises:
        FileNotFoundError: a file of the pair is missing.
        ValueError: the JSON or the weights are damaged, inconsistent or too large; the message
            names the file.
    """
    weights_file = _weights_path(path)
    description = read_description(weights_file)
    if not weights_file.is_file():
        raise FileNotFoundError(f"no weights file {weights_file} (a distilled explorer is NAME.pt beside NAME.json)")
    size = weights_file.stat().st_size
    if size > MAX_MODEL_BYTES or size != description["weights_bytes"]:
        raise ValueError(
            f"{weights_file} holds {size} bytes; its JSON says {description['weights_bytes']} "
            f"(at most {MAX_MODEL_BYTES} are read)"
        )
    payload = weights_file.read_bytes()
    if hashlib.sha256(payload).hexdigest() != description["weights_sha256"]:
        raise ValueError(f"{weights_file} does not match the weights_sha256 of its JSON: damaged or replaced")
    try:
        state = torch.load(io.BytesIO(payload), map_location="cpu", weights_only=True)
    except Exception as error:  # weights_only refuses pickled objects; a damaged file fails in many ways
        raise ValueError(f"{weights_file} is not a weights-only tensor file: {type(error).__name__}: {error}") from None
    arch = description["architecture"]
    net = AcquisitionNet(arch["in_channels"], arch["width"], tuple(arch["dilations"]))
    expected = net.state_dict()
    if not isinstance(state, dict) or set(state) != set(expected):
        raise ValueError(f"{weights_file}: the weights do not name the parameters of the architecture in its JSON")
    for name, reference in expected.items():
        tensor = state[name]
        if not isinstance(tensor, torch.Tensor) or tensor.shape != reference.shape or tensor.dtype != reference.dtype:
            wanted = f"a {reference.dtype} tensor of shape {tuple(reference.shape)}"
            raise ValueError(f"{weights_file}: {name} must be {wanted}")
        if not bool(torch.isfinite(tensor).all()):
            raise ValueError(f"{weights_file}: {name} holds non-finite values")
    net.load_state_dict(state, strict=True)
    net.eval()
    return LoadedModel(
        net=channels_last(net),
        n_cells=description["n_cells"],
        distance_scale_cells=float(description["distance_scale_cells"]),
        n_random_initial=description["n_random_initial"],
        query_grid_n=description["query_grid_n"],
        description=description,
    )


def _weights_path(path: str | Path) -> Path:
    path = Path(path)
    if path.suffix not in (".pt", ".json"):
        raise ValueError(f"a distilled explorer is NAME.pt (with NAME.json beside it), got {path}")
    return path.with_suffix(".pt")


# -- the decision -----------------------------------------------------------------------------


def best_cell(scores: np.ndarray, excluded: np.ndarray) -> tuple[int, int]:
    """The cell (a, b) of the largest score among the cells not ``excluded``.

    Ties go to the first cell in x-major order. When every cell is excluded (more contacts than
    cells), the exclusion is ignored.

    Args:
        scores: (n, n).
        excluded: bool (n, n).

    Returns:
        The cell.
    """
    masked = np.where(excluded, -np.inf, scores)
    if not np.isfinite(masked).any():
        masked = scores
    a, b = divmod(int(np.argmax(masked)), scores.shape[-1])
    return a, b


class AcquisitionAgent(Agent):
    """Waypoints from a distilled acquisition map (module docstring).

    The first ``n_random_initial`` contacts of an episode go to uniform random cells (the agent's
    seeded generator), the rest to the best cell by the net that holds no contact and was not chosen
    before in the episode, so a cell is never tapped twice. Deterministic but for those first cells.

    Args:
        workspace: the workspace, or an env whose ``.unwrapped.workspace`` is one; its query grid
            must be the one the model was trained on.
        seed: seed of the generators that pick the first cells; None draws fresh entropy.
        path: the model ``NAME.pt`` (with ``NAME.json``), read at the first decision.
        n_random_initial: contacts at random cells; None takes the model file's (how it was trained).

    Attributes:
        model_: the :class:`LoadedModel`; grid_: its cell grid.
        chosen_: per environment slot, the cells chosen this episode, bool (n_cells, n_cells).
        last_maps_: ``"score"``, the net's scores of the last decision on the query grid [mm].

    Raises:
        ValueError: a bad ``path`` suffix or ``n_random_initial``.
    """

    score_map = "score"
    score_map_info = ScoreMapInfo("predicted local error where a tap lands", "max", "mm")

    def __init__(
        self,
        workspace: Workspace | EnvLike,
        *,
        seed: int | None = None,
        path: str | Path = "",
        n_random_initial: int | None = None,
    ) -> None:
        super().__init__(workspace, seed=seed)
        _weights_path(path)
        if n_random_initial is not None:
            check_integer("n_random_initial", n_random_initial, 0)
        self.path = path
        self.n_random_initial = n_random_initial

    def load(self) -> None:
        """Read the model now (else at the first decision).

        Raises:
            FileNotFoundError, ValueError: as :func:`load_model`; ValueError also for a model
                trained on another query grid.
        """
        model = load_model(self.path)
        if model.query_grid_n != self.workspace.query_grid_n:
            raise ValueError(
                f"{self.path} was trained on a {model.query_grid_n} x {model.query_grid_n} query grid; "
                f"this workspace has {self.workspace.query_grid_n} x {self.workspace.query_grid_n}"
            )
        self.model_ = model
        self.grid_ = CellGrid(self.workspace, model.n_cells)
        self.n_random_initial_ = model.n_random_initial if self.n_random_initial is None else self.n_random_initial

    def reset(self) -> None:
        """Start a new episode in every slot: no cell chosen, generators re-seeded."""
        super().reset()
        self.chosen_: dict[int, np.ndarray] = {}

    def scores(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        """The net's score of every cell for one observation, (n_cells, n_cells) [mm]."""
        if not hasattr(self, "model_"):
            self.load()
        channels = acquisition_channels(obs["maps"], obs["budget_left"], self.grid_, self.model_.distance_scale_cells)
        return cell_scores(self.model_.net, channels)

    def _act(self, obs: Mapping[str, np.ndarray], slot: int) -> np.ndarray:
        if not hasattr(self, "model_"):
            self.load()
        if not hasattr(self, "chosen_"):
            self.chosen_ = {}
        n_contacts = int(np.count_nonzero(np.asarray(obs["contact_mask"]) > 0.5))
        if n_contacts == 0 or slot not in self.rngs_ or slot not in self.chosen_:
            # a new episode in this slot: its first cells replay from the seed
            self.rngs_[slot] = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(slot,)))
            self.chosen_[slot] = np.zeros((self.grid_.n_cells, self.grid_.n_cells), dtype=bool)
        chosen = self.chosen_[slot]
        sampled = self.grid_.max_pool(np.asarray(obs["maps"])[1]) > 0
        if n_contacts < self.n_random_initial_:
            free = np.flatnonzero(~(chosen | sampled).ravel())
            if not len(free):
                free = np.arange(chosen.size)
            a, b = divmod(int(self.rngs_[slot].choice(free)), self.grid_.n_cells)
        else:
            scores = self.scores(obs)
            a, b = best_cell(scores, sampled | chosen)
            self.last_maps_ = {"score": self.grid_.upsample(scores)}
        chosen[a, b] = True
        return self.grid_.centres_action[a, b].copy()

    def _next_xy_m(self, contacts_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        raise NotImplementedError("AcquisitionAgent acts on whole observations (maps included); call predict()")
