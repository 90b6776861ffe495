"""MomentumGate: a one-dimensional timing task, to wait and then accelerate through a gate while it is open."""

from typing import Any

from sb3_hits_envs.momentum_gate.momentum_gate import MomentumGateEnv, hits_kwargs

__all__ = ["HITS_KWARGS", "MomentumGateEnv", "hits_kwargs"]


def __getattr__(name: str) -> Any:
    # HITS_KWARGS are read from hits.yml when asked for: making the env needs no yaml.
    if name == "HITS_KWARGS":
        return hits_kwargs()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
