"""TactileExplore-v0 as Gymnasium's own env tests check envs: checkers, determinism, spaces, close."""

import copy
import gc
import os
import pickle
import subprocess
import sys
import textwrap
import warnings

import gymnasium as gym
import numpy as np
import pybullet
import pytest
import trimesh

import tactile_env
from tactile_env import env as env_module
from tactile_env import object_source
from tactile_env.env import MAX_CONTACTS_LIMIT, TactileExploreEnv
from tactile_env.finger import FingerConfig
from tactile_env.objects import OBJECT_NAMES
from tactile_env.sim import MESH_DIR_PREFIX, MESHES_PER_SERVER


def _no_warnings(check, *args, **kwargs):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check(*args, **kwargs)
    messages = [str(w.message) for w in caught]
    assert messages == [], messages


@pytest.mark.parametrize("env_id", tactile_env.ENV_IDS)
def test_gymnasium_env_checker_passes_without_warnings(env_id):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id, max_contacts=12)
    _no_warnings(check_env, env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", tactile_env.ENV_IDS)
def test_stable_baselines3_env_checker_passes_without_warnings(env_id):
    from stable_baselines3.common.env_checker import check_env

    env = gym.make(env_id, max_contacts=12)
    _no_warnings(check_env, env.unwrapped, warn=True)
    env.close()


def test_registration_is_idempotent_and_make_takes_the_documented_arguments():
    tactile_env.register_envs()
    env = gym.make("TactileExplore-v0", object="arch", max_contacts=150)
    assert env.unwrapped.max_contacts == 150
    assert env.unwrapped.object_spec == "arch"
    env.close()


def _rollout(env, seed, n_steps, actions_seed=0):
    observation, info = env.reset(seed=seed)
    trace = [(observation, info)]
    actions = np.random.default_rng(actions_seed).uniform(-1.0, 1.0, size=(n_steps, 2)).astype(np.float32)
    for action in actions:
        trace.append(env.step(action))
    return trace


def _same(a, b):
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return np.array_equal(np.asarray(a), np.asarray(b))


def test_same_seed_same_rollout_step_by_step_with_noise_on():
    kwargs = {"max_contacts": 15, "contact_noise_m": 0.0005, "taxel_noise": 2.0}
    first, second = gym.make("TactileExplore-v0", **kwargs), gym.make("TactileExplore-v0", **kwargs)
    for step_a, step_b in zip(_rollout(first, 7, 15), _rollout(second, 7, 15), strict=True):
        assert _same(step_a, step_b)
    other = _rollout(first, 8, 15)
    again = _rollout(second, 7, 15)
    assert not _same(other[-1][4]["contact"], again[-1][4]["contact"])
    first.close()
    second.close()


def test_random_pose_differs_between_seeds_and_repeats_with_a_seed():
    env = gym.make("TactileExplore-v0", object="block", random_pose=True, max_contacts=3, ground_truth_spacing_m=0.005)
    env.reset(seed=1)
    pose_one = env.unwrapped.mesh.vertices_m.copy()
    env.reset(seed=2)
    assert not np.allclose(env.unwrapped.mesh.vertices_m, pose_one)
    env.reset(seed=1)
    np.testing.assert_array_equal(env.unwrapped.mesh.vertices_m, pose_one)
    env.close()


def test_observations_stay_in_their_space_and_the_episode_truncates():
    env = gym.make("TactileExplore-v0", max_contacts=20)
    observation, info = env.reset(seed=0)
    env.action_space.seed(0)
    assert env.observation_space.contains(observation)
    total_reward = 0.0
    for step in range(20):
        observation, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(observation)
        assert not terminated
        assert truncated == (step == 19)
        total_reward += reward
        assert int(observation["contact_mask"].sum()) == step + 1
    # The rewards telescope: their sum is the start RMSE minus the final RMSE.
    assert total_reward == pytest.approx(info["start_rmse_mm"] - info["rmse_mm"], abs=1e-9)
    for key in ("rmse_mm", "contact_m", "waypoint_m", "on_object", "taps", "robot_time_s", "taxels", "force_n"):
        assert key in info
    assert info["taxels"].shape == (12,) and np.all((info["taxels"] >= 0) & (info["taxels"] <= 250))
    with pytest.raises(RuntimeError, match="reset"):
        env.step(env.action_space.sample())
    env.close()


#: The info keys of v0's first release, without units, and the keys with units that replace them.
UNIT_LESS_INFO_KEYS = {
    "rmse": "rmse_mm",
    "start_rmse": "start_rmse_mm",
    "rmse_before": "rmse_before_mm",
    "robot_time": "robot_time_s",
    "total_robot_time": "total_robot_time_s",
    "contact": "contact_m",
    "waypoint": "waypoint_m",
    "force": "force_n",
}


def test_the_unit_less_info_keys_stay_for_a_release_with_the_values_of_the_keys_with_units():
    env = TactileExploreEnv(object="block", max_contacts=3, contact_noise_m=0.001)
    env.action_space.seed(0)
    infos = [env.reset(seed=0)[1]] + [env.step(env.action_space.sample())[-1] for _ in range(3)]
    for info in infos:
        shown = {old: new for old, new in UNIT_LESS_INFO_KEYS.items() if new in info}
        assert set(shown) == {old for old in UNIT_LESS_INFO_KEYS if old in info}
        for old, new in shown.items():
            np.testing.assert_array_equal(info[old], info[new], err_msg=old)
    assert len([old for old in UNIT_LESS_INFO_KEYS if old in infos[0]]) == 3
    assert all(old in infos[-1] for old in UNIT_LESS_INFO_KEYS)
    infos[-1]["contact_m"][0] = -1.0  # each key holds its own copy
    assert infos[-1]["contact"][0] != -1.0
    env.close()


def test_start_rmse_is_that_of_the_flat_table():
    env = TactileExploreEnv(object="arch")
    _, info = env.reset(seed=0)
    truth = env.truth.surface_m
    assert info["rmse_mm"] == pytest.approx(np.sqrt(np.mean(truth**2)) * 1000.0)
    assert info["rmse_mm"] > 5.0
    env.close()


def test_action_mapping_and_clipping():
    env = TactileExploreEnv(max_contacts=5)
    np.testing.assert_allclose(env.action_to_xy_m(np.array([-1.0, -1.0])), [0.0, 0.0])
    np.testing.assert_allclose(env.action_to_xy_m(np.array([1.0, 1.0])), [0.13, 0.10])
    np.testing.assert_allclose(env.xy_m_to_action(np.array([0.065, 0.05])), [0.0, 0.0], atol=1e-7)
    env.reset(seed=0)
    *_, info = env.step(np.array([3.0, -0.5], dtype=np.float32))
    assert info["action_clipped"]
    np.testing.assert_allclose(info["waypoint_m"], [0.13, 0.025])
    *_, info = env.step(np.array([0.5, -0.5], dtype=np.float32))
    assert not info["action_clipped"]
    for bad in ([np.nan, 0.0], [0.0, np.inf]):
        with pytest.raises(ValueError, match="finite"):
            env.step(np.array(bad, dtype=np.float32))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3, dtype=np.float32))
    env.close()


def _box_file(tmp_path, extents_mm, name="box.obj"):
    box = trimesh.creation.box(extents=extents_mm)
    path = tmp_path / name
    box.export(path)
    return path


def test_contacts_on_known_surfaces_lie_on_them(tmp_path):
    # A 40 x 30 x 20 mm box given in millimetres: fitted (scale 1e-3 set explicitly) and centred.
    path = _box_file(tmp_path, [40.0, 30.0, 20.0])
    env = TactileExploreEnv(object=str(path), mesh_scale=0.001, max_contacts=10)
    env.reset(seed=0)
    top_m = env.mesh.vertices_m[:, 2].max()
    assert top_m == pytest.approx(0.020, abs=1e-6)
    on_top = env.xy_m_to_action(np.array([0.065, 0.05]))
    *_, info = env.step(on_top)
    assert info["on_object"] and abs(info["contact_m"][2] - top_m) < 0.0005
    assert info["taps"] == 2  # 40 mm to descend with 20 mm extensions
    *_, info = env.step(env.xy_m_to_action(np.array([0.01, 0.01])))
    assert not info["on_object"] and abs(info["contact_m"][2]) < 0.0005
    assert info["taps"] == 3
    np.testing.assert_allclose(info["contact_m"][:2], [0.01, 0.01], atol=0.0005)
    # Beside the box's edge the pad meets the edge, not the waypoint: the contact is on the box.
    *_, info = env.step(env.xy_m_to_action(np.array([0.065 - 0.020 - 0.003, 0.05])))
    assert info["on_object"] and info["contact_m"][0] == pytest.approx(0.045, abs=0.0005)
    env.close()


def test_contacts_on_a_slope_lie_on_the_plane(tmp_path):
    # A wedge in millimetres, placed as given (fit_mesh=False): its top face is z = 30 (1 - (x - 30) / 60).
    base = np.array([[0, 0, 0], [60, 0, 0], [0, 40, 0], [60, 40, 0], [0, 0, 30], [0, 40, 30]], dtype=float)
    wedge = trimesh.Trimesh(
        vertices=base + np.array([30.0, 30.0, 0.0]),
        faces=[[0, 2, 1], [1, 2, 3], [0, 1, 4], [2, 5, 3], [0, 4, 5], [0, 5, 2], [1, 3, 5], [1, 5, 4]],
    )
    path = tmp_path / "wedge.stl"
    wedge.export(path)
    env = TactileExploreEnv(object=str(path), mesh_scale=0.001, fit_mesh=False, max_contacts=10)
    env.reset(seed=0)
    for x_m in (0.045, 0.06, 0.075):
        *_, info = env.step(env.xy_m_to_action(np.array([x_m, 0.05])))
        contact = info["contact_m"]
        assert info["on_object"]
        assert abs(contact[2] - 0.030 * (1 - (contact[0] - 0.030) / 0.060)) < 0.0005
        # On a slope the pad touches uphill of the waypoint, not under it.
        assert contact[0] < x_m
    env.close()


@pytest.mark.parametrize("name", OBJECT_NAMES)
def test_every_builtin_object_gives_an_episode(name):
    env = gym.make("TactileExplore-v0", object=name, max_contacts=10)
    _, info = env.reset(seed=0)
    env.action_space.seed(0)  # reset's seed leaves the action space's own generator unseeded
    assert info["rmse_mm"] > 3.0
    rewards = [env.step(env.action_space.sample())[1] for _ in range(10)]
    assert env.unwrapped.rmse < info["rmse_mm"]
    assert np.isfinite(rewards).all()
    # The benchmark scan hits the object where the object is.
    assert env.unwrapped.truth.grid_on_object.any() and not env.unwrapped.truth.grid_on_object.all()
    env.close()


def test_procedural_objects_change_on_reset_and_reset_can_switch_objects():
    env = TactileExploreEnv(object="random", max_contacts=3, ground_truth_spacing_m=0.005)
    env.reset(seed=0)
    first = env.mesh.name
    env.reset()
    assert env.mesh.name != first and env.mesh.name.startswith("random:train:")
    env.reset(options={"object": "random-test:3"})
    assert env.mesh.name == "random:test:3"
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"objet": "arch"})
    env.close()


def test_bad_arguments_fail_at_construction_with_clear_messages(tmp_path):
    with pytest.raises(ValueError, match="arch"):
        TactileExploreEnv(object="teapot")
    with pytest.raises(FileNotFoundError, match=r"missing\.obj"):
        TactileExploreEnv(object=str(tmp_path / "missing.obj"))
    broken = tmp_path / "broken.stl"
    broken.write_text("this is not a mesh")
    with pytest.raises(ValueError, match=r"broken\.stl"):
        TactileExploreEnv(object=str(broken))
    for bad in (0, -3, 2.5):
        with pytest.raises(ValueError, match="max_contacts"):
            TactileExploreEnv(max_contacts=bad)
    with pytest.raises(ValueError, match="render_mode"):
        TactileExploreEnv(render_mode="window")
    with pytest.raises(ValueError, match="contact_noise_m"):
        TactileExploreEnv(contact_noise_m=-1.0)
    with pytest.raises(ValueError, match="size_x_m"):
        tactile_env.Workspace(size_x_m=0.0)


BAD_ARGUMENTS = [
    ({"max_contacts": MAX_CONTACTS_LIMIT + 1}, ValueError, r"max_contacts must be an integer in \[1, 10000\]"),
    ({"max_contacts": 10**9}, ValueError, "max_contacts"),
    ({"max_contacts": True}, ValueError, "max_contacts"),
    ({"image_size_px": -5}, ValueError, r"image_size_px must be an integer in \[16, 4096\]"),
    ({"image_size_px": 0}, ValueError, "image_size_px"),
    ({"image_size_px": 4097}, ValueError, "image_size_px"),
    ({"image_size_px": 96.0}, ValueError, "image_size_px"),
    ({"finger": "x"}, TypeError, "finger must be a tactile_env.finger.FingerConfig or None"),
    ({"workspace": (0.13, 0.1, 0.06)}, TypeError, "workspace must be a tactile_env.Workspace"),
    ({"fit_mesh": "no"}, TypeError, "fit_mesh must be True or False"),
    ({"fit_mesh": 0}, TypeError, "fit_mesh"),
    ({"random_pose": 1}, TypeError, "random_pose must be True or False"),
    ({"mesh_scale": "0.001"}, ValueError, "mesh_scale must be a finite number > 0"),
    ({"mesh_scale": 0.0}, ValueError, "mesh_scale must be a finite number > 0"),
    ({"mesh_scale": -1}, ValueError, "mesh_scale"),
    ({"mesh_scale": float("nan")}, ValueError, "mesh_scale"),
    ({"mesh_scale": float("inf")}, ValueError, "mesh_scale"),
    ({"contact_noise_m": True}, ValueError, "contact_noise_m must be a finite number >= 0"),
    ({"taxel_noise": "1"}, ValueError, "taxel_noise"),
    ({"ground_truth_spacing_m": float("nan")}, ValueError, "ground_truth_spacing_m"),
    ({"object": 3}, TypeError, "object must be a string"),
    ({"object": "  "}, ValueError, "object must be a non-empty string"),
]


@pytest.mark.parametrize(("kwargs", "error", "match"), BAD_ARGUMENTS)
def test_each_bad_argument_is_refused_before_anything_is_built(monkeypatch, kwargs, error, match):
    def built(*args, **kwargs):
        raise AssertionError("something was built before the arguments were checked")

    for name in ("Simulation", "observation_space"):
        monkeypatch.setattr(env_module, name, built)
    monkeypatch.setattr(object_source, "make_object", built)
    with pytest.raises(error, match=match):
        TactileExploreEnv(**kwargs)


def test_the_limits_themselves_are_accepted():
    env = TactileExploreEnv(
        max_contacts=np.int64(MAX_CONTACTS_LIMIT),
        image_size_px=16,
        finger=FingerConfig(),
        random_pose=np.True_,
        contact_noise_m=np.float32(0.001),
    )
    assert env.observation_space["contact_mask"].shape == (MAX_CONTACTS_LIMIT,)
    env.close()
    TactileExploreEnv(render_mode="rgb_array", image_size_px=4096, max_contacts=1).close()


def test_human_rendering_without_a_display_raises_and_leaves_nothing_behind(monkeypatch, tmp_path):
    monkeypatch.delenv("DISPLAY", raising=False)
    with pytest.raises(RuntimeError, match='Use render_mode="rgb_array"'):
        TactileExploreEnv(render_mode="human")
    # pybullet used to call exit() here: a fresh interpreter must live on after the error.
    code = """
        import os
        from tactile_env.env import TactileExploreEnv
        try:
            TactileExploreEnv(render_mode="human")
        except RuntimeError as error:
            print("raised:", error)
        print("alive")
    """
    environ = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    result = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        env={**environ, "TMPDIR": str(tmp_path)},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    assert 'raised: render_mode="human"' in result.stdout and "alive" in result.stdout
    assert list(tmp_path.glob(f"{MESH_DIR_PREFIX}*")) == []


def test_a_deep_copy_has_its_own_physics_server_and_the_original_lives_on():
    env = TactileExploreEnv(object="block", max_contacts=6, contact_noise_m=0.0005)
    reference = _rollout(env, 3, 4)
    twin = copy.deepcopy(env)
    assert twin._simulation is not env._simulation
    assert twin._simulation.client_id != env._simulation.client_id
    # A copy is a fresh env of the same settings: reset, it repeats the original's episode.
    assert _same(_rollout(twin, 3, 4), reference)
    del twin
    gc.collect()
    *_, info = env.step(np.zeros(2, dtype=np.float32))
    assert info["n_contacts"] == 5
    env.close()


def test_a_pickled_env_comes_back_with_its_settings_and_a_server_of_its_own():
    kwargs = {
        "object": "ridge",
        "max_contacts": 4,
        "random_pose": True,
        "taxel_noise": 1.0,
        "finger": FingerConfig(force_threshold_n=0.2),
        "workspace": tactile_env.Workspace(query_grid_n=40),
        "ground_truth_spacing_m": 0.005,
    }
    env = TactileExploreEnv(**kwargs)
    clone = pickle.loads(pickle.dumps(env))
    for name in ("object_spec", "max_contacts", "random_pose", "taxel_noise", "finger_config", "workspace"):
        assert getattr(clone, name) == getattr(env, name)
    assert clone._simulation.client_id != env._simulation.client_id
    assert _same(_rollout(clone, 5, 4), _rollout(env, 5, 4))
    clone.close()
    env.close()


def test_a_deep_copy_of_a_made_env_keeps_both_working():
    wrapped = gym.make("TactileExplore-v0", max_contacts=3)
    twin = copy.deepcopy(wrapped)
    twin.reset(seed=0)
    twin.step(np.zeros(2, dtype=np.float32))
    del twin
    gc.collect()
    wrapped.reset(seed=0)
    *_, info = wrapped.step(np.zeros(2, dtype=np.float32))
    assert info["n_contacts"] == 1
    wrapped.close()


def test_rgb_array_render_shows_the_scene_and_contacts():
    env = gym.make("TactileExplore-v0", render_mode="rgb_array", max_contacts=5, image_size_px=96)
    env.reset(seed=0)
    before = env.render()
    for _ in range(5):
        env.step(env.unwrapped.xy_m_to_action(np.array([0.065, 0.05])))
    after = env.render()
    assert before.shape == (96, 96, 3) and before.dtype == np.uint8
    assert before.std() > 5.0  # not a blank image
    assert np.any(before != after)  # the contact markers are drawn
    env.close()


def test_close_twice_is_safe_and_disconnects():
    env = TactileExploreEnv(max_contacts=2)
    client = env._simulation.client_id
    env.close()
    env.close()
    assert not pybullet.isConnected(physicsClientId=client)


def _rss_mb():
    with open("/proc/self/statm") as statm:
        return int(statm.read().split()[1]) * 4096 / 2**20


def test_creating_and_closing_500_envs_leaves_memory_flat_and_no_client_connected():
    clients = []

    def cycle(n):
        for k in range(n):
            # Each env loads an object into its own physics server, alternating objects, so the
            # meshes and scans that an env holds are part of what must be freed. Every tenth
            # also taps (a step costs ~40 ms, mostly the first reconstruction, not pybullet).
            env = TactileExploreEnv(object=("arch", "block")[k % 2], max_contacts=2)
            env.reset(seed=k)
            if k % 10 == 0:
                env.step(np.zeros(2, dtype=np.float32))
            clients.append(env._simulation.client_id)
            env.close()
        gc.collect()

    cycle(20)  # warm-up: caches, allocator arenas
    start_mb = _rss_mb()
    cycle(480)
    growth_mb = _rss_mb() - start_mb
    assert growth_mb < 30.0, f"memory grew by {growth_mb:.1f} MB over 480 envs"
    assert not any(pybullet.isConnected(physicsClientId=c) for c in clients)


@pytest.mark.slow  # ~10 s, most of it the 70 benchmark scans; tests/test_sim.py taps the same in ~2 s
def test_more_than_two_servers_of_mesh_files_are_each_tapped_as_themselves(tmp_path):
    # Box files of distinct heights, one after another into one env: past MESHES_PER_SERVER the
    # physics server is replaced, and box 33 was once simulated as box 1 (pybullet's file cache).
    # A small workspace keeps each scene's ray grid and benchmark scan cheap.
    workspace = tactile_env.Workspace(size_x_m=0.02, size_y_m=0.02, query_grid_n=2)
    heights_m = 0.005 + 0.0005 * np.arange(2 * MESHES_PER_SERVER + 6)
    paths = []
    for k, height_m in enumerate(heights_m):
        box = trimesh.creation.box(extents=[0.012, 0.012, height_m])
        box.apply_translation([0.01, 0.01, 0.5 * height_m])
        paths.append(str(tmp_path / f"box_{k}.obj"))
        box.export(paths[-1])
    env = TactileExploreEnv(
        object=paths[0], fit_mesh=False, workspace=workspace, ground_truth_spacing_m=0.02, max_contacts=1
    )
    tapped_m = []
    for path in paths:
        env.reset(seed=0, options={"object": path})
        *_, info = env.step(np.zeros(2, dtype=np.float32))  # the workspace centre, on the box
        assert info["on_object"]
        tapped_m.append(info["contact_m"][2])
    env.close()
    np.testing.assert_allclose(tapped_m, heights_m, atol=1e-6)


def test_changing_the_object_at_every_reset_leaves_memory_flat():
    from tactile_env.objects import make_object
    from tactile_env.sim import Simulation

    workspace = tactile_env.Workspace()
    meshes = [make_object(f"random:{k}", workspace) for k in range(3)]
    simulation = Simulation(visuals=False)

    def load(n):
        for k in range(n):
            simulation.set_object(meshes[k % 3].vertices_m, meshes[k % 3].faces)

    load(70)  # warm-up: allocator arenas, a first server replacement
    start_mb = _rss_mb()
    load(320)
    growth_mb = _rss_mb() - start_mb
    simulation.close()
    # Before the fix this grew by about 0.4 MB per change, 120 MB here.
    assert growth_mb < 15.0, f"memory grew by {growth_mb:.1f} MB over 320 object changes"
