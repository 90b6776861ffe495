"""Models saved before the envs moved into subpackages name the old modules: those still import, lazily."""

from __future__ import annotations

import importlib
import subprocess
import sys
from pathlib import Path

import pytest

CHECKPOINT = Path(__file__).resolve().parents[1] / "benchmarks/results/UR5Reacher-v1/checkpoints/hits_seed1/model.zip"


def test_an_old_module_name_is_a_view_of_the_new_module() -> None:
    from sb3_hits_envs.mujoco import ur5

    old = importlib.import_module("sb3_hits_envs.ur5")
    assert old.ur5_achieved_subgoal is ur5.ur5_achieved_subgoal
    assert (
        importlib.import_module("sb3_hits_envs.base").SubgoalSpec
        is importlib.import_module("sb3_hits_envs.core").SubgoalSpec
    )


def test_importing_the_envs_loads_no_old_module_and_no_mujoco() -> None:
    loaded = "sorted(m for m in sys.modules if m.startswith(('mujoco', 'sb3_hits_envs.ur5')))"
    code = f"import sys, sb3_hits_envs; print({loaded})"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout == "[]\n"


@pytest.mark.slow
@pytest.mark.skipif(not CHECKPOINT.is_file(), reason="the committed UR5 checkpoint is not in this checkout")
def test_a_model_saved_in_the_flat_layout_loads() -> None:
    from sb3_hits import HiTS

    model = HiTS.load(CHECKPOINT)
    assert model.subgoal_spec is not None and model.subgoal_spec.subgoal_dim == 6
    assert model.subgoal_spec.achieved_subgoal_fn.__module__ == "sb3_hits_envs.mujoco.ur5"
