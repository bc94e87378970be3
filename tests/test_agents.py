"""The agents without a simulator: synthetic surfaces fed through the observation layout."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import DummyVecEnv

import agents
from agents.baselines import coverage_gap_m, raster_shape
from agents.gp import HoldoutCV, KernelEigen, holdout_splits, rbf_kernel, squared_loss
from agents.gpc import (
    abs_score_confidence,
    band_labels,
    class_band_count,
    margin_confidence,
    scheduled_band_count,
)
from tactile_env.observation import build_observation, decode_contacts, observation_space
from tactile_env.workspace import Workspace

WORKSPACE = Workspace()
MAX_CONTACTS = 150
BOX_M = (0.04, 0.09, 0.03, 0.07)  # x0, x1, y0, y1 of a box standing on the table
BOX_HEIGHT_M = 0.03
ACTION_SPACE = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
# The oracle needs an env and the learned agent a model: their contracts are tested in
# test_oracle.py and test_train.py.
AGENT_SPECS = [(name, None) for name in agents.AGENT_NAMES if name not in ("oracle", "learned")] + [
    ("gpc", "authors_code")
]


def box_height_m(xy_m: np.ndarray) -> float:
    x0, x1, y0, y1 = BOX_M
    return BOX_HEIGHT_M if x0 <= xy_m[0] <= x1 and y0 <= xy_m[1] <= y1 else 0.0


def distance_to_box_edge_m(xy_m: np.ndarray) -> float:
    x0, x1, y0, y1 = BOX_M
    dx, dy = max(x0 - xy_m[0], 0.0, xy_m[0] - x1), max(y0 - xy_m[1], 0.0, xy_m[1] - y1)
    if dx > 0.0 or dy > 0.0:
        return float(np.hypot(dx, dy))
    return float(min(xy_m[0] - x0, x1 - xy_m[0], xy_m[1] - y0, y1 - xy_m[1]))


def observation(contacts_m: np.ndarray, max_contacts: int = MAX_CONTACTS) -> dict[str, np.ndarray]:
    return build_observation(contacts_m, WORKSPACE, max_contacts)


def explore_box(agent: agents.Agent, n_contacts: int) -> tuple[np.ndarray, np.ndarray]:
    """Actions (n, 2) and contacts (n, 3) [m] of an episode on the box; the agent is reset first."""
    agent.reset()
    actions, contacts = [], []
    for _ in range(n_contacts):
        action, state = agent.predict(observation(np.array(contacts)))
        assert state is None
        xy_m = WORKSPACE.action_to_xy_m(action)
        actions.append(action)
        contacts.append([xy_m[0], xy_m[1], box_height_m(xy_m)])
    return np.array(actions), np.array(contacts)


def make(name: str, preset: str | None, **params: object) -> agents.Agent:
    return agents.make(name, WORKSPACE, preset=preset, **params)


@pytest.mark.parametrize(("name", "preset"), AGENT_SPECS)
def test_actions_are_float32_in_the_action_space(name: str, preset: str | None) -> None:
    agent = make(name, preset, seed=1)
    actions, _ = explore_box(agent, 25)
    for action in actions:
        assert action.dtype == np.float32 and action.shape == (2,)
        assert ACTION_SPACE.contains(action)


# gpc:authors_code fits 316 prior sites and takes about 20 s here: slow (gpc itself stays in the default run).
@pytest.mark.parametrize(
    ("name", "preset"),
    [pytest.param(*spec, marks=pytest.mark.slow) if spec[1] else spec for spec in AGENT_SPECS],
)
def test_same_seed_same_actions_and_reset_replays_them(name: str, preset: str | None) -> None:
    agent = make(name, preset, seed=7)
    first, _ = explore_box(agent, 25)
    np.testing.assert_array_equal(explore_box(make(name, preset, seed=7), 25)[0], first)
    np.testing.assert_array_equal(explore_box(agent, 25)[0], first)  # explore_box resets
    if name != "grid":  # the raster scan has no randomness
        assert not np.array_equal(explore_box(make(name, preset, seed=8), 25)[0], first)


@pytest.mark.parametrize(("name", "preset"), AGENT_SPECS)
def test_batched_predict_acts_per_environment(name: str, preset: str | None) -> None:
    rng = np.random.default_rng(0)
    contact_sets = [np.zeros((0, 3)), rng.uniform(0.0, 0.06, (1, 3)), rng.uniform(0.0, 0.06, (12, 3))]
    singles = [observation(contacts) for contacts in contact_sets]
    batch = {key: np.stack([obs[key] for obs in singles]) for key in singles[0]}
    actions, state = make(name, preset, seed=3).predict(batch, episode_start=np.ones(3, dtype=bool))
    assert state is None and actions.shape == (3, 2) and actions.dtype == np.float32
    assert np.all(np.abs(actions) <= 1.0)
    np.testing.assert_array_equal(actions[0], make(name, preset, seed=3).predict(singles[0])[0])
    np.testing.assert_array_equal(actions[2], make(name, preset, seed=3).predict(batch)[0][2])


def test_episode_start_restarts_that_environment_only() -> None:
    agent = make("random", None, seed=5)
    batch = {key: np.stack([value, value]) for key, value in observation(np.zeros((0, 3))).items()}
    first, _ = agent.predict(batch, episode_start=np.array([True, True]))
    again, _ = agent.predict(batch, episode_start=np.array([True, False]))
    np.testing.assert_array_equal(again[0], first[0])
    assert not np.array_equal(again[1], first[1])


def test_class_band_schedule_of_the_paper() -> None:
    counts = {n: class_band_count(n) for n in (0, 2, 20, 21, 30, 31, 40, 41, 150)}
    assert counts == {0: 2, 2: 2, 20: 2, 21: 4, 30: 4, 31: 6, 40: 6, 41: 8, 150: 28}


def test_scheduled_band_count_reads_the_table_row_by_row() -> None:
    schedule = ((15, 1), (30, 3), (45, 6))
    counts = {n: scheduled_band_count(n, schedule) for n in (0, 14, 15, 29, 30, 44, 45, 500)}
    assert counts == {0: 1, 14: 1, 15: 3, 29: 3, 30: 6, 44: 6, 45: 6, 500: 6}


def test_band_labels_split_the_height_range_evenly() -> None:
    np.testing.assert_array_equal(band_labels(np.array([0.0, 1.0, 2.0, 3.0, 4.0]), 4), [0, 1, 2, 3, 3])
    np.testing.assert_array_equal(band_labels(np.array([4.0, 0.0, 1.9, 2.0]), 2), [1, 0, 0, 1])
    np.testing.assert_array_equal(band_labels(np.array([0.03, 0.03, 0.03]), 4), [0, 0, 0])
    np.testing.assert_array_equal(band_labels(np.array([0.0, 0.03]), 1), [0, 0])


def test_confidences_are_lowest_on_class_boundaries() -> None:
    scores = np.array([[1.0, -1.0], [0.0, 0.0], [0.5, -0.5], [-0.2, 0.2]])  # two classes: f_1 = -f_0
    np.testing.assert_allclose(margin_confidence(scores), [1.0, 0.0, 0.5, 0.2])
    np.testing.assert_allclose(abs_score_confidence(scores), [1.0, 0.0, 0.5, 0.2])
    three = np.array([[1.0, -1.0, -1.0], [0.4, 0.4, -1.0], [-1.0, 0.2, -0.6]])
    np.testing.assert_allclose(margin_confidence(three), [1.0, 0.0, 0.4])  # margins 2, 0, 0.8


def test_gpc_samples_the_box_edges_far_more_than_random() -> None:
    """The paper's Fig. 3 situation: once object and table are told apart, contacts go to the edges."""

    def near_edge_share(name: str, seed: int) -> float:
        _, contacts = explore_box(make(name, None, seed=seed), 40)
        return np.mean([distance_to_box_edge_m(c[:2]) <= 0.010 for c in contacts[2:]])  # contacts 3..40

    gpc = [near_edge_share("gpc", seed) for seed in range(3)]
    random = [near_edge_share("random", seed) for seed in range(3)]
    assert min(gpc) > 0.5, gpc
    assert np.mean(gpc) > np.mean(random) + 0.25, (gpc, random)


def test_gpc_exposes_its_maps_and_classes() -> None:
    agent = make("gpc", None, seed=0)
    explore_box(agent, 30)
    n = WORKSPACE.query_grid_n
    assert set(agent.last_maps_) == {"score", "confidence", "exploration", "variance", "labels"}
    assert all(values.shape == (n, n) for values in agent.last_maps_.values())
    assert agent.last_scores_ is agent.last_maps_["score"]
    assert len(agent.classes_) == 2 and agent.classifier_ is not None
    # the box top is labelled as the upper class, the table beside it as the lower one
    labels = agent.last_maps_["labels"]
    inside = WORKSPACE.query_xy_m[labels.ravel() == agent.classes_[1]]
    assert np.mean([box_height_m(xy) > 0 for xy in inside]) > 0.8


def test_gpr_picks_the_point_of_largest_variance() -> None:
    rng = np.random.default_rng(4)
    xy_m = rng.uniform(WORKSPACE.low_xy_m, WORKSPACE.high_xy_m, (12, 2))
    contacts = np.column_stack([xy_m, [box_height_m(p) for p in xy_m]])
    obs = observation(contacts)
    agent = make("gpr", None, seed=0)
    action, _ = agent.predict(obs)
    # the same GP, eqs. (1)-(3), by scikit-learn with the agent's hyperparameters held fixed
    gp = agent.gp_
    kernel = ConstantKernel(gp.signal_variance, "fixed") * RBF(gp.length_scale_m, "fixed")
    reference = GaussianProcessRegressor(kernel, alpha=gp.noise_variance, optimizer=None)
    decoded = decode_contacts(obs, WORKSPACE)
    # the GP's data: the border prior's table-height sites, then the contacts
    n_prior = len(gp.eigen.x_m) - len(decoded)
    np.testing.assert_array_equal(gp.eigen.x_m[n_prior:], decoded[:, :2])
    heights = np.concatenate([np.zeros(n_prior), decoded[:, 2]])
    mean, std = reference.fit(gp.eigen.x_m, heights).predict(WORKSPACE.query_xy_m, return_std=True)
    variance = std**2
    n = WORKSPACE.query_grid_n
    np.testing.assert_allclose(
        agent.last_maps_["variance"].ravel(), variance, rtol=1e-6, atol=1e-9 * gp.signal_variance
    )
    np.testing.assert_allclose(agent.last_maps_["mean"], mean.reshape(n, n), atol=1e-9)
    distances = np.linalg.norm(WORKSPACE.query_xy_m - WORKSPACE.action_to_xy_m(action), axis=1)
    chosen = int(np.argmin(distances))
    assert distances[chosen] < 1e-6  # a query-grid point (up to float32 rounding of the action)
    assert variance[chosen] >= np.max(variance) * (1 - 1e-9)


def test_holdout_predictions_equal_refitting_without_the_held_out_points() -> None:
    rng = np.random.default_rng(2)
    x_m, y = rng.uniform(0.0, 0.1, (30, 2)), rng.normal(size=(30, 3))
    ratios = np.array([1e-4, 1e-2, 1.0])
    val = np.stack(holdout_splits(30, 3, 0.2, rng))
    predictions = KernelEigen.of(x_m, 0.02).holdout_predictions(y, ratios, val)
    for s, held_out in enumerate(val):
        train = np.setdiff1d(np.arange(30), held_out)
        for r, ratio in enumerate(ratios):
            gram = rbf_kernel(x_m[train], x_m[train], 0.02) + ratio * np.eye(len(train))
            refit = rbf_kernel(x_m[held_out], x_m[train], 0.02) @ np.linalg.solve(gram, y[train])
            np.testing.assert_allclose(predictions[s, r], refit, atol=1e-8)


def test_model_selection_finds_the_length_scale_of_a_smooth_surface() -> None:
    rng = np.random.default_rng(3)
    x_m = rng.uniform(WORKSPACE.low_xy_m, WORKSPACE.high_xy_m, (80, 2))
    z_m = 0.02 * np.sin(x_m[:, :1] / 0.02) * np.cos(x_m[:, 1:] / 0.02)
    [(eigen, _)] = HoldoutCV().select(x_m, [z_m], [squared_loss], rng)
    assert 0.005 < eigen.length_scale_m < 0.05


def test_grid_covers_the_workspace_evenly() -> None:
    agent = make("grid", None)
    assert raster_shape(WORKSPACE, 150) == (15, 10)
    waypoints = np.array([WORKSPACE.action_to_xy_m(a) for a in explore_box(agent, 150)[0]])
    assert len(np.unique(np.round(waypoints, 9), axis=0)) == 150
    cell = np.array([WORKSPACE.size_x_m / 15, WORKSPACE.size_y_m / 10])
    assert coverage_gap_m(WORKSPACE, waypoints) <= 0.5 * np.hypot(*cell) + 1e-6  # half a cell diagonal
    steps = np.linalg.norm(np.diff(waypoints, axis=0), axis=1)
    assert np.all(steps <= cell.max() + 1e-9)  # boustrophedon: each waypoint next to the last
    assert (
        coverage_gap_m(WORKSPACE, WORKSPACE.action_to_xy_m(explore_box(make("random", None, seed=0), 150)[0])) > 0.012
    )


def test_registry_names_and_errors() -> None:
    assert tuple(agents.AGENTS) == agents.AGENT_NAMES and {"random", "grid", "gpr", "gpc"} <= set(agents.AGENTS)
    with pytest.raises(ValueError, match=r"unknown agent 'nope'.*random.*gpc"):
        agents.make("nope", WORKSPACE)
    with pytest.raises(TypeError, match=r"bogus.*allowed:.*alpha"):
        agents.make("gpc", WORKSPACE, bogus=1)
    with pytest.raises(ValueError, match="alpha"):
        agents.make("gpc", WORKSPACE, alpha=2.0)
    with pytest.raises(ValueError, match="n_contacts"):
        agents.make("grid", WORKSPACE, n_contacts=0)
    with pytest.raises(ValueError, match="noise_ratios"):
        HoldoutCV(noise_ratios=(0.0,))
    with pytest.raises(ValueError, match=r"preset 'nope'.*authors_code"):
        agents.make("gpc", WORKSPACE, preset="nope")
    with pytest.raises(TypeError, match="Workspace"):
        agents.make("random", object())


def test_presets_give_way_to_explicit_parameters() -> None:
    assert agents.make("gpc", WORKSPACE).alpha == 0.3
    authors = agents.make("gpc", WORKSPACE, preset="authors_code")
    assert (authors.alpha, authors.confidence, authors.n_classes(20)) == (0.025, "authors", 2)
    tuned = agents.make("gpc", WORKSPACE, preset="authors_code", alpha=0.1)
    assert (tuned.alpha, tuned.n_classes(40)) == (0.1, 4)


class BoxEnv(gym.Env):
    """A stand-in for TactileExplore-v0: the box surface, no physics."""

    def __init__(self, max_contacts: int = 6) -> None:
        self.workspace = WORKSPACE
        self.max_contacts = max_contacts
        self.observation_space = observation_space(WORKSPACE, max_contacts)
        self.action_space = ACTION_SPACE

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        super().reset(seed=seed)
        self.contacts: list[list[float]] = []
        return observation(np.array(self.contacts), self.max_contacts), {}

    def step(self, action: np.ndarray) -> tuple[dict, float, bool, bool, dict]:
        assert self.action_space.contains(action)
        xy_m = WORKSPACE.action_to_xy_m(action)
        self.contacts.append([xy_m[0], xy_m[1], box_height_m(xy_m)])
        done = len(self.contacts) == self.max_contacts
        return observation(np.array(self.contacts), self.max_contacts), float(box_height_m(xy_m) > 0), done, False, {}


@pytest.mark.parametrize("name", ["random", "gpc"])
def test_agents_run_in_sb3_evaluate_policy(name: str) -> None:
    env = BoxEnv()
    agent = agents.make(name, env, seed=0)  # built from the env: its .unwrapped.workspace
    assert agent.workspace is WORKSPACE
    rewards, lengths = evaluate_policy(
        agent, DummyVecEnv([BoxEnv, BoxEnv]), n_eval_episodes=4, return_episode_rewards=True, warn=False
    )
    assert lengths == [6, 6, 6, 6] and len(rewards) == 4


def test_grid_lays_its_lattice_out_for_the_episode_budget() -> None:
    agent = make("grid", None)
    agent.reset()
    budget = 50
    contacts: list[list[float]] = []
    for _ in range(budget):
        action, _ = agent.predict(observation(np.array(contacts).reshape(-1, 3), max_contacts=budget))
        xy_m = WORKSPACE.action_to_xy_m(action)
        contacts.append([xy_m[0], xy_m[1], 0.0])
    waypoints = np.array(contacts)[:, :2]
    nx, ny = raster_shape(WORKSPACE, budget)
    assert nx * ny >= budget
    # The whole workspace is covered within the budget: no gap wider than about one lattice cell.
    assert coverage_gap_m(WORKSPACE, waypoints) <= np.hypot(WORKSPACE.size_x_m / nx, WORKSPACE.size_y_m / ny)
