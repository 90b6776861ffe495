import warnings

import gymnasium as gym
import numpy as np
import pytest
from dynamic_goal_env import GateEnv, make_gate_env
from gymnasium import spaces
from helpers import force_actions, make_static_hits, start_rollout, step
from sb3_contrib import TQC
from stable_baselines3 import DDPG, SAC, TD3
from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

from sb3_hits import HindsightSampling, HiTS, InterruptSubgoal, SubgoalSpec
from sb3_hits.buffers import TIME_LEFT_KEY

# Δt_max = 10: a scaled Δt of -0.5 is Δt = 2.5, so the lower level acts for ⌈2.5⌉ = 3 steps.
DELTA_T_2_5 = -0.5
FULL_SPEED = [1.0]  # x += 0.1 per step, from -0.4


def low_buffer_columns(model, length):
    buffer = model.low.replay_buffer
    return {
        "time": buffer.observations[TIME_LEFT_KEY][:length, 0, 0],
        "next_time": buffer.next_observations[TIME_LEFT_KEY][:length, 0, 0],
        "rewards": buffer.rewards[:length, 0],
        "dones": buffer.dones[:length, 0],
        "timeouts": buffer.timeouts[:length, 0],
        "ep_length": buffer.ep_length[:length, 0],
    }


def test_countdown_and_exact_number_of_low_steps():
    model = make_static_hits()
    force_actions(model, {1: [-0.1, DELTA_T_2_5], 0: FULL_SPEED})
    start_rollout(model)
    step(model, 2)
    assert model.low.replay_buffer.pos == 0  # the segment is still running
    np.testing.assert_allclose(model._rollout.time_left, [0.5])
    step(model, 1)
    columns = low_buffer_columns(model, 3)
    assert model.low.replay_buffer.pos == 3
    np.testing.assert_array_equal(columns["ep_length"], [3, 3, 3])
    # 2·(2.5 - k)/10 - 1 before step k and 2·(1.5 - k)/10 - 1 after it.
    np.testing.assert_allclose(columns["time"], [-0.5, -0.7, -0.9], atol=1e-6)
    np.testing.assert_allclose(columns["next_time"], [-0.7, -0.9, -1.1], atol=1e-6)


@pytest.mark.parametrize("scaled_delta_t, steps", [(-1.0, 1), (-0.8, 1), (-0.79, 2), (-0.2, 4), (1.0, 10)])
def test_lower_level_keeps_control_for_ceil_delta_t_steps(scaled_delta_t, steps):
    # Δt = (a + 1) / 2 · 10: 0 → 1 step (at least one), 1.0 → 1, 1.05 → 2, 4.0 → 4, 10 → 10.
    model = make_static_hits()
    force_actions(model, {1: [0.0, scaled_delta_t], 0: [0.0]})
    start_rollout(model)
    step(model, steps - 1)
    assert model.low.replay_buffer.pos == 0
    step(model, 1)
    assert model.low.replay_buffer.pos == steps


def test_low_reward_only_at_time_up():
    model = make_static_hits()
    force_actions(model, {1: [-0.1, DELTA_T_2_5], 0: FULL_SPEED})
    start_rollout(model)
    step(model, 3)  # x: -0.3, -0.2, -0.1 = the subgoal when the time is up
    columns = low_buffer_columns(model, 3)
    np.testing.assert_array_equal(columns["rewards"], [0.0, 0.0, 1.0])
    np.testing.assert_array_equal(columns["dones"], [0.0, 0.0, 1.0])
    np.testing.assert_array_equal(columns["timeouts"], [0.0, 0.0, 0.0])


def test_no_low_reward_for_reaching_the_subgoal_early():
    model = make_static_hits()
    force_actions(model, {1: [-0.2, DELTA_T_2_5], 0: FULL_SPEED})
    start_rollout(model)
    step(model, 3)  # x = -0.2 after step 2 (early), -0.1 at time-up: missed
    np.testing.assert_array_equal(low_buffer_columns(model, 3)["rewards"], [0.0, 0.0, 0.0])


def high_buffer(model):
    return model.high.replay_buffer


def test_hindsight_action_relabeling_only_when_missed():
    model = make_static_hits(delta_t_cost=1.0)
    force_actions(model, {1: [-0.1, DELTA_T_2_5], 0: FULL_SPEED})
    start_rollout(model)
    step(model, 6)  # two segments: budget 2 ends the episode
    buffer = high_buffer(model)
    assert buffer.pos == 2
    actions = buffer.actions[:2, 0]
    # Segment 1 reaches x = -0.1 = the subgoal: original action kept.
    np.testing.assert_allclose(actions[0], [-0.1, DELTA_T_2_5], atol=1e-6)
    # Segment 2 ends at x = 0.2 (missed): the achieved subgoal replaces the subgoal, Δt stays.
    np.testing.assert_allclose(actions[1], [0.2, DELTA_T_2_5], atol=1e-6)
    # Released reward: -1 (env goal not reached) - w·Δt/Δt_max = -1 - 2.5/10.
    np.testing.assert_allclose(buffer.rewards[:2, 0], [-1.25, -1.25])
    # The budget truncates the episode: the last transition bootstraps.
    np.testing.assert_array_equal(buffer.dones[:2, 0], [0.0, 1.0])
    np.testing.assert_array_equal(buffer.timeouts[:2, 0], [0.0, 1.0])


def test_penalty_only_for_missed_testing_subgoals_and_never_relabeled():
    model = make_static_hits(testing_fraction=1.0)
    force_actions(model, {1: [-0.1, DELTA_T_2_5], 0: FULL_SPEED})
    start_rollout(model)
    step(model, 6)
    buffer = high_buffer(model)
    assert buffer.pos == 3  # 2 transitions + 1 penalty (segment 2 missed; segment 1 achieved)
    np.testing.assert_array_equal(buffer.hindsight[:3, 0], [True, True, False])
    np.testing.assert_allclose(buffer.actions[2, 0], [-0.1, DELTA_T_2_5], atol=1e-6)  # the original action
    assert buffer.rewards[2, 0] == -2.0  # -subgoal_budget
    assert buffer.dones[2, 0] * (1 - buffer.timeouts[2, 0]) == 0.0  # bootstrapped
    buffer.her_ratio = 1.0
    np.random.seed(0)
    samples = buffer.sample(300)
    penalty_rows = samples.rewards.numpy()[:, 0] == -2.0
    assert penalty_rows.any()
    np.testing.assert_allclose(
        samples.observations["desired_goal"].numpy()[penalty_rows],
        np.repeat(buffer.observations["desired_goal"][2, 0][None], penalty_rows.sum(), axis=0),
    )


def test_lower_level_is_deterministic_while_testing_only_when_asked():
    calls = []
    model = make_static_hits(testing_fraction=1.0)  # the default
    assert model.deterministic_testing is True
    force_actions(model, {1: [-0.1, DELTA_T_2_5]}, calls)
    start_rollout(model)
    step(model, 2)
    low_calls = [deterministic for level, deterministic in calls if level == 0]
    assert all(bool(np.all(flags)) for flags in low_calls)
    stochastic = make_static_hits(testing_fraction=1.0, deterministic_testing=False)
    calls.clear()
    force_actions(stochastic, {1: [-0.1, DELTA_T_2_5]}, calls)
    start_rollout(stochastic)
    step(stochastic, 2)
    assert not any(bool(np.any(flags)) for level, flags in calls if level == 0)


def test_high_level_rewards_of_both_forms():
    model = make_static_hits(delta_t_max=20.0, delta_t_cost=2.0)
    achieved = np.array([[0.5], [0.0]], dtype=np.float32)
    goal = np.array([[0.5], [0.5]], dtype=np.float32)
    actions = np.array([[0.0, 0.0], [0.0, 0.0]], dtype=np.float32)  # Δt = 10 of Δt_max = 20
    rewards, terminals = model.high_level_reward(achieved, goal, actions, np.array([4, 4]))
    np.testing.assert_allclose(rewards, [0.0 - 2.0 * 0.5, -1.0 - 2.0 * 0.5])
    np.testing.assert_array_equal(terminals, [True, False])
    summed = make_static_hits(high_reward="return", subgoal_cost=1.0)
    rewards, _ = summed.high_level_reward(achieved, goal, actions, np.array([4, 4]), env_reward_sum=np.array([-3, -4]))
    np.testing.assert_allclose(rewards, [-4.0, -5.0])
    # Hindsight goals: every step before the last counts -1, the last step the env reward (0 on success).
    rewards, _ = summed.high_level_reward(achieved, goal, actions, np.array([4, 4]))
    np.testing.assert_allclose(rewards, [-3.0 - 1.0, -4.0 - 1.0])


def train_briefly(seed, steps=600):
    model = HiTS(
        "MultiInputPolicy",
        make_gate_env(),
        subgoal_budget=2,
        seed=seed,
        learner_kwargs=dict(buffer_size=5000, batch_size=32, policy_kwargs=dict(net_arch=[16]), gradient_steps=0.25),
    )
    return model.learn(steps)


def test_save_load_gives_identical_deterministic_actions(tmp_path):
    model = train_briefly(seed=1, steps=400)
    model.save(tmp_path / "hits")
    loaded = HiTS.load(tmp_path / "hits", env=make_gate_env())
    env = DummyVecEnv([make_gate_env for _ in range(3)])
    env.seed(5)
    observation = env.reset()
    state, loaded_state = None, None
    for _ in range(30):
        action, state = model.predict(observation, state=state, deterministic=True)
        loaded_action, loaded_state = loaded.predict(observation, state=loaded_state, deterministic=True)
        np.testing.assert_array_equal(action, loaded_action)
        observation, *_ = env.step(action)
    for original, restored in zip(model.levels, loaded.levels):
        assert original._n_updates == restored._n_updates > 0
        assert float(original.log_ent_coef.detach()) == float(restored.log_ent_coef.detach())


@pytest.mark.slow
def test_same_seed_gives_identical_runs():
    first, second = train_briefly(seed=3, steps=2000), train_briefly(seed=3, steps=2000)
    for level in (0, 1):
        a, b = first.levels[level].replay_buffer, second.levels[level].replay_buffer
        assert a.pos == b.pos > 0
        np.testing.assert_array_equal(a.actions[: a.pos], b.actions[: b.pos])
        np.testing.assert_array_equal(a.observations["observation"][: a.pos], b.observations["observation"][: b.pos])
    other = train_briefly(seed=4, steps=300)
    assert not np.array_equal(other.low.replay_buffer.actions[:50], first.low.replay_buffer.actions[:50])


def test_resume_with_replay_buffers(tmp_path):
    model = train_briefly(seed=2, steps=300)
    model.save(tmp_path / "model")
    model.save_replay_buffer(tmp_path / "buffers")
    loaded = HiTS.load(tmp_path / "model", env=make_gate_env())
    loaded.load_replay_buffer(tmp_path / "buffers")
    assert loaded.low.replay_buffer.pos == model.low.replay_buffer.pos
    updates_before = loaded.low._n_updates
    loaded.learn(200, reset_num_timesteps=False)
    assert loaded.num_timesteps == 500
    assert loaded.low._n_updates > updates_before


def test_sb3_callbacks_and_evaluation_work_unchanged(tmp_path):
    model = HiTS(
        "MultiInputPolicy",
        make_gate_env(),
        subgoal_budget=2,
        seed=0,
        learner_kwargs=dict(buffer_size=2000, batch_size=16, policy_kwargs=dict(net_arch=[8])),
    )
    eval_callback = EvalCallback(make_gate_env(), n_eval_episodes=2, eval_freq=100, log_path=str(tmp_path))
    checkpoint = CheckpointCallback(save_freq=150, save_path=str(tmp_path / "checkpoints"))
    model.learn(300, callback=[eval_callback, checkpoint], progress_bar=False)
    assert (tmp_path / "evaluations.npz").exists()
    assert len(list((tmp_path / "checkpoints").glob("*.zip"))) == 2
    mean_reward, _ = evaluate_policy(model, make_gate_env(), n_eval_episodes=2)
    assert -40.0 <= mean_reward <= 0.0
    # A single (non-vectorized) observation gives a single action.
    observation, _ = make_gate_env().reset(seed=0)
    action, state = model.predict(observation, deterministic=True)
    assert action.shape == (1,) and state is not None


def test_tensorboard_logs_levels_with_prefixes(tmp_path):
    model = HiTS(
        "MultiInputPolicy",
        make_gate_env(),
        subgoal_budget=2,
        seed=0,
        tensorboard_log=str(tmp_path),
        learner_kwargs=dict(buffer_size=2000, batch_size=16, policy_kwargs=dict(net_arch=[8])),
    )
    model.learn(400, log_interval=2)
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run = next(tmp_path.iterdir())
    accumulator = EventAccumulator(str(run))
    accumulator.Reload()
    tags = set(accumulator.Tags()["scalars"])
    assert {
        "high/train/critic_loss",
        "low/train/critic_loss",
        "rollout/success_rate",
        "hierarchy/subgoal_achievement_rate",
        "hierarchy/mean_delta_t",
    } <= tags


@pytest.mark.parametrize("high_class, low_class", [(TD3, SAC), (DDPG, TQC)])
def test_other_learner_classes_per_level(high_class, low_class):
    model = HiTS(
        "MultiInputPolicy",
        make_gate_env(),
        subgoal_budget=2,
        high_class=high_class,
        low_class=low_class,
        seed=0,
        learner_kwargs=dict(buffer_size=2000, batch_size=16, policy_kwargs=dict(net_arch=[8])),
    )
    model.learn(200)
    assert isinstance(model.high, high_class) and isinstance(model.low, low_class)
    critic_output = model.high.critic.q_networks[0][-1]
    assert isinstance(critic_output, __import__("torch").nn.LogSigmoid)


def test_no_gradient_steps_are_banked_while_a_level_has_nothing_to_sample():
    model = HiTS(
        "MultiInputPolicy",
        make_gate_env(),
        subgoal_budget=2,
        seed=0,
        learner_kwargs=dict(batch_size=16, gradient_steps=1.0, policy_kwargs=dict(net_arch=[8])),
    )
    # 500 env steps before anything was stored earn nothing (banked, they would all go to the first transitions).
    for level in model.hierarchy_levels:
        level.train(500, num_timesteps=500, progress_remaining=1.0)
    assert [level.gradient_step_credit for level in model.hierarchy_levels] == [0.0, 0.0]
    assert [level._n_updates for level in model.levels] == [0, 0]


def test_learning_starts_shorter_than_an_episode_does_not_crash():
    model = HiTS(
        "MultiInputPolicy",
        make_gate_env(),
        subgoal_budget=2,
        train_freq=1,
        seed=0,
        learner_kwargs=dict(buffer_size=2000, batch_size=16, learning_starts=5, policy_kwargs=dict(net_arch=[8])),
    )
    model.learn(100)
    assert model.low._n_updates > 0


@pytest.mark.parametrize("uniform_warmup", [True, False])
def test_warmup_actions_uniform_or_from_the_untrained_policy(uniform_warmup):
    import torch as th

    model = HiTS(
        "MultiInputPolicy",
        make_gate_env(),
        subgoal_budget=2,
        seed=0,
        random_action_fraction=0.0,
        learner_kwargs=dict(buffer_size=1000, learning_starts=10**9, policy_kwargs=dict(net_arch=[8])),
        low_kwargs=dict(uniform_warmup=uniform_warmup),
    )
    assert model.hierarchy_levels[0].uniform_warmup is uniform_warmup
    with th.no_grad():
        # A policy that always pushes right: pre-tanh mean 3, σ = e^-12 (a sample is tanh(3) to 1e-5).
        model.low.actor.mu.weight.zero_()
        model.low.actor.mu.bias.fill_(3.0)
        model.low.actor.log_std.weight.zero_()
        model.low.actor.log_std.bias.fill_(-12.0)
    step(model, 40)  # before learning_starts: its first segments are stored
    stored = model.low.replay_buffer.pos
    assert stored >= 20
    actions = model.low.replay_buffer.actions[:stored, 0, 0]
    if uniform_warmup:
        assert actions.min() < 0.0 < actions.max()  # uniform over [-1, 1]: 20 draws all near 0.995 cannot happen
    else:
        np.testing.assert_allclose(actions, np.tanh(3.0), atol=1e-4)


# ---------------------------------------------------------------- bad input
class NoComputeReward(GateEnv):
    compute_reward = None  # type: ignore[assignment]


def test_bad_inputs_raise_clear_errors():
    with pytest.raises(ValueError, match="goal-based environment"):
        HiTS(
            "MultiInputPolicy",
            gym.make("Pendulum-v1"),
            subgoal_spec=SubgoalSpec(spaces.Box(-1, 1, (1,)), 0.1, indices=[0]),
        )
    plain = make_gate_env()
    plain.unwrapped.subgoal_spec = None
    with pytest.raises(ValueError, match="No subgoal specification"):
        HiTS("MultiInputPolicy", plain)
    with pytest.raises(ValueError, match="out of range"):
        HiTS("MultiInputPolicy", make_gate_env(), subgoal_spec=SubgoalSpec(spaces.Box(-1, 1, (1,)), 0.1, indices=[7]))
    with pytest.raises(ValueError, match="compute_reward"):
        HiTS("MultiInputPolicy", gym.wrappers.TimeLimit(NoComputeReward(), 40))
    with pytest.raises(ValueError, match="delta_t_max must be at least 1"):
        HiTS("MultiInputPolicy", make_gate_env(), delta_t_max=0.5)
    with pytest.raises(ValueError, match="subgoal_budget must be at least 1"):
        HiTS("MultiInputPolicy", make_gate_env(), subgoal_budget=0)
    with pytest.raises(ValueError, match="delta_t_max = T / 10: the env has no registered time limit"):
        HiTS("MultiInputPolicy", GateEnv())
    with pytest.raises(ValueError, match="delta_t_max = T / subgoal_budget: the env has no registered time limit"):
        HiTS("MultiInputPolicy", GateEnv(), subgoal_budget=5)
    with pytest.raises(TypeError, match="Invalid keyword argument for level 1"):
        HiTS("MultiInputPolicy", make_gate_env(), high_kwargs=dict(learning_rat=1e-3))
    with pytest.raises(gym.error.Error, match="doesn't exist"):
        HiTS("MultiInputPolicy", "NoSuchEnv-v0")


@pytest.mark.parametrize("vec_env_class", [DummyVecEnv, pytest.param(SubprocVecEnv, marks=pytest.mark.slow)])
def test_vectorized_envs_keep_one_hierarchy_state_each(vec_env_class):
    env = vec_env_class([make_gate_env for _ in range(3)])
    model = HiTS(
        "MultiInputPolicy",
        env,
        subgoal_budget=2,
        seed=0,
        learner_kwargs=dict(buffer_size=4000, batch_size=16, policy_kwargs=dict(net_arch=[8])),
    )
    model.learn(600)
    assert model.num_timesteps == 600
    assert len(model._rollout.envs) == 3
    # Every lower-level segment is stored whole: lengths within one segment agree.
    buffer = model.low.replay_buffer
    starts, lengths = buffer.ep_start[: buffer.pos, 0], buffer.ep_length[: buffer.pos, 0]
    for position in range(buffer.pos):
        assert starts[position] <= position < starts[position] + lengths[position]
    assert lengths.max() <= np.ceil(model.delta_t_max)
    env.close()


def test_evaluate_hierarchy_ends_episodes_at_the_budget():
    from sb3_hits.evaluation import evaluate_hierarchy

    model = make_static_hits()
    force_actions(model, {1: [-0.1, DELTA_T_2_5], 0: FULL_SPEED})
    result = evaluate_hierarchy(model, make_gate_env(gate=False), n_eval_episodes=2, seed=0)
    assert result["lengths"] == [6, 6]  # 2 timed subgoals of ⌈2.5⌉ = 3 steps
    assert result["success_rate"] == 0.0 and result["mean_return"] == -6.0
    no_budget = make_static_hits(subgoal_budget=None)
    force_actions(no_budget, {1: [-0.1, DELTA_T_2_5], 0: FULL_SPEED})
    # Without a budget the episode runs until x = 0.5 is within 0.05 of the goal (0.546 for seed 0): 9 steps.
    assert evaluate_hierarchy(no_budget, make_gate_env(gate=False), n_eval_episodes=1, seed=0)["lengths"] == [9]


def test_load_applies_level_overrides(tmp_path):
    model = make_static_hits()
    model.save(tmp_path / "hits")
    loaded = HiTS.load(tmp_path / "hits", env=make_gate_env(gate=False), high_kwargs=dict(learning_rate=0.0123))
    assert loaded.high.learning_rate == 0.0123
    assert loaded.low.learning_rate == model.low.learning_rate


def test_hindsight_sampling_options_reach_the_levels_buffers():
    model = make_static_hits()
    low, high = model.low.replay_buffer, model.high.replay_buffer
    # The defaults: SB3's draw at the lower level, stored copies at the higher one.
    assert low.hindsight_sampling == HindsightSampling.TRANSITION and not low.fractional_time_left
    assert high.hindsight_sampling == HindsightSampling.COPIES and not high.fractional_time_left
    chosen = make_static_hits(low_kwargs=dict(hindsight_sampling="pair", fractional_time_left=True)).low.replay_buffer
    assert chosen.hindsight_sampling == HindsightSampling.PAIR and chosen.fractional_time_left
    with pytest.raises(ValueError, match="'future' strategy"):
        make_static_hits(low_kwargs=dict(goal_selection_strategy="final", hindsight_sampling="pair"))
    with pytest.raises(ValueError, match="only HiTS's lower level"):
        make_static_hits(high_kwargs=dict(fractional_time_left=True))
    with pytest.raises(ValueError, match="hindsight goal filter"):
        make_static_hits(
            hindsight_goal_filter=lambda goals: goals[..., 0] > 0, high_kwargs=dict(hindsight_sampling="pair")
        )
    with pytest.raises(ValueError, match="is not one of 'transition', 'pair', 'copies'"):
        make_static_hits(high_kwargs=dict(hindsight_sampling="stored"))
    # Copies and a goal filter go together (Tennis2D's higher level).
    filtered = make_static_hits(hindsight_goal_filter=lambda goals: goals[..., 0] > 0)
    assert filtered.high.replay_buffer.stored_copies


def test_earlier_sampling_flags_are_accepted_with_a_deprecation_warning():
    with pytest.warns(DeprecationWarning, match="hindsight_sampling='pair' or 'copies'"):
        model = make_static_hits(low_kwargs=dict(future_pairs=True), high_kwargs=dict(stored_copies=False))
    assert model.low.replay_buffer.hindsight_sampling == HindsightSampling.PAIR
    assert model.high.replay_buffer.hindsight_sampling == HindsightSampling.TRANSITION


def test_a_tested_segment_that_reaches_the_env_goal_is_not_penalized():
    # Goal 0.5: from -0.4 at full speed the env goal is reached at step 9, before Δt = 10 is up.
    env = make_gate_env(gate=False, goal_range=(0.5, 0.5))
    model = make_static_hits(env, subgoal_budget=2, testing_fraction=1.0)
    force_actions(model, {1: [0.9, 1.0], 0: FULL_SPEED})
    start_rollout(model)
    step(model, 9)
    buffer = high_buffer(model)
    assert model._episode_num == 1
    assert buffer.pos == 1  # the segment's transition, no penalty
    np.testing.assert_array_equal(buffer.hindsight[:1, 0], [True])
    assert buffer.rewards[0, 0] == 0.0 and buffer.dones[0, 0] == 1.0 and buffer.timeouts[0, 0] == 0.0


def crossing(x_value):
    return lambda observation, info: abs(float(observation["observation"][0]) - x_value) < 1e-6


def test_an_interruption_ends_the_segment_at_that_step():
    # Δt = 10, but the env interrupts when x reaches -0.1 (after 3 steps from -0.4 at full speed).
    env = InterruptSubgoal(make_gate_env(gate=False, goal_range=(0.95, 0.95)), crossing(-0.1))
    model = make_static_hits(env, subgoal_budget=2, testing_fraction=1.0)
    force_actions(model, {1: [0.9, 1.0], 0: FULL_SPEED})
    start_rollout(model)
    step(model, 3)
    low, high = model.low.replay_buffer, high_buffer(model)
    assert low.pos == 3 and high.pos == 0  # the high episode is stored when it ends
    np.testing.assert_array_equal(low.dones[:3, 0], [0.0, 0.0, 1.0])
    np.testing.assert_array_equal(low.timeouts[:3, 0], [0.0, 0.0, 1.0])  # cut short: bootstrapped
    transition = model._rollout.envs[0].high_episode.transitions[0]
    # Relabeled to the reached x = -0.1, its Δt to the elapsed 3 steps minus U(0, 1): in (2, 3].
    np.testing.assert_allclose(transition[2][0], -0.1, atol=1e-6)
    assert 2.0 <= model.decode_delta_t(transition[2][-1]) <= 3.0
    assert transition[5] == 3
    assert model._rollout.envs[0].high_episode.penalties == []  # an interrupted subgoal is not judged
    assert model._rollout.time_left[0] == 0.0 and model._rollout.envs[0].subgoals_used == 1
    step(model, 10)  # the second (last) subgoal runs its 10 steps: the budget ends the episode
    assert model._episode_num == 1 and low.pos == 13
    np.testing.assert_array_equal(high.segment_steps[:2, 0], [3, 10])


def test_an_interruption_of_the_last_subgoal_ends_the_episode_through_the_wrapper():
    env = InterruptSubgoal(make_gate_env(gate=False, goal_range=(0.95, 0.95)), crossing(-0.1))
    model = make_static_hits(env, subgoal_budget=1)
    force_actions(model, {1: [0.9, 1.0], 0: FULL_SPEED})
    start_rollout(model)
    assert model._interrupting_envs
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no direct reset: the wrapper truncated the step
        step(model, 3)
    assert model._episode_num == 1
    assert model._step_locals["infos"][0].get("hierarchy_truncated") is True
    np.testing.assert_array_equal(high_buffer(model).segment_steps[:1, 0], [3])


def test_the_lower_level_sees_and_is_rewarded_as_the_timed_goal_wrapper_shows_it():
    # Subgoal x = -0.1 due after Δt = 2.5: 3 steps at full speed from -0.4 reach it when due (reward 1 then).
    from sb3_hits import TimedGoalWrapper

    model = make_static_hits()
    force_actions(model, {1: [-0.1, DELTA_T_2_5], 0: FULL_SPEED})
    step(model, 3)
    buffer = model.low.replay_buffer
    wrapper = TimedGoalWrapper(make_gate_env(gate=False), delta_t_max=10.0)
    subgoal, delta_t = model.decode_timed_subgoal(np.array([-0.1, DELTA_T_2_5], dtype=np.float32))
    observation, _ = wrapper.reset(seed=0, options={"subgoal": subgoal, "delta_t": float(delta_t)})
    for index in range(3):
        next_observation, reward, terminated, truncated, _ = wrapper.step(np.array(FULL_SPEED, dtype=np.float32))
        for key, value in observation.items():
            np.testing.assert_array_equal(buffer.observations[key][index, 0], value, err_msg=key)
            np.testing.assert_array_equal(buffer.next_observations[key][index, 0], next_observation[key], err_msg=key)
        assert (buffer.rewards[index, 0], buffer.dones[index, 0]) == (reward, float(terminated))
        assert not truncated
        observation = next_observation
    assert terminated and buffer.pos == 3
    np.testing.assert_array_equal(buffer.rewards[:3, 0], [0.0, 0.0, 1.0])
