"""The one-off investigations of benchmarks/investigations/ (``pytest -m investigations``)."""

from __future__ import annotations

import pathlib
import sys
import textwrap
from typing import Any

import numpy as np
import pytest
from gymnasium.utils import seeding

BENCHMARKS = pathlib.Path(__file__).resolve().parent.parent / "benchmarks"
sys.path.insert(0, str(BENCHMARKS / "investigations"))
sys.path.insert(0, str(BENCHMARKS))

import critic_saturation  # noqa: E402
import drawbridge_delta_t  # noqa: E402
import hac_budget  # noqa: E402
import platforms_exploration  # noqa: E402
import platforms_oracle  # noqa: E402

pytestmark = pytest.mark.investigations


@pytest.mark.parametrize("thresholds", [[0.05, 0.2], [10.0, 10.0]])
def test_platforms_trace_lists_each_budgeted_subgoal_with_the_ball_when_it_was_due(
    thresholds: list[float], monkeypatch: pytest.MonkeyPatch
) -> None:
    import gymnasium as gym

    import sb3_hits_envs  # noqa: F401
    from sb3_hits import HiTS, SubgoalSpec

    class RecordingEnv(gym.Wrapper):
        """Keeps every observation of the episode, the reset's first."""

        def reset(self, **kwargs: Any) -> Any:
            observation, info = self.env.reset(**kwargs)
            self.observations = [observation["observation"]]
            return observation, info

        def step(self, action: Any) -> Any:
            result = self.env.step(action)
            self.observations.append(result[0]["observation"])
            return result

    env = RecordingEnv(gym.make("Platforms-v1"))
    spec = env.unwrapped.subgoal_spec
    # Thresholds of 10 exceed the subgoal box's diameter: every timed subgoal is achieved.
    spec = SubgoalSpec(spec.space, thresholds=thresholds, groups=[[0, 1], [2, 3]], indices=[0, 1, 2, 3])
    hits = HiTS("MultiInputPolicy", "Platforms-v1", subgoal_spec=spec, subgoal_budget=4, seed=0)
    subgoals_returned: list[np.ndarray] = []  # the subgoal in the state predict returned at each step
    predict = hits.predict

    def recording_predict(*args: Any, **kwargs: Any) -> Any:
        action, state = predict(*args, **kwargs)
        subgoals_returned.append(state[0][0].copy())
        return action, state

    monkeypatch.setattr(hits, "predict", recording_predict)
    traced = platforms_exploration.trace_episode(hits, env, seed=0)
    assert len(traced) == 4 and traced[0].emitted_step == 0
    for entry, following in zip(traced, [*traced[1:], None]):
        assert entry.due_step == entry.emitted_step + max(1, int(np.ceil(entry.delta_t)))
        if following is not None:  # the next subgoal is emitted at the step this one is due
            assert following.emitted_step == entry.due_step
        # The subgoal pursued over the whole segment, and the ball's state after the segment's last step.
        for step in range(entry.emitted_step, entry.due_step):
            np.testing.assert_array_equal(subgoals_returned[step], entry.subgoal)
        ball = spec.achieved_subgoal(env.observations[entry.due_step][None])
        np.testing.assert_array_equal(entry.achieved_subgoal, ball[0])
        assert entry.achieved == bool(spec.is_achieved(ball, entry.subgoal[None])[0])
    if thresholds[0] == 10.0:
        assert all(entry.achieved for entry in traced)
    lines = platforms_exploration.trace_lines(traced, seed=0)
    assert len(lines) == 4 + 4 and lines[4].startswith(f"| 0 | ({traced[0].subgoal[0]:.2f}, ")


def test_oracle_waypoints_end_each_stage_and_split_long_ones() -> None:
    # Stage "a" covers steps 0-4 and "b" steps 5-7. With gaps of at most 2: "a" (5 steps from -1) in 3 pieces at
    # -1 + round(5k/3) = 1, 2, 4; "b" (3 steps from 4) in 2 pieces at 4 + round(1.5) = 6 and 7.
    stages = ["a"] * 5 + ["b"] * 3
    assert platforms_oracle.waypoint_steps(stages, max_gap=2) == [1, 2, 4, 6, 7]
    assert platforms_oracle.waypoint_steps(stages, max_gap=40) == [4, 7]
    with pytest.raises(ValueError, match="max_gap must be at least 1"):
        platforms_oracle.waypoint_steps(stages, max_gap=0)


def test_oracle_reference_is_the_scripted_solution() -> None:
    reference = platforms_oracle.scripted_reference(seed=0)
    assert reference.stages[0] == "approach" and reference.stages[-1] == "ledge"
    assert reference.states.shape == (len(reference.stages), 4)
    # The last state is at the goal: x = -0.5 ± 0.1, on the ledge (y = 0.45), within 0.05 of the goal.
    assert abs(reference.states[-1][1] - 0.45) < 0.01 and -0.65 < reference.states[-1][0] < -0.35


def test_oracle_reference_runs_in_the_env_the_run_was_trained_with() -> None:
    # platform1's velocity only acts once the ball touches it: the script's two episodes agree until then.
    default = platforms_oracle.scripted_reference(seed=0)
    original = platforms_oracle.scripted_reference(seed=0, env_kwargs={"original_platform1_velocity": True})
    before_platform1 = default.stages.index("transfer")
    np.testing.assert_array_equal(default.states[:before_platform1], original.states[:before_platform1])
    common = min(len(default.stages), len(original.stages))
    assert not np.array_equal(default.states[:common], original.states[:common])


@pytest.mark.parametrize(
    ("steps", "message"),
    [
        ([], "must be steps"),
        ([-1, 5], "must be steps"),
        ([3, 10], "must be steps"),
        ([2, 2], "must increase"),
        ([2, 8], "Δt of 6, above the run's Δt_max of 5"),
    ],
)
def test_oracle_waypoints_are_checked(steps: list[int], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        platforms_oracle.check_waypoints(steps, reference_length=10, delta_t_max=5.0)
    platforms_oracle.check_waypoints([0, 4, 9], reference_length=10, delta_t_max=5.0)


def test_critic_inspection_splits_the_higher_levels_targets() -> None:
    import gymnasium as gym
    import torch as th

    import sb3_hits_envs  # noqa: F401
    from sb3_hits import HiTS

    model = HiTS("MultiInputPolicy", gym.make("MomentumGate-v1"), subgoal_budget=None, delta_t_max=50, seed=0)
    model.learn(400)
    samples = model.high.replay_buffer.sample(64, env=None)
    parts = critic_saturation.target_parts(model.high, samples)
    with th.no_grad():
        head = model.high.critic.q_networks[0]
        features = model.high.critic.extract_features(samples.observations, model.high.critic.features_extractor)
        first_head_q = head(th.cat([features, samples.actions], dim=1)).squeeze(1).numpy()
    # The recorded pre-squash output is what the head's log-sigmoid turns into its Q-value.
    np.testing.assert_allclose(-np.logaddexp(0.0, -parts["pre-squash x"]), first_head_q, rtol=1e-5, atol=1e-6)
    assert np.all(parts["Q(s, a)"] <= first_head_q + 1e-6)  # the minimum over both heads
    np.testing.assert_array_equal(parts["reward r"], samples.rewards.squeeze(1).numpy())
    # No entropy part and no bootstrap on terminal transitions.
    done = samples.dones.squeeze(1).numpy() > 0
    assert np.all(parts["entropy part -γ·α·log π"][done] == 0) and np.all(parts["bootstrap γ·min Q'"][done] == 0)


def test_batch_composition_counts_penalties_under_either_draw() -> None:
    from gymnasium import spaces

    from sb3_hits.buffers import HierarchicalReplayBuffer

    box = spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float32)
    space = spaces.Dict({"observation": box, "achieved_goal": box, "desired_goal": box})
    buffer = HierarchicalReplayBuffer(
        100, space, spaces.Box(-1, 1, shape=(1,)), n_sampled_goal=3, future_offset=1,
        goal_reward_fn=lambda achieved, goal, actions, steps: (-np.ones(len(goal)), np.zeros(len(goal), bool)),
    )  # fmt: skip

    def add(length: int, hindsight: bool) -> None:
        column = np.zeros((length, 1), dtype=np.float32)
        observation = {"observation": column, "achieved_goal": column, "desired_goal": column}
        buffer.add_episode(observation, observation, column, -np.ones(length), np.arange(length) == length - 1,
                           hindsight=np.full(length, hindsight))  # fmt: skip

    add(10, True)
    for _ in range(3):
        add(1, False)
    np.random.seed(0)
    uniform = critic_saturation.batch_composition(buffer, 100_000, stored_copies=False)
    stored = critic_saturation.batch_composition(buffer, 100_000, stored_copies=True)
    # Uniform: 3 of 13 are penalties, 3/4 of the 9 with a later goal relabeled; stored copies: 3 and 24 of 37.
    np.testing.assert_allclose([uniform["testing penalties"], uniform["relabeled"]], [3 / 13, 27 / 52], atol=0.006)
    np.testing.assert_allclose([stored["testing penalties"], stored["relabeled"]], [3 / 37, 24 / 37], atol=0.006)
    assert buffer.stored_copies is False  # the buffer's own setting is left as it was
    # Fill the buffer of 100: 8 more episodes (positions 13-92), 3 penalties (93-95), then an episode that wraps
    # (96-99, 0-5) and cuts the first one, whose rest (6-9) can no longer be drawn.
    for _ in range(8):
        add(10, True)
    for _ in range(3):
        add(1, False)
    add(10, True)
    assert buffer.full and buffer.n_sampleable == 100 - 4
    stored = critic_saturation.batch_composition(buffer, 200_000, stored_copies=True)
    # Left: 9 episodes of 34 stored entries each and 6 penalties: 6 of 312 entries.
    np.testing.assert_allclose(stored["testing penalties"], 6 / 312, atol=0.003)


def test_actor_extremes_measure_the_original_clamps() -> None:
    import gymnasium as gym
    import torch as th

    import sb3_hits_envs  # noqa: F401
    from sb3_hits import HiTS

    model = HiTS("MultiInputPolicy", gym.make("MomentumGate-v1"), subgoal_budget=None, delta_t_max=50, seed=0)
    model.learn(200)
    actor = model.low.actor
    with th.no_grad():
        # Constant outputs: mean 4 (past the original's ±3) and log σ -8 (below log 1e-3 = -6.91).
        actor.mu.weight.zero_()
        actor.mu.bias.fill_(4.0)
        actor.log_std.weight.zero_()
        actor.log_std.bias.fill_(-8.0)
    assert critic_saturation.actor_extremes(model.low, 32) == "| 4 | 100.00% | -8 … -8 | 100.00% |"
    with th.no_grad():
        actor.mu.bias.fill_(-2.5)
        actor.log_std.bias.fill_(1.5)
    assert critic_saturation.actor_extremes(model.low, 32) == "| 2.5 | 0.00% | 1.5 … 1.5 | 0.00% |"


def test_engine_comparison_runs_the_script_on_every_engine() -> None:
    pytest.importorskip("Box2D")
    import platforms_engines

    for name, make in platforms_engines.ENGINES.items():
        success, steps, on_platform1, gap = platforms_engines.run_episode(make(), 2.0, 0.0, seed=0)
        # The scripted controller's default launch phase solves every engine, riding platform1 on the way.
        assert success and on_platform1 and steps < 400, name
        assert 0.0 <= gap < 0.05
        # A launch far outside the window misses the elevator: no transfer, no success.
        success, steps, on_platform1, _ = platforms_engines.run_episode(make(), 3.4, 0.0, seed=0)
        assert not success and not on_platform1 and steps == 500, name
    table = platforms_engines.to_markdown(
        [
            {
                "engine": "e",
                "noise": 0.3,
                "episodes": 4,
                "success": 0.5,
                "onto_platform1": 0.75,
                "steps_to_goal": 350.0,
                "largest_gap": 0.012,
            }
        ],
        "python benchmarks/investigations/platforms_engines.py",
        [],
    )
    assert "| e | 0.3 | 4 | 0.50 | 0.75 | 350 | 0.012 |" in table and "Produced by" in table


def _write_stand_in_original(root: pathlib.Path, force_scale: float, tolerance: float) -> None:
    """
    A package named as the original's env module, holding PlatformsBox2D-v1 behind the original's old-gym API, with
    its force scaled by ``force_scale`` and success within ``tolerance`` of the goal (the env's own: 0.05).
    """
    package = root / "dyn_rl_benchmarks" / "envs"
    package.mkdir(parents=True)
    (root / "dyn_rl_benchmarks" / "__init__.py").write_text("")
    (package / "__init__.py").write_text("")
    (package / "platforms_env.py").write_text(
        textwrap.dedent(
            f"""
            import gym  # the stand-in installed by _gym_for_original
            import numpy as np
            from sb3_hits_envs.platforms.platforms_box2d import PlatformsBox2DEnv

            assert hasattr(gym, "GoalEnv") and hasattr(gym.spaces, "Box")


            class PlatformsEnv:
                def __init__(self):
                    self.env = PlatformsBox2DEnv()
                    self.episode = 0

                def _split(self, obs):
                    o = np.asarray(obs["observation"], dtype=np.float64)
                    parts = {{"position": o[:2], "velocity": o[2:4], "ang_vel": o[4:5]}}
                    parts.update(platform0=o[5:9], platform1=o[9:13])
                    return {{"observation": parts, "desired_goal": obs["desired_goal"]}}

                def reset(self):
                    obs, _ = self.env.reset(seed=self.episode)
                    self.episode += 1
                    return self._split(obs)

                def step(self, action):
                    obs, *_ = self.env.step(({force_scale} * np.asarray(action)).astype(np.float32))
                    distance = np.linalg.norm(obs["achieved_goal"] - obs["desired_goal"])
                    reward = 0.0 if distance <= {tolerance} else -1.0
                    return self._split(obs), reward, reward == 0.0, {{}}
            """
        )
    )


@pytest.mark.parametrize("variant", ["same", "weaker force", "wider goal", "narrower goal"])
def test_original_env_comparison(tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch, variant: str) -> None:
    pytest.importorskip("Box2D")
    import platforms_engines

    variants = {
        "same": (1.0, 0.05),
        "weaker force": (0.9, 0.05),
        "wider goal": (1.0, 0.1),
        "narrower goal": (1.0, 0.03),
    }
    force_scale, tolerance = variants[variant]
    _write_stand_in_original(tmp_path, force_scale, tolerance)
    monkeypatch.syspath_prepend(str(tmp_path))
    gym_before, random_state = sys.modules.get("gym"), np.random.get_state()[1].copy()
    try:
        results = {
            one_world: platforms_engines.original_difference(np.array([2.0, 3.4]), 0.0, 2, one_world)
            for one_world in (True, False)
        }
    finally:  # each parametrisation imports its own stand-in
        for name in [name for name in sys.modules if name.startswith("dyn_rl_benchmarks")]:
            del sys.modules[name]
    assert sys.modules.get("gym") is gym_before  # the stand-in is gone after the import
    np.testing.assert_array_equal(np.random.get_state()[1], random_state)  # NumPy's global generator untouched
    assert results[True] == results[False]  # the stand-in behaves the same whether or not it is rebuilt
    result = results[True]
    # Launch phase 2.0 solves (both seeds), 3.4 misses the elevator.
    expected = {
        "same": dict(agreeing=4, largest=0.0, mismatched_steps=0, solved_same_step=2, solved_different_steps=0),
        # The "original" reaches its wider goal first: one step with differing rewards per solved episode, after
        # which it stops and nothing more is compared.
        "wider goal": dict(agreeing=4, largest=0.0, mismatched_steps=2, solved_same_step=0, solved_different_steps=2),
    }
    if variant in expected:
        assert result == {"episodes": 4, **expected[variant], "solved_original_only": 0, "solved_twin_only": 0}
    elif variant == "narrower goal":
        # The twin solves first; the "original" goes on, driven by its own observations, and solves later or not.
        assert result["agreeing"] == 4 and result["largest"] == 0.0 and result["mismatched_steps"] == 2
        assert result["solved_different_steps"] + result["solved_twin_only"] == 2 and result["solved_same_step"] == 0
    else:
        # A 10% weaker force on the "original" side shows up in every episode's observations.
        assert result["episodes"] == 4 and result["agreeing"] == 0 and result["largest"] > 0.01
    text = platforms_engines.original_to_markdown(
        {"version": "1.0.3", "noise": 0.0, "seeds": 2, "one world": result, "a new world per episode": result}
    )
    assert f"agree to 1e-4 at every step in {result['agreeing']} of 4 episodes" in text
    assert f"at different steps {result['solved_different_steps']}" in text


def test_box2d_moves_the_ball_faster_than_the_clip_it_reports() -> None:
    pytest.importorskip("Box2D")
    import platforms_engines

    pymunk = platforms_engines.ground_motion(platforms_engines.ENGINES["pymunk (Platforms-v1)"]())
    box2d = platforms_engines.ground_motion(platforms_engines.ENGINES["Box2D, true platform1 velocity"]())
    # pymunk moves bodies with the velocity of the previous step: the clipped 0.9 m/s.
    assert pymunk["travel_speed"] == pytest.approx(0.9, abs=1e-3)
    # Box2D first adds the force's F/m·dt = 0.1 / (π·0.05²) / 60 = 0.2122 m/s, takes off at most the sliding
    # friction's μ·g·dt = 0.2·9.8 / 60 = 0.0327 m/s, moves the ball, and only then is the velocity clipped.
    assert box2d["travel_speed"] == pytest.approx(0.9 + 0.2122 - 0.0327, abs=0.01)
    assert pymunk["reported_speed"] == pytest.approx(0.9) and box2d["reported_speed"] == pytest.approx(0.9)


def test_tennis_engines_racket_speed_and_held_actions() -> None:
    pytest.importorskip("Box2D")
    import tennis_engines

    from sb3_hits_envs.tennis2d import Tennis2DEnv

    env = Tennis2DEnv()
    env.reset(seed=0)
    assert tennis_engines.racket_speed(env) == 0.0
    # The whole arm turning at 1 rad/s about its base (joint velocities 1, 0, 0): the racket's centre, at
    # (1.010607, 0.717713) in the initial pose, moves at its distance from the base, 0.717791 m/s.
    for body in env._links:
        body.angular_velocity = 1.0
    assert tennis_engines.racket_speed(env) == pytest.approx(0.717791, abs=1e-6)
    actions = tennis_engines.held_random_actions(seed=0, steps=25, hold=10)
    assert actions.shape == (25, 3)
    np.testing.assert_array_equal(actions[:10], np.repeat(actions[:1], 10, axis=0))
    assert not np.array_equal(actions[9], actions[10])
    statistics = tennis_engines.run_engine(Tennis2DEnv, episodes=2, hold=10)
    # The pymunk env applies the gun's spin, N(0, 5) drawn after height, speed and angle: none above 20 here.
    drawn = []
    for seed in (0, 1):
        rng = seeding.np_random(seed)[0]
        rng.normal(1.2, 0.1), rng.normal(5.4, 0.2), rng.uniform(-0.1 * np.pi, 0.1 * np.pi)
        drawn.append(abs(rng.normal(0.0, 5.0)))
    assert statistics["reset_spin_abs_median"] == pytest.approx(float(np.median(drawn)), rel=1e-5)
    assert statistics["fast_spin_share"] == 0.0
    assert statistics["racket_speed_p90"] >= statistics["racket_speed_median"] > 0.0


def test_drawbridge_delta_t_reads_the_evaluations(tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "run.csv").write_text(
        "steps,success_rate,mean_return,mean_delta_t\n10000,0.0,-1000.0,76.4\n50000,0.2,-950.0,\n100000,1.0,-700.0,150.6\n"
    )
    monkeypatch.setattr(drawbridge_delta_t, "RESULTS", tmp_path)
    rows = drawbridge_delta_t.evaluations("run")
    assert drawbridge_delta_t.first_success(rows) == "50,000"
    # The evaluation at 5e4 has no Δt recorded; none was made at 2e5.
    assert [drawbridge_delta_t.delta_t_at(rows, steps) for steps in (10_000, 50_000, 100_000, 200_000)] == [
        "76", "–", "151", "–"
    ]  # fmt: skip
    assert drawbridge_delta_t.first_success(rows[:1]) == "never"


class _SailsAtOnce:
    """A scripted stand-in for a HAC model: full sails from the start, a new top-level subgoal every 100 steps."""

    subgoal_budget = 5

    def predict(self, observation: Any, state: Any = None, deterministic: bool = True) -> tuple[np.ndarray, Any]:
        steps = 0 if state is None else state[2] + 1
        counts = np.array([[steps % 100, steps // 100]])
        return np.array([1.0], dtype=np.float32), (None, counts, steps)

    def budget_exhausted(self, state: Any) -> np.ndarray:
        return state[1][:, 1] >= self.subgoal_budget


def test_hac_budget_follows_an_episode_past_its_budget() -> None:
    import gymnasium as gym

    import sb3_hits_envs  # noqa: F401

    env = gym.make("Drawbridge-v1")
    episode = hac_budget.run_episode(_SailsAtOnce(), env, seed=0, max_steps=1000)
    # Unfurling at once pins the ship at the bridge (4.3) until it opens and reaches the goal with a return of
    # −853 (SPEC: "unfurl at once" ≈ −853): the goal at step 854, past the budget that ended at step 500.
    assert episode.subgoal_lengths[:8] == [100] * 8
    assert episode.budget_end_step == 500
    assert episode.state_at_budget_end == pytest.approx(4.3, abs=0.01)
    assert episode.goal_step == 854 and not episode.reached_within_budget
    assert hac_budget.evaluated_return(episode, 1000) == -1000
    within_budget = hac_budget.Episode(budget_end_step=900, goal_step=854)
    assert within_budget.reached_within_budget and hac_budget.evaluated_return(within_budget, 1000) == -853
    assert hac_budget.evaluated_return(hac_budget.Episode(), 1000) == -1000


def test_hac_budget_reads_the_pendulum_angle_from_upright() -> None:
    # [cos θ, sin θ, θ̇]: upright is 0°, hanging 180°, a quarter turn either way 90°.
    for angle, degrees in ((0.0, 0.0), (np.pi, 180.0), (-np.pi / 2, 90.0), (np.pi / 3, 60.0)):
        observation = {"observation": np.array([np.cos(angle), np.sin(angle), 0.0], dtype=np.float32)}
        assert hac_budget.pendulum_angle(observation) == pytest.approx(degrees, abs=1e-4)
