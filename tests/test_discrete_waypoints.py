"""tactile_env.cells and tactile_env.discrete_waypoints: the cell grid and its channels on known answers,
TactileExploreDiscrete-v0 as Gymnasium's own env tests check envs, masks, MaskablePPO and rl-zoo3."""

import pickle
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, cast

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gymnasium_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import tactile_env
from tactile_env.cells import CHANNEL_HIGH, CHANNEL_LOW, DISTANCE_CAP, CellGrid, cell_channels, cell_channels_space
from tactile_env.discrete_waypoints import DiscreteWaypoints, TactileExploreDiscreteEnv
from tactile_env.workspace import Workspace
from tests.zoo_runs import run_rl_zoo3

REPO = Path(__file__).resolve().parent.parent
ENV_ID = "TactileExploreDiscrete-v0"
WORKSPACE = Workspace()
#: A coarse benchmark scan (42 taps instead of 2173): these tests need the interface, not the score's precision.
FAST: dict[str, Any] = {"object": "arch", "ground_truth_spacing_m": 0.02}


def _discrete(env: gym.Env) -> TactileExploreDiscreteEnv:
    """The discrete env under gym.make's wrappers."""
    unwrapped = env.unwrapped
    assert isinstance(unwrapped, TactileExploreDiscreteEnv)
    return unwrapped


def _no_warnings(check: Callable[..., object], *args: Any, **kwargs: Any) -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check(*args, **kwargs)
    messages = [str(w.message) for w in caught]
    assert messages == [], messages


# -- the cell grid -------------------------------------------------------------------------------


def test_cell_grid_known_centres_and_indices() -> None:
    grid = CellGrid(WORKSPACE, 40)
    assert (grid.factor, grid.size) == (2, 1600)
    spacing_m = np.array([0.130, 0.100]) / 79  # the 80-point query grid's step
    # cell [0, 0] holds query points 0 and 1 along each axis, cell [39, 39] points 78 and 79
    np.testing.assert_allclose(grid.centres_xy_m[0, 0], 0.5 * spacing_m, rtol=1e-12)
    np.testing.assert_allclose(grid.centres_xy_m[39, 39], [0.130, 0.100] - 0.5 * spacing_m, rtol=1e-12)
    np.testing.assert_allclose(grid.centres_xy_m[3, 7], [6.5 * spacing_m[0], 14.5 * spacing_m[1]], rtol=1e-12)
    # the action grid is symmetric about the workspace centre
    np.testing.assert_allclose(grid.centres_action, -grid.centres_action[::-1, ::-1], atol=1e-6)
    assert grid.centres_action.dtype == np.float32
    assert grid.cell_of_index(41) == (1, 1) and grid.cell_of_index(1599) == (39, 39)
    with pytest.raises(ValueError, match=r"cell index must be an integer in \[0, 1599\]"):
        grid.cell_of_index(1600)
    assert isinstance(CellGrid(WORKSPACE, np.int64(20)).n_cells, int)


@pytest.mark.parametrize("n_cells", [2, 5, 16, 40, 80])
def test_every_cell_waypoint_lies_in_its_cell(n_cells: int) -> None:
    grid = CellGrid(WORKSPACE, n_cells)
    a, b = np.meshgrid(np.arange(n_cells), np.arange(n_cells), indexing="ij")
    assert np.array_equal(grid.cell_of_xy_m(grid.centres_xy_m), np.stack([a, b], axis=-1))
    # and between the first and last query points of its block
    xs, ys = WORKSPACE.query_axes_m
    f = grid.factor
    assert np.all(grid.centres_xy_m[..., 0] >= xs[f * a] - 1e-15)
    assert np.all(grid.centres_xy_m[..., 0] <= xs[f * a + f - 1] + 1e-15)
    assert np.all(grid.centres_xy_m[..., 1] >= ys[f * b] - 1e-15)
    assert np.all(grid.centres_xy_m[..., 1] <= ys[f * b + f - 1] + 1e-15)
    # the action is the centre through the workspace's mapping, and maps back onto it
    np.testing.assert_allclose(WORKSPACE.action_to_xy_m(grid.centres_action), grid.centres_xy_m, atol=1e-8)


@pytest.mark.parametrize(
    ("n_cells", "message"),
    [
        (3, r"must divide query_grid_n = 80 \(one of \[2, 4, 5, 8, 10, 16, 20, 40, 80\]\), got 3"),
        (1, r"CellGrid.n_cells must be an integer in \[2, 80\], got 1"),
        (160, r"CellGrid.n_cells must be an integer in \[2, 80\], got 160"),
        (40.0, r"CellGrid.n_cells must be an integer in \[2, 80\], got 40.0"),
        (True, r"CellGrid.n_cells must be an integer in \[2, 80\], got True"),
    ],
)
def test_cell_grid_rejects_bad_sizes(n_cells: Any, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        CellGrid(WORKSPACE, n_cells)


def test_pooling_on_known_grids() -> None:
    grid = CellGrid(WORKSPACE, 40)
    values = np.arange(80 * 80, dtype=float).reshape(80, 80)
    # cell [a, b] holds rows 2a, 2a + 1 and columns 2b, 2b + 1 of the x-major grid
    assert grid.mean_pool(values)[1, 2] == np.mean([164, 165, 244, 245])
    assert grid.max_pool(values)[1, 2] == 245
    assert np.array_equal(grid.mean_pool(grid.upsample(grid.mean_pool(values))), grid.mean_pool(values))


# -- the channels --------------------------------------------------------------------------------


def _maps(sampled_query_points: Sequence[tuple[int, int]] = (), heights: np.ndarray | None = None) -> np.ndarray:
    maps = np.zeros((2, 80, 80), dtype=np.uint8)
    if heights is not None:
        maps[0] = heights
    for i, j in sampled_query_points:
        maps[1, i, j] = 255
    return maps


def test_channels_before_the_first_contact() -> None:
    grid = CellGrid(WORKSPACE, 40)
    channels = cell_channels(_maps(), np.array([1.0], dtype=np.float32), grid)
    assert channels.shape == (6, 40, 40) and channels.dtype == np.float32
    assert np.all(channels[0] == 0.0) and np.all(channels[1] == 0.0)
    assert np.all(channels[2] == DISTANCE_CAP)  # no contact yet: the cap everywhere
    assert np.array_equal(channels[3:5], np.moveaxis(grid.centres_action, -1, 0))
    assert np.all(channels[5] == 0.0)  # nothing of the budget used


def test_channels_on_known_maps() -> None:
    grid = CellGrid(WORKSPACE, 40)
    heights = np.zeros((80, 80), dtype=np.uint8)
    heights[0:2, 0:2] = [[0, 255], [255, 51]]  # cell [0, 0]
    channels = cell_channels(_maps([(10, 21)], heights), 0.25, grid)
    assert channels[0, 0, 0] == np.float32(np.float32(561 / 4) / 255.0)
    assert channels[0, 0, 1] == 0.0
    assert channels[1].sum() == 1.0 and channels[1, 5, 10] == 1.0  # query point (10, 21) is in cell [5, 10]
    assert channels[2, 5, 10] == 0.0
    assert channels[2, 5, 11] == np.float32(1 / 40)
    assert channels[2, 8, 14] == np.float32(5 / 40)  # a 3-4-5 triangle of cells away
    assert channels[2, 39, 39] == np.float32(np.hypot(34, 29) / 40)
    assert np.all(channels[5] == 0.75)  # budget used
    assert np.all(channels >= CHANNEL_LOW[:, None, None]) and np.all(channels <= CHANNEL_HIGH[:, None, None])
    assert cell_channels_space(grid).contains(channels.ravel())
    # on a coarser grid the distances are in its own cells, / its own side
    coarse = cell_channels(_maps([(10, 21)]), 0.25, CellGrid(WORKSPACE, 20))
    assert coarse[1, 2, 5] == 1.0 and coarse[2, 2, 9] == np.float32(4 / 20)


def test_channels_reject_maps_of_another_grid() -> None:
    with pytest.raises(ValueError, match=r"maps must have shape \(2, 80, 80\)"):
        cell_channels(np.zeros((2, 40, 40), dtype=np.uint8), 1.0, CellGrid(WORKSPACE, 40))


# -- the env -------------------------------------------------------------------------------------


def test_registration_is_idempotent_and_takes_the_env_arguments_plus_n_cells() -> None:
    assert ENV_ID in tactile_env.ENV_IDS and ENV_ID in gym.registry
    tactile_env.register_envs()
    env = gym.make(ENV_ID, object="wave", max_contacts=20, contact_noise_m=0.001, n_cells=20)
    unwrapped = _discrete(env)
    assert unwrapped.n_cells == 20 and unwrapped.action_space == gym.spaces.Discrete(400)
    assert unwrapped.base_env.object_spec == "wave" and unwrapped.max_contacts == 20
    assert unwrapped.base_env.contact_noise_m == 0.001
    assert cast(gym.spaces.Dict, unwrapped.observation_space)["cells"].shape == (6 * 400,)
    env.close()
    env.close()  # twice is safe


def test_a_bad_n_cells_fails_at_construction_with_what_is_allowed() -> None:
    with pytest.raises(ValueError, match=r"n_cells must divide query_grid_n = 80"):
        gym.make(ENV_ID, n_cells=3)
    with pytest.raises(ValueError, match=r"n_cells must divide query_grid_n = 60 \(one of \[2, 3, 4,"):
        gym.make(ENV_ID, n_cells=40, workspace=Workspace(query_grid_n=60))


def test_gymnasium_env_checker_passes_without_warnings() -> None:
    # test_env.py checks every id of ENV_IDS with its defaults; this is another grid
    env = gym.make(ENV_ID, max_contacts=12, n_cells=20, **FAST)
    _no_warnings(gymnasium_check_env, env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("form", ["registered", "wrapper"])
def test_stable_baselines3_env_checker_passes_without_warnings(form: str) -> None:
    if form == "registered":
        env = gym.make(ENV_ID, max_contacts=12, n_cells=20, **FAST).unwrapped
    else:
        env = DiscreteWaypoints(gym.make("TactileExplore-v0", max_contacts=12, **FAST), n_cells=20)
    _no_warnings(sb3_check_env, env, warn=True)
    env.close()


def test_an_episode_masks_the_chosen_and_sampled_cells_and_stays_in_the_spaces() -> None:
    max_contacts, n = 12, 40
    env = gym.make(ENV_ID, max_contacts=max_contacts, n_cells=n, **FAST)
    env.action_space.seed(3)
    obs, _ = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    mask = _discrete(env).action_masks()
    assert mask.shape == (n * n,) and mask.dtype == np.bool_ and mask.all()
    chosen = np.zeros((n, n), dtype=bool)
    for step in range(max_contacts):
        action = env.action_space.sample(mask=mask.astype(np.int8))
        obs, reward, terminated, truncated, info = env.step(action)
        assert env.observation_space.contains(obs)
        assert reward == pytest.approx(info["rmse_before_mm"] - info["rmse_mm"])
        a, b = divmod(int(action), n)
        assert info["cell"] == (a, b) and not info["masked_action"]
        # the waypoint tapped is the cell's centre, inside the cell
        assert np.array_equal(_discrete(env).grid.cell_of_xy_m(info["waypoint_m"]), [a, b])
        np.testing.assert_allclose(info["waypoint_m"], _discrete(env).grid.centres_xy_m[a, b], atol=1e-8)
        chosen[a, b] = True
        sampled = obs["cells"].reshape(6, n, n)[1] > 0
        assert sampled.sum() >= 1 and (terminated, truncated) == (False, step == max_contacts - 1)
        mask = _discrete(env).action_masks()
        assert np.array_equal(mask, ~(chosen | sampled).ravel())
        # a contact lands in a cell near its waypoint, and that cell is masked too
        contact_cell = _discrete(env).grid.cell_of_xy_m(info["contact_m"][:2])
        assert not mask[contact_cell[0] * n + contact_cell[1]]
    with pytest.raises(RuntimeError, match="the episode is over"):
        env.step(0)
    obs, _ = env.reset(seed=4)
    assert _discrete(env).action_masks().all()  # a new episode: nothing chosen, nothing sampled
    env.close()


def test_masked_actions_are_allowed_and_flagged_and_a_full_grid_unmasks_every_cell() -> None:
    env = gym.make(ENV_ID, max_contacts=8, n_cells=2, **FAST)
    env.reset(seed=0)
    _, _, _, _, info = env.step(0)
    assert not info["masked_action"] and not _discrete(env).action_masks()[0]
    _, _, _, _, info = env.step(0)  # the same cell again: tapped, and said to be masked
    assert info["masked_action"] and info["cell"] == (0, 0)
    for action in (1, 2, 3):
        env.step(action)
    # every one of the 4 cells is chosen: none is masked rather than all
    assert _discrete(env).action_masks().all()
    _, _, _, _, info = env.step(2)
    assert not info["masked_action"]
    env.close()


@pytest.mark.parametrize("action", [-1, 1600, 3.0, np.float32(3), True, "3", np.array([3]), np.array(3.0), None])
def test_invalid_actions_raise_a_clear_error(action: Any) -> None:
    env = gym.make(ENV_ID, max_contacts=4, **FAST)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"divmod\(k, 40\)\) must be an integer in \[0, 1599\], got "):
        env.step(action)
    env.close()


def test_integer_kinds_of_actions_are_taken() -> None:
    env = gym.make(ENV_ID, max_contacts=4, **FAST)
    env.reset(seed=0)
    for action, cell in ((41, (1, 1)), (np.int64(42), (1, 2)), (np.array(43, dtype=np.int32), (1, 3))):
        assert env.step(action)[4]["cell"] == cell
    env.close()


def _rollout(env: gym.Env, seed: int, n_steps: int) -> list[tuple[Any, ...]]:
    observation, info = env.reset(seed=seed)
    env.action_space.seed(seed)
    trace: list[tuple[Any, ...]] = [(observation, info, _discrete(env).action_masks())]
    for _ in range(n_steps):
        action = env.action_space.sample(mask=trace[-1][-1].astype(np.int8))
        trace.append((*env.step(action), _discrete(env).action_masks()))
    return trace


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return np.array_equal(np.asarray(a), np.asarray(b))


def test_same_seed_same_rollout_step_by_step_with_noise_on() -> None:
    kwargs = {"max_contacts": 10, "contact_noise_m": 0.0005, "taxel_noise": 2.0, "n_cells": 20, **FAST}
    first, second = gym.make(ENV_ID, **kwargs), gym.make(ENV_ID, **kwargs)
    assert _same(_rollout(first, 5, 10), _rollout(second, 5, 10))
    assert not _same(_rollout(first, 5, 10), _rollout(second, 6, 10))
    first.close()
    second.close()


def test_a_pickled_env_is_rebuilt_with_its_grid() -> None:
    env = _discrete(gym.make(ENV_ID, max_contacts=5, n_cells=16, **FAST))
    copy = pickle.loads(pickle.dumps(env))
    assert copy.n_cells == 16 and copy.base_env is not env.base_env
    first, second = env.reset(seed=1)[0], copy.reset(seed=1)[0]
    assert _same(first, second)
    env.close()
    copy.close()


def test_the_wrapper_refuses_what_it_cannot_wrap() -> None:
    base = gym.make("TactileExplore-v0", max_contacts=4)
    with pytest.raises(TypeError, match="wrapped twice"):
        DiscreteWaypoints(cast(Any, DiscreteWaypoints(base)))
    with pytest.raises(TypeError, match=r"needs a TactileExplore env"):
        DiscreteWaypoints(gym.make("CartPole-v1"))
    base.close()


# -- MaskablePPO and rl-zoo3 ---------------------------------------------------------------------


def test_maskable_ppo_learns_with_the_multi_input_policy_and_picks_no_masked_cell() -> None:
    sb3_contrib = pytest.importorskip("sb3_contrib", reason="sb3-contrib (the train extra) is not installed")
    env = gym.make(ENV_ID, max_contacts=8, n_cells=20, **FAST)
    model = sb3_contrib.MaskablePPO("MultiInputPolicy", env, n_steps=16, batch_size=16, n_epochs=1, seed=0)
    model.learn(32)
    assert model.num_timesteps == 32
    obs, _ = env.reset(seed=0)
    for _ in range(8):
        action, _ = model.predict(obs, action_masks=_discrete(env).action_masks(), deterministic=True)
        obs, _, _, _, info = env.step(action)
        assert not info["masked_action"]
    env.close()


@pytest.mark.slow
def test_rl_zoo3_trains_maskable_ppo_with_the_shipped_hyperparameters(tmp_path: Path) -> None:
    sb3_contrib = pytest.importorskip("sb3_contrib", reason="sb3-contrib (the train extra) is not installed")
    saved = run_rl_zoo3("ppo_mask", ENV_ID, timesteps=64, n_steps=32, out=tmp_path)  # through train.zoo
    assert sb3_contrib.MaskablePPO.load(saved).num_timesteps >= 64
