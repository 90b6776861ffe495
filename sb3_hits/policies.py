"""Policies of the hierarchy's levels: SB3's own, with critics squashed to (-∞, 0) where rewards are ≤ 0."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import torch as th
from stable_baselines3.common.policies import BasePolicy
from torch import nn
from torch.nn import functional as F


class _LogSigmoidMatchingGradient(th.autograd.Function):
    """``log(sigmoid(x))`` forward; the output's gradient passed to ``x`` unchanged on the way back."""

    @staticmethod
    def forward(ctx: Any, pre_squash: th.Tensor) -> th.Tensor:
        return F.logsigmoid(pre_squash)

    @staticmethod
    def backward(ctx: Any, grad_output: th.Tensor) -> th.Tensor:
        return grad_output


class LogSigmoidSquash(nn.LogSigmoid):
    """
    ``log(sigmoid(x))`` on a critic's output, with an optional *matching* gradient for the critic's loss.

    Through the plain squash, the mean squared error's gradient with respect to the pre-squash output ``x`` is
    ``(Q - y) · sigmoid(-x)``: it vanishes where ``Q`` is near 0, so a critic whose outputs drift there (pushed
    by the inputs it generalizes from) can no longer be pulled back, whatever its error, and its Q-values stay
    exactly 0. With ``matching_gradient`` set, the gradient with respect to ``x`` is ``Q - y``: that of the
    matching loss of the squash, whose minimiser for each input is the same mean target. Where ``Q`` is
    far below 0, ``sigmoid(-x) ≈ 1`` and the two gradients agree.
    """

    matching_gradient: bool = False

    def forward(self, input: th.Tensor) -> th.Tensor:
        if self.matching_gradient:
            return _LogSigmoidMatchingGradient.apply(input)
        return F.logsigmoid(input)


def critic_squashes(critic: nn.Module) -> list[LogSigmoidSquash]:
    """The log-sigmoid squashes of a critic (empty for an unsquashed one)."""
    return [module for module in critic.modules() if isinstance(module, LogSigmoidSquash)]


@contextmanager
def matching_squash_gradient(squashes: Sequence[LogSigmoidSquash], enabled: bool = True) -> Iterator[None]:
    """
    Within the block, these log-sigmoid squashes record the matching gradient (see :class:`LogSigmoidSquash`);
    graphs built inside keep it when backpropagated later.

    :param squashes: e.g. :func:`critic_squashes` of a critic
    :param enabled: ``False`` leaves the plain gradient
    """
    for squash in squashes:
        squash.matching_gradient = enabled
    try:
        yield
    finally:
        for squash in squashes:
            squash.matching_gradient = False


class LogSigmoidCriticMixin:
    """
    Squash every Q-network's output with ``log(sigmoid(x)) = -softplus(-x)``, mapping it to (-∞, 0).

    Levels whose rewards are never positive (HiTS's higher level, every HAC level) cannot have positive
    Q-values; the squashing encodes that bound without capping how negative bootstrapped values may get.
    Mix it in front of an SB3 off-policy policy class whose critic keeps its heads in ``q_networks``
    (SAC, TD3, DDPG, TQC).
    """

    def make_critic(self, *args: Any, **kwargs: Any) -> nn.Module:
        critic = super().make_critic(*args, **kwargs)  # type: ignore[misc]
        squash_q_networks(critic)
        return critic


def squash_q_networks(critic: nn.Module) -> None:
    """
    Append a :class:`LogSigmoidSquash` to each Q-network of an SB3 critic, in place.

    :param critic: an SB3 continuous critic with a ``q_networks`` list of ``nn.Sequential``
    """
    q_networks = getattr(critic, "q_networks", None)
    if not q_networks:
        raise TypeError(f"{type(critic).__name__} has no `q_networks`; cannot squash its outputs.")
    for q_network in q_networks:
        if not isinstance(q_network, nn.Sequential):
            raise TypeError(f"Expected nn.Sequential Q-networks, got {type(q_network).__name__}.")
        if not isinstance(q_network[-1], nn.LogSigmoid):
            q_network.append(LogSigmoidSquash())


_NEGATIVE_CRITIC_CLASSES: dict[type[BasePolicy], type[BasePolicy]] = {}


def negative_critic_policy(policy_class: type[BasePolicy]) -> type[BasePolicy]:
    """
    The variant of ``policy_class`` whose critics output values in (-∞, 0).

    Classes are created once per base class and cached, so that a saved model refers to a stable class.

    :param policy_class: an SB3 off-policy policy class, e.g. ``stable_baselines3.sac.MultiInputPolicy``
    :return: a subclass with log-sigmoid critic outputs
    """
    if issubclass(policy_class, LogSigmoidCriticMixin):
        return policy_class
    if policy_class not in _NEGATIVE_CRITIC_CLASSES:
        # e.g. NegativeCriticSACMultiInputPolicy: the algorithm's package keeps names of different bases apart.
        package = policy_class.__module__.split(".")[-2].upper() if "." in policy_class.__module__ else ""
        name = f"NegativeCritic{package}{policy_class.__name__}"
        _NEGATIVE_CRITIC_CLASSES[policy_class] = type(
            name, (LogSigmoidCriticMixin, policy_class), {"__module__": __name__, "__qualname__": name}
        )
    return _NEGATIVE_CRITIC_CLASSES[policy_class]


def resolve_level_policy(
    learner_class: type, policy: str | type[BasePolicy], negative_critic: bool
) -> type[BasePolicy]:
    """
    The policy class one level's learner uses.

    :param learner_class: the level's SB3 off-policy algorithm class (SAC, TD3, TQC, ...)
    :param policy: ``"MultiInputPolicy"`` (the learner's own alias) or a policy class
    :param negative_critic: whether to squash the critic to (-∞, 0)
    :return: the policy class
    """
    if isinstance(policy, str):
        aliases = getattr(learner_class, "policy_aliases", {})
        if policy not in aliases:
            raise ValueError(
                f"{learner_class.__name__} has no policy named {policy!r}; use one of {sorted(aliases)} or a class."
            )
        policy = aliases[policy]
    assert isinstance(policy, type)
    return negative_critic_policy(policy) if negative_critic else policy


def obs_to_tensor(observation: dict[str, Any], device: th.device) -> dict[str, th.Tensor]:
    """Batch of dict observations (NumPy) to float tensors on ``device``."""
    return {key: th.as_tensor(value, device=device, dtype=th.float32) for key, value in observation.items()}
