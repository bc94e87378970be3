"""train/ and agents.learned: configs, the command line, tiny training runs, resume, loading, rl-zoo3."""

import csv
import os
import shutil
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
import yaml
from stable_baselines3 import PPO
from stable_baselines3.common.torch_layers import CombinedExtractor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

import tactile_env
from agents.learned import SHIPPED_POLICY, LearnedAgent
from train.callbacks import final_rmse_mm
from train.cli import main
from train.config import algo_kwargs, resolve, resolve_policy_kwargs
from train.envs import ObjectSampler, make_vec_env
from train.features import TactileExtractor
from train.run import latest_checkpoint, read_config, train

REPO = Path(__file__).resolve().parent.parent
MAX_CONTACTS = 10
TINY_HYPERPARAMS = {
    "policy": "MultiInputPolicy",
    "n_steps": 64,
    "batch_size": 32,
    "n_epochs": 1,
    "learning_rate": 1e-3,
    "policy_kwargs": {"features_extractor_class": "tactile", "net_arch": {"pi": [16], "vf": [16]}},
}


@pytest.fixture(scope="module")
def tiny_yaml(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("conf") / "ppo_tiny.yml"
    path.write_text(yaml.safe_dump({"TactileExplore-v0": TINY_HYPERPARAMS}))
    return path


def _argv(out: Path, conf: Path, *, seed: int = 0, timesteps: int = 256) -> list[str]:
    return [
        "--algo", "ppo", "--objects", "arch", "--timesteps", str(timesteps), "--n-envs", "1",
        "--seed", str(seed), "--out", str(out), "--max-contacts", str(MAX_CONTACTS), "--config", str(conf),
        "--eval-objects", "arch", "--eval-freq", "128", "--checkpoint-freq", "128", "--no-progress-bar",
    ]  # fmt: skip


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, tiny_yaml) -> Path:
    out = tmp_path_factory.mktemp("runs") / "tiny"
    main(_argv(out, tiny_yaml))
    return out


def _episode_actions(path: Path, seed: int = 3) -> np.ndarray:
    env = gym.make("TactileExplore-v0", object="arch", max_contacts=MAX_CONTACTS)
    agent = LearnedAgent(env, path=path)
    obs, _ = env.reset(seed=seed)
    actions = []
    for _ in range(MAX_CONTACTS):
        action, state = agent.predict(obs)
        assert state is None
        assert action.shape == (2,) and action.dtype == np.float32
        assert env.action_space.contains(action)
        actions.append(action)
        obs, *_ = env.step(action)
    env.close()
    return np.array(actions)


# -- configs and arguments -----------------------------------------------------------------


def test_shipped_hyperparameter_files_resolve_with_the_tactile_extractor():
    for algo in ("ppo", "sac"):
        config = resolve(algo, objects="arch", max_contacts=10, n_envs=1, timesteps=100)
        kwargs = algo_kwargs(config)
        assert kwargs["policy"] == "MultiInputPolicy"
        assert kwargs["policy_kwargs"]["features_extractor_class"] is TactileExtractor
        assert (config.objects, config.max_contacts, config.n_envs, config.timesteps) == ("arch", 10, 1, 100)


def test_file_values_are_defaults_of_the_unset_arguments():
    config = resolve("ppo")
    assert (config.objects, config.max_contacts, config.n_envs, config.timesteps) == ("random", 150, 2, 100_000)
    assert "n_envs" not in config.hyperparams and "env_kwargs" not in config.hyperparams


def test_policy_kwargs_mapping_names_resolve_to_classes():
    kwargs = resolve_policy_kwargs({"features_extractor_class": "combined", "activation_fn": "tanh"})
    assert kwargs["features_extractor_class"] is CombinedExtractor
    assert kwargs["activation_fn"] is th.nn.Tanh
    assert resolve_policy_kwargs("dict(features_extractor_class=TactileExtractor)") == {
        "features_extractor_class": TactileExtractor
    }
    with pytest.raises(ValueError, match="features_extractor_class must be one of tactile, combined"):
        resolve_policy_kwargs({"features_extractor_class": "resnet"})
    with pytest.raises(ValueError, match="could not evaluate"):
        resolve_policy_kwargs("dict(features_extractor_class=Unknown)")


def test_a_linear_schedule_string_becomes_a_schedule(tmp_path):
    path = tmp_path / "lin.yml"
    path.write_text(yaml.safe_dump({"TactileExplore-v0": {"learning_rate": "lin_1e-3"}}))
    schedule = algo_kwargs(resolve("ppo", config_file=path, timesteps=10))["learning_rate"]
    assert schedule(1.0) == pytest.approx(1e-3) and schedule(0.5) == pytest.approx(5e-4)


@pytest.mark.parametrize(
    ("section", "message"),
    [
        ({"n_stepz": 64}, "unknown hyperparameter"),
        ({"normalize": True}, "not supported"),
        ({"learning_rate": "cos_1e-3"}, "schedule"),
    ],
)
def test_bad_hyperparameter_files_raise(tmp_path, section, message):
    path = tmp_path / "bad.yml"
    path.write_text(yaml.safe_dump({"TactileExplore-v0": section}))
    with pytest.raises(ValueError, match=message):
        algo_kwargs(resolve("ppo", config_file=path, timesteps=10))


def test_a_file_without_the_env_id_raises(tmp_path):
    path = tmp_path / "other.yml"
    path.write_text(yaml.safe_dump({"CartPole-v1": {"n_steps": 8}}))
    with pytest.raises(ValueError, match="no top-level key 'TactileExplore-v0'"):
        resolve("ppo", config_file=path, timesteps=10)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--algo", "dqn", "--out", "x"], "invalid choice"),
        (["--algo", "ppo", "--out", "x", "--timesteps", "0"], "positive integer"),
        (["--algo", "ppo", "--out", "x", "--n-envs", "-2"], "positive integer"),
        (["--algo", "ppo", "--out", "x", "--max-contacts", "1.5"], "must be an integer"),
        (["--algo", "ppo", "--out", "x", "--objects", "arch,,wave"], "empty entry"),
        (["--algo", "ppo", "--out", "x", "--objects", "arch,cube"], "unknown object 'cube'"),
        (["--algo", "ppo", "--out", "x", "--eval-objects", "random-test:x"], "random-test:x"),
        (["--out", "x"], "--algo is required"),
        (["--algo", "ppo"], "--out"),
        (["--algo", "ppo", "--out", "x", "--config", "missing.yml"], "does not exist"),
    ],
)
def test_bad_arguments_are_usage_errors(capsys, argv, message):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


def test_resume_needs_a_run_and_keeps_its_config(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["--out", str(tmp_path / "none"), "--resume"])
    assert "not a run directory" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--out", str(tmp_path / "none"), "--resume", "--objects", "wave", "--seed", "3"])
    assert "--objects, --seed cannot change a resumed run" in capsys.readouterr().err


# -- parts ---------------------------------------------------------------------------------


def test_extractor_reads_only_the_masked_contacts():
    env = gym.make("TactileExplore-v0", object="arch", max_contacts=MAX_CONTACTS)
    extractor = TactileExtractor(env.observation_space, cnn_dim=8, mlp_dim=4)
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        obs, *_ = env.step(env.action_space.sample())
    env.close()
    batch = {key: th.as_tensor(np.stack([value, value])).float() for key, value in obs.items()}
    batch["maps"] = batch["maps"] / 255.0
    batch["contacts"][1, 9:] = 0.7  # rows 3.. are not contacts: the mask says so
    features = extractor(batch)
    assert features.shape == (2, 12)
    th.testing.assert_close(features[0], features[1])
    batch["contacts"][1, 0] = -0.7  # a real contact moved: the features must change
    assert not th.allclose(extractor(batch)[0], extractor(batch)[1])


def test_object_sampler_draws_from_the_list_by_seed():
    env = ObjectSampler(gym.make("TactileExplore-v0", object="arch", max_contacts=2), ["arch", "wave"])

    def names(seed):
        first = env.reset(seed=seed)[1]["object"]
        return [first] + [env.reset()[1]["object"] for _ in range(7)]

    drawn = names(5)
    assert set(drawn) == {"arch", "wave"}
    assert names(5) == drawn
    env.close()


def test_one_env_is_a_dummy_vec_env_and_more_are_subprocesses():
    kwargs = {"max_contacts": 2}
    one = make_vec_env(["arch"], kwargs, 1)
    assert isinstance(one, DummyVecEnv)
    one.close()
    two = make_vec_env(["arch"], kwargs, 2)
    assert isinstance(two, SubprocVecEnv)
    obs = two.reset()
    assert obs["maps"].shape == (2, 2, 80, 80)
    two.close()


# -- a tiny run ----------------------------------------------------------------------------


def test_a_run_directory_holds_model_config_checkpoints_and_curve(run_dir):
    assert (run_dir / "model.zip").is_file()
    config = yaml.safe_load((run_dir / "config.yml").read_text())
    assert config["seed"] == 0 and config["algo"] == "ppo" and config["max_contacts"] == MAX_CONTACTS
    assert config["provenance"]["tactile_env_version"] == tactile_env.__version__
    assert config["provenance"]["git_commit"]
    assert read_config(run_dir).hyperparams["n_steps"] == 64
    assert latest_checkpoint(run_dir).name == "model_256_steps.zip"
    with np.load(run_dir / "evaluations.npz") as data:
        assert data["timesteps"].tolist() == [0, 128, 256]
        assert data["final_rmse"].shape == (3, 1)
        assert list(data["objects"]) == ["arch"]
    rows = list(csv.DictReader((run_dir / "evaluations.csv").open()))
    assert [int(row["timesteps"]) for row in rows] == [0, 128, 256]
    assert float(rows[-1]["mean_final_rmse_mm"]) > 0.0


def test_the_learned_agent_loads_the_model_and_plays_an_episode(run_dir):
    actions = _episode_actions(run_dir / "model.zip")
    assert np.ptp(actions, axis=0).max() > 0.0  # it reacts to the observation
    env = gym.make("TactileExplore-v0", object="arch", max_contacts=MAX_CONTACTS)
    agent = LearnedAgent(env, path=run_dir / "model.zip")
    assert not hasattr(agent, "model_")  # __init__ only stores parameters
    obs, _ = env.reset(seed=0)
    batch = {key: np.stack([value, value, value]) for key, value in obs.items()}
    batched, _ = agent.predict(batch)
    assert batched.shape == (3, 2) and batched.dtype == np.float32
    np.testing.assert_allclose(batched[0], agent.predict(obs)[0], atol=1e-6)
    assert agent.algo_ == "ppo"
    final, start = final_rmse_mm(lambda o: agent.predict(o)[0], env, ["arch"])
    assert 0.0 < final[0] < start[0]
    env.close()


def test_the_shipped_policy_is_the_default_and_acts_on_150_contacts():
    env = gym.make("TactileExplore-v0", object="arch", max_contacts=150)
    agent = LearnedAgent(env)
    assert Path(agent.path) == SHIPPED_POLICY and SHIPPED_POLICY.stat().st_size <= 5 * 2**20
    obs, _ = env.reset(seed=0)
    action, _ = agent.predict(obs)
    assert agent.algo_ == "ppo" and env.action_space.contains(action)
    env.close()


def test_the_learned_agent_refuses_another_max_contacts(run_dir):
    env = gym.make("TactileExplore-v0", object="arch", max_contacts=MAX_CONTACTS + 1)
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match=f"max_contacts={MAX_CONTACTS}"):
        LearnedAgent(env, path=run_dir / "model.zip").predict(obs)
    env.close()
    with pytest.raises(FileNotFoundError, match="no model"):
        LearnedAgent(env, path=run_dir / "missing.zip").predict(obs)


def test_same_seed_same_actions_other_seed_other_actions(run_dir, tiny_yaml, tmp_path):
    main(_argv(tmp_path / "same", tiny_yaml, seed=0))
    main(_argv(tmp_path / "other", tiny_yaml, seed=1))
    reference = _episode_actions(run_dir / "model.zip")
    np.testing.assert_array_equal(_episode_actions(tmp_path / "same" / "model.zip"), reference)
    assert not np.allclose(_episode_actions(tmp_path / "other" / "model.zip"), reference)


def test_resume_continues_from_the_latest_checkpoint(run_dir, tmp_path):
    resumed = tmp_path / "resumed"
    shutil.copytree(run_dir, resumed)
    (resumed / "model.zip").unlink()
    (resumed / "checkpoints" / "model_256_steps.zip").unlink()  # as if stopped after 128 steps
    main(["--out", str(resumed), "--resume", "--timesteps", "384", "--no-progress-bar"])
    assert PPO.load(resumed / "model.zip").num_timesteps == 384
    assert read_config(resumed).timesteps == 384
    stored = yaml.safe_load((resumed / "config.yml").read_text())
    assert "--resume" not in stored["provenance"]["command"]
    assert stored["resumes"][0]["from"].endswith("model_128_steps.zip")
    assert latest_checkpoint(resumed).name == "model_384_steps.zip"
    with np.load(resumed / "evaluations.npz") as data:
        assert data["timesteps"].tolist() == [0, 128, 256, 384]


def test_sac_trains_and_the_agent_tells_it_from_ppo_without_its_config(tmp_path):
    conf = tmp_path / "sac_tiny.yml"
    section = {
        "buffer_size": 200,
        "learning_starts": 32,
        "batch_size": 16,
        "policy_kwargs": {"features_extractor_class": "tactile", "net_arch": [16]},
    }
    conf.write_text(yaml.safe_dump({"TactileExplore-v0": section}))
    out = tmp_path / "sac"
    argv = _argv(out, conf, timesteps=64)
    argv[argv.index("ppo")] = "sac"
    main([*argv, "--eval-freq", "0"])
    (out / "config.yml").unlink()  # no run config: PPO is tried, then SAC
    env = gym.make("TactileExplore-v0", object="arch", max_contacts=MAX_CONTACTS)
    obs, _ = env.reset(seed=0)
    agent = LearnedAgent(env, path=out / "model.zip")
    action, _ = agent.predict(obs)
    assert agent.algo_ == "sac" and action.shape == (2,) and env.action_space.contains(action)
    env.close()


def test_a_fresh_run_refuses_an_existing_run_directory(run_dir):
    with pytest.raises(FileExistsError, match="--resume"):
        train(read_config(run_dir), run_dir, progress_bar=False)


# -- rl-zoo3 as a client -------------------------------------------------------------------


@pytest.mark.slow
def test_rl_zoo3_trains_with_the_shipped_hyperparameters(tmp_path):
    command = [
        sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", "TactileExplore-v0",
        "--gym-packages", "tactile_env", "-conf", str(REPO / "train" / "hyperparams" / "ppo.yml"),
        "-n", "256", "--env-kwargs", "object:'arch'", "max_contacts:10", "--hyperparams", "n_steps:64",
        "batch_size:32", "n_envs:1", "--eval-freq", "-1", "-f", str(tmp_path), "--seed", "0", "--num-threads", "1",
    ]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))}
    result = subprocess.run(command, cwd=REPO, env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    saved = list(tmp_path.glob("ppo/TactileExplore-v0_*/TactileExplore-v0.zip"))
    assert len(saved) == 1
    assert PPO.load(saved[0]).num_timesteps >= 256
