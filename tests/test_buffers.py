import numpy as np
import pytest
from gymnasium import spaces

from sb3_hits.buffers import TIME_LEFT_KEY, HierarchicalReplayBuffer, normalized_time_left

DELTA_T_MAX = 10.0


def timed_space() -> spaces.Dict:
    box = spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float32)
    return spaces.Dict({"observation": box, "achieved_goal": box, "desired_goal": box, TIME_LEFT_KEY: box})


def achieved_within(achieved, goal):
    return np.abs(achieved[..., 0] - goal[..., 0]) < 0.05


def make_timed_buffer(**kwargs) -> HierarchicalReplayBuffer:
    return HierarchicalReplayBuffer(
        100,
        timed_space(),
        spaces.Box(-1, 1, shape=(1,)),
        timed_goals=True,
        delta_t_max=DELTA_T_MAX,
        subgoal_achieved_fn=achieved_within,
        **kwargs,
    )


def add_segment(buffer, achieved, delta_t=3.0, subgoal=0.9, actions=None):
    """A segment whose k-th transition reaches achieved[k]; time left before step k is delta_t - k."""
    length = len(achieved)
    time_left = delta_t - np.arange(length)
    previous = np.concatenate([[0.0], achieved[:-1]])
    column = lambda values: np.asarray(values, dtype=np.float32).reshape(-1, 1)  # noqa: E731
    goal = np.full(length, subgoal)
    buffer.add_episode(
        observations={
            "observation": column(previous),
            "achieved_goal": column(previous),
            "desired_goal": column(goal),
            TIME_LEFT_KEY: column(normalized_time_left(time_left, DELTA_T_MAX)),
        },
        next_observations={
            "observation": column(achieved),
            "achieved_goal": column(achieved),
            "desired_goal": column(goal),
            TIME_LEFT_KEY: column(normalized_time_left(time_left - 1, DELTA_T_MAX)),
        },
        actions=column(np.arange(length) / 10.0 if actions is None else actions),
        rewards=np.zeros(length),
        dones=np.arange(length) == length - 1,
    )


def test_timed_her_relabels_goal_and_time_and_recomputes_done():
    buffer = make_timed_buffer(n_sampled_goal=1_000_000)  # (almost) every sample relabeled
    achieved = np.array([0.1, 0.2, 0.3])
    add_segment(buffer, achieved)
    np.random.seed(0)
    samples = buffer.sample(400)
    index = np.round(samples.actions.numpy()[:, 0] * 10).astype(int)  # the transition's step in the segment
    goals = samples.observations["desired_goal"].numpy()[:, 0]
    time_obs = samples.observations[TIME_LEFT_KEY].numpy()[:, 0]
    time_next = samples.next_observations[TIME_LEFT_KEY].numpy()[:, 0]
    rewards = samples.rewards.numpy()[:, 0]
    dones = samples.dones.numpy()[:, 0]
    relabeled = goals != np.float32(0.9)
    assert relabeled.mean() > 0.99
    for k, goal, t_obs, t_next, reward, done in zip(
        index[relabeled],
        goals[relabeled],
        time_obs[relabeled],
        time_next[relabeled],
        rewards[relabeled],
        dones[relabeled],
    ):
        future = int(np.argmin(np.abs(achieved - goal)))  # the goal came from transition `future` >= k
        assert future >= k
        steps_ahead = future - k + 1
        # Hand-derived: time feature 2n/Δt_max - 1 before, 2(n-1)/Δt_max - 1 after the transition.
        assert t_obs == pytest.approx(2 * steps_ahead / DELTA_T_MAX - 1)
        assert t_next == pytest.approx(2 * (steps_ahead - 1) / DELTA_T_MAX - 1)
        assert reward == (1.0 if steps_ahead == 1 else 0.0)
        assert done == (1.0 if steps_ahead == 1 else 0.0)
    # Every future choice occurs, including later ones for the first transition.
    assert {(k, round(float(g), 1)) for k, g in zip(index[relabeled], goals[relabeled])} == {
        (0, 0.1),
        (0, 0.2),
        (0, 0.3),
        (1, 0.2),
        (1, 0.3),
        (2, 0.3),
    }


def test_timed_her_never_crosses_segments():
    buffer = make_timed_buffer(n_sampled_goal=1_000_000)
    add_segment(buffer, np.array([0.1, 0.2]))
    add_segment(buffer, np.array([0.7, 0.8]), actions=np.array([0.5, 0.6]))
    np.random.seed(1)
    samples = buffer.sample(300)
    first_segment = samples.actions.numpy()[:, 0] < 0.45
    goals = samples.observations["desired_goal"].numpy()[:, 0]
    assert np.all(goals[first_segment] < 0.25)
    assert np.all(goals[~first_segment] > 0.65)


def goal_space() -> spaces.Dict:
    box = spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float32)
    return spaces.Dict({"observation": box, "achieved_goal": box, "desired_goal": box})


def goal_reward(achieved, goal, actions, steps):
    success = np.abs(achieved[:, 0] - goal[:, 0]) < 0.05
    return np.where(success, 0.0, -1.0), success


def add_goal_episode(buffer, achieved, hindsight=True, goal=5.0):
    length = len(achieved)
    column = lambda values: np.asarray(values, dtype=np.float32).reshape(-1, 1)  # noqa: E731
    previous = np.concatenate([[0.0], achieved[:-1]])
    buffer.add_episode(
        observations={
            "observation": column(previous),
            "achieved_goal": column(previous),
            "desired_goal": column(np.full(length, goal)),
        },
        next_observations={
            "observation": column(achieved),
            "achieved_goal": column(achieved),
            "desired_goal": column(np.full(length, goal)),
        },
        actions=column(np.arange(length) / 10.0),
        rewards=-np.ones(length),
        dones=np.arange(length) == length - 1,
        timeouts=np.arange(length) == length - 1,
        hindsight=np.full(length, hindsight),
    )


def test_goal_her_strictly_later_goals_and_recomputed_done():
    buffer = HierarchicalReplayBuffer(
        100,
        goal_space(),
        spaces.Box(-1, 1, shape=(1,)),
        n_sampled_goal=1_000_000,
        future_offset=1,
        goal_reward_fn=goal_reward,
    )
    achieved = np.array([1.0, 2.0, 3.0])
    add_goal_episode(buffer, achieved)
    np.random.seed(2)
    samples = buffer.sample(400)
    index = np.round(samples.actions.numpy()[:, 0] * 10).astype(int)
    goals = samples.observations["desired_goal"].numpy()[:, 0]
    rewards, dones = samples.rewards.numpy()[:, 0], samples.dones.numpy()[:, 0]
    pairs = {(k, float(g)) for k, g in zip(index, goals)}
    # Transition k takes goals only from transitions > k; the last has none and stays real (goal 5.0).
    assert pairs == {(0, 2.0), (0, 3.0), (1, 3.0), (2, 5.0)}
    # No relabeled goal equals the transition's own next achieved goal, so rewards are -1, dones recomputed 0.
    relabeled = goals != 5.0
    assert np.all(rewards[relabeled] == -1.0) and np.all(dones[relabeled] == 0.0)
    # The real last transition keeps its stored reward; its end is a timeout, so it bootstraps.
    assert np.all(rewards[~relabeled] == -1.0) and np.all(dones[~relabeled] == 0.0)


def test_inclusive_future_rewards_own_goal_and_sets_done():
    buffer = HierarchicalReplayBuffer(
        100,
        goal_space(),
        spaces.Box(-1, 1, shape=(1,)),
        n_sampled_goal=1_000_000,
        future_offset=0,
        goal_reward_fn=goal_reward,
    )
    add_goal_episode(buffer, np.array([1.0, 2.0]))
    np.random.seed(3)
    samples = buffer.sample(200)
    index = np.round(samples.actions.numpy()[:, 0] * 10).astype(int)
    goals = samples.observations["desired_goal"].numpy()[:, 0]
    own = goals == np.array([1.0, 2.0])[index]
    assert own.any()
    assert np.all(samples.rewards.numpy()[own, 0] == 0.0) and np.all(samples.dones.numpy()[own, 0] == 1.0)


def test_transitions_without_hindsight_are_never_relabeled():
    buffer = HierarchicalReplayBuffer(
        100,
        goal_space(),
        spaces.Box(-1, 1, shape=(1,)),
        n_sampled_goal=1_000_000,
        goal_reward_fn=goal_reward,
    )
    add_goal_episode(buffer, np.array([1.0, 2.0, 3.0]), hindsight=False)
    samples = buffer.sample(100)
    assert np.all(samples.observations["desired_goal"].numpy() == 5.0)


def test_overwritten_episodes_are_not_sampled():
    buffer = HierarchicalReplayBuffer(
        5,
        goal_space(),
        spaces.Box(-1, 1, shape=(1,)),
        n_sampled_goal=1,
        goal_reward_fn=goal_reward,
    )
    add_goal_episode(buffer, np.array([1.0, 1.0, 1.0]), goal=5.0)
    add_goal_episode(buffer, np.array([2.0, 2.0, 2.0]), goal=6.0)  # wraps: overwrites 1 transition of the first
    # Positions: [6, 5(old, cut), 5(old, cut), 6, 6]: the first episode's rest must not be sampled.
    assert buffer.n_sampleable == 3
    samples = buffer.sample(200)
    assert set(np.unique(samples.next_observations["observation"].numpy())) == {2.0}
    add_goal_episode(buffer, np.array([3.0]), goal=7.0)  # writes into the dead tail
    assert buffer.n_sampleable == 4


def test_sb3_style_add_caches_until_done():
    buffer = HierarchicalReplayBuffer(
        20,
        goal_space(),
        spaces.Box(-1, 1, shape=(1,)),
        n_envs=2,
        goal_reward_fn=goal_reward,
    )
    obs = {key: np.zeros((2, 1), dtype=np.float32) for key in ("observation", "achieved_goal", "desired_goal")}
    buffer.add(obs, obs, np.zeros((2, 1)), np.zeros(2), np.array([False, True]), [{}, {}])
    assert buffer.n_sampleable == 1  # env 1's episode is complete, env 0's is cached
    buffer.add(obs, obs, np.zeros((2, 1)), np.zeros(2), np.array([True, False]), [{}, {}])
    assert buffer.n_sampleable == 3


def test_goal_filter_restricts_hindsight_goals():
    buffer = HierarchicalReplayBuffer(
        100,
        goal_space(),
        spaces.Box(-1, 1, shape=(1,)),
        n_sampled_goal=1_000_000,
        goal_reward_fn=goal_reward,
        hindsight_goal_filter=lambda achieved: achieved[..., 0] >= 3.0,
        future_offset=1,
    )
    add_goal_episode(buffer, np.array([1.0, 2.0, 3.0, 4.0]))
    np.random.seed(4)
    samples = buffer.sample(400)
    index = np.round(samples.actions.numpy()[:, 0] * 10).astype(int)
    goals = samples.observations["desired_goal"].numpy()[:, 0]
    # Only achieved goals 3 and 4 pass; the last transition has no later one and keeps its goal 5.
    pairs = {(k, float(g)) for k, g in zip(index, goals)}
    assert pairs == {(0, 3.0), (0, 4.0), (1, 3.0), (1, 4.0), (2, 4.0), (3, 5.0)}


def test_sample_batches_are_one_sample_split_in_order():
    buffer = make_timed_buffer(n_sampled_goal=3)
    add_segment(buffer, np.array([0.2, 0.5, 0.9, 0.7]), delta_t=4.0)
    add_segment(buffer, np.array([0.1, 0.3]), delta_t=2.0)
    np.random.seed(5)
    whole = buffer.sample(12)
    np.random.seed(5)
    batches = buffer.sample_batches(3, 4)
    assert len(batches) == 3
    for index, batch in enumerate(batches):
        rows = slice(4 * index, 4 * index + 4)
        for key in whole.observations:
            np.testing.assert_array_equal(batch.observations[key].numpy(), whole.observations[key].numpy()[rows])
            np.testing.assert_array_equal(
                batch.next_observations[key].numpy(), whole.next_observations[key].numpy()[rows]
            )
        for field in ("actions", "rewards", "dones"):
            assert getattr(batch, field).shape == (4, 1)
            np.testing.assert_array_equal(getattr(batch, field).numpy(), getattr(whole, field).numpy()[rows])
