"""Helpers of the benchmark scripts: hyperparameter overrides, the budget sweep's run names, Fig. S3 timing."""

from __future__ import annotations

import pathlib
import sys

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent / "benchmarks"))

import budget_sweep
import reproduce
import tennis_timing


def test_overrides_set_top_level_and_nested_values_without_touching_the_input() -> None:
    settings = {"subgoal_budget": 10, "learner_kwargs": {"batch_size": 512, "tau": 0.02}}
    changed = reproduce.apply_overrides(settings, ["subgoal_budget=20", "learner_kwargs.batch_size=256", "w=0.5"])
    assert changed == {"subgoal_budget": 20, "learner_kwargs": {"batch_size": 256, "tau": 0.02}, "w": 0.5}
    assert settings == {"subgoal_budget": 10, "learner_kwargs": {"batch_size": 512, "tau": 0.02}}


@pytest.mark.parametrize(("override", "message"), [("subgoal_budget", "not KEY=VALUE"), ("w.x=1", "not a nested")])
def test_bad_overrides_name_the_problem(override: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        reproduce.apply_overrides({"w": 2.0}, [override])


def test_budget_sweep_reuses_the_main_runs_for_the_files_own_budget() -> None:
    assert budget_sweep.budget_tag("hits", "Platforms-v1", 10) == ""
    assert budget_sweep.budget_tag("hits", "Platforms-v1", 20) == "budget20"
    assert budget_sweep.budget_tag("hac", "Platforms-v1", 5) == "budget5"


def hits_state(time_left: float, used: int) -> tuple[np.ndarray, ...]:
    return np.zeros((1, 2), np.float32), np.array([time_left]), np.array([used])


def hac_state(lower_count: int, top_count: int) -> tuple[np.ndarray, ...]:
    return np.zeros((1, 1, 2), np.float32), np.array([[lower_count, top_count]]), np.zeros((1, 1), bool)


def test_hits_subgoal_is_due_delta_t_after_the_step_that_emitted_it() -> None:
    # A timed subgoal with Δt = 4.5 emitted at step 0 leaves time_left 3.5 after the call: due at 4.5.
    assert tennis_timing.subgoal_due_time(True, None, hits_state(3.5, 1), 0) == pytest.approx(4.5)
    assert tennis_timing.subgoal_due_time(True, hits_state(3.5, 1), hits_state(2.5, 1), 1) is None
    # The second one, Δt = 10, emitted at step 5.
    assert tennis_timing.subgoal_due_time(True, hits_state(-0.5, 1), hits_state(9.0, 2), 5) == pytest.approx(15.0)


def test_hac_subgoal_ends_at_the_step_the_lower_level_hands_control_back() -> None:
    assert tennis_timing.subgoal_due_time(False, None, hac_state(1, 0), 0) is None
    assert tennis_timing.subgoal_due_time(False, hac_state(3, 0), hac_state(4, 0), 3) is None
    assert tennis_timing.subgoal_due_time(False, hac_state(4, 0), hac_state(1, 1), 7) == 7.0
