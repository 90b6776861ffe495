"""
The hierarchies' observable behaviour is pinned: short seeded HiTS and HAC trainings (MomentumGate-v1,
Drawbridge-v1, an env that interrupts subgoals) give the numbers recorded in ``fixtures/engine_equivalence.json``
(episode returns and lengths, the hierarchy's statistics, sums and hashes of every level's replay buffer and of a
seeded batch from it, sums of the networks' parameters after training, evaluation results).

The fixture was written by ``tests/engine_equivalence.py`` on the code before the levels and the episode engine
were restructured, and must hold unchanged after. Integers, flags and hashes compare exactly; float sums compare
with rtol 1e-6, the round-off of summing the same float32 values in another order (no value itself may differ:
one changed reward or action would move the parameter sums by far more).
"""

from __future__ import annotations

import json
import math
import warnings
from typing import Any

import pytest
from engine_equivalence import FIXTURE, _runs, run

EXPECTED = json.loads(FIXTURE.read_text())

# Six short trainings (about 30 s): run with the whole suite, or alone when changing the engine.
pytestmark = pytest.mark.slow


def assert_same(actual: Any, expected: Any, where: str) -> None:
    if isinstance(expected, dict):
        assert isinstance(actual, dict) and sorted(actual) == sorted(expected), where
        for key in expected:
            assert_same(actual[key], expected[key], f"{where}/{key}")
    elif isinstance(expected, list):
        assert isinstance(actual, list) and len(actual) == len(expected), f"{where}: {actual} != {expected}"
        for index, (left, right) in enumerate(zip(actual, expected)):
            assert_same(left, right, f"{where}[{index}]")
    elif isinstance(expected, float):
        assert math.isclose(actual, expected, rel_tol=1e-6, abs_tol=1e-9), f"{where}: {actual} != {expected}"
    else:
        assert actual == expected, f"{where}: {actual!r} != {expected!r}"


def test_the_fixture_covers_every_run() -> None:
    assert sorted(EXPECTED) == sorted(_runs())


@pytest.mark.parametrize("name", sorted(_runs()))
def test_a_seeded_training_gives_the_recorded_numbers(name: str) -> None:
    with warnings.catch_warnings():
        # The interrupting env sits outside the registered HierarchyEpisodeEnd: the hierarchy resets it itself.
        warnings.simplefilter("ignore", UserWarning)
        assert_same(run(name), EXPECTED[name], name)
