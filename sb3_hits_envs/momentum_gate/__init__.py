"""MomentumGate: a one-dimensional timing task, to wait and then accelerate through a gate while it is open."""

from sb3_hits_envs.momentum_gate.momentum_gate import HITS_KWARGS, MomentumGateEnv

__all__ = ["HITS_KWARGS", "MomentumGateEnv"]
