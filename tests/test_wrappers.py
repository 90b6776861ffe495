import gymnasium as gym
import numpy as np
import pytest
from dynamic_goal_env import GateEnv, make_gate_env
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env

from sb3_hits import SubgoalSpec, TimedGoalWrapper
from sb3_hits.buffers import TIME_LEFT_KEY


def test_wrapper_passes_gymnasium_checker():
    check_env(TimedGoalWrapper(make_gate_env(gate=False), delta_t_max=10.0), skip_render_check=True)


def test_wrapper_episode_is_one_timed_subgoal():
    env = TimedGoalWrapper(make_gate_env(gate=False), delta_t_max=10.0)
    observation, _ = env.reset(seed=0, options={"subgoal": [-0.1], "delta_t": 2.5})
    assert observation[TIME_LEFT_KEY][0] == pytest.approx(-0.5)
    rewards, terminations = [], []
    for _ in range(3):  # x: -0.3, -0.2, -0.1
        observation, reward, terminated, truncated, _ = env.step(np.array([1.0], dtype=np.float32))
        rewards.append(reward)
        terminations.append(terminated)
        assert not truncated
    assert rewards == [0.0, 0.0, 1.0] and terminations == [False, False, True]
    np.testing.assert_allclose(observation["achieved_goal"], [-0.1], atol=1e-6)
    # The next episode continues from the env's state with a new timed subgoal.
    observation, _ = env.reset(options={"subgoal": [0.0], "delta_t": 1.0})
    np.testing.assert_allclose(observation["observation"][0], -0.1, atol=1e-6)


def test_wrapper_compute_reward_is_vectorised_over_time():
    env = TimedGoalWrapper(make_gate_env(gate=False), delta_t_max=10.0)
    achieved = np.array([[0.0], [0.0], [0.5]])
    desired = np.array([[0.01], [0.01], [0.0]])
    time_left = np.array([-1.0, -0.8, -1.0])  # due now, 1 step early, due now
    np.testing.assert_array_equal(env.compute_reward(achieved, desired, None, time_left=time_left), [1.0, 0.0, 0.0])


def test_wrapper_rejects_bad_input():
    with pytest.raises(ValueError, match="at least 1"):
        TimedGoalWrapper(make_gate_env(), delta_t_max=0.5)
    with pytest.raises(ValueError, match="goal-based"):
        TimedGoalWrapper(gym.make("Pendulum-v1"), delta_t_max=5.0)
    env = TimedGoalWrapper(make_gate_env(), delta_t_max=5.0)
    with pytest.raises(ValueError, match="delta_t must lie"):
        env.reset(options={"subgoal": [0.0], "delta_t": 7.0})


# ---------------------------------------------------------------- episode ends the wrappers around the env see
def test_episode_end_rule_per_level():
    from sb3_hits import EpisodeEndRule

    spec = SubgoalSpec(spaces.Box(-1.0, 1.0, shape=(1,)), thresholds=[0.1], indices=[0])
    goals = np.array([[0.5], [0.9]], dtype=np.float32)

    def holds(x, exhausted):
        return EpisodeEndRule(spec, goals, exhausted).holds({"observation": np.array([x], dtype=np.float32)})

    # A three-level HAC whose top level takes its last budgeted action (the third flag). Level 0 completes on its
    # own goal (0.5) or a higher one; level 1 only on its goal (0.9) or its last attempt.
    assert not holds(0.5, (False, False, True))
    assert holds(0.9, (False, False, True))
    assert not holds(0.0, (True, False, True))
    assert holds(0.5, (False, True, True))
    assert holds(0.0, (True, True, True))
    # Attempts left at the top: every level below completing is not enough.
    assert not holds(0.9, (True, True, False))
    assert EpisodeEndRule().holds({"observation": np.zeros(1)})  # no goals: always
    # The env goal reached completes every level's action, the top's included.
    observation = {"observation": np.zeros(1), "achieved_goal": np.zeros(1), "desired_goal": np.ones(1)}
    rule = EpisodeEndRule(spec, goals, (False, False, False), env_goal=True)
    assert not rule.holds(observation, lambda achieved, desired, info: -1.0)
    assert rule.holds(observation, lambda achieved, desired, info: np.array([0.0]))


def test_hierarchy_episode_end_truncates_only_the_requested_step():
    from sb3_hits import HierarchyEpisodeEnd

    env = HierarchyEpisodeEnd(make_gate_env())
    env.reset(seed=0)
    env.request_episode_end()
    _, _, terminated, truncated, info = env.step(np.zeros(1, dtype=np.float32))
    assert (terminated, truncated, info.get("hierarchy_truncated")) == (False, True, True)
    env.reset(seed=0)
    _, _, _, truncated, info = env.step(np.zeros(1, dtype=np.float32))
    assert not truncated and "hierarchy_truncated" not in info
    env.request_episode_end()
    env.reset(seed=0)  # a reset drops a pending request
    assert not env.step(np.zeros(1, dtype=np.float32))[3]


def budget_model(algo, env):
    from sb3_hits import HAC, HiTS

    small = dict(buffer_size=1000, batch_size=16, policy_kwargs=dict(net_arch=[8]))
    if algo == "hits":
        return HiTS("MultiInputPolicy", env, subgoal_budget=2, delta_t_max=5, seed=0, learner_kwargs=small)
    return HAC("MultiInputPolicy", env, subgoal_budget=2, max_actions=3, seed=0, learner_kwargs=small)


def monitor_lengths(folder):
    """Episode lengths in a folder's Monitor files (a json line, then a CSV with header ``r,l,t``)."""
    import csv

    lengths = []
    for path in sorted(folder.glob("*.monitor.csv")):
        rows = list(csv.DictReader(path.read_text().splitlines()[1:]))
        lengths += [int(row["l"]) for row in rows]
    return lengths


@pytest.mark.parametrize("algo", ["hits", "hac"])
def test_monitor_records_every_budget_ended_episode(algo, tmp_path):
    import warnings

    from stable_baselines3.common.env_util import make_vec_env

    from sb3_hits import HierarchyEpisodeEnd

    env = make_vec_env(lambda: HierarchyEpisodeEnd(make_gate_env()), n_envs=2, monitor_dir=str(tmp_path))
    model = budget_model(algo, env)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)  # the hierarchy never resets an env itself
        model.learn(300)
    lengths = monitor_lengths(tmp_path)
    assert len(lengths) == model._episode_num > 0
    assert max(lengths) < 40  # every episode ended by the budget, before the env's time limit


@pytest.mark.parametrize("algo", ["hits", "hac"])
def test_unwrapped_envs_are_reset_directly_with_a_warning(algo, tmp_path):
    from stable_baselines3.common.env_util import make_vec_env

    env = make_vec_env(make_gate_env, n_envs=2, monitor_dir=str(tmp_path))
    model = budget_model(algo, env)
    with pytest.warns(UserWarning, match="HierarchyEpisodeEnd inside Monitor"):
        model.learn(300)
    assert len(monitor_lengths(tmp_path)) < model._episode_num


class GoalWithoutTermination(GateEnv):
    """The gate env with a goal next to the start that does not end the episode when reached."""

    def __init__(self) -> None:
        super().__init__(gate=False, goal_range=(-0.35, -0.3))

    def step(self, action):
        observation, reward, _, truncated, info = super().step(action)
        return observation, reward, False, truncated, info


def test_hac_episodes_ended_at_the_env_goal_reach_the_monitor(tmp_path):
    import warnings

    from stable_baselines3.common.env_util import make_vec_env

    from sb3_hits import HAC, HierarchyEpisodeEnd

    def make_env():
        return HierarchyEpisodeEnd(gym.wrappers.TimeLimit(GoalWithoutTermination(), max_episode_steps=40))

    env = make_vec_env(make_env, n_envs=2, monitor_dir=str(tmp_path))
    small = dict(buffer_size=1000, batch_size=16, policy_kwargs=dict(net_arch=[8]))
    model = HAC("MultiInputPolicy", env, subgoal_budget=None, max_actions=[4], seed=0, learner_kwargs=small)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        model.learn(400)
    lengths = monitor_lengths(tmp_path)
    assert len(lengths) == model._episode_num
    assert min(lengths) < 40  # some ended at the goal, which the env itself never ends an episode for


def test_a_single_env_gets_the_wrapper_inside_its_monitor(tmp_path):
    from stable_baselines3.common.monitor import Monitor

    from sb3_hits import HierarchyEpisodeEnd, HiTS

    monitor = Monitor(make_gate_env())
    model = budget_model("hits", monitor)
    assert isinstance(monitor.env, HierarchyEpisodeEnd)
    model.learn(300)
    assert len(monitor.get_episode_lengths()) == model._episode_num > 0
    model.save(tmp_path / "model")
    loaded = HiTS.load(tmp_path / "model", env=make_gate_env())
    assert loaded.env.env_is_wrapped(HierarchyEpisodeEnd) == [True]


def test_an_env_id_is_made_for_rgb_array_rendering():
    import sb3_hits_envs  # noqa: F401
    from sb3_hits import HiTS

    model = HiTS("MultiInputPolicy", "MomentumGate-v1", learner_kwargs=dict(buffer_size=1000))
    assert model.env.get_attr("render_mode") == ["rgb_array"]


@pytest.mark.slow
def test_hac_falls_back_when_its_rule_cannot_reach_worker_processes():
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from sb3_hits import HAC, HierarchyEpisodeEnd

    spec = SubgoalSpec(
        spaces.Box(-1.0, 1.0, shape=(1,)), thresholds=[0.05], achieved_subgoal_fn=lambda obs: obs[..., :1]
    )
    env = SubprocVecEnv([lambda: HierarchyEpisodeEnd(make_gate_env())] * 2)
    small = dict(buffer_size=1000, batch_size=16, policy_kwargs=dict(net_arch=[8]))
    model = HAC(
        "MultiInputPolicy", env, subgoal_spec=spec, subgoal_budget=2, max_actions=3, seed=0, learner_kwargs=small
    )
    with pytest.warns(UserWarning, match="cannot send its episode-end rules"):
        model.learn(100)
    assert model._episode_num > 0
    env.close()


def test_vec_normalize_normalizes_the_observation_after_a_budget_end():
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_hits import HierarchyEpisodeEnd

    env = VecNormalize(
        make_vec_env(lambda: HierarchyEpisodeEnd(make_gate_env()), n_envs=2), norm_obs_keys=["observation"]
    )

    class CheckNormalized(BaseCallback):
        episode_ends = 0

        def _on_step(self) -> bool:
            # What the hierarchy got is the normalized version of the env's last raw observation, also right after
            # the budget ended an episode (a direct reset would hand over the raw reset observation).
            expected = env.normalize_obs(env.get_original_obs())["observation"]
            np.testing.assert_allclose(self.locals["new_obs"]["observation"], expected, rtol=1e-5)
            self.episode_ends += int(self.locals["dones"].sum())
            return True

    check = CheckNormalized()
    budget_model("hits", env).learn(200, callback=check)
    assert check.episode_ends > 10
