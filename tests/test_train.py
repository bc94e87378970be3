"""train/ and agents.learned: configs, the command line, tiny training runs, interruption and resume,
policy files, loading, rl-zoo3."""

import csv
import hashlib
import json
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import threading
import time
from contextlib import nullcontext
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
from agents.learned import PPO_POLICY, LearnedAgent, UntrustedFileWarning
from agents.policy_file import load_policy
from agents.tactile_extractor import TactileExtractor
from tests.zoo_runs import run_rl_zoo3
from train import export
from train.callbacks import final_rmse_mm
from train.checkpoints import checkpoints
from train.cli import main, parser
from train.config import EXTRACTOR_CLASS_PATHS, algo_kwargs, read_policy_kwargs_string, resolve, resolve_policy_kwargs
from train.envs import ObjectSampler, make_vec_env
from train.plot import EPISODE_COLUMNS, training_episodes
from train.plot import main as plot_main
from train.run import read_config, train, whole_rollouts_notice

REPO = Path(__file__).resolve().parent.parent
SHIPPED_ZIP = PPO_POLICY.with_suffix(".zip")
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


def _episode_actions(
    path: Path, seed: int = 3, *, deterministic: bool = True, max_contacts: int = MAX_CONTACTS, steps: int | None = None
) -> np.ndarray:
    """The actions of the learned agent at ``path`` on arch; SB3 zips are expected to warn."""
    env = gym.make("TactileExplore-v0", object="arch", max_contacts=max_contacts)
    agent = LearnedAgent(env, path=path, deterministic=deterministic, seed=seed)
    obs, _ = env.reset(seed=seed)
    actions = []
    for step in range(steps or max_contacts):
        loading_a_zip = step == 0 and Path(path).suffix == ".zip"
        with pytest.warns(UntrustedFileWarning, match="load only files you trust") if loading_a_zip else nullcontext():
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
    with pytest.raises(ValueError, match="features_extractor_class must be one of tactile, combined"):
        resolve_policy_kwargs({"features_extractor_class": "os.system"})
    with pytest.raises(ValueError, match="'Unknown' is not allowed"):
        resolve_policy_kwargs("dict(features_extractor_class=Unknown)")


def test_the_shipped_policy_kwargs_strings_read_as_before():
    ppo = {"features_extractor_class": TactileExtractor, "net_arch": {"pi": [64], "vf": [64]}, "log_std_init": -0.5}
    expected = {
        REPO / "train" / "hyperparams" / "ppo.yml": ppo,
        REPO / "train" / "hyperparams" / "sac.yml": {
            "features_extractor_class": TactileExtractor,
            "net_arch": [64, 64],
        },
        PPO_POLICY.with_suffix(".yml"): ppo,  # the run's record: the extractor's path before it moved
    }
    for path, kwargs in expected.items():
        content = yaml.safe_load(path.read_text())
        section = content.get("TactileExplore-v0", content.get("hyperparams"))
        assert resolve_policy_kwargs(section["policy_kwargs"]) == kwargs, path
    assert read_policy_kwargs_string(
        "dict(activation_fn=nn.ReLU, net_arch={'pi': [8, 8]}, ortho_init=False, extra=(1, +2.5, None, 'x'), "
        "features_extractor_class=get_class_by_name('stable_baselines3.common.torch_layers.CombinedExtractor'))"
    ) == {
        "activation_fn": th.nn.ReLU,
        "net_arch": {"pi": [8, 8]},
        "ortho_init": False,
        "extra": (1, 2.5, None, "x"),
        "features_extractor_class": CombinedExtractor,
    }


@pytest.mark.parametrize(
    "text",
    [
        "get_class_by_name('os.system')",
        "dict(features_extractor_class=get_class_by_name('subprocess.Popen'))",
        "get_class_by_name('train.features.th')",  # a module attribute that is not an extractor
        "get_class_by_name('agents.tactile_extractor.th')",
        "__import__('os').system('true')",
        "().__class__.__base__.__subclasses__()",
        "nn.modules.activation",
        "nn.Module",
        "getattr(nn, 'ReLU')",
        "lambda: 0",
        "dict(**{'a': 1})",
        "[x for x in ()]",
        "'a' * 10**9",
        "{1: 2}",
        "f'{1}'",
        "exec",
    ],
)
def test_policy_kwargs_strings_reach_nothing_but_data_activations_and_extractors(text):
    with pytest.raises(ValueError, match=r"allowed|reaches only") as refused:
        resolve_policy_kwargs(text)
    assert "nn.<activation>" in str(refused.value) or all(p in str(refused.value) for p in EXTRACTOR_CLASS_PATHS)


def test_the_default_checkpoint_interval_scales_to_the_run():
    # ppo.yml: 256 steps x 2 envs per rollout; never more often than once per update.
    assert resolve("ppo", timesteps=1024).checkpoint_interval_steps == 512
    assert resolve("ppo", timesteps=100_000).checkpoint_interval_steps == 10_000
    assert resolve("ppo", timesteps=50_000).checkpoint_interval_steps == 5_000
    assert resolve("sac", timesteps=1024).checkpoint_interval_steps == 102
    assert resolve("ppo", timesteps=1024, checkpoint_freq=100).checkpoint_interval_steps == 100
    assert parser().parse_args(["--out", "x"]).checkpoint_freq is None
    with pytest.raises(ValueError, match="checkpoint_freq must be a positive integer"):
        resolve("ppo", timesteps=1024, checkpoint_freq=0)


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
        (["--algo", "ppo", "--out", "x", "--max-contacts", "1.5"], "must be an integer in [1, 10000], got '1.5'"),
        (["--algo", "ppo", "--out", "x", "--max-contacts", "20000"], "must be an integer in [1, 10000], got '20000'"),
        (["--algo", "distill", "--out", "x", "--max-contacts", "20000"], "must be an integer in [1, 10000]"),
        (["--algo", "ppo", "--out", "x", "--seed", "-1"], "must be an integer >= 0, got '-1'"),
        (["--algo", "ppo", "--out", "x", "--objects", "arch,,wave"], "empty object spec"),
        (["--algo", "ppo", "--out", "x", "--objects", "random:3-1"], "empty shape range"),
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
    th.manual_seed(0)  # the extractor's initial weights
    env = gym.make("TactileExplore-v0", object="arch", max_contacts=MAX_CONTACTS)
    # 32 MLP units, not 4: with 4 ReLUs all of them were dead for the input in ~10 % of the
    # initialisations, and a moved contact then changed nothing.
    extractor = TactileExtractor(env.observation_space, cnn_dim=8, mlp_dim=32)
    env.action_space.seed(0)
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        obs, *_ = env.step(env.action_space.sample())
    env.close()
    batch = {key: th.as_tensor(np.stack([value, value])).float() for key, value in obs.items()}
    batch["maps"] = batch["maps"] / 255.0
    batch["contacts"][1, 9:] = 0.7  # rows 3.. are not contacts: the mask says so
    batch["contacts"].requires_grad_(True)
    features = extractor(batch)
    assert features.shape == (2, 40)
    th.testing.assert_close(features[0], features[1])
    # Exactly: the features do not depend on the masked entries at all, whatever the weights.
    (gradient,) = th.autograd.grad(features.sum(), batch["contacts"])
    assert th.all(gradient[:, 9:] == 0.0)
    with th.no_grad():
        batch["contacts"][1, 0] = -0.7  # a real contact moved: the features must change
        moved = extractor(batch)
    assert not th.allclose(moved[0], moved[1])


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
    two.seed(0)
    obs = two.reset()
    assert obs["maps"].shape == (2, 2, 80, 80)
    two.close()


# -- a tiny run ----------------------------------------------------------------------------


def test_a_run_directory_holds_model_config_checkpoints_and_curve(run_dir):
    assert (run_dir / "model.zip").is_file()
    assert (run_dir / "policy.pt").is_file() and (run_dir / "policy.json").is_file()
    config = yaml.safe_load((run_dir / "config.yml").read_text())
    assert config["seed"] == 0 and config["algo"] == "ppo" and config["max_contacts"] == MAX_CONTACTS
    assert config["provenance"]["tactile_env_version"] == tactile_env.__version__
    assert config["provenance"]["git_commit"]
    assert read_config(run_dir).hyperparams["n_steps"] == 64
    assert [path.name for path in checkpoints(run_dir)] == ["model_256_steps.zip", "model_128_steps.zip"]
    # The last checkpoint is the final model, saved after the last update.
    last, final = PPO.load(run_dir / "checkpoints" / "model_256_steps.zip"), PPO.load(run_dir / "model.zip")
    assert last.num_timesteps == final.num_timesteps == 256
    for name, tensor in final.policy.state_dict().items():
        assert th.equal(last.policy.state_dict()[name], tensor), name
    with np.load(run_dir / "evaluations.npz") as data:
        assert data["timesteps"].tolist() == [0, 128, 256]
        assert data["final_rmse"].shape == (3, 1)
        assert list(data["objects"]) == ["arch"]
    rows = list(csv.DictReader((run_dir / "evaluations.csv").open()))
    assert [int(row["timesteps"]) for row in rows] == [0, 128, 256]
    assert float(rows[-1]["mean_final_rmse_mm"]) > 0.0


def test_the_training_curve_is_drawn_into_a_png_beside_the_episodes_csv(run_dir, tmp_path):
    png, episodes_csv = tmp_path / "curve.png", tmp_path / "episodes.csv"
    plot_main([str(run_dir), "--png", str(png), "--csv", str(episodes_csv)])
    assert png.read_bytes().startswith(b"\x89PNG\r\n\x1a\n")
    rows = list(csv.DictReader(episodes_csv.open()))
    assert list(rows[0]) == list(EPISODE_COLUMNS)
    assert len(rows) == len(training_episodes(run_dir)) > 0


def test_the_learned_agent_loads_the_policy_and_plays_an_episode(run_dir):
    actions = _episode_actions(run_dir / "policy.pt")
    assert np.ptp(actions, axis=0).max() > 0.0  # it reacts to the observation
    env = gym.make("TactileExplore-v0", object="arch", max_contacts=MAX_CONTACTS)
    agent = LearnedAgent(env, path=run_dir / "policy.pt")
    assert not hasattr(agent, "policy_")  # __init__ only stores parameters
    obs, _ = env.reset(seed=0)
    batch = {key: np.stack([value, value, value]) for key, value in obs.items()}
    batched, _ = agent.predict(batch)
    assert batched.shape == (3, 2) and batched.dtype == np.float32
    np.testing.assert_allclose(batched[0], agent.predict(obs)[0], atol=1e-6)
    assert agent.algo_ == "ppo"
    final, start = final_rmse_mm(lambda o: agent.predict(o)[0], env, ["arch"])
    assert 0.0 < final[0] < start[0]
    env.close()


@pytest.mark.parametrize("deterministic", [True, False])
def test_the_zip_and_its_weights_only_export_decide_identically(run_dir, tmp_path, deterministic):
    export.main([str(run_dir / "model.zip"), "--out", str(tmp_path / "exported.pt")])
    reference = _episode_actions(run_dir / "model.zip", deterministic=deterministic)
    np.testing.assert_array_equal(_episode_actions(run_dir / "policy.pt", deterministic=deterministic), reference)
    np.testing.assert_array_equal(_episode_actions(tmp_path / "exported.pt", deterministic=deterministic), reference)
    assert json.loads((tmp_path / "exported.json").read_text())["num_timesteps"] == 256


def test_export_takes_a_run_directory_and_refuses_what_is_not_a_zip(run_dir, tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    shutil.copy(run_dir / "model.zip", run / "model.zip")
    shutil.copy(run_dir / "config.yml", run / "config.yml")
    export.main([str(run)])
    assert load_policy(run / "policy.pt").algo == "ppo"
    for argv, message in [([str(tmp_path / "none")], "not an SB3 .zip"), ([str(run), "--out", "p.zip"], "end in .pt")]:
        with pytest.raises(SystemExit) as exit_info:
            export.main(argv)
        assert exit_info.value.code == 2 and message in capsys.readouterr().err


class _TouchOnUnpickle:
    """A pickle payload: unpickling it calls ``Path.touch(marker)``, as a crafted file would call os.system."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return pathlib.Path.touch, (self.marker,)


def _copy_policy(run_dir: Path, to: Path) -> Path:
    to.mkdir()
    shutil.copy(run_dir / "policy.pt", to / "policy.pt")
    shutil.copy(run_dir / "policy.json", to / "policy.json")
    return to / "policy.pt"


def _rewrite_spec(path: Path, **changes) -> None:
    spec_path = path.with_suffix(".json")
    spec = json.loads(spec_path.read_text())
    spec.update(changes)
    spec["weights_sha256"] = hashlib.sha256(path.read_bytes()).hexdigest()
    spec_path.write_text(json.dumps(spec))


def test_a_policy_file_runs_no_code_when_loaded(run_dir, tmp_path):
    path = _copy_policy(run_dir, tmp_path / "crafted")
    marker = tmp_path / "code_ran"
    weights = th.load(path, weights_only=True)
    th.save({**weights, "payload": _TouchOnUnpickle(marker)}, path)
    _rewrite_spec(path)  # a matching hash: only the loader itself stands in the way
    with pytest.raises(ValueError, match="not a weights-only tensor file"):
        load_policy(path)
    env = gym.make("TactileExplore-v0", object="arch", max_contacts=MAX_CONTACTS)
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match="not a weights-only tensor file"):
        LearnedAgent(env, path=path).predict(obs)
    env.close()
    assert not marker.exists()
    th.load(path, weights_only=False)  # what an unpickling loader (an SB3 zip's) would have done
    assert marker.exists()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"algo": "dqn"}, "algo must be one of ppo, sac"),
        ({"format_version": 99}, "format"),
        ({"max_contacts": 11}, "max_contacts 11 disagrees"),
        ({"weights_sha256": "0" * 64}, "does not match the SHA-256"),
        ({"observation_space": {"type": "Discrete", "n": 3}}, "type must be Box or Dict"),
    ],
)
def test_a_damaged_policy_description_is_refused_with_its_name(run_dir, tmp_path, change, message):
    path = _copy_policy(run_dir, tmp_path / "damaged")
    spec = json.loads(path.with_suffix(".json").read_text())
    spec.update(change)
    path.with_suffix(".json").write_text(json.dumps(spec))
    with pytest.raises(ValueError, match=message) as refused:
        load_policy(path)
    assert str(path.with_suffix(".json")) in str(refused.value) or str(path) in str(refused.value)


def test_a_policy_description_names_nothing_outside_the_allowlists(run_dir, tmp_path):
    path = _copy_policy(run_dir, tmp_path / "names")
    spec = json.loads(path.with_suffix(".json").read_text())
    kwargs = spec["policy_kwargs"]
    cases = [
        ({**kwargs, "features_extractor_class": "os.system"}, "features_extractor_class must be one of tactile"),
        ({**kwargs, "activation_fn": "torch.nn.Module"}, "activation_fn must be one of relu"),
        ({**kwargs, "optimizer_class": "Adam"}, "unknown policy argument"),
        # Billions of weights: refused by comparing shapes on the meta device, never allocated.
        ({**kwargs, "net_arch": {"pi": [100_000, 100_000], "vf": [64]}}, "does not fit its policy"),
    ]
    for policy_kwargs, message in cases:
        _rewrite_spec(path, policy_kwargs=policy_kwargs)
        with pytest.raises(ValueError, match=message):
            load_policy(path)


def test_non_finite_or_misshapen_weights_are_refused(run_dir, tmp_path):
    path = _copy_policy(run_dir, tmp_path / "weights")
    weights = th.load(path, weights_only=True)
    name = next(iter(weights))
    for damaged, message in [(th.full_like(weights[name], float("nan")), "non-finite"), (th.zeros(3), "shape")]:
        th.save({**weights, name: damaged}, path)
        _rewrite_spec(path)
        with pytest.raises(ValueError, match=message):
            load_policy(path)
    path.write_bytes(b"not a tensor file")
    _rewrite_spec(path)
    with pytest.raises(ValueError, match="not a weights-only tensor file"):
        load_policy(path)
    path.unlink()
    with pytest.raises(FileNotFoundError, match=r"policy\.pt"):
        load_policy(path.with_suffix(".json"))


def test_the_ppo_baseline_is_the_weights_only_file_and_decides_as_its_zip():
    env = gym.make("TactileExplore-v0", object="arch", max_contacts=150)
    agent = LearnedAgent(env, path=PPO_POLICY)
    assert PPO_POLICY.suffix == ".pt" and PPO_POLICY.stat().st_size <= 5 * 2**20
    obs, _ = env.reset(seed=0)
    action, _ = agent.predict(obs)
    assert agent.algo_ == "ppo" and env.action_space.contains(action)
    env.close()
    assert load_policy(PPO_POLICY).spec["num_timesteps"] == 70_512
    for deterministic in (True, False):
        np.testing.assert_array_equal(
            _episode_actions(PPO_POLICY, deterministic=deterministic, max_contacts=150, steps=8),
            _episode_actions(SHIPPED_ZIP, deterministic=deterministic, max_contacts=150, steps=8),
        )


def test_the_learned_agent_refuses_another_max_contacts_and_other_files(run_dir):
    env = gym.make("TactileExplore-v0", object="arch", max_contacts=MAX_CONTACTS + 1)
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match=f"max_contacts={MAX_CONTACTS}"):
        LearnedAgent(env, path=run_dir / "policy.pt").predict(obs)
    with pytest.raises(FileNotFoundError, match="no model"):
        LearnedAgent(env, path=run_dir / "missing.zip").predict(obs)
    with pytest.raises(FileNotFoundError, match="no policy file"):
        LearnedAgent(env, path=run_dir / "missing.pt").predict(obs)
    with pytest.raises(ValueError, match=r"NAME\.pt"):
        LearnedAgent(env, path=run_dir / "model.pkl")
    env.close()


def test_same_seed_same_actions_other_seed_other_actions(run_dir, tiny_yaml, tmp_path):
    main(_argv(tmp_path / "same", tiny_yaml, seed=0))
    main(_argv(tmp_path / "other", tiny_yaml, seed=1))
    reference = _episode_actions(run_dir / "policy.pt")
    np.testing.assert_array_equal(_episode_actions(tmp_path / "same" / "policy.pt"), reference)
    assert not np.allclose(_episode_actions(tmp_path / "other" / "policy.pt"), reference)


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
    assert checkpoints(resumed)[0].name == "model_384_steps.zip"
    with np.load(resumed / "evaluations.npz") as data:
        assert data["timesteps"].tolist() == [0, 128, 256, 384]


def test_resume_skips_an_unreadable_newest_checkpoint_and_names_it(run_dir, tmp_path):
    resumed = tmp_path / "resumed"
    shutil.copytree(run_dir, resumed)
    newest = resumed / "checkpoints" / "model_320_steps.zip"
    newest.write_bytes((resumed / "model.zip").read_bytes()[:5000])  # cut short, as by a full disk
    with pytest.warns(UserWarning, match=r"skipped unreadable checkpoint .*model_320_steps\.zip"):
        main(["--out", str(resumed), "--resume", "--timesteps", "384", "--no-progress-bar"])
    stored = yaml.safe_load((resumed / "config.yml").read_text())
    assert stored["resumes"][0]["from"].endswith("model_256_steps.zip")
    assert PPO.load(resumed / "model.zip").num_timesteps == 384


def test_config_is_unchanged_when_the_resume_load_fails(run_dir, tmp_path, capsys):
    resumed = tmp_path / "resumed"
    shutil.copytree(run_dir, resumed)
    for path in [*checkpoints(resumed), resumed / "model.zip"]:
        path.write_bytes(b"\0" * 100)
    config_before = (resumed / "config.yml").read_bytes()
    with pytest.raises(SystemExit) as exit_info, pytest.warns(UserWarning, match="skipped unreadable"):
        main(["--out", str(resumed), "--resume", "--timesteps", "384", "--no-progress-bar"])
    assert exit_info.value.code == 2
    error = capsys.readouterr().err
    assert "nothing readable to resume" in error and "model_128_steps.zip" in error and "model.zip" in error
    assert (resumed / "config.yml").read_bytes() == config_before


def test_resume_with_nothing_to_resume_is_a_usage_error(run_dir, tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    shutil.copy(run_dir / "config.yml", empty / "config.yml")  # a run whose files were lost
    with pytest.raises(SystemExit) as exit_info:
        main(["--out", str(empty), "--resume", "--no-progress-bar"])
    assert exit_info.value.code == 2
    assert "nothing to resume" in capsys.readouterr().err


def _monitor_rows(out: Path) -> int:
    path = out / "monitor" / "env_0.monitor.csv"
    return max(len(path.read_text().splitlines()) - 2, 0) if path.is_file() else 0  # two header lines


def _endless_argv(out: Path, conf: Path, n_envs: int) -> list[str]:
    """A tiny run that would take many minutes: only a signal ends it."""
    argv = _argv(out, conf, timesteps=100_000)
    argv[argv.index("--n-envs") + 1] = str(n_envs)
    argv[argv.index("--eval-freq") + 1] = "0"
    argv[argv.index("--checkpoint-freq") + 1] = "100000"  # no periodic checkpoint: only the signal's
    return argv


def _wait_for_an_update(out: Path, still_running) -> None:
    # 8 episodes of 10 contacts in env 0: past its first 64-step rollout, so one update is done.
    deadline = time.monotonic() + 120
    while _monitor_rows(out) < 8 and still_running() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _monitor_rows(out) >= 8, "the run did not finish its first update in 120 s (or it ended)"


def _check_stopped_and_resume(out: Path, n_envs: int) -> None:
    """One checkpoint holds the steps its name says, no final model; --resume continues from it."""
    [checkpoint] = checkpoints(out)
    steps = int(checkpoint.name.split("_")[1])
    # whole rollouts of 64 steps per env: the one the signal cut short is not counted
    assert steps >= 64 * n_envs and steps % (64 * n_envs) == 0
    assert PPO.load(checkpoint).num_timesteps == steps
    assert not (out / "model.zip").exists()
    main(["--out", str(out), "--resume", "--timesteps", str(steps + 64), "--no-progress-bar"])
    assert PPO.load(out / "model.zip").num_timesteps >= steps + 64
    assert yaml.safe_load((out / "config.yml").read_text())["resumes"][0]["from"].endswith(checkpoint.name)


def test_ctrl_c_saves_a_checkpoint_and_resume_continues_from_it(tiny_yaml, tmp_path):
    # Ctrl-C in a terminal signals the whole process group: the SubprocVecEnv workers too.
    out = tmp_path / "stopped"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))}
    command = [sys.executable, "-m", "train", *_endless_argv(out, tiny_yaml, n_envs=2)]
    process = subprocess.Popen(
        command, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )
    try:
        _wait_for_an_update(out, lambda: process.poll() is None)
        assert process.poll() is None, process.communicate()
        os.killpg(process.pid, signal.SIGINT)
        stdout, stderr = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    assert process.returncode == 130, stdout[-2000:] + stderr[-2000:]
    assert f"python -m train --out {out} --resume" in stderr and "Traceback" not in stderr
    _check_stopped_and_resume(out, n_envs=2)


class _StraySignalError(Exception):
    pass


def _raise_stray_signal(signum, frame):
    raise _StraySignalError(f"signal {signum} reached the test: training did not handle it")


def test_sigterm_saves_a_checkpoint_and_resume_continues_from_it(tiny_yaml, tmp_path, capsys):
    out = tmp_path / "stopped"
    running = threading.Event()
    running.set()

    def terminate_once_training() -> None:
        _wait_for_an_update(out, running.is_set)
        if running.is_set():
            os.kill(os.getpid(), signal.SIGTERM)

    # A SIGTERM that training does not catch fails this test instead of killing pytest.
    previous = signal.signal(signal.SIGTERM, _raise_stray_signal)
    sender = threading.Thread(target=terminate_once_training, daemon=True)
    try:
        sender.start()
        with pytest.raises(SystemExit) as exit_info:
            main(_endless_argv(out, tiny_yaml, n_envs=1))
    finally:
        running.clear()
        sender.join()
        signal.signal(signal.SIGTERM, previous)
    assert exit_info.value.code == 143
    assert "stopped by SIGTERM" in capsys.readouterr().err
    assert signal.getsignal(signal.SIGTERM) is previous  # training restored the handler it replaced
    _check_stopped_and_resume(out, n_envs=1)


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
    with pytest.warns(UntrustedFileWarning):
        action, _ = agent.predict(obs)
    assert agent.algo_ == "sac" and action.shape == (2,) and env.action_space.contains(action)
    env.close()
    assert load_policy(out / "policy.pt").algo == "sac"
    np.testing.assert_array_equal(_episode_actions(out / "policy.pt"), _episode_actions(out / "model.zip"))


def test_a_fresh_run_refuses_an_existing_run_directory(run_dir, capsys):
    with pytest.raises(FileExistsError, match="--resume"):
        train(read_config(run_dir), run_dir, progress_bar=False)
    with pytest.raises(SystemExit) as exit_info:
        main(["--algo", "ppo", "--out", str(run_dir), "--timesteps", "64"])
    assert exit_info.value.code == 2 and "already holds a run" in capsys.readouterr().err


# -- rl-zoo3 as a client -------------------------------------------------------------------


@pytest.mark.slow
def test_rl_zoo3_trains_with_the_shipped_hyperparameters(tmp_path):
    saved = run_rl_zoo3("ppo", "TactileExplore-v0", timesteps=256, n_steps=64, out=tmp_path)
    assert PPO.load(saved).num_timesteps >= 256


@pytest.mark.parametrize("keys", [("rmse_mm", "start_rmse_mm"), ("rmse", "start_rmse")])
def test_training_episodes_read_monitor_files_with_and_without_unit_keys(tmp_path, keys):
    # Runs started before the info keys had units logged them without; both read the same.
    (tmp_path / "monitor").mkdir()
    (tmp_path / "monitor" / "env_0.monitor.csv").write_text(
        '#{"t_start": 0, "env_id": "TactileExplore-v0"}\n'
        f"r,l,t,{keys[0]},{keys[1]}\n"
        "3.5,10,0.1,2.5,6.0\n"
        "4.0,10,0.2,2.0,6.0\n"
    )
    episodes = training_episodes(tmp_path)
    np.testing.assert_allclose(episodes, [[10, 3.5, 2.5, 6.0], [20, 4.0, 2.0, 6.0]])


def test_training_says_when_it_rounds_timesteps_to_whole_rollouts():
    assert whole_rollouts_notice(256, 256, 2) == (
        "--timesteps: 256 more steps asked; the algorithm collects whole rollouts of 512 steps "
        "(256 per env x 2 envs), so it trains 512"
    )
    assert whole_rollouts_notice(1024, 256, 2) is None  # already whole rollouts
    assert whole_rollouts_notice(300, None, 2) is None  # off-policy: exactly what was asked
