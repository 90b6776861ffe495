"""
Tennis2D: a 3-joint planar robot arm has to return a tennis ball onto a target zone (pymunk), with its twin on the
paper's Box2D physics (``tennis2d_box2d``, needs ``pip install box2d``).
"""

from sb3_hits_envs.tennis2d.tennis2d import Tennis2DEnv
from sb3_hits_envs.tennis2d.tennis2d_box2d import Tennis2DBox2DEnv

__all__ = ["Tennis2DBox2DEnv", "Tennis2DEnv"]
