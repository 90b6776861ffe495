"""sb3_hits.diagnostics: the measurements of a run, derived by hand for a scripted higher level, and the findings."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from sb3_hits import HiTS
from sb3_hits.diagnostics import DiagnosticsCallback, HiTSDiagnosis, diagnose, findings, format_diagnosis

SMALL = dict(learner_kwargs=dict(buffer_size=1000, batch_size=8, learning_starts=10_000))


class StandStillHiTS(HiTS):
    """
    A scripted hierarchy: every timed subgoal is the current state with Δt = 5, and the cart never accelerates
    (MomentumGate ignores actions ≤ 0), so every subgoal is achieved when due.
    """

    def predict(
        self,
        observation: dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        assert self.subgoal_spec is not None
        if state is None or state[1][0] <= 0:
            subgoal = self.subgoal_spec.achieved_subgoal(np.asarray(observation["observation"]))[None]
            used = np.array([1 if state is None else int(state[2][0]) + 1])
            state = (subgoal, np.array([5.0]), used)
        return np.array([-1.0], dtype=np.float32), (state[0], state[1] - 1.0, state[2])


def test_a_scripted_run_is_measured_exactly() -> None:
    model = StandStillHiTS("MultiInputPolicy", "MomentumGate-v1", seed=0, **SMALL)
    diagnosis = diagnose(model, gym.make("MomentumGate-v1"), n_episodes=2)
    # T = 100 steps of Δt = 5: 20 subgoals per episode, all achieved (the cart stands still), none at Δt_max = 10.
    assert diagnosis.success_rate == 0.0 and diagnosis.mean_episode_length == 100.0
    assert diagnosis.subgoals_per_episode == 20.0 and diagnosis.subgoal_achievement_rate == 1.0
    assert diagnosis.mean_delta_t == 5.0 and diagnosis.longest_delta_t_share == 0.0
    assert diagnosis.shortest_delta_t_share == 0.0 and diagnosis.budget_ended == 0.0
    # Subgoal (x, v / v_max) = (-0.5, 0): the velocity sits at the space's lower bound 0, the position does not.
    assert diagnosis.subgoal_at_bound_share == 0.5
    assert diagnosis.delta_t_max == 10.0 and diagnosis.subgoal_budget is None
    assert diagnosis.high_q_floor == pytest.approx(-1 / (1 - 0.97))
    assert diagnosis.high_entropy_coefficient == pytest.approx(1.0)  # SAC's "auto" starts at 1
    assert diagnosis.high_initial_q is not None
    assert any("the higher level's plan (where and when) is what fails" in message for message in diagnosis.messages)
    assert any("50% of the subgoal coordinates lie at the bounds" in message for message in diagnosis.messages)


def test_a_budget_that_ends_episodes_early_is_found() -> None:
    model = StandStillHiTS("MultiInputPolicy", "MomentumGate-v1", subgoal_budget=4, seed=0, **SMALL)
    diagnosis = diagnose(model, gym.make("MomentumGate-v1"), n_episodes=2)
    # The 5th subgoal would be emitted at step 20: the budget ends the episode there, 80 steps before T.
    assert diagnosis.mean_episode_length == 20.0 and diagnosis.subgoals_per_episode == 4.0
    assert diagnosis.budget_ended == 1.0
    assert diagnosis.messages[0].startswith("The subgoal budget ends 100% of the episodes before the time limit T=100")
    assert "4 subgoals of the chosen Δt (mean 5.0) cover about 20 steps" in diagnosis.messages[0]


def test_the_return_of_never_reaching_the_goal_counts_the_delta_t_cost() -> None:
    model = StandStillHiTS("MultiInputPolicy", "MomentumGate-v1", delta_t_cost=0.6, seed=0, **SMALL)
    diagnosis = diagnose(model, gym.make("MomentumGate-v1"), n_episodes=1)
    # Each subgoal of Δt = 5 of Δt_max = 10 costs 1 + 0.6 · 5 / 10 = 1.3; γ = 0.97: -1.3 / 0.03.
    assert diagnosis.high_q_floor == pytest.approx(-1.3 / 0.03)
    assert diagnosis.high_gamma == pytest.approx(0.97)


def _diagnosis(**values: Any) -> HiTSDiagnosis:
    defaults: dict[str, Any] = dict(
        episodes=10, success_rate=0.5, mean_episode_length=100.0, budget_ended=0.0, subgoals_per_episode=5.0,
        subgoal_achievement_rate=0.7, mean_delta_t=10.0, longest_delta_t_share=0.1, shortest_delta_t_share=0.1,
        subgoal_at_bound_share=0.0, high_entropy_coefficient=0.1, high_initial_q=-5.0, high_q_floor=-33.3,
        high_gamma=0.97, delta_t_max=30.0, subgoal_budget=None, max_episode_steps=100, deterministic=True,
    )  # fmt: skip
    return HiTSDiagnosis(**{**defaults, **values})


@pytest.mark.parametrize(
    ("values", "expected"),
    [
        ({}, "Nothing stands out: success 50%, subgoals achieved when due 70%, mean Δt 10.0 of 30."),
        ({"success_rate": 0.95}, "The policy reaches the goal in 95% of the episodes."),
        ({"subgoal_achievement_rate": 0.2}, "The lower level achieves 20% of the timed subgoals that come due"),
        ({"longest_delta_t_share": 0.8}, "80% of the subgoals use Δt = Δt_max (30 steps)"),
        ({"shortest_delta_t_share": 0.6}, "60% of the subgoals last at most two steps"),
        ({"high_entropy_coefficient": 1e-4}, "The higher level's entropy coefficient is 1.0e-04"),
        ({"high_initial_q": -30.0}, "The higher level's critic values the episodes' start at -30.0, near the lowest"),
        # γ = 1 - 1/33.3 ≈ 0.97: -(1 - γⁿ)/(1 - γ) = -8 gives γⁿ = 0.76, n = ln 0.76 / ln 0.97 ≈ 9.
        (
            {"high_initial_q": -8.0, "success_rate": 0.0, "subgoal_achievement_rate": 0.5},
            "The higher level's critic values the episodes' start at -8.0 (the goal about 9 subgoals away), yet",
        ),
    ],
)
def test_each_finding_fires_on_its_measurement(values: dict[str, Any], expected: str) -> None:
    messages = findings(_diagnosis(**values))
    assert len(messages) == 1 and messages[0].startswith(expected)


def test_the_report_lists_measurements_then_findings() -> None:
    text = format_diagnosis(_diagnosis(messages=["a finding"]))
    assert text.splitlines()[0].split() == ["episodes", "10"]
    assert "subgoal_achievement_rate  0.7" in text and text.endswith("\n\n- a finding")


def test_diagnose_refuses_other_models_and_the_callback_logs() -> None:
    with pytest.raises(TypeError, match="diagnose measures HiTS models"):
        diagnose(object(), gym.make("MomentumGate-v1"))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="check_freq must be at least 1"):
        DiagnosticsCallback(gym.make("MomentumGate-v1"), check_freq=0)
    model = HiTS("MultiInputPolicy", "MomentumGate-v1", seed=0, **SMALL)
    callback = DiagnosticsCallback(gym.make("MomentumGate-v1"), check_freq=100, n_episodes=1)
    model.learn(200, callback=callback)
    assert callback.last_diagnosis is not None and callback.last_diagnosis.episodes == 1
