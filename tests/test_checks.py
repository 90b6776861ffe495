"""The checks at the door let good input through unchanged, and can be switched off where they cost time."""

from __future__ import annotations

import inspect
import pathlib

import gymnasium as gym
import numpy as np
import pytest
from bad_inputs import SMALL, NaNAfter, hac, hits
from dynamic_goal_env import GateEnv

from sb3_hits import HAC, HiTS, checks


def test_one_reward_per_goal_is_accepted_as_a_column_too() -> None:
    np.testing.assert_array_equal(checks.check_batch_rewards(np.array([[0.0], [-1.0]]), 2), [0.0, -1.0])
    np.testing.assert_array_equal(checks.check_batch_rewards(np.float32(-1.0), 1), [-1.0])
    with pytest.raises(ValueError, match=r"returned shape \(2, 2\) for a batch of 2 goals"):
        checks.check_batch_rewards(np.zeros((2, 2)), 2)
    with pytest.raises(ValueError, match=r"non-finite reward \(nan\) for goal 1 of a batch of 2"):
        checks.check_batch_rewards(np.array([0.0, np.nan]), 2)


def test_the_finite_check_can_be_switched_off() -> None:
    env = gym.wrappers.TimeLimit(NaNAfter(GateEnv(gate=False), 7, "observation"), max_episode_steps=40)
    model = hits(env)
    model.check_finite = False
    model.learn(60)  # the NaN observations go through unchecked
    # Segments last at most delta_t_max = 40 / 2 steps: by step 60 one from after step 7 is stored.
    buffer = model.level_0.replay_buffer
    assert model.num_timesteps == 60 and np.isnan(buffer.observations["observation"][: buffer.pos]).any()


def test_a_finite_step_with_an_episode_end_passes_and_a_nan_terminal_observation_is_named() -> None:
    observations = {"observation": np.zeros((2, 3)), "achieved_goal": np.zeros((2, 1))}
    terminal = {"observation": np.zeros(3), "achieved_goal": np.zeros(1)}
    checks.check_finite_step("HiTS", 5, observations, np.zeros(2), [{}, {"terminal_observation": terminal}])
    terminal["observation"] = np.array([0.0, np.inf, 0.0])
    with pytest.raises(ValueError, match=r"env step 5 returned a non-finite terminal observation\['observation'\] "):
        checks.check_finite_step("HiTS", 5, observations, np.zeros(2), [{}, {"terminal_observation": terminal}])


def test_load_makes_an_env_id_into_its_env_and_keeps_the_saved_level_count(tmp_path: pathlib.Path) -> None:
    model = HiTS("MultiInputPolicy", "MomentumGate-v1", subgoal_budget=None, delta_t_max=50.0, **SMALL)
    model.save(tmp_path / "hits.zip")
    loaded = HiTS.load(tmp_path / "hits", env="MomentumGate-v1")  # SB3's ".zip" added
    assert loaded.env is not None and loaded.env.num_envs == 1
    assert loaded.env.get_attr("spec")[0].id == "MomentumGate-v1"
    hac(n_levels=3).save(tmp_path / "hac3.zip")
    assert HAC.load(tmp_path / "hac3.zip").n_levels == 3
    assert HAC.load(tmp_path / "hac3.zip", n_levels=3).n_levels == 3


def test_checked_constructors_keep_their_signatures_and_accept_numpy_numbers() -> None:
    parameters = inspect.signature(HiTS.__init__).parameters
    assert parameters["subgoal_budget"].annotation == "int | None" and parameters["subgoal_budget"].default is None
    model = hits(subgoal_budget=np.int64(4), delta_t_max=np.float32(10.0))
    assert model.subgoal_budget == 4 and model.delta_t_max == 10.0


def test_an_argument_annotated_with_other_types_is_left_to_the_algorithm() -> None:
    assert checks.annotation_kinds("int | None") == ["int", "None"]
    assert checks.annotation_kinds("GymEnv | str | None") is None
    assert checks.annotation_kinds("int | tuple[int, str] | None") is None
