"""Write the net of a fine-tuning checkpoint (``python -m train.finetune``) as a distilled-explorer pair.

    .venv/bin/python docs/export_checkpoint.py CHECKPOINT.zip INIT.pt OUT.pt

``INIT.pt`` is the distilled net the fine-tuning started from (its grid, distance scale and first
random contacts are the pair's); ``OUT.pt`` and ``OUT.json`` are written, and ``learned:OUT.pt``
plays the net as it was at that checkpoint. The checkpoint is an SB3 zip, unpickled: export only
checkpoints of your own runs.
"""

from __future__ import annotations

import argparse

from sb3_contrib import MaskablePPO

import train.finetune  # noqa: F401  (the policy classes the checkpoint names)
from agents.acquisition import load_model, save_model
from tactile_env.cells import CellGrid
from tactile_env.workspace import Workspace


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("checkpoint", help="a checkpoint of a fine-tuning run, model_<steps>_steps.zip")
    parser.add_argument("init", help="the distilled net the fine-tuning started from (NAME.pt)")
    parser.add_argument("out", help="the pair to write, OUT.pt (OUT.json beside it)")
    args = parser.parse_args()
    model = MaskablePPO.load(args.checkpoint, device="cpu")
    init = load_model(args.init)
    grid = CellGrid(Workspace(query_grid_n=init.query_grid_n), init.n_cells)
    path = save_model(
        model.policy.features_extractor.net.eval(),
        grid,
        args.out,
        distance_scale_cells=init.distance_scale_cells,
        n_random_initial=init.n_random_initial,
        training={"checkpoint": str(args.checkpoint), "timesteps": int(model.num_timesteps), "init": str(args.init)},
    )
    print(f"{model.num_timesteps} steps; wrote {path}")


if __name__ == "__main__":
    main()
