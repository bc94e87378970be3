"""agents.acquisition and the learned agent's two kinds: model files (round trip, tampering refused),
the decision (no cell twice, actions in [-1, 1]), the input channels, and learned:PATH for both kinds."""

import hashlib
import io
import json
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

import agents
from agents import policy_file
from agents.acquisition import (
    FORMAT,
    MAX_MODEL_BYTES,
    AcquisitionAgent,
    AcquisitionNet,
    acquisition_channels,
    best_cell,
    load_model,
    n_parameters,
    save_model,
)
from agents.learned import (
    DISTILLED_POLICY,
    FINETUNED_POLICY,
    KIND_OF_FORMAT,
    PPO_POLICY,
    LearnedAgent,
    UntrustedFileWarning,
    policy_files,
    policy_kind,
)
from tactile_env.cells import CellGrid, cell_channels
from tactile_env.env import TactileExploreEnv
from tactile_env.objects import expand_object_specs
from tactile_env.observation import build_observation
from tactile_env.workspace import Workspace
from train.distill.config import train_family_shape

WORKSPACE = Workspace()
GRID = CellGrid(WORKSPACE, 40)
#: A coarse benchmark scan: these tests need the interface, not the score's precision.
FAST = {"object": "arch", "ground_truth_spacing_m": 0.02}


@pytest.fixture(scope="module")
def model_path(tmp_path_factory) -> Path:
    """A small untrained explorer (width 4), as training writes one."""
    torch.manual_seed(0)
    net = AcquisitionNet(width=4, dilations=(2,))
    path = tmp_path_factory.mktemp("model") / "explorer.pt"
    return save_model(net, GRID, path, distance_scale_cells=4.0, n_random_initial=1, training={"round": 0})


def _copy(model_path: Path, tmp_path: Path) -> Path:
    target = tmp_path / "copy.pt"
    shutil.copy(model_path, target)
    shutil.copy(model_path.with_suffix(".json"), target.with_suffix(".json"))
    return target


def _rewrite_json(path: Path, **changes) -> None:
    description = json.loads(path.with_suffix(".json").read_text())
    description.update(changes)
    path.with_suffix(".json").write_text(json.dumps(description))


def _replace_weights(path: Path, payload: bytes) -> None:
    """New weights with a matching digest and size: only the checks after the digest can refuse them."""
    path.write_bytes(payload)
    _rewrite_json(path, weights_sha256=hashlib.sha256(payload).hexdigest(), weights_bytes=len(payload))


def _observation(n_contacts: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    contacts = np.column_stack(
        [rng.uniform(WORKSPACE.low_xy_m, WORKSPACE.high_xy_m, (n_contacts, 2)), np.zeros(n_contacts)]
    )
    return build_observation(contacts, WORKSPACE, 150)


def test_a_model_file_reads_back_as_the_net_it_was_written_from(model_path):
    loaded = load_model(model_path)
    torch.manual_seed(0)
    reference = AcquisitionNet(width=4, dilations=(2,))
    for name, tensor in reference.state_dict().items():
        assert torch.equal(loaded.net.state_dict()[name], tensor)
    assert (loaded.n_cells, loaded.distance_scale_cells, loaded.n_random_initial, loaded.query_grid_n) == (
        40,
        4.0,
        1,
        80,
    )
    assert loaded.description["format"] == FORMAT and loaded.description["training"] == {"round": 0}
    assert not loaded.net.training
    x = torch.from_numpy(acquisition_channels(_observation(5)["maps"], 0.5, GRID, 4.0))[None]
    with torch.inference_mode():  # channels-last weights: the same sums in another order
        torch.testing.assert_close(loaded.net(x), reference.eval()(x), rtol=1e-5, atol=1e-6)


def test_the_default_net_fits_the_size_limit(tmp_path):
    net = AcquisitionNet()
    assert n_parameters(net) == 72_561
    path = save_model(net, GRID, tmp_path / "default.pt", distance_scale_cells=4.0, n_random_initial=1)
    assert path.stat().st_size <= MAX_MODEL_BYTES
    with pytest.raises(ValueError, match="more than"):
        save_model(AcquisitionNet(width=96), GRID, tmp_path / "wide.pt", distance_scale_cells=4.0, n_random_initial=1)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"format": "tactile-explore-policy"}, "expected format"),
        ({"format_version": 2}, "expected format"),
        ({"surprise": 1}, "unknown field"),
        ({"architecture": {"in_channels": 6, "width": 8, "dilations": [2]}}, "do not name|must be a"),
        ({"architecture": {"in_channels": 6, "width": 4, "dilations": [2], "code": "os.system"}}, "exactly"),
        ({"architecture": {"in_channels": 6, "width": 10_000, "dilations": [2]}}, "width"),
        ({"n_cells": 41}, "multiple of 4"),
        ({"distance_scale_cells": float("nan")}, "distance_scale_cells"),
        ({"weights_sha256": "0" * 64}, "does not match"),
        ({"weights_bytes": MAX_MODEL_BYTES + 1}, "weights_bytes"),
    ],
)
def test_a_tampered_description_is_refused_with_its_name(model_path, tmp_path, change, message):
    path = _copy(model_path, tmp_path)
    _rewrite_json(path, **change)
    with pytest.raises(ValueError, match=message) as error:
        load_model(path)
    assert "copy" in str(error.value)


def test_tampered_weights_are_refused(model_path, tmp_path):
    path = _copy(model_path, tmp_path)
    payload = bytearray(path.read_bytes())
    payload[len(payload) // 2] ^= 0xFF
    path.write_bytes(bytes(payload))
    with pytest.raises(ValueError, match="does not match"):
        load_model(path)
    state = load_model(model_path).net.state_dict()
    state["head.bias"] = torch.tensor([float("nan")])
    buffer = io.BytesIO()
    torch.save(state, buffer)
    _replace_weights(path, buffer.getvalue())
    with pytest.raises(ValueError, match="non-finite"):
        load_model(path)
    state = load_model(model_path).net.state_dict()
    state["head.bias"] = state["head.bias"].double()
    buffer = io.BytesIO()
    torch.save(state, buffer)
    _replace_weights(path, buffer.getvalue())
    with pytest.raises(ValueError, match="float32"):
        load_model(path)
    with pytest.raises(FileNotFoundError, match="no weights file"):
        path.unlink()
        load_model(path)


class _Payload:
    """Unpickling this would write a file: a model that runs code."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.write_text, (self.marker, "ran"))


def test_weights_that_would_run_code_are_refused_unrun(model_path, tmp_path):
    path = _copy(model_path, tmp_path)
    marker = tmp_path / "marker"
    buffer = io.BytesIO()
    torch.save({"head.bias": _Payload(marker)}, buffer)
    _replace_weights(path, buffer.getvalue())
    with pytest.raises(ValueError, match="weights-only"):
        load_model(path)
    assert not marker.exists()


def test_the_decision_never_repeats_a_cell_and_acts_in_the_workspace(model_path):
    env = TactileExploreEnv(max_contacts=150, **FAST)
    agent = AcquisitionAgent(env, seed=3, path=model_path)
    observation, _ = env.reset(seed=0)
    agent.reset()
    cells = []
    for _ in range(150):
        action, _ = agent.predict(observation)
        assert action.shape == (2,) and action.dtype == np.float32
        assert np.all(np.abs(action) <= 1.0)
        cells.append(tuple(GRID.cell_of_xy_m(env.action_to_xy_m(action))))
        observation, _, _, _, _ = env.step(action)
    assert len(set(cells)) == 150
    assert agent.last_scores_.shape == (80, 80)
    # a new episode forgets the cells chosen: the same seed replays the same first cells
    observation, _ = env.reset(seed=0)
    agent.reset()
    replay = []
    for _ in range(3):
        action, _ = agent.predict(observation)
        replay.append(tuple(GRID.cell_of_xy_m(env.action_to_xy_m(action))))
        observation, _, _, _, _ = env.step(action)
    assert replay == cells[:3]
    env.close()


def test_the_first_cell_comes_from_the_seed_and_a_batch_has_a_slot_per_env(model_path):
    first = [AcquisitionAgent(WORKSPACE, seed=s, path=model_path).predict(_observation(0))[0] for s in (5, 5, 6)]
    np.testing.assert_array_equal(first[0], first[1])
    assert not np.array_equal(first[0], first[2])
    agent = AcquisitionAgent(WORKSPACE, seed=5, path=model_path)
    single = agent.predict(_observation(7))[0]
    batch = {key: np.stack([value, value]) for key, value in _observation(7).items()}
    actions, _ = AcquisitionAgent(WORKSPACE, seed=5, path=model_path).predict(batch)
    assert actions.shape == (2, 2)
    np.testing.assert_array_equal(actions[0], single)
    np.testing.assert_array_equal(actions[1], single)  # the slots are separate episodes


def test_best_cell_skips_excluded_cells_and_ignores_the_exclusion_when_all_are():
    scores = np.arange(16.0).reshape(4, 4)
    excluded = np.zeros((4, 4), bool)
    excluded[3, 3] = True
    assert best_cell(scores, excluded) == (3, 2)
    assert best_cell(scores, np.ones((4, 4), bool)) == (3, 3)


def test_the_input_channels_are_the_cell_channels_but_for_the_distance_scale():
    obs = _observation(30)
    same = acquisition_channels(obs["maps"], obs["budget_left"], GRID, 40.0)
    np.testing.assert_array_equal(same, cell_channels(obs["maps"], obs["budget_left"], GRID))
    scaled = acquisition_channels(obs["maps"], obs["budget_left"], GRID, 4.0)
    np.testing.assert_array_equal(np.delete(scaled, 2, axis=0), np.delete(same, 2, axis=0))
    np.testing.assert_allclose(scaled[2], np.minimum(same[2] * 10.0, 2.0), rtol=1e-6)
    before = acquisition_channels(_observation(0)["maps"], 1.0, GRID, 4.0)
    assert np.all(before[2] == 2.0)


def test_learned_path_loads_a_distilled_explorer_and_both_sb3_kinds(model_path):
    env = TactileExploreEnv(max_contacts=150, **FAST)
    observation, _ = env.reset(seed=0)
    distilled = agents.AgentSpec.parse(f"learned:{model_path}").make(env, seed=3)
    action, _ = distilled.predict(observation)
    assert distilled.algo_ == "distill" and distilled.max_contacts_ is None
    np.testing.assert_array_equal(action, AcquisitionAgent(env, seed=3, path=model_path).predict(observation)[0])
    for path in (PPO_POLICY, PPO_POLICY.with_suffix(".zip")):
        agent = agents.AgentSpec.parse(f"learned:{path}").make(env, seed=0)
        with pytest.warns(UntrustedFileWarning) if path.suffix == ".zip" else warnings.catch_warnings():
            if path.suffix == ".pt":
                warnings.simplefilter("error")  # the weights-only file loads without a warning
            action, _ = agent.predict(observation)
        assert agent.algo_ == "ppo" and action.shape == (2,)
    env.close()
    assert policy_kind(model_path) == policy_kind(model_path.with_suffix(".json")) == "distilled"
    assert policy_kind(PPO_POLICY) == "sb3_policy" and policy_kind(PPO_POLICY.with_suffix(".zip")) == "sb3_zip"
    assert policy_files(model_path) == [model_path, model_path.with_suffix(".json")]
    assert policy_files(PPO_POLICY) == [PPO_POLICY, PPO_POLICY.with_suffix(".json")]
    # learned.py names the formats without importing torch: they must be the loaders' own
    assert KIND_OF_FORMAT == {FORMAT: "distilled", policy_file.FORMAT: "sb3_policy"}


def test_a_file_of_no_known_kind_is_refused(model_path, tmp_path):
    path = _copy(model_path, tmp_path)
    _rewrite_json(path, format="something-else")
    with pytest.raises(ValueError, match="format must be one of"):
        LearnedAgent(WORKSPACE, path=path).predict(_observation(1))
    with pytest.raises(FileNotFoundError, match=r"copy\.json"):
        path.with_suffix(".json").unlink()
        policy_kind(path)
    with pytest.raises(ValueError, match="query grid"):
        AcquisitionAgent(Workspace(query_grid_n=40), path=model_path).load()


@pytest.mark.parametrize("path", [DISTILLED_POLICY, FINETUNED_POLICY], ids=["distilled", "finetuned"])
def test_the_explorers_in_the_package_are_weights_only_small_and_trained_on_the_train_family(path):
    model = load_model(path)  # every field and the digest checked
    assert path.stat().st_size <= MAX_MODEL_BYTES
    assert policy_kind(path) == "distilled"
    training = model.description["training"]
    config = training["config"]
    pool = set(expand_object_specs(config["objects"]))
    assert all(train_family_shape(spec) is not None for spec in pool)
    assert not set(config["validation_objects"]) & pool
    if "finetune" in training:  # fine-tuned on train-family shapes too, none of them a validation shape
        finetune_pool = set(expand_object_specs(training["finetune"]["objects"]))
        assert all(train_family_shape(spec) is not None for spec in finetune_pool)
        assert not set(config["validation_objects"]) & finetune_pool
    action, _ = LearnedAgent(WORKSPACE, path=path, seed=0).predict(_observation(20))
    assert action.shape == (2,) and np.all(np.abs(action) <= 1.0)
