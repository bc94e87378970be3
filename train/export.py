"""``python -m train.export RUN_OR_ZIP [--out NAME.pt]``: a trusted SB3 zip as a weights-only policy file.

The zip is loaded with stable-baselines3, which unpickles it: convert only files you trust.
What it writes (:mod:`agents.policy_file`) runs no code when loaded. The shipped policy::

    python -m train.export agents/policies/ppo_tactile.zip --out agents/policies/ppo_tactile.pt
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from agents.policy_file import load_sb3_model, save_policy
from agents.policy_paths import config_path
from train.checkpoints import FINAL_MODEL
from train.run import FINAL_POLICY


def parser() -> argparse.ArgumentParser:
    """The parser of ``python -m train.export``'s arguments."""
    p = argparse.ArgumentParser(
        prog="python -m train.export",
        description="Convert a stable-baselines3 .zip (a trusted one: loading it runs the code it names) into "
        "NAME.pt + NAME.json, a policy file that runs no code when loaded.",
        epilog="Example: python -m train.export runs/ppo (writes runs/ppo/policy.pt and runs/ppo/policy.json)",
    )
    p.add_argument("source", help="a run directory (its model.zip) or an SB3 .zip")
    p.add_argument(
        "--out", help="the .pt to write, its .json beside it (default: RUN/policy.pt, or the zip's name with .pt)"
    )
    return p


def main(argv: Sequence[str] | None = None) -> None:
    """Convert the zip; a missing or damaged one is a usage error (exit status 2).

    Args:
        argv: The command-line arguments; None reads ``sys.argv``.
    """
    p = parser()
    args = p.parse_args(argv)
    source = Path(args.source)
    if source.is_dir():
        zip_path, default_out = source / FINAL_MODEL, source / FINAL_POLICY
    else:
        zip_path, default_out = source, source.with_suffix(".pt")
    if zip_path.suffix != ".zip" or not zip_path.is_file():
        p.error(f"{zip_path} is not an SB3 .zip (give a run directory holding {FINAL_MODEL}, or the .zip)")
    out = Path(args.out) if args.out is not None else default_out
    if out.suffix != ".pt":
        p.error(f"--out must end in .pt (its .json goes beside it), got {out}")
    try:
        model, _ = load_sb3_model(zip_path)
        save_policy(model, out)
    except ValueError as error:
        p.error(str(error))
    print(f"wrote {out} and {config_path(out)} ({model.num_timesteps} steps) from {zip_path}")


if __name__ == "__main__":
    main()
