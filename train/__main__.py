"""``python -m train``: train a policy on TactileExplore-v0 (see train/README.md)."""

from train.cli import main

# SubprocVecEnv's workers re-import the main module: build envs only when run as a script.
if __name__ == "__main__":
    main()
