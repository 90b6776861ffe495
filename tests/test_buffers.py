import numpy as np
import pytest
from gymnasium import spaces

from sb3_hits.buffers import (
    TIME_LEFT_KEY,
    HierarchicalReplayBuffer,
    HindsightSampling,
    normalized_time_left,
    rows_at,
)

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


def make_goal_buffer(buffer_size: int = 100, **kwargs) -> HierarchicalReplayBuffer:
    return HierarchicalReplayBuffer(
        buffer_size, goal_space(), spaces.Box(-1, 1, shape=(1,)), goal_reward_fn=goal_reward, **kwargs
    )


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
    buffer = make_goal_buffer(n_sampled_goal=1_000_000, future_offset=1)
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
    buffer = make_goal_buffer(n_sampled_goal=1_000_000, future_offset=0)
    add_goal_episode(buffer, np.array([1.0, 2.0]))
    np.random.seed(3)
    samples = buffer.sample(200)
    index = np.round(samples.actions.numpy()[:, 0] * 10).astype(int)
    goals = samples.observations["desired_goal"].numpy()[:, 0]
    own = goals == np.array([1.0, 2.0])[index]
    assert own.any()
    assert np.all(samples.rewards.numpy()[own, 0] == 0.0) and np.all(samples.dones.numpy()[own, 0] == 1.0)


def test_transitions_without_hindsight_are_never_relabeled():
    buffer = make_goal_buffer(n_sampled_goal=1_000_000)
    add_goal_episode(buffer, np.array([1.0, 2.0, 3.0]), hindsight=False)
    samples = buffer.sample(100)
    assert np.all(samples.observations["desired_goal"].numpy() == 5.0)


def test_overwritten_episodes_are_not_sampled():
    buffer = make_goal_buffer(buffer_size=5, n_sampled_goal=1)
    add_goal_episode(buffer, np.array([1.0, 1.0, 1.0]), goal=5.0)
    add_goal_episode(buffer, np.array([2.0, 2.0, 2.0]), goal=6.0)  # wraps: overwrites 1 transition of the first
    # Positions: [6, 5(old, cut), 5(old, cut), 6, 6]: the first episode's rest must not be sampled.
    assert buffer.n_sampleable == 3
    samples = buffer.sample(200)
    assert set(np.unique(samples.next_observations["observation"].numpy())) == {2.0}
    add_goal_episode(buffer, np.array([3.0]), goal=7.0)  # writes into the dead tail
    assert buffer.n_sampleable == 4


def test_sb3_style_add_caches_until_done():
    buffer = make_goal_buffer(buffer_size=20, n_envs=2)
    obs = {key: np.zeros((2, 1), dtype=np.float32) for key in ("observation", "achieved_goal", "desired_goal")}
    buffer.add(obs, obs, np.zeros((2, 1)), np.zeros(2), np.array([False, True]), [{}, {}])
    assert buffer.n_sampleable == 1  # env 1's episode is complete, env 0's is cached
    buffer.add(obs, obs, np.zeros((2, 1)), np.zeros(2), np.array([True, False]), [{}, {}])
    assert buffer.n_sampleable == 3


def test_goal_filter_restricts_hindsight_goals():
    buffer = make_goal_buffer(
        n_sampled_goal=1_000_000, hindsight_goal_filter=lambda achieved: achieved[..., 0] >= 3.0, future_offset=1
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


def relabeled_pairs(samples, achieved, unrelabeled_goal):
    """(transition index, goal's transition index) of each relabeled sample of a segment or episode."""
    index = np.round(samples.actions.numpy()[:, 0] * 10).astype(int)
    goals = samples.observations["desired_goal"].numpy()[:, 0]
    relabeled = goals != np.float32(unrelabeled_goal)
    goal_index = np.argmin(np.abs(achieved[None, :] - goals[relabeled, None]), axis=1)
    return index[relabeled], goal_index


def pair_shares(transitions, goals):
    pairs, counts = np.unique(np.stack([transitions, goals], axis=1), axis=0, return_counts=True)
    return {(int(i), int(j)): count / len(transitions) for (i, j), count in zip(pairs, counts)}


@pytest.mark.parametrize("future_pairs", [True, False])
def test_future_pairs_are_uniform_over_a_segments_pairs(future_pairs):
    buffer = make_timed_buffer(n_sampled_goal=1_000_000, hindsight_sampling="pair" if future_pairs else "transition")
    achieved = np.array([0.1, 0.2, 0.3])
    add_segment(buffer, achieved)
    np.random.seed(6)
    transitions, goals = relabeled_pairs(buffer.sample(60_000), achieved, 0.9)
    shares = pair_shares(transitions, goals)
    if future_pairs:
        # The 6 pairs (i, j >= i) of a 3-step segment, 1/6 each (the original's explicit hindsight copies).
        expected = {pair: 1 / 6 for pair in [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]}
    else:
        # SB3: the transition uniformly (1/3), then one of its 3 - i future goals.
        expected = {(0, 0): 1 / 9, (0, 1): 1 / 9, (0, 2): 1 / 9, (1, 1): 1 / 6, (1, 2): 1 / 6, (2, 2): 1 / 3}
    assert shares.keys() == expected.keys()
    for pair, share in expected.items():
        assert shares[pair] == pytest.approx(share, abs=0.01)


def test_future_pairs_with_strictly_later_goals():
    buffer = make_goal_buffer(n_sampled_goal=1_000_000, future_offset=1, hindsight_sampling="pair")
    achieved = np.array([1.0, 2.0, 3.0, 4.0])
    add_goal_episode(buffer, achieved)
    add_goal_episode(buffer, np.array([9.0]))  # one transition: no later goal, never relabeled
    np.random.seed(7)
    samples = buffer.sample(60_000)
    single = samples.next_observations["observation"].numpy()[:, 0] == 9.0
    assert np.all(samples.observations["desired_goal"].numpy()[single, 0] == 5.0)
    in_first = ~single
    transitions, goals = relabeled_pairs(_subset(samples, in_first), achieved, 5.0)
    shares = pair_shares(transitions, goals)
    assert shares.keys() == {(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)}
    for share in shares.values():
        assert share == pytest.approx(1 / 6, abs=0.01)


def test_future_pairs_of_transitions_that_may_be_relabeled_stay_uniform():
    buffer = make_goal_buffer(n_sampled_goal=1_000_000, hindsight_sampling="pair")
    achieved = np.array([1.0, 2.0, 3.0])
    add_goal_episode(buffer, achieved)
    buffer.hindsight[2, 0] = False  # the last transition may not get a hindsight goal, but may serve as one
    np.random.seed(10)
    transitions, goals = relabeled_pairs(buffer.sample(60_000), achieved, 5.0)
    shares = pair_shares(transitions, goals)
    # The 5 pairs of the two eligible transitions, 1/5 each of the relabeled entries.
    assert shares.keys() == {(0, 0), (0, 1), (0, 2), (1, 1), (1, 2)}
    for share in shares.values():
        assert share == pytest.approx(1 / 5, abs=0.01)


def _subset(samples, mask):
    return type(samples)(
        observations={key: value[mask] for key, value in samples.observations.items()},
        actions=samples.actions[mask],
        next_observations={key: value[mask] for key, value in samples.next_observations.items()},
        dones=samples.dones[mask],
        rewards=samples.rewards[mask],
    )


def test_future_pairs_keep_the_relabeled_values_of_the_moved_transition():
    buffer = make_timed_buffer(n_sampled_goal=1_000_000, hindsight_sampling="pair")
    achieved = np.array([0.1, 0.2, 0.3, 0.4])
    add_segment(buffer, achieved, delta_t=4.0)
    np.random.seed(8)
    samples = buffer.sample(2_000)
    transitions, goals = relabeled_pairs(samples, achieved, 0.9)
    relabeled = samples.observations["desired_goal"].numpy()[:, 0] != np.float32(0.9)
    # Observation, next observation and time all belong to the transition the pair moved to.
    observed = samples.observations["observation"].numpy()[relabeled, 0]
    reached = samples.next_observations["observation"].numpy()[relabeled, 0]
    assert np.allclose(observed, np.concatenate([[0.0], achieved[:-1]])[transitions])
    assert np.allclose(reached, achieved[transitions])
    steps_ahead = goals - transitions + 1
    assert np.allclose(samples.observations[TIME_LEFT_KEY].numpy()[relabeled, 0], 2 * steps_ahead / DELTA_T_MAX - 1)
    assert np.array_equal(samples.dones.numpy()[relabeled, 0], (steps_ahead == 1).astype(np.float32))


def test_fractional_time_left_spans_the_step_before_the_goal_is_due():
    buffer = make_timed_buffer(n_sampled_goal=1_000_000, fractional_time_left=True)
    achieved = np.array([0.1, 0.2, 0.3])
    add_segment(buffer, achieved)
    np.random.seed(9)
    samples = buffer.sample(20_000)
    transitions, goals = relabeled_pairs(samples, achieved, 0.9)
    relabeled = samples.observations["desired_goal"].numpy()[:, 0] != np.float32(0.9)
    steps_ahead = goals - transitions + 1
    # Back from the feature 2t/Δt_max - 1: t in (n - 1, n] before the transition, one less after it.
    time_left = (samples.observations[TIME_LEFT_KEY].numpy()[relabeled, 0] + 1) * DELTA_T_MAX / 2
    next_time_left = (samples.next_observations[TIME_LEFT_KEY].numpy()[relabeled, 0] + 1) * DELTA_T_MAX / 2
    assert np.all(time_left > steps_ahead - 1 - 1e-5) and np.all(time_left <= steps_ahead + 1e-5)
    assert np.allclose(next_time_left, time_left - 1, atol=1e-5)
    fraction = steps_ahead - time_left
    assert fraction.mean() == pytest.approx(0.5, abs=0.02) and fraction.std() == pytest.approx(12**-0.5, abs=0.02)
    # Reward and done still only when the goal is due at the next observation.
    due = steps_ahead == 1
    assert np.array_equal(samples.dones.numpy()[relabeled, 0], due.astype(np.float32))
    assert np.all(samples.rewards.numpy()[relabeled, 0][~due] == 0.0)


def test_buffers_pickled_before_pair_sampling_keep_sampling_as_they_did():
    buffer = make_timed_buffer(hindsight_sampling="pair", fractional_time_left=True)
    state = buffer.__getstate__()
    del state["hindsight_sampling"], state["fractional_time_left"], state["goal_candidates"]
    restored = HierarchicalReplayBuffer.__new__(HierarchicalReplayBuffer)
    restored.__setstate__(state)
    assert restored.hindsight_sampling == HindsightSampling.TRANSITION and restored.fractional_time_left is False
    # Buffers of the boolean options' time sample as those said.
    for flags, sampling in (({"stored_copies": True}, "copies"), ({"future_pairs": True}, "pair")):
        older = {key: value for key, value in state.items() if key != "hindsight_sampling"}
        restored = HierarchicalReplayBuffer.__new__(HierarchicalReplayBuffer)
        restored.__setstate__({**older, "future_pairs": False, "stored_copies": False, **flags})
        assert restored.hindsight_sampling == HindsightSampling(sampling)
        assert "stored_copies" not in restored.__dict__ and "future_pairs" not in restored.__dict__
    np.testing.assert_array_equal(restored.goal_candidates, buffer.goal_candidates)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"timed_goals": True, "hindsight_sampling": "pair", "goal_selection_strategy": "final"}, "'future' strategy"),
        ({"hindsight_sampling": "pair", "hindsight_goal_filter": lambda goals: goals[..., 0] > 0}, "goal filter"),
        ({"fractional_time_left": True}, "timed_goals=False"),
        ({"hindsight_sampling": "copies", "goal_selection_strategy": "final"}, "'future' strategy"),
        ({"hindsight_sampling": "everything"}, "is not one of"),
    ],
)
def test_sampling_options_refuse_what_they_cannot_do(kwargs, message):
    space = timed_space() if kwargs.get("timed_goals") else goal_space()
    extra = {"delta_t_max": DELTA_T_MAX} if kwargs.get("timed_goals") else {}
    with pytest.raises(ValueError, match=message):
        HierarchicalReplayBuffer(100, space, spaces.Box(-1, 1, shape=(1,)), **extra, **kwargs)


def add_higher_level_episode_with_penalties(buffer, n_subgoals=10, penalties=(2, 5, 8)):
    """An episode of ``n_subgoals`` transitions (achieved goals 1 … n), then one-step testing-penalty episodes."""
    add_goal_episode(buffer, np.arange(1.0, n_subgoals + 1), goal=50.0)
    for index in penalties:
        add_goal_episode(buffer, np.array([-float(index)]), hindsight=False, goal=50.0)


def test_stored_copies_are_min_k_and_the_future_transitions():
    buffer = make_goal_buffer(n_sampled_goal=3, future_offset=1, hindsight_sampling="copies")
    add_higher_level_episode_with_penalties(buffer)
    # Transition i of 10 has 9 - i strictly later ones: min(3, 9 - i); the penalties get none.
    np.testing.assert_array_equal(buffer.hindsight_copies(np.arange(13)), [3, 3, 3, 3, 3, 3, 3, 2, 1, 0, 0, 0, 0])
    inclusive = make_goal_buffer(n_sampled_goal=3, future_offset=0, hindsight_sampling="copies")
    add_goal_episode(inclusive, np.array([1.0, 2.0, 3.0]))
    np.testing.assert_array_equal(inclusive.hindsight_copies(np.arange(3)), [3, 2, 1])


@pytest.mark.parametrize("stored_copies", [False, True])
def test_stored_copies_give_the_original_batch_composition(stored_copies):
    buffer = make_goal_buffer(
        n_sampled_goal=3, future_offset=1, hindsight_sampling="copies" if stored_copies else "transition"
    )
    add_higher_level_episode_with_penalties(buffer)
    np.random.seed(4)
    samples = buffer.sample(200_000)
    achieved = samples.next_observations["achieved_goal"].numpy()[:, 0]
    goals = samples.observations["desired_goal"].numpy()[:, 0]
    penalty = achieved < 0
    relabeled = goals != 50.0
    assert not np.any(relabeled & penalty)
    # Stored copies: 37 entries (7 transitions of 4, then 3, 2, 1, and the 3 penalties); 24 of them relabeled.
    # SB3's draw: 13 transitions uniform, 3/4 of the 9 with a later goal relabeled.
    expected_penalty, expected_relabeled = (3 / 37, 24 / 37) if stored_copies else (3 / 13, 0.75 * 9 / 13)
    assert abs(penalty.mean() - expected_penalty) < 0.005
    assert abs(relabeled.mean() - expected_relabeled) < 0.005
    if stored_copies:
        # Transition 8 (one later goal) is drawn 2/37 of the time and relabeled half of those.
        eighth = achieved == 9.0
        assert abs(eighth.mean() - 2 / 37) < 0.003 and abs(relabeled[eighth].mean() - 0.5) < 0.02
        assert np.all(goals[eighth & relabeled] == 10.0)


def test_stored_copies_skip_overwritten_episodes():
    buffer = make_goal_buffer(buffer_size=5, n_sampled_goal=1, hindsight_sampling="copies")
    add_goal_episode(buffer, np.array([1.0, 1.0, 1.0]), goal=5.0)
    add_goal_episode(buffer, np.array([2.0, 2.0, 2.0]), goal=6.0)  # wraps and cuts the first episode
    samples = buffer.sample(500)
    assert set(np.unique(samples.next_observations["observation"].numpy())) == {2.0}


def test_stored_copies_count_penalties_out_with_inclusive_goals_too():
    # HAC's levels take goals from the transition's own next state (future_offset=0): a one-step penalty
    # episode would have one candidate, but it has no hindsight, so no copies.
    buffer = make_goal_buffer(n_sampled_goal=3, future_offset=0, hindsight_sampling="copies")
    add_higher_level_episode_with_penalties(buffer, n_subgoals=4, penalties=(1,))
    np.testing.assert_array_equal(buffer.hindsight_copies(np.arange(5)), [3, 3, 2, 1, 0])


def test_stored_copies_count_within_an_episode_that_wraps_around():
    buffer = make_goal_buffer(buffer_size=8, n_sampled_goal=3, future_offset=1, hindsight_sampling="copies")
    add_goal_episode(buffer, np.arange(1.0, 6.0), goal=50.0)  # positions 0-4
    add_goal_episode(buffer, np.arange(11.0, 17.0), goal=50.0)  # positions 5, 6, 7, 0, 1, 2
    wrapped = np.array([5, 6, 7, 0, 1, 2])
    np.testing.assert_array_equal(buffer.hindsight_copies(wrapped), [3, 3, 3, 2, 1, 0])
    # The first episode's rest (positions 3, 4) is cut: never drawn. Entries: 4 + 4 + 4 + 3 + 2 + 1 = 18.
    np.random.seed(5)
    drawn = buffer.draw_positions(180_000)
    shares = np.bincount(drawn, minlength=8) / len(drawn)
    np.testing.assert_allclose(shares, np.array([3, 2, 1, 0, 0, 4, 4, 4]) / 18, atol=0.004)


def test_stored_copies_hold_none_where_hindsight_goals_are_off():
    # HAC's top level with summed rewards sets her_ratio to 0: no relabeling, with or without stored copies.
    buffer = make_goal_buffer(n_sampled_goal=3, future_offset=1, hindsight_sampling="copies")
    add_higher_level_episode_with_penalties(buffer)
    buffer.her_ratio = 0.0
    assert not buffer.hindsight_copies(np.arange(13)).any()
    samples = buffer.sample(2_000)
    assert np.all(samples.observations["desired_goal"].numpy() == 50.0)


def test_buffers_pickled_before_stored_copies_bound_the_draw_by_their_longest_episode():
    buffer = make_goal_buffer(n_sampled_goal=3, future_offset=1)
    add_higher_level_episode_with_penalties(buffer)
    state = buffer.__getstate__()
    del state["_longest_episode"]
    restored = HierarchicalReplayBuffer.__new__(HierarchicalReplayBuffer)
    restored.__setstate__(state)
    assert restored._longest_episode == 10


def test_copies_with_a_goal_filter_count_and_draw_only_accepted_goals():
    # Goals are accepted only where the achieved goal's first entry is positive: transitions 2 and 4 of 6.
    buffer = make_goal_buffer(
        n_sampled_goal=3,
        future_offset=1,
        hindsight_sampling="copies",
        hindsight_goal_filter=lambda goals: goals[..., 0] > 0,
    )
    achieved = np.array([-1.0, -1.0, 1.0, -1.0, 2.0, -1.0])
    add_goal_episode(buffer, achieved)
    # Strictly later accepted goals: index 0 and 1 see {2, 4}, 2 and 3 see {4}, 4 and 5 none.
    np.testing.assert_array_equal(buffer.hindsight_copies(np.arange(6)), [2, 2, 1, 1, 0, 0])
    np.random.seed(0)
    samples = buffer.sample(4000)
    relabeled = samples.observations["desired_goal"].numpy()[:, 0]
    original = buffer.observations["desired_goal"][0, 0, 0]
    new_goals = relabeled[relabeled != original]
    assert set(np.unique(new_goals)) == {1.0, 2.0}
    # Entries: 6 transitions + 6 copies; 6 of 12 carry a hindsight goal, 4 of them goal 2.0 (from 0, 1, 2, 3).
    assert abs(len(new_goals) / 4000 - 6 / 12) < 0.03
    assert abs(np.mean(new_goals == 2.0) - 4 / 6) < 0.04


def pickled_buffer_arrays(buffer: HierarchicalReplayBuffer) -> dict[str, np.ndarray]:
    """Every array of a buffer, observation dicts flattened to ``observations.<key>``."""
    arrays = {}
    for name, value in vars(buffer).items():
        if isinstance(value, np.ndarray):
            arrays[name] = value
        elif isinstance(value, dict) and value and all(isinstance(item, np.ndarray) for item in value.values()):
            arrays.update({f"{name}.{key}": item for key, item in value.items()})
    return arrays


def test_a_pickled_buffer_that_is_not_full_stores_its_written_rows_and_loads_back_the_same():
    import pickle

    buffer = make_timed_buffer()
    add_segment(buffer, np.array([0.2, 0.5, 0.9]))
    add_segment(buffer, np.array([0.1, 0.3]))
    assert buffer.pos == 5 and not buffer.full
    data = pickle.dumps(buffer)
    restored = pickle.loads(data)
    original, loaded = pickled_buffer_arrays(buffer), pickled_buffer_arrays(restored)
    assert original.keys() == loaded.keys()
    for name in original:
        np.testing.assert_array_equal(loaded[name], original[name], err_msg=name)
        assert loaded[name].dtype == original[name].dtype, name
    # The unwritten rows come back as a new buffer has them: goal_source starts as True, the rest as zeros.
    assert restored.goal_source[5:].all() and not restored.observations["observation"][5:].any()
    # 5 of the 100 rows of each per-row array are stored.
    state = buffer.__getstate__()
    assert state["goal_source"].shape == (5, 1) and state["observations"]["observation"].shape == (5, 1, 1)
    assert state["_current_ep_start"].shape == (1,)
    for _ in range(19):
        add_segment(buffer, np.array([0.2, 0.5, 0.9, 0.4, 0.6]))
    assert buffer.full and len(pickle.dumps(buffer)) > len(data) + 95 * 40  # ≥ 40 bytes per row in its arrays
    # A full buffer pickles every row, and loads back the same.
    refilled = pickle.loads(pickle.dumps(buffer))
    for name, array in pickled_buffer_arrays(buffer).items():
        np.testing.assert_array_equal(pickled_buffer_arrays(refilled)[name], array, err_msg=name)
    # A restored buffer goes on storing and sampling where it stopped.
    restored.subgoal_achieved_fn = achieved_within  # a hierarchy attaches it again after loading
    add_segment(restored, np.array([0.4, 0.9]))
    assert restored.pos == 7 and restored.ep_length[5:7, 0].tolist() == [2, 2]
    assert restored.sample(8).observations["observation"].shape == (8, 1)


def test_rows_at_gathers_what_fancy_indexing_gathers() -> None:
    array = np.arange(5 * 1 * 3, dtype=np.float32).reshape(5, 1, 3)
    np.testing.assert_array_equal(rows_at(array, np.array([4, 0, 4])), [[12, 13, 14], [0, 1, 2], [12, 13, 14]])
    flags = np.array([[True], [False], [True], [False], [False]])
    np.testing.assert_array_equal(rows_at(flags, np.array([[0, 1], [2, 3]])), [[True, False], [True, False]])
    gathered = rows_at(array, np.array([1]))
    gathered[0, 0] = -1.0  # a new array: the buffer is untouched
    assert array[1, 0, 0] == 3.0
