"""The oracle frames the curves from above, and reads the env without touching it."""

import numpy as np
import pytest

import agents
from tactile_env.env import TactileExploreEnv


def _final_rmse(env, agent, seed, contacts):
    observation, _ = env.reset(seed=seed)
    agent.reset()
    for _ in range(contacts):
        action, _ = agent.predict(observation)
        observation, _, _, _, info = env.step(action)
    return info["rmse_mm"]


def test_oracle_beats_the_fixed_agents_on_a_small_case():
    env = TactileExploreEnv(object="block", max_contacts=15)
    oracle = _final_rmse(env, agents.make("oracle", env, n_candidates=16), seed=0, contacts=15)
    others = {name: _final_rmse(env, agents.make(name, env, seed=0), seed=0, contacts=15) for name in ("random", "gpc")}
    assert all(oracle < rmse for rmse in others.values()), (oracle, others)
    env.close()


def test_oracle_decisions_leave_the_env_unchanged():
    env = TactileExploreEnv(object="arch", max_contacts=5)
    observation, _ = env.reset(seed=0)
    oracle = agents.make("oracle", env, n_candidates=8)
    oracle.reset()
    observation, *_ = env.step(np.zeros(2, dtype=np.float32))
    before = (env.rmse, env.reconstruction_m.copy(), env.contacts_m.copy())
    oracle.predict(observation)
    assert env.rmse == before[0]
    np.testing.assert_array_equal(env.reconstruction_m, before[1])
    np.testing.assert_array_equal(env.contacts_m, before[2])
    env.close()


def test_oracle_needs_the_env():
    env = TactileExploreEnv(max_contacts=2)
    with pytest.raises(TypeError, match="env"):
        agents.make("oracle", env.workspace)
    env.close()
