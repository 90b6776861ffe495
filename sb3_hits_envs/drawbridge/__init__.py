"""Drawbridge: a ship on a river has to pass a drawbridge that only opens late in the episode (pure NumPy)."""

from sb3_hits_envs.drawbridge.drawbridge import DrawbridgeEnv

__all__ = ["DrawbridgeEnv"]
