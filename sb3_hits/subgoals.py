"""
Subgoal specification: which part of the state a higher level may ask a lower level to control.

Defined in :mod:`sb3_hits_envs.core`, on NumPy and Gymnasium alone, so that environments declare their spec without
importing torch; saved models that name ``sb3_hits.subgoals.SubgoalSpec`` load through this module.
"""

from sb3_hits_envs.core import AchievedSubgoalFn, SubgoalSpec, check_goal_observation_space

__all__ = ["AchievedSubgoalFn", "SubgoalSpec", "check_goal_observation_space"]
