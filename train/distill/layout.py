"""Where a distillation run keeps its files, ``runs/NAME/`` (the list is in :mod:`train.distill`)."""

from __future__ import annotations

import re
from pathlib import Path

SHARD_DIR = "shards"
MODEL_DIR = "models"
CHECKPOINT_DIR = "checkpoints"
CONFIG_FILE = "config.yml"
ROUNDS_FILE = "rounds.json"
EVALUATIONS_JSON = "evaluations.json"
EVALUATIONS_CSV = "evaluations.csv"
#: The explorer the run ships, the round picked on the validation shapes (what ``learned:PATH`` takes).
FINAL_POLICY = "policy.pt"
_CHECKPOINT = re.compile(r"round(\d+)_step(\d+)\.pt")


def shard_path(out_dir: str | Path, round_index: int, episode: int) -> Path:
    """The shard of an episode: ``shards/round<RR>/episode<EEE>.npz``."""
    return Path(out_dir) / SHARD_DIR / f"round{round_index:02d}" / f"episode{episode:03d}.npz"


def model_path(out_dir: str | Path, round_index: int) -> Path:
    """The explorer trained in a round: ``models/round<RR>.pt`` (beside its ``.json``)."""
    return Path(out_dir) / MODEL_DIR / f"round{round_index:02d}.pt"


def checkpoint_path(out_dir: str | Path, round_index: int, step: int) -> Path:
    """The fit's state after ``step`` gradient steps of a round: ``checkpoints/round<RR>_step<SSSSSS>.pt``."""
    return Path(out_dir) / CHECKPOINT_DIR / f"round{round_index:02d}_step{step:06d}.pt"


def checkpoints(out_dir: str | Path) -> list[tuple[int, int, Path]]:
    """The checkpoints of a run as (round, step, path), the latest first."""
    found = [
        (int(m.group(1)), int(m.group(2)), p)
        for p in (Path(out_dir) / CHECKPOINT_DIR).glob("*.pt")
        if (m := _CHECKPOINT.fullmatch(p.name))
    ]
    return sorted(found, reverse=True)
