"""Test helpers: compare the replay buffers and parameters of two reproduction runs."""

from __future__ import annotations

import pathlib
import pickle
from typing import Any

import numpy as np
import torch as th


def buffer_contents(path: pathlib.Path) -> dict[str, dict[str, Any]]:
    """
    The stored transitions and bookkeeping of a pickled set of replay buffers, per level: every array, scalar and
    dict of arrays (the spaces are left out: their generators are seeded from the OS and never sampled).

    :param path: a file written by ``save_replay_buffer``
    """
    buffers = pickle.loads(path.read_bytes())
    if not isinstance(buffers, dict):
        buffers = {"level_0": buffers}
    contents: dict[str, dict[str, Any]] = {}
    for level, buffer in buffers.items():
        kept: dict[str, Any] = {}
        for name, value in vars(buffer).items():
            if isinstance(value, np.ndarray) or isinstance(value, (int, float, bool, str)):
                kept[name] = value
            elif isinstance(value, dict) and all(isinstance(item, np.ndarray) for item in value.values()):
                kept.update({f"{name}.{key}": item for key, item in value.items()})
        contents[level] = kept
    return contents


def assert_same_buffers(path: pathlib.Path, other: pathlib.Path) -> None:
    """Both files hold the same transitions at the same places, with the same sampling state."""
    first, second = buffer_contents(path), buffer_contents(other)
    assert first.keys() == second.keys()
    for level in first:
        assert first[level].keys() == second[level].keys(), level
        for name, value in first[level].items():
            if isinstance(value, np.ndarray):
                np.testing.assert_array_equal(value, second[level][name], err_msg=f"{level}.{name}")
            else:
                assert value == second[level][name], f"{level}.{name}: {value!r} != {second[level][name]!r}"


def assert_same_parameters(model: Any, other: Any) -> None:
    """Every level's networks (and SAC's entropy coefficients) hold bit-identical parameters."""
    for learner, other_learner in zip(getattr(model, "levels", [model]), getattr(other, "levels", [other])):
        state, other_state = learner.policy.state_dict(), other_learner.policy.state_dict()
        assert state.keys() == other_state.keys()
        for name, tensor in state.items():
            assert th.equal(tensor, other_state[name]), name
        if getattr(learner, "log_ent_coef", None) is not None:
            assert th.equal(learner.log_ent_coef, other_learner.log_ent_coef)
