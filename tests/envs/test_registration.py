import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sb3_hits_envs
import sb3_hits_envs.momentum_gate
from sb3_hits import HAC, HiTS

CHEAP_ENVS = [
    "Platforms-v1",
    "PlatformsTime-v1",
    "Drawbridge-v1",
    "Tennis2D-v1",
    "PendulumHAC-v1",
    "UR5Reacher-v1",
    "MomentumGate-v1",
]


@pytest.mark.parametrize("env_id", sb3_hits_envs.ENV_IDS)
def test_every_env_is_registered_with_a_fitting_subgoal_spec(env_id):
    if env_id == "BallInCup-v1":
        pytest.importorskip("dm_control")
    if env_id in ("PlatformsBox2D-v1", "Tennis2DBox2D-v1"):
        pytest.importorskip("Box2D")
    env = gym.make(f"sb3_hits_envs:{env_id}")
    observation, _ = env.reset(seed=0)
    spec = env.unwrapped.subgoal_spec
    spec.check_observation_space(env.observation_space)
    assert spec.achieved_subgoal(observation["observation"]).shape == spec.space.shape
    assert env.spec.max_episode_steps is not None
    env.close()


@pytest.mark.parametrize("env_id", CHEAP_ENVS)
def test_hierarchies_train_on_every_env(env_id):
    budget = 5
    for algorithm in (HiTS, HAC):
        model = algorithm(
            "MultiInputPolicy",
            env_id,
            subgoal_budget=budget,
            seed=0,
            learner_kwargs=dict(buffer_size=2000, batch_size=8, policy_kwargs=dict(net_arch=[8])),
        )
        model.learn(150)
        assert model.num_timesteps == 150


def test_momentum_gate_checker_and_dynamics():
    env = sb3_hits_envs.momentum_gate.MomentumGateEnv()
    check_env(env)
    env.reset(seed=0)
    # Full acceleration: v = 0.004 k until the cap of 0.04, x = -0.5 + Σ v.
    for _ in range(5):
        observation, *_ = env.step(np.array([1.0], dtype=np.float32))
    np.testing.assert_allclose(observation["observation"][:2], [-0.5 + 0.004 * 15, 0.5], atol=1e-6)
    # Rushing reaches the closed gate (x ≥ 0.2) long before step 60 and wrecks the cart.
    for _ in range(30):
        env.step(np.array([1.0], dtype=np.float32))
    assert env.wrecked and env.x < 0.3
    frame = sb3_hits_envs.momentum_gate.MomentumGateEnv(render_mode="rgb_array")
    frame.reset(seed=0)
    frame.show_subgoal(np.array([0.0, 0.5]), delta_t=10)
    assert frame.render().shape == (80, 400, 3)
