"""agents.learned and the parts of it in agents/: the shipped policy, models saved before the
extractor moved (``train.features.TactileExtractor``), the files a learned agent reads, and
agents/ standing on its own (torch only when a policy loads; tests/test_layering.py checks its imports)."""

from __future__ import annotations

import ast
import base64
import contextlib
import fnmatch
import json
import subprocess
import sys
import textwrap
import warnings
import zipfile
from collections.abc import Iterator
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO

import train.features
from agents.learned import (
    FINETUNED_POLICY,
    PPO_POLICY,
    SHIPPED_POLICY,
    LearnedAgent,
    UntrustedFileWarning,
    policy_files,
)
from agents.policy_paths import run_config_files
from agents.sb3_classes import FEATURE_EXTRACTORS
from agents.tactile_extractor import TactileExtractor
from tactile_env.workspace import Workspace
from train.config import EXTRACTOR_CLASS_PATHS

REPO = Path(__file__).resolve().parent.parent
SHIPPED_ZIP = PPO_POLICY.with_suffix(".zip")  # the PPO baseline's SB3 zip, the record of its run

#: The shipped policy's actions for :func:`_fixed_observations`, computed with the code before the
#: extractor, the algorithm table and the policy files moved to agents/ (issue 11).
SHIPPED_MEAN_ACTIONS = [
    [-0.15282811224460602, -0.30129897594451904],
    [-0.15748493373394012, -0.29714155197143555],
    [-0.15783290565013885, -0.2891031503677368],
]
#: The same, sampled (``deterministic=False``) by an agent of seed 7.
SHIPPED_SAMPLED_ACTIONS_SEED_7 = [
    [-0.2172243893146515, 0.08292773365974426],
    [0.2578681707382202, -0.8417774438858032],
    [0.5838853716850281, -0.7264504432678223],
]


def _fixed_observations(max_contacts: int = 150) -> dict[str, np.ndarray]:
    """Three observations of the env's layout, from a seeded generator: 0, some and all contacts."""
    rng = np.random.default_rng(2024)
    mask = np.zeros((3, max_contacts), np.float32)
    for row, n_contacts in enumerate((0, 20 * max_contacts // 150, max_contacts - 1)):
        mask[row, :n_contacts] = 1.0
    return {
        "maps": rng.integers(0, 256, size=(3, 2, 80, 80), dtype=np.uint8),
        "contacts": rng.uniform(-1.0, 1.0, size=(3, 3 * max_contacts)).astype(np.float32),
        "contact_mask": mask,
        "budget_left": np.array([[1.0], [0.8], [0.0066667]], np.float32),
    }


@contextlib.contextmanager
def _no_warnings() -> Iterator[None]:
    """Any warning fails the test: the weights-only file loads without one."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        yield


@pytest.mark.parametrize("path", [PPO_POLICY, SHIPPED_ZIP], ids=["weights-only", "sb3-zip"])
@pytest.mark.parametrize(
    ("deterministic", "expected"), [(True, SHIPPED_MEAN_ACTIONS), (False, SHIPPED_SAMPLED_ACTIONS_SEED_7)]
)
def test_the_shipped_policy_acts_as_before_the_move(path, deterministic, expected):
    agent = LearnedAgent(Workspace(), path=path, deterministic=deterministic, seed=7)
    with pytest.warns(UntrustedFileWarning) if path.suffix == ".zip" else _no_warnings():
        actions, _ = agent.predict(_fixed_observations())
    np.testing.assert_allclose(actions, np.array(expected, np.float32), rtol=0, atol=1e-5)
    assert type(agent.policy_.features_extractor) is TactileExtractor


def _pickled_policy_kwargs(zip_path: Path) -> bytes:
    """The cloudpickle of a saved SB3 model's ``policy_kwargs`` (where class paths are stored)."""
    with zipfile.ZipFile(zip_path) as archive:
        data = json.loads(archive.read("data"))
    return base64.b64decode(data["policy_kwargs"][":serialized:"])


def test_the_shipped_zip_names_the_old_class_path_which_the_alias_resolves():
    assert b"train.features" in _pickled_policy_kwargs(SHIPPED_ZIP)
    assert train.features.TactileExtractor is TactileExtractor
    assert EXTRACTOR_CLASS_PATHS["train.features.TactileExtractor"] is TactileExtractor
    assert EXTRACTOR_CLASS_PATHS["agents.tactile_extractor.TactileExtractor"] is TactileExtractor
    assert FEATURE_EXTRACTORS["tactile"] is TactileExtractor


def test_a_model_saved_with_the_old_class_path_still_loads(tmp_path, monkeypatch):
    env = gym.make("TactileExplore-v0", object="arch", max_contacts=4)
    model = PPO(
        "MultiInputPolicy",
        env,
        n_steps=8,
        batch_size=8,
        seed=0,
        device="cpu",
        policy_kwargs={
            "features_extractor_class": TactileExtractor,
            "features_extractor_kwargs": {"cnn_dim": 8, "mlp_dim": 8},
            "net_arch": {"pi": [8], "vf": [8]},
        },
    )
    env.close()
    observations = _fixed_observations(max_contacts=4)
    expected, _ = model.policy.predict(observations, deterministic=True)
    # Pickled as it was before the move: cloudpickle writes a class by its __module__ and name.
    with monkeypatch.context() as patch:
        patch.setattr(TactileExtractor, "__module__", "train.features")
        model.save(tmp_path / "old.zip")
    pickled = _pickled_policy_kwargs(tmp_path / "old.zip")
    assert b"train.features" in pickled and b"agents.tactile_extractor" not in pickled

    agent = LearnedAgent(Workspace(), path=tmp_path / "old.zip")
    with pytest.warns(UntrustedFileWarning):
        actions, _ = agent.predict(observations)
    assert type(agent.policy_.features_extractor) is TactileExtractor and agent.algo_ == "ppo"
    np.testing.assert_array_equal(actions, np.clip(expected, -1.0, 1.0))


def test_policy_files_are_the_files_the_learned_agent_reads(tmp_path):
    shipped = [SHIPPED_POLICY, SHIPPED_POLICY.with_suffix(".json")]
    assert policy_files(None) == shipped and all(path.is_file() for path in shipped)
    assert LearnedAgent(Workspace()).path == SHIPPED_POLICY == FINETUNED_POLICY  # the best learned explorer
    assert SHIPPED_POLICY.parent == REPO / "agents" / "policies"
    for given in ("runs/a/policy.pt", "runs/a/policy.json", Path("runs/a/policy.pt")):
        assert policy_files(given) == [Path("runs/a/policy.pt"), Path("runs/a/policy.json")]
    checkpoint = Path("runs/a/checkpoints/model_512_steps.zip")
    assert policy_files(checkpoint) == [
        checkpoint,
        Path("runs/a/checkpoints/model_512_steps.yml"),
        Path("runs/a/checkpoints/config.yml"),
        Path("runs/a/config.yml"),
    ]
    assert policy_files(checkpoint)[1:] == run_config_files(checkpoint)


def test_the_shipped_policy_files_are_package_data():
    # tomllib is 3.11's, and the package supports 3.10: the one line is read as a Python list.
    section = (REPO / "pyproject.toml").read_text().partition("[tool.setuptools.package-data]")[2]
    line = next(line for line in section.splitlines() if line.startswith("agents = "))
    patterns = ast.literal_eval(line.partition("=")[2].strip())
    for path in SHIPPED_POLICY.parent.iterdir():
        relative = path.relative_to(REPO / "agents").as_posix()
        assert any(fnmatch.fnmatch(relative, pattern) for pattern in patterns), relative


def _run_python(code: str) -> str:
    result = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], cwd=REPO, capture_output=True, text=True, timeout=300
    )
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    return result.stdout


def test_playing_the_shipped_policy_loads_nothing_of_train_or_tactile_bench():
    out = _run_python(
        """
        import sys
        import numpy as np
        import agents
        from tactile_env.observation import observation_space
        from tactile_env.workspace import Workspace

        space = observation_space(Workspace(), 150)
        space.seed(0)
        action, _ = agents.make("learned", Workspace()).predict(space.sample())
        assert action.shape == (2,)
        print(sorted({name.partition(".")[0] for name in sys.modules} & {"train", "tactile_bench", "torch"}))
        """
    )
    assert out.strip() == "['torch']"


def test_agents_import_without_the_train_extra():
    out = _run_python(
        """
        import sys
        sys.modules["torch"] = None  # as if the optional train extra were not installed
        sys.modules["stable_baselines3"] = None
        import agents
        from agents.learned import SHIPPED_POLICY, policy_files
        from tactile_env.workspace import Workspace

        agent = agents.make("learned", Workspace())
        assert policy_files(None) == [SHIPPED_POLICY, SHIPPED_POLICY.with_suffix(".json")]
        try:
            agent.predict({})
        except ImportError as error:
            print("needs", error.name)
        """
    )
    assert out.strip() in ("needs torch", "needs stable_baselines3")
