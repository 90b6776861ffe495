"""sb3-hits: hierarchical RL with timed subgoals (HiTS) and HAC for Stable-Baselines3."""

from sb3_hits.buffers import HierarchicalReplayBuffer, HindsightSampling
from sb3_hits.fast_sac import ConcatExtractor, FastSAC
from sb3_hits.hac import HAC
from sb3_hits.hits import HiTS
from sb3_hits.policies import LogSigmoidCriticMixin, negative_critic_policy
from sb3_hits.subgoals import SubgoalSpec
from sb3_hits.wrappers import EpisodeEndRule, HierarchyEpisodeEnd, InterruptSubgoal, TimedGoalWrapper

__all__ = [
    "HAC",
    "ConcatExtractor",
    "EpisodeEndRule",
    "FastSAC",
    "HiTS",
    "HierarchicalReplayBuffer",
    "HierarchyEpisodeEnd",
    "HindsightSampling",
    "InterruptSubgoal",
    "LogSigmoidCriticMixin",
    "SubgoalSpec",
    "TimedGoalWrapper",
    "negative_critic_policy",
]
__version__ = "0.1.0"
