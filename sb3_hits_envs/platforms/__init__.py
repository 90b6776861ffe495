"""
Platforms: a ball has to fire a trigger and ride an elevator and a platform at the right times (pymunk), with its twin
on the paper's Box2D physics (``platforms_box2d``, needs ``pip install box2d``) and a scripted solution (``scripted``).
"""

from sb3_hits_envs.platforms.platforms import PlatformsEnv, PlatformsTimeEnv
from sb3_hits_envs.platforms.platforms_box2d import PlatformsBox2DEnv

__all__ = ["PlatformsBox2DEnv", "PlatformsEnv", "PlatformsTimeEnv"]
