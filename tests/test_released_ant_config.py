"""AntFourRooms-v1's entries of rl_zoo_hyperparams/ hold the released configuration and build the runs' models."""

from __future__ import annotations

import pathlib
import sys
from typing import Any

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent / "benchmarks"))

import reproduce

ENV_ID = "AntFourRooms-v1"


def build(algo: str) -> Any:
    """The model ``reproduce.py run`` would start (no training)."""
    return reproduce.make_model(algo, ENV_ID, 0, reproduce.load_settings(algo, ENV_ID))


def assert_level(level: Any, learning_rate: float, tau: float, gamma: float, batch_size: int) -> None:
    assert level.learning_rate == pytest.approx(learning_rate)
    assert level.tau == pytest.approx(tau)
    assert level.gamma == pytest.approx(gamma)
    assert level.batch_size == batch_size
    assert level.policy.actor.latent_pi[0].out_features == 64
    assert len([layer for layer in level.policy.actor.latent_pi if hasattr(layer, "out_features")]) == 3


def test_hits_entry_is_the_released_configuration() -> None:
    model = build("hits")
    try:
        assert model.subgoal_budget == 22
        assert model.delta_t_max == pytest.approx(700 / 22)  # 31.8
        assert model.delta_t_min == pytest.approx(19.0)
        assert model.delta_t_cost == pytest.approx(1.211)
        assert_level(model.low, 9.289e-4, 0.001086, 0.99, 1024)
        assert_level(model.high, 2.733e-3, 0.001086, 0.97, 1024)
        assert model.low.ent_coef_tensor.item() == pytest.approx(0.002610)
        assert model.high.ent_coef_tensor.item() == pytest.approx(1.1267)
        assert [level.gradient_steps for level in model.hierarchy_levels] == pytest.approx([0.07, 0.07])
        # Released: HER "future" with k = 3 at both levels, testing penalty -(budget).
        assert model.low.replay_buffer.n_sampled_goal == model.high.replay_buffer.n_sampled_goal == 3
        assert model.testing_penalty == -22.0
    finally:
        model.env.close()


def test_hac_entry_is_the_released_configuration() -> None:
    model = build("hac")
    try:
        assert model.subgoal_budget == 17
        assert model.max_actions == [27]
        low, high = model.levels
        assert_level(low, 1.652e-3, 0.001710, 0.99, 1024)
        assert_level(high, 1.291e-3, 0.001710, 0.97, 1024)
        assert low.ent_coef_tensor.item() == pytest.approx(0.04873)
        # Released: α tuned towards -4.80, starting from log α = -5.
        assert high.target_entropy == pytest.approx(-4.80)
        assert high.log_ent_coef.item() == pytest.approx(-5.0, abs=1e-3)
        assert [level.gradient_steps for level in model.hierarchy_levels] == pytest.approx([0.07, 0.07])
    finally:
        model.env.close()


def test_sac_her_entry_is_the_released_configuration() -> None:
    model = build("sac")
    try:
        assert_level(model, 2.404e-3, 0.003290, 0.99, 1024)
        assert model.target_entropy == pytest.approx(-7.94)
        assert model.log_ent_coef.item() == pytest.approx(-1.0, abs=1e-3)
        # 0.07 gradient steps per env step: one every 14 steps.
        assert model.train_freq.frequency == 14 and model.gradient_steps == 1
        assert model.buffer_size == 1_200_000
    finally:
        model.env.close()
