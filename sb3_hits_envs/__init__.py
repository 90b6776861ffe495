"""The paper's environments as goal-based Gymnasium envs.

Installed, they are registered through the ``gymnasium.envs`` entry point ``__root__ = sb3_hits_envs:register_envs``,
which ``import sb3_hits`` loads; ``import sb3_hits_envs`` (or ``gym.make("sb3_hits_envs:Platforms-v1")``) registers
them too:

=====================  =============================================================  ====
id                     entry point                                                    T
=====================  =============================================================  ====
``Platforms-v1``       ``sb3_hits_envs.platforms.platforms:PlatformsEnv``             500
``PlatformsTime-v1``   ``sb3_hits_envs.platforms.platforms:PlatformsTimeEnv``         500
``PlatformsBox2D-v1``  ``sb3_hits_envs.platforms.platforms_box2d:PlatformsBox2DEnv``  500
``Drawbridge-v1``      ``sb3_hits_envs.drawbridge.drawbridge:DrawbridgeEnv``          1000
``Tennis2D-v1``        ``sb3_hits_envs.tennis2d.tennis2d:Tennis2DEnv``                500
``Tennis2DBox2D-v1``   ``sb3_hits_envs.tennis2d.tennis2d_box2d:Tennis2DBox2DEnv``     500
``UR5Reacher-v1``      ``sb3_hits_envs.mujoco.ur5:UR5ReacherEnv``                     600
``PendulumHAC-v1``     ``sb3_hits_envs.mujoco.pendulum:PendulumHACEnv``               1000
``AntFourRooms-v1``    ``sb3_hits_envs.mujoco.ant_four_rooms:AntFourRoomsEnv``        700
``BallInCup-v1``       ``sb3_hits_envs.mujoco.ball_in_cup:BallInCupEnv``              1000
``MomentumGate-v1``    ``sb3_hits_envs.momentum_gate.momentum_gate:MomentumGateEnv``  100
=====================  =============================================================  ====

``MomentumGate-v1`` is not from the paper: a one-dimensional timing task (wait, then accelerate through a gate
while it is open) on which HiTS learns in minutes, used by the quick start and the learning tests.
``PlatformsBox2D-v1`` and ``Tennis2DBox2D-v1`` are Platforms and Tennis2D on the paper's physics engine (Box2D,
stepped as the original did) beside the pymunk ``Platforms-v1`` and ``Tennis2D-v1``, to compare the engines.
"""

import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import sys
from types import ModuleType

from gymnasium.envs.registration import WrapperSpec, register, registry

from sb3_hits_envs.core import SubgoalRenderMixin, SubgoalSpec

__all__ = ["ENV_IDS", "SubgoalRenderMixin", "SubgoalSpec", "register_envs"]

_ENVS = {
    "Platforms-v1": ("platforms.platforms:PlatformsEnv", 500),
    "PlatformsTime-v1": ("platforms.platforms:PlatformsTimeEnv", 500),
    "PlatformsBox2D-v1": ("platforms.platforms_box2d:PlatformsBox2DEnv", 500),
    "Drawbridge-v1": ("drawbridge.drawbridge:DrawbridgeEnv", 1000),
    "Tennis2D-v1": ("tennis2d.tennis2d:Tennis2DEnv", 500),
    "Tennis2DBox2D-v1": ("tennis2d.tennis2d_box2d:Tennis2DBox2DEnv", 500),
    "UR5Reacher-v1": ("mujoco.ur5:UR5ReacherEnv", 600),
    "PendulumHAC-v1": ("mujoco.pendulum:PendulumHACEnv", 1000),
    "AntFourRooms-v1": ("mujoco.ant_four_rooms:AntFourRoomsEnv", 700),
    "BallInCup-v1": ("mujoco.ball_in_cup:BallInCupEnv", 1000),
    "MomentumGate-v1": ("momentum_gate.momentum_gate:MomentumGateEnv", 100),
}

ENV_IDS = tuple(_ENVS)
_EPISODE_END = WrapperSpec("HierarchyEpisodeEnd", "sb3_hits_envs.hierarchy_wrappers:HierarchyEpisodeEnd", {})


def register_envs() -> None:
    """Register every env of the package that is not registered yet (the ``gymnasium.envs`` entry point)."""
    for env_id, (entry_point, max_episode_steps) in _ENVS.items():
        if env_id not in registry:
            register(
                id=env_id,
                entry_point=f"sb3_hits_envs.{entry_point}",
                max_episode_steps=max_episode_steps,
                # Lets HiTS and HAC end an episode at the subgoal budget as a truncation Monitor and VecNormalize see.
                additional_wrappers=(_EPISODE_END,),
            )


# Modules of the flat layout that models saved before the subpackages name (a SubgoalSpec's f_G, an env class).
_MOVED_MODULES = {
    "sb3_hits_envs.base": "sb3_hits_envs.core",
    "sb3_hits_envs._mujoco": "sb3_hits_envs.mujoco.mujoco_env",
    "sb3_hits_envs.ur5": "sb3_hits_envs.mujoco.ur5",
    "sb3_hits_envs.pendulum": "sb3_hits_envs.mujoco.pendulum",
    "sb3_hits_envs.ant_four_rooms": "sb3_hits_envs.mujoco.ant_four_rooms",
    "sb3_hits_envs.ball_in_cup": "sb3_hits_envs.mujoco.ball_in_cup",
    "sb3_hits_envs.platforms_box2d": "sb3_hits_envs.platforms.platforms_box2d",
    "sb3_hits_envs.tennis2d_box2d": "sb3_hits_envs.tennis2d.tennis2d_box2d",
}


class _MovedModuleLoader(importlib.abc.Loader):
    """Loads an old module name as a view of the module that now holds its code."""

    def __init__(self, new_name: str) -> None:
        self.new_name = new_name

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        return ModuleType(spec.name)

    def exec_module(self, module: ModuleType) -> None:
        moved = importlib.import_module(self.new_name)
        module.__dict__.update({key: value for key, value in vars(moved).items() if not key.startswith("__")})


class _MovedModuleFinder(importlib.abc.MetaPathFinder):
    """Finds the old module names of ``_MOVED_MODULES``, imported only when a saved model asks for them."""

    def find_spec(
        self, fullname: str, path: object = None, target: object = None
    ) -> importlib.machinery.ModuleSpec | None:
        new_name = _MOVED_MODULES.get(fullname)
        return None if new_name is None else importlib.util.spec_from_loader(fullname, _MovedModuleLoader(new_name))


if not any(isinstance(finder, _MovedModuleFinder) for finder in sys.meta_path):
    sys.meta_path.append(_MovedModuleFinder())

register_envs()
