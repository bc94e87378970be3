"""Running rl-zoo3's training command on a tiny budget, for the tests of the shipped hyperparameters."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def run_rl_zoo3(algo: str, env_id: str, timesteps: int, n_steps: int, out: Path) -> Path:
    """Train ``algo`` on ``env_id`` for ``timesteps`` with ``train/hyperparams/{algo}.yml`` through
    ``python -m train.zoo`` (rl-zoo3 with ``ppo_mask`` added); the one saved model's path.

    The env is the arch with 10 contacts, one env, no evaluation, one thread, seed 0.
    """
    command = [
        sys.executable, "-m", "train.zoo", "--algo", algo, "--env", env_id,
        "--gym-packages", "tactile_env", "-conf", str(REPO / "train" / "hyperparams" / f"{algo}.yml"),
        "-n", str(timesteps), "--env-kwargs", "object:'arch'", "max_contacts:10", "--hyperparams",
        f"n_steps:{n_steps}", "batch_size:32", "n_envs:1", "--eval-freq", "-1", "-f", str(out), "--seed", "0",
        "--num-threads", "1",
    ]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))}
    result = subprocess.run(command, cwd=REPO, env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    saved = list(out.glob(f"{algo}/{env_id}_*/{env_id}.zip"))
    assert len(saved) == 1, f"expected one saved model under {out}/{algo}, found {saved}"
    return saved[0]
