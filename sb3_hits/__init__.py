"""sb3-hits: hierarchical RL with timed subgoals (HiTS) and HAC for Stable-Baselines3."""

from sb3_hits.buffers import HierarchicalReplayBuffer, HindsightSampling
from sb3_hits.diagnostics import DiagnosticsCallback, diagnose
from sb3_hits.env_checker import check_env
from sb3_hits.fast_sac import ConcatExtractor, FastSAC
from sb3_hits.hac import HAC
from sb3_hits.hits import HiTS
from sb3_hits.policies import LogSigmoidCriticMixin, negative_critic_policy
from sb3_hits.registration import load_env_plugins
from sb3_hits.subgoals import SubgoalSpec
from sb3_hits.wrappers import EpisodeEndRule, HierarchyEpisodeEnd, InterruptSubgoal, TimedGoalWrapper

__all__ = [
    "HAC",
    "ConcatExtractor",
    "DiagnosticsCallback",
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
    "check_env",
    "diagnose",
    "load_env_plugins",
    "negative_critic_policy",
]
__version__ = "0.1.0"

# Gymnasium 1.x no longer runs the `gymnasium.envs` entry points: run them (this package's envs and any other
# package's) so that env ids resolve without an import. Last, so that a plugin importing sb3_hits finds it whole.
load_env_plugins()
