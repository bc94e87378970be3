"""rl-zoo3's ``train`` with sb3-contrib's MaskablePPO added as ``--algo ppo_mask``.

rl-zoo3 2.9.2 offers no ``ppo_mask`` among its algorithms and checks ``--algo`` before it imports
``--gym-packages``, so the masked PPO of ``TactileExploreDiscrete-v0`` cannot be reached from its
own command line. This adds it to rl-zoo3's algorithm table and hands every argument to rl-zoo3:

    python -m train.zoo --algo ppo_mask --env TactileExploreDiscrete-v0 --gym-packages tactile_env \\
        -conf train/hyperparams/ppo_mask.yml
"""

from __future__ import annotations

import rl_zoo3.utils
from rl_zoo3.train import train
from sb3_contrib import MaskablePPO

#: The algorithm name rl-zoo3 is taught.
MASKABLE_PPO_NAME = "ppo_mask"


def main() -> None:
    """Run rl-zoo3's training command (it reads ``sys.argv``) with ``ppo_mask`` available."""
    rl_zoo3.utils.ALGOS.setdefault(MASKABLE_PPO_NAME, MaskablePPO)
    train()


if __name__ == "__main__":
    main()
