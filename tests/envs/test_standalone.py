"""``sb3_hits_envs`` stands alone: importing an env loads neither torch nor Stable-Baselines3 nor ``sb3_hits``."""

from __future__ import annotations

import importlib.util
import os
import pathlib
import pkgutil
import subprocess
import sys

import sb3_hits_envs

ROOT = pathlib.Path(__file__).resolve().parents[2]
HEAVY_MODULES = ("torch", "stable_baselines3", "sb3_hits")
# Modules that import an optional dependency at import time.
OPTIONAL_DEPENDENCIES = {
    "sb3_hits_envs.mujoco.ball_in_cup": "dm_control",
    "sb3_hits_envs.mujoco.ant_four_rooms": "gymnasium_robotics",
}


def env_modules() -> list[str]:
    """Every module of the package whose optional dependency is installed."""
    modules = ["sb3_hits_envs"]
    for module in pkgutil.walk_packages(sb3_hits_envs.__path__, prefix="sb3_hits_envs."):
        dependency = OPTIONAL_DEPENDENCIES.get(module.name)
        if dependency is None or importlib.util.find_spec(dependency) is not None:
            modules.append(module.name)
    return modules


def last_line_of(code: str) -> str:
    """Run ``code`` in a fresh interpreter on this checkout; its last line of output."""
    environment = {**os.environ, "PYTHONPATH": str(ROOT)}
    result = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, env=environment, capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    return result.stdout.splitlines()[-1]


IMPORT_EACH = """
import importlib, sys
heavy = {heavy!r}
for name in {modules!r}:
    importlib.import_module(name)
    loaded = [module for module in heavy if module in sys.modules]
    if loaded:
        print(name, "imports", *loaded)
        break
else:
    print("light")
"""


def test_every_env_module_imports_without_torch_or_sb3() -> None:
    modules = env_modules()
    assert {"sb3_hits_envs.drawbridge.drawbridge", "sb3_hits_envs.platforms.scripted", "sb3_hits_envs.core"} <= set(
        modules
    )
    # The first module whose import loads a heavy module is named (one interpreter, modules imported in turn).
    assert last_line_of(IMPORT_EACH.format(heavy=HEAVY_MODULES, modules=modules)) == "light"


MAKE_EACH = """
import sys
import gymnasium as gym
import sb3_hits_envs
heavy = {heavy!r}
for env_id in {env_ids!r}:
    gym.make(env_id).close()
    loaded = [module for module in heavy if module in sys.modules]
    if loaded:
        print(env_id, "loads", *loaded)
        break
else:
    print("light")
"""


def test_making_a_registered_env_imports_without_torch_or_sb3() -> None:
    # Registered envs carry HierarchyEpisodeEnd, which lives with the envs for this reason.
    env_ids = ["Drawbridge-v1", "Platforms-v1", "Tennis2D-v1", "MomentumGate-v1", "UR5Reacher-v1"]
    assert last_line_of(MAKE_EACH.format(heavy=HEAVY_MODULES, env_ids=env_ids)) == "light"
