import numpy as np
import pytest
from dynamic_goal_env import make_gate_env
from helpers import force_actions, start_rollout, step
from stable_baselines3.common.evaluation import evaluate_policy
from torch import nn

from sb3_hits import HAC, InterruptSubgoal
from sb3_hits.common import DEFAULTS_VERSION
from sb3_hits.hac import with_time_dimension


def make_static_hac(env=None, **kwargs):
    defaults = dict(
        subgoal_budget=2,
        max_actions=3,
        testing_fraction=0.0,
        random_action_fraction=0.0,
        learner_kwargs=dict(buffer_size=1000, learning_starts=10**9),
        seed=0,
    )
    defaults.update(kwargs)
    return HAC("MultiInputPolicy", env if env is not None else make_gate_env(gate=False), **defaults)


def test_lower_level_returns_early_on_achievement():
    model = make_static_hac()
    force_actions(model, {1: [-0.2], 0: [1.0]})  # x: -0.4 → -0.3 → -0.2 = the subgoal after 2 of 3 steps
    start_rollout(model)
    step(model, 2)
    low = model.level_0.replay_buffer
    assert low.pos == 2
    np.testing.assert_array_equal(low.rewards[:2, 0], [-1.0, 0.0])
    np.testing.assert_array_equal(low.dones[:2, 0], [0.0, 1.0])
    np.testing.assert_array_equal(low.timeouts[:2, 0], [0.0, 0.0])
    assert model._rollout.needs_goal[0, 0]  # the top level emits its next subgoal at the next step
    assert model._rollout.counts[0, 1] == 1


def test_missed_subgoal_is_relabeled_and_penalized_when_tested():
    model = make_static_hac(testing_fraction=1.0)
    force_actions(model, {1: [-0.6], 0: [1.0]})  # moves away from the subgoal: missed after H = 3 steps
    start_rollout(model)
    step(model, 6)  # two subgoals: budget 2 ends the episode
    low, high = model.level_0.replay_buffer, model.level_1.replay_buffer
    np.testing.assert_array_equal(low.ep_length[:6, 0], [3] * 6)
    np.testing.assert_array_equal(low.timeouts[[2, 5], 0], [1.0, 1.0])  # out of actions: bootstrap
    # Two top-level transitions (relabeled to the reached x = -0.1 and 0.2) and two penalties.
    assert high.pos == 4
    np.testing.assert_allclose(high.actions[:2, 0, 0], [-0.1, 0.2], atol=1e-6)
    np.testing.assert_array_equal(high.hindsight[:4, 0], [True, True, False, False])
    np.testing.assert_allclose(high.actions[2:4, 0, 0], [-0.6, -0.6], atol=1e-6)
    # The penalty is minus the tested level's own budget (the top level's: 2), not the child's H = 3.
    np.testing.assert_array_equal(high.rewards[:4, 0], [-1.0, -1.0, -2.0, -2.0])


def test_all_levels_have_log_sigmoid_critics():
    model = make_static_hac(n_levels=3, max_actions=[3, 3])
    for learner in model.levels:
        assert isinstance(learner.critic.q_networks[0][-1], nn.LogSigmoid)
        assert isinstance(learner.critic_target.q_networks[0][-1], nn.LogSigmoid)


@pytest.mark.parametrize("n_levels", [2, 3])
def test_hac_learns_and_predicts_with_n_levels(n_levels, tmp_path):
    model = HAC(
        "MultiInputPolicy",
        make_gate_env(gate=False),
        n_levels=n_levels,
        subgoal_budget=4,
        seed=0,
        learner_kwargs=dict(buffer_size=2000, batch_size=16, policy_kwargs=dict(net_arch=[8])),
    )
    assert model.max_actions == ([10] if n_levels == 2 else [4, 4])  # (40 / 4) ** (1 / (n_levels - 1))
    model.learn(300)
    assert all(learner._n_updates > 0 for learner in model.levels)
    mean_reward, _ = evaluate_policy(model, make_gate_env(gate=False), n_eval_episodes=2)
    assert -40.0 <= mean_reward <= 0.0
    model.save(tmp_path / "hac")
    loaded = HAC.load(tmp_path / "hac", env=make_gate_env(gate=False))
    observation, _ = make_gate_env(gate=False).reset(seed=1)
    np.testing.assert_array_equal(
        model.predict(observation, deterministic=True)[0], loaded.predict(observation, deterministic=True)[0]
    )


def test_hac_time_subgoal_spec():
    env = make_gate_env(gate=False)
    spec = with_time_dimension(env.unwrapped.subgoal_spec, max_episode_steps=40)
    assert spec.groups == [[0], [1]]
    np.testing.assert_allclose(spec.thresholds, [0.05, 1.5 * 2 / 40])
    observation = np.array([0.3, -0.5], dtype=np.float32)  # x, time = 2·10/40 - 1
    np.testing.assert_allclose(spec.achieved_subgoal(observation), [0.3, -0.5])
    assert spec.is_achieved(spec.achieved_subgoal(observation), np.array([0.3, -0.5 + 2 / 40]))  # one step off
    assert not spec.is_achieved(spec.achieved_subgoal(observation), np.array([0.3, -0.5 + 4 / 40]))  # two steps
    model = make_static_hac(time_in_subgoal=True, max_episode_steps=40)
    assert model.subgoal_spec.subgoal_dim == 2


def test_bad_hac_inputs():
    with pytest.raises(ValueError, match="at least 2 levels"):
        HAC("MultiInputPolicy", make_gate_env(), n_levels=1)
    with pytest.raises(ValueError, match="max_actions needs 2"):
        HAC("MultiInputPolicy", make_gate_env(), n_levels=3, max_actions=[3])


def test_second_episode_starts_with_a_fresh_budget():
    model = make_static_hac()
    force_actions(model, {1: [-0.6], 0: [1.0]})
    start_rollout(model)
    step(model, 12)  # two episodes of 2 subgoals × 3 steps
    np.testing.assert_array_equal(model.level_1.replay_buffer.ep_length[:4, 0], [2, 2, 2, 2])
    assert model._episode_num == 2


def test_evaluate_hierarchy_ends_hac_episodes_at_the_budget():
    from sb3_hits.evaluation import evaluate_hierarchy

    model = make_static_hac()
    force_actions(model, {1: [-0.6], 0: [1.0]})  # every subgoal missed: H = 3 steps each, budget 2
    result = evaluate_hierarchy(model, make_gate_env(gate=False), n_eval_episodes=1, seed=0)
    assert result["lengths"] == [6]


def test_return_objective_envs_get_a_clear_error(tmp_path):
    pytest.importorskip("dm_control")
    import gymnasium as gym

    import sb3_hits_envs  # noqa: F401
    from sb3_hits import HiTS

    with pytest.raises(ValueError, match="top_reward='return'"):
        HAC("MultiInputPolicy", gym.make("BallInCup-v1"))
    hac = HAC(
        "MultiInputPolicy",
        gym.make("BallInCup-v1"),
        top_reward="return",
        subgoal_budget=20,
        learner_kwargs=dict(buffer_size=2000, batch_size=8, policy_kwargs=dict(net_arch=[8])),
    )
    hac.learn(300)
    assert hac.level_1.replay_buffer.her_ratio == 0.0
    with pytest.raises(ValueError, match="high_reward='return'"):
        HiTS("MultiInputPolicy", gym.make("BallInCup-v1"))
    # The supported form builds, saves and loads.
    model = HiTS(
        "MultiInputPolicy",
        gym.make("BallInCup-v1"),
        high_reward="return",
        high_kwargs=dict(n_sampled_goal=0),
        learner_kwargs=dict(buffer_size=1000),
    )
    model.save(tmp_path / "hits")
    assert HiTS.load(tmp_path / "hits", env=gym.make("BallInCup-v1")).high_reward == "return"


def test_hac_predicts_without_an_env(tmp_path):
    model = make_static_hac()
    model.save(tmp_path / "hac")
    loaded = HAC.load(tmp_path / "hac")  # as rl-zoo's enjoy does: no env
    observation, _ = make_gate_env(gate=False).reset(seed=0)
    action, _ = loaded.predict(observation, deterministic=True)
    np.testing.assert_array_equal(action, model.predict(observation, deterministic=True)[0])


def test_return_top_reward_is_the_segment_return_minus_c():
    model = make_static_hac(top_reward="return", subgoal_cost=1.0)
    force_actions(model, {1: [-0.6], 0: [1.0]})  # missed subgoals, 3 steps each, budget 2
    start_rollout(model)
    step(model, 6)
    # Each top-level action lasted 3 env steps of reward -1: -3 - c.
    np.testing.assert_array_equal(model.level_1.replay_buffer.rewards[:2, 0], [-4.0, -4.0])


def test_discounts_and_strictly_later_goals_per_level():
    model = make_static_hac(n_levels=3, max_actions=[3, 3])
    assert [learner.gamma for learner in model.levels] == [0.99, 0.99, 0.97]
    assert [learner.replay_buffer.future_offset for learner in model.levels] == [1, 1, 1]
    assert all(learner.replay_buffer.stored_copies for learner in model.levels)
    # A middle level's penalty is minus its own max_actions; the top's minus the budget.
    assert (model._testing_penalty(1), model._testing_penalty(2)) == (-3.0, -2.0)


def test_levels_below_a_tested_subgoal_stay_stochastic_unless_asked():
    for deterministic_testing in (False, True):
        calls = []
        model = make_static_hac(testing_fraction=1.0, deterministic_testing=deterministic_testing)
        force_actions(model, {1: [-0.6], 0: [1.0]}, calls)
        start_rollout(model)
        step(model, 2)
        low_flags = [bool(np.all(flags)) for level, flags in calls if level == 0]
        assert low_flags == [deterministic_testing] * 2


def test_a_tested_subgoal_cut_short_by_the_env_goal_is_not_penalized():
    # Env goal 0.5 is reached at step 9 under a subgoal at 0.9 with H = 10: the child never used its actions.
    model = make_static_hac(testing_fraction=1.0, max_actions=10, env=make_gate_env(gate=False, goal_range=(0.5, 0.5)))
    force_actions(model, {1: [0.9], 0: [1.0]})
    start_rollout(model)
    step(model, 9)
    high = model.level_1.replay_buffer
    assert model._episode_num == 1 and high.pos == 1
    assert high.rewards[0, 0] == 0.0 and high.dones[0, 0] == 1.0


def test_an_interruption_ends_every_level_below_the_top():
    env = InterruptSubgoal(
        make_gate_env(gate=False, goal_range=(0.95, 0.95)),
        lambda observation, info: abs(float(observation["observation"][0]) + 0.1) < 1e-6,
    )
    model = make_static_hac(testing_fraction=1.0, max_actions=10, env=env)
    force_actions(model, {1: [0.9], 0: [1.0]})
    start_rollout(model)
    step(model, 3)  # x: -0.3, -0.2, -0.1: interrupted after 3 of 10 actions
    low = model.level_0.replay_buffer
    assert low.pos == 3 and model._rollout.counts[0, 1] == 1 and model._rollout.needs_goal[0, 0]
    np.testing.assert_array_equal(low.timeouts[:3, 0], [0.0, 0.0, 1.0])  # cut short: bootstrapped
    transition = model._rollout.episodes[0][1].transitions[0]
    np.testing.assert_allclose(transition[2], [-0.1], atol=1e-6)  # relabeled to the reached x
    assert model._rollout.episodes[0][1].penalties == []


def test_models_saved_by_earlier_versions_keep_the_defaults_they_were_trained_with():
    import pathlib

    import gymnasium as gym

    import sb3_hits_envs  # noqa: F401
    from sb3_hits import HiTS

    results = pathlib.Path(__file__).resolve().parent.parent / "benchmarks" / "results" / "Drawbridge-v1"
    hac = HAC.load(results / "checkpoints" / "hac_seed0" / "model.zip", env=gym.make("Drawbridge-v1"))
    assert hac.defaults_version == 1
    assert [learner.gamma for learner in hac.levels] == [0.98, 0.98]
    assert [learner.replay_buffer.future_offset for learner in hac.levels] == [0, 0]
    assert not any(learner.replay_buffer.stored_copies for learner in hac.levels)
    assert hac._testing_penalty(1) == -200.0  # minus the child's H = 1000 / 5, as it trained
    hits = HiTS.load(results / "checkpoints" / "hits_seed0" / "model.zip", env=gym.make("Drawbridge-v1"))
    assert hits.defaults_version == 1 and not hits.high.replay_buffer.stored_copies
    assert hits.deterministic_testing is True and hits.high_reward == "goal"
    # A model saved now carries the version and rebuilds with today's defaults.
    model = make_static_hac()
    assert model.defaults_version == DEFAULTS_VERSION


def test_critics_are_unsquashed_where_rewards_can_be_positive(tmp_path):
    pytest.importorskip("dm_control")
    import gymnasium as gym

    import sb3_hits_envs  # noqa: F401
    from sb3_hits import HiTS

    small = dict(buffer_size=1000, batch_size=8, policy_kwargs=dict(net_arch=[8]))
    hac = HAC(
        "MultiInputPolicy", gym.make("BallInCup-v1"), top_reward="return", subgoal_budget=20, learner_kwargs=small
    )
    assert isinstance(hac.level_0.critic.q_networks[0][-1], nn.LogSigmoid)
    assert not isinstance(hac.level_1.critic.q_networks[0][-1], nn.LogSigmoid)
    hits = HiTS(
        "MultiInputPolicy",
        gym.make("BallInCup-v1"),
        high_reward="return",
        high_kwargs=dict(n_sampled_goal=0),
        learner_kwargs=small,
    )
    assert not isinstance(hits.high.critic.q_networks[0][-1], nn.LogSigmoid)
    assert not hits.squashes_high_critic
    with pytest.raises(ValueError, match="squash_high_critic=True keeps the higher level's Q-values below 0"):
        HiTS(
            "MultiInputPolicy",
            gym.make("BallInCup-v1"),
            high_reward="return",
            squash_high_critic=True,
            high_kwargs=dict(n_sampled_goal=0),
            learner_kwargs=small,
        )
    # Goal-reaching envs keep the squash by default.
    assert isinstance(make_static_hac().level_1.critic.q_networks[0][-1], nn.LogSigmoid)


def test_earlier_reward_form_names_are_accepted_with_a_deprecation_warning():
    with pytest.warns(DeprecationWarning, match="top_reward='summed' is deprecated: use top_reward='return'"):
        model = make_static_hac(top_reward="summed")
    assert model.top_reward == "return"
