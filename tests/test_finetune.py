"""MaskablePPO fine-tuning (train/finetune.py): the policy starts as the distilled net; a run writes an explorer."""

import argparse

import numpy as np
import pytest
import torch
from stable_baselines3.common.vec_env import DummyVecEnv

from agents.acquisition import acquisition_channels, cell_scores, load_model
from agents.learned import DISTILLED_POLICY, policy_kind
from tactile_env.cells import CellGrid
from tactile_env.discrete_waypoints import DiscreteWaypoints
from tactile_env.env import TactileExploreEnv
from train import finetune
from train.callbacks import UpdateThreads

FAST = {"object": "arch", "ground_truth_spacing_m": 0.02}


def _arguments(**changes):
    values = {"temperature_mm": 0.1, "learning_rate": 1e-4, "gamma": 0.99, "n_steps": 64, "seed": 0}
    return argparse.Namespace(**{**values, **changes})


def test_the_policy_starts_as_the_distilled_net_and_its_logits_are_scores_over_the_temperature():
    loaded = load_model(DISTILLED_POLICY)
    env = DiscreteWaypoints(TactileExploreEnv(**FAST), n_cells=loaded.n_cells)
    model = finetune._new_model(loaded, DummyVecEnv([lambda: env]), _arguments(temperature_mm=0.25))
    grid = CellGrid(env.unwrapped.workspace, loaded.n_cells)
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(12):
        obs, *_ = env.step(int(rng.integers(loaded.n_cells**2)))
    channels = acquisition_channels(obs["maps"], obs["budget_left"], grid, loaded.distance_scale_cells)
    expected_mm = cell_scores(loaded.net, channels).ravel()
    with torch.no_grad():
        observation, _ = model.policy.obs_to_tensor(obs)
        features = model.policy.extract_features(observation)
        logits = model.policy.action_net(model.policy.mlp_extractor.forward_actor(features))[0].numpy()
    # The distance channel is rescaled from the env's float32 d / n_cells: equal up to that rounding.
    np.testing.assert_allclose(0.25 * logits, expected_mm, atol=1e-4)
    assert int(np.argmax(logits)) == int(np.argmax(expected_mm))
    env.close()


def test_bad_arguments_are_usage_errors(tmp_path, capsys):
    for argv, message in [
        (["--out", str(tmp_path / "a"), "--objects", "random-test:0"], "train-family shapes"),
        (["--out", str(tmp_path / "b"), "--resume"], "nothing to resume"),
        (["--out", str(tmp_path / "c"), "--temperature-mm", "0"], "must be positive"),
        (["--out", str(tmp_path / "d"), "--torch-threads", "0"], "--torch-threads"),
        (["--out", str(tmp_path / "e"), "--gamma", "0"], "--gamma must be in (0, 1]"),
        (["--out", str(tmp_path / "f"), "--gamma", "1.5"], "--gamma must be in (0, 1]"),
    ]:
        with pytest.raises(SystemExit) as stopped:
            finetune.main(argv)
        assert stopped.value.code == 2
        assert message in capsys.readouterr().err


def test_updates_run_on_their_threads_and_rollouts_on_one():
    previous = torch.get_num_threads()
    try:
        switch = UpdateThreads(2)
        switch.on_rollout_end()
        assert torch.get_num_threads() == 2
        switch.on_rollout_start()
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(previous)
    with pytest.raises(ValueError, match="at least 1"):
        UpdateThreads(0)


@pytest.mark.slow
def test_a_short_run_writes_an_explorer_that_loads_and_resumes(tmp_path, capsys):
    out = tmp_path / "run"
    common = ["--out", str(out), "--objects", "random:0", "--n-envs", "1", "--n-steps", "64", "--no-progress-bar"]
    finetune.main([*common, "--timesteps", "64"])
    assert policy_kind(out / "finetuned.pt") == "distilled"
    description = load_model(out / "finetuned.pt").description["training"]
    assert description["finetune"]["timesteps_trained"] == 64
    assert description["config"]["objects"] == load_model(DISTILLED_POLICY).description["training"]["config"]["objects"]
    finetune.main([*common, "--timesteps", "128", "--resume"])
    assert load_model(out / "finetuned.pt").description["training"]["finetune"]["timesteps_trained"] == 128
    # A setting other than the run's is refused, not ignored.
    with pytest.raises(SystemExit) as stopped:
        finetune.main([*common, "--timesteps", "192", "--resume", "--gamma", "0.9"])
    assert stopped.value.code == 2
    assert "made with --gamma 0.99 (given 0.9)" in capsys.readouterr().err
    assert load_model(out / "finetuned.pt").description["training"]["finetune"]["timesteps_trained"] == 128
