"""benchmarks/own_env_defaults.py: the settings it compares and its tables, on hand-made run records."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import own_env_defaults as benchmark


def record(task: str, setting: str, successes: list[float]) -> dict:
    rows = [{"steps": 10_000 * (index + 1), "success_rate": value} for index, value in enumerate(successes)]
    return {"task": task, "setting": setting, "learner": "jax", "rows": rows}


def test_success_at_a_checkpoint_is_the_last_evaluation_up_to_it() -> None:
    run = record("DoorTiming-v0", "hits", [0.1, 0.4, 0.6])
    assert benchmark.success_at(run, 20_000) == 0.4 and benchmark.success_at(run, 25_000) == 0.4
    assert benchmark.success_at(run, 40_000) is None  # the run has not got there
    # An evaluation at the end of the episode that crossed 20,000 steps counts as at 20,000.
    late = {"rows": [{"steps": 10_050, "success_rate": 0.2}, {"steps": 20_120, "success_rate": 0.7}]}
    assert benchmark.success_at(late, 20_000) == 0.7 and benchmark.success_at(late, 10_000) == 0.2


def test_the_summary_averages_the_seeds_of_each_setting() -> None:
    runs = [
        record("DoorTiming-v0", "hits", [0.5, 1.0]),
        record("DoorTiming-v0", "hits", [0.0, 0.5]),
        record("DoorTiming-v0", "sac-her", [0.0]),
    ]
    lines = benchmark.compact_table(runs, [10_000, 20_000], ("hits", "sac-her"))
    assert lines[0] == "| task | hits at 10,000 | hits at 20,000 | sac-her at 10,000 | sac-her at 20,000 |"
    assert lines[2] == "| DoorTiming-v0 | 0.25 (2) | 0.75 (2) | 0.00 (1) | – |"


def test_the_settings_build_what_they_say() -> None:
    hits = benchmark.SETTINGS["hits"]("DoorTiming-v0", 0, "torch")
    assert hits.subgoal_budget is None and hits.delta_t_max == 15.0  # T = 150, no budget: T / 10
    assert [level.gradient_steps for level in hits.hierarchy_levels] == [0.5, 0.5]
    budget = benchmark.SETTINGS["hits-budget10"]("DoorTiming-v0", 0, "torch")
    assert budget.subgoal_budget == 10 and budget.delta_t_max == 15.0
    assert benchmark.SETTINGS["hits-dt-half-T"]("DoorTiming-v0", 0, "torch").delta_t_max == 75.0
    assert benchmark.SETTINGS["hits-dt-third-T"]("DoorTiming-v0", 0, "torch").delta_t_max == 50.0
    sac = benchmark.SETTINGS["sac-her"]("DoorTiming-v0", 0, "torch")
    assert sac.learning_rate == 1e-3 and sac.batch_size == 256 and sac.gradient_steps == -1
