"""SB3's SAC with a leaner update loop: the same losses in the same order, less per-step overhead."""

from __future__ import annotations

import math
from collections.abc import Iterator
from functools import partial
from typing import Any, Literal, cast

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.distributions import SquashedDiagGaussianDistribution
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.policies import ContinuousCritic
from stable_baselines3.common.preprocessing import get_flattened_obs_dim
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, FlattenExtractor
from stable_baselines3.common.type_aliases import (
    DictReplayBufferSamples,
    GymEnv,
    PyTorchObs,
    ReplayBufferSamples,
    Schedule,
)
from stable_baselines3.sac.policies import LOG_STD_MAX, LOG_STD_MIN, Actor, SACPolicy
from torch import nn
from torch.nn import functional as F

from sb3_hits.policies import LogSigmoidSquash, critic_squashes, matching_squash_gradient

# Batches drawn per buffer call when the buffer offers `sample_batches` (bounds the memory of one draw).
SAMPLE_CHUNK = 64
SQUASHED_CRITIC_LOSSES = ("matching", "mse")
# Q above this through a log-sigmoid squash: the plain gradient keeps under 1% of the error's (x > 4.6).
SATURATED_Q = -0.01
# The constants of torch.distributions.Normal.log_prob and of SB3's tanh correction.
LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))
TANH_EPSILON = 1e-6


class ConcatExtractor(BaseFeaturesExtractor):
    """
    Dict observations of flat Box spaces, concatenated in key order.

    The same features as SB3's :class:`~stable_baselines3.common.torch_layers.CombinedExtractor` gives such
    spaces (no parameters, identical output), without one ``Flatten`` module call per key.

    :param observation_space: a Dict of 1-D Box spaces
    """

    def __init__(self, observation_space: spaces.Dict) -> None:
        if not is_flat_box_dict(observation_space):
            raise ValueError(
                f"ConcatExtractor needs a Dict of 1-D Box spaces, got {observation_space}; use SB3's "
                "CombinedExtractor for images or nested spaces."
            )
        features_dim = sum(get_flattened_obs_dim(space) for space in observation_space.spaces.values())
        super().__init__(observation_space, features_dim=features_dim)
        self.keys = list(observation_space.spaces)

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:  # type: ignore[override]
        return th.cat([observations[key] for key in self.keys], dim=1)


def is_flat_box_dict(observation_space: spaces.Space) -> bool:
    """Whether ``observation_space`` is a Dict whose entries are all 1-D Box spaces."""
    return isinstance(observation_space, spaces.Dict) and all(
        isinstance(space, spaces.Box) and len(space.shape) == 1 for space in observation_space.spaces.values()
    )


class FastSAC(SAC):
    """
    Soft Actor-Critic with the update loop of SB3's :class:`~stable_baselines3.SAC`, made cheaper per step.

    Small networks on a CPU spend more time in Python and per-tensor dispatch than in arithmetic; this class
    removes what does not change the update:

    - Adam with ``fused=True`` (one kernel for all parameters instead of a Python loop per tensor) for the actor,
      the critics (unless ``policy_kwargs["optimizer_kwargs"]`` says otherwise) and the entropy coefficient;
    - target networks updated with one ``_foreach_lerp_`` over cached parameter lists (SB3 walks the module
      tree and runs two ops per tensor on every update);
    - Dict observations of flat Box spaces go through :class:`ConcatExtractor` (same features as SB3's
      ``CombinedExtractor``);
    - replay buffers with a ``sample_batches(n_batches, batch_size)`` method (the hierarchical buffer) are
      sampled for up to 64 gradient steps at once: independent batches, NumPy's overhead paid once;
    - the critics' parameters are frozen while the actor loss backpropagates (SB3 computes their gradients there
      and discards them);
    - argument validation of ``torch.distributions`` is off inside the update loop;
    - where the features extractors only concatenate or flatten (no parameters: ``ConcatExtractor``, SB3's
      ``FlattenExtractor``), gSDE is off and the actor and critics are SB3's own classes (no overridden
      methods), each batch's observations are turned into features once, not once per network call, and the
      actor's squashed Gaussian is sampled with the same tensor operations as ``torch.distributions.Normal``
      and SB3's tanh correction, without building distribution objects;
    - on the same direct path, :meth:`act` (the hierarchies' rollouts) samples actions without building
      distribution objects, with ``policy._predict``'s numbers and random draws;
    - losses are logged from one stacked tensor per call instead of one ``.item()`` per step; squashed critics
      also log ``train/critic_saturated_fraction``, the share of Q-values above -0.01, where the plain gradient
      through the squash is below 1% of the error's.

    One change concerns critics squashed with :class:`~sb3_hits.policies.LogSigmoidSquash` only (levels whose
    rewards are ≤ 0): by default their loss backpropagates the matching gradient of the squash, so that a
    critic whose outputs saturate at 0 is still pulled back to its targets, and soft targets above 0 are aimed
    at 0 (``squashed_critic_loss="mse"`` keeps the plain gradient and targets). Unsquashed critics are
    unaffected.

    Otherwise the losses and their order are SB3's; on SB3's buffers so are the random draws, and with
    ``fused=False`` a seeded update matches SB3's SAC up to float rounding of the target update (tested, also for
    a squashed critic with ``squashed_critic_loss="mse"``). Batches drawn 64 at a
    time follow the same distribution with different draws. Every SB3 SAC argument is
    accepted; saved models load with either class.

    The parameters are SB3 SAC's (see :class:`~stable_baselines3.SAC`), and:

    :param squashed_critic_loss: ``"matching"`` (default): for a log-sigmoid squashed critic, the gradient of
        its squared error with respect to the pre-squash output is ``Q - min(y, 0)`` (targets the squash cannot
        reach are aimed at 0); ``"mse"``: the plain gradient ``(Q - y) · sigmoid(-x)``, which vanishes where the
        critic saturates
    """

    def __init__(
        self,
        policy: str | type[SACPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 3e-4,
        buffer_size: int = 1_000_000,
        learning_starts: int = 100,
        batch_size: int = 256,
        tau: float = 0.005,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        action_noise: ActionNoise | None = None,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        n_steps: int = 1,
        ent_coef: str | float = "auto",
        target_update_interval: int = 1,
        target_entropy: str | float = "auto",
        use_sde: bool = False,
        sde_sample_freq: int = -1,
        use_sde_at_warmup: bool = False,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        squashed_critic_loss: Literal["matching", "mse"] = "matching",
        _init_setup_model: bool = True,
    ) -> None:
        if squashed_critic_loss not in SQUASHED_CRITIC_LOSSES:
            raise ValueError(
                f"squashed_critic_loss={squashed_critic_loss!r} is not one of {SQUASHED_CRITIC_LOSSES}: use "
                "'matching' (gradient Q - y through the critic's squash) or 'mse' (the plain gradient)."
            )
        self.squashed_critic_loss = squashed_critic_loss
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            action_noise=action_noise,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            n_steps=n_steps,
            ent_coef=ent_coef,
            target_update_interval=target_update_interval,
            target_entropy=target_entropy,
            use_sde=use_sde,
            sde_sample_freq=sde_sample_freq,
            use_sde_at_warmup=use_sde_at_warmup,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=_init_setup_model,
        )

    @classmethod
    def load(cls, path: Any, *args: Any, **kwargs: Any) -> Any:  # type: ignore[override]
        """SB3's ``load``, after checking that ``path`` holds a whole single learner (not a HiTS or HAC model)."""
        from sb3_hits.checks import check_saved_learner

        check_saved_learner(path, cls.__name__)
        return super().load(path, *args, **kwargs)

    def _excluded_save_params(self) -> list[str]:
        # Derived from the networks at setup, rebuilt on load.
        return [*super()._excluded_save_params(), "_critic_squashes", "_feature_keys"]

    def _setup_model(self) -> None:
        self.policy_kwargs = dict(self.policy_kwargs)
        optimizer_class = self.policy_kwargs.get("optimizer_class", th.optim.Adam)
        if optimizer_class is th.optim.Adam and self.device.type == "cpu":
            self.policy_kwargs["optimizer_kwargs"] = {"fused": True, **self.policy_kwargs.get("optimizer_kwargs", {})}
        if "features_extractor_class" not in self.policy_kwargs and is_flat_box_dict(self.observation_space):
            self.policy_kwargs["features_extractor_class"] = ConcatExtractor
        super()._setup_model()
        self._critic_squashes: list[LogSigmoidSquash] = critic_squashes(self.critic)
        self._feature_keys: list[str] | Literal[False] | None = self._parameter_free_features()
        fused = self.policy_kwargs.get("optimizer_kwargs", {}).get("fused", False)
        if self.ent_coef_optimizer is not None and self.log_ent_coef is not None and fused:
            # SB3's entropy optimizer is a one-tensor Adam: fused, it is one kernel instead of a dozen ops.
            self.ent_coef_optimizer = th.optim.Adam([self.log_ent_coef], lr=self.lr_schedule(1), fused=True)

    def _parameter_free_features(self) -> list[str] | Literal[False] | None:
        """
        How the update path may build features itself: the Dict keys to concatenate (``ConcatExtractor``),
        ``None`` to flatten a Box (``FlattenExtractor``), ``False`` when a network's features need its own call
        (an extractor with parameters or its own preprocessing, or gSDE).
        """
        extractors = [self.actor.features_extractor, self.critic.features_extractor]
        extractors.append(self.critic_target.features_extractor)
        if self.use_sde or not self._stock_networks():
            return False
        if all(type(extractor) is ConcatExtractor for extractor in extractors):  # not a subclass with parameters
            keys = [cast(ConcatExtractor, extractor).keys for extractor in extractors]
            return keys[0] if keys[1] == keys[0] == keys[2] else False
        box = self.observation_space
        float_box = isinstance(box, spaces.Box) and np.issubdtype(box.dtype, np.floating)
        if float_box and all(type(extractor) is FlattenExtractor for extractor in extractors):
            return None
        return False

    def _stock_networks(self) -> bool:
        """Whether the actor and critics compute what SB3's ``Actor`` and ``ContinuousCritic`` do (no overrides)."""
        actor_type, critic_types = type(self.actor), (type(self.critic), type(self.critic_target))
        stock_actor = all(
            getattr(actor_type, name) is getattr(Actor, name)
            for name in ("action_log_prob", "get_action_dist_params", "extract_features")
        )
        stock_critics = all(
            critic_type.forward is ContinuousCritic.forward
            and critic_type.extract_features is ContinuousCritic.extract_features
            for critic_type in critic_types
        )
        distribution = self.actor.action_dist
        stock_distribution = (
            type(distribution) is SquashedDiagGaussianDistribution and distribution.epsilon == TANH_EPSILON
        )
        return stock_actor and stock_critics and stock_distribution

    def _features(self, observations: PyTorchObs) -> th.Tensor:
        """The features every network of this learner computes from ``observations`` (direct path only)."""
        if self._feature_keys is None:
            assert isinstance(observations, th.Tensor)
            return observations.float().flatten(start_dim=1)
        assert isinstance(observations, dict) and self._feature_keys
        return th.cat([observations[key].float() for key in self._feature_keys], dim=1)

    def _mean_log_std(self, features: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """The actor's Gaussian before the tanh: mean and clamped log-std (``Actor.get_action_dist_params``)."""
        latent = self.actor.latent_pi(features)
        log_std_layer = cast(nn.Module, self.actor.log_std)  # a layer without gSDE (the direct path's condition)
        return self.actor.mu(latent), th.clamp(log_std_layer(latent), LOG_STD_MIN, LOG_STD_MAX)

    def act(self, observations: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        """
        The policy's actions for observations already on the device: ``policy._predict``'s numbers (the same
        draws from torch's generator) without building a distribution object per call, which costs more than
        the networks of the small policies acting in rollouts.

        :param observations: a batch of observations as tensors
        :param deterministic: the mean action instead of a sample
        :return: actions in the squashed range [-1, 1]
        """
        with th.no_grad():
            if not self._direct_act():
                return self.policy._predict(observations, deterministic=deterministic)
            mean, log_std = self._mean_log_std(self._features(observations))
            if deterministic:
                return th.tanh(mean)
            return th.tanh(mean + th.empty_like(mean).normal_() * log_std.exp())

    def _direct_act(self) -> bool:
        """
        Whether :meth:`act` may compute the actions itself: the update's direct path, and neither the actor's
        ``forward`` nor the policy's ``_predict`` overridden (checked per call: a policy can be swapped).
        """
        return (
            self._feature_keys is not False
            and type(self.actor).forward is Actor.forward
            and type(self.policy)._predict is SACPolicy._predict
        )

    def _actor_sample(self, features: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """
        A reparametrised action of the actor and its log-probability, ``Actor.action_log_prob``'s numbers.

        :param features: the actor's input features
        :return: actions in [-1, 1] and log-probabilities, shape ``(batch,)``
        """
        mean, log_std = self._mean_log_std(features)
        scale = log_std.exp()
        gaussian = mean + th.empty_like(mean).normal_() * scale  # Normal.rsample
        actions = th.tanh(gaussian)
        log_prob = (-((gaussian - mean) ** 2) / (2 * scale**2) - scale.log() - LOG_SQRT_2PI).sum(dim=1)
        log_prob = log_prob - th.sum(th.log(1 - actions**2 + TANH_EPSILON), dim=1)
        return actions, log_prob

    @staticmethod
    def _q_values(critic: ContinuousCritic, features: th.Tensor, actions: th.Tensor) -> tuple[th.Tensor, ...]:
        """``ContinuousCritic.forward`` on features already built."""
        critic_input = th.cat([features, actions], dim=1)
        return tuple(q_network(critic_input) for q_network in critic.q_networks)

    def _update_path(self, replay_data: ReplayBufferSamples | DictReplayBufferSamples) -> tuple[Any, ...]:
        """
        One batch's network inputs and the calls that use them: features and the direct functions where the
        networks allow (:meth:`_parameter_free_features`), else the observations and SB3's modules.

        :return: inputs, next inputs, the actor's ``(inputs) -> (actions, log_prob)``, the critic's and the target
            critic's ``(inputs, actions) -> Q-values``
        """
        if self._feature_keys is False:
            return (
                replay_data.observations,
                replay_data.next_observations,
                self.actor.action_log_prob,
                self.critic,
                self.critic_target,
            )
        return (
            self._features(replay_data.observations),
            self._features(replay_data.next_observations),
            self._actor_sample,
            partial(self._q_values, self.critic),
            partial(self._q_values, self.critic_target),
        )

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        self.policy.set_training_mode(True)
        optimizers = [self.actor.optimizer, self.critic.optimizer]
        if self.ent_coef_optimizer is not None:
            optimizers += [self.ent_coef_optimizer]
        self._update_learning_rate(optimizers)

        critic_parameters: list[th.Tensor] = list(self.critic.parameters())
        # What the critic optimizer steps (not a features extractor shared with the actor, not frozen layers).
        critic_trained = [
            parameter
            for group in self.critic.optimizer.param_groups
            for parameter in group["params"]
            if parameter.requires_grad
        ]
        target_parameters: list[th.Tensor] = list(self.critic_target.parameters())
        losses: dict[str, list[th.Tensor]] = {
            "ent_coef": [],
            "actor_loss": [],
            "critic_loss": [],
            "ent_coef_loss": [],
            "critic_saturated_fraction": [],
        }
        validate_args = th.distributions.Distribution._validate_args
        th.distributions.Distribution.set_default_validate_args(False)
        try:
            for gradient_step, replay_data in enumerate(self._replay_batches(gradient_steps, batch_size)):
                self._gradient_step(replay_data, losses, critic_trained)
                if gradient_step % self.target_update_interval == 0:
                    self._update_targets(critic_parameters, target_parameters)
        finally:
            th.distributions.Distribution.set_default_validate_args(validate_args)
            for parameter in critic_trained:  # also after an exception inside the actor step
                parameter.requires_grad_(True)
        self._n_updates += gradient_steps
        self._record_losses(losses)

    def _replay_batches(
        self, gradient_steps: int, batch_size: int
    ) -> Iterator[ReplayBufferSamples | DictReplayBufferSamples]:
        """One replay batch per gradient step, drawn in chunks where the buffer can."""
        buffer = self.replay_buffer
        assert buffer is not None
        if not hasattr(buffer, "sample_batches"):
            for _ in range(gradient_steps):
                yield buffer.sample(batch_size, env=self._vec_normalize_env)
            return
        for first in range(0, gradient_steps, SAMPLE_CHUNK):
            n_batches = min(SAMPLE_CHUNK, gradient_steps - first)
            yield from buffer.sample_batches(n_batches, batch_size, env=self._vec_normalize_env)

    def _gradient_step(
        self,
        replay_data: ReplayBufferSamples | DictReplayBufferSamples,
        losses: dict[str, list[th.Tensor]],
        critic_trained: list[th.Tensor],
    ) -> None:
        """
        One SAC update of the entropy coefficient, the critics and the actor (SB3's order).

        :param replay_data: one batch
        :param losses: per-step losses, appended to
        :param critic_trained: the critic optimizer's parameters, frozen while the actor loss backpropagates
        """
        discounts = replay_data.discounts if replay_data.discounts is not None else self.gamma
        inputs, next_inputs, sample, q_values, target_q_values = self._update_path(replay_data)
        if self.use_sde:
            self.actor.reset_noise()
        actions_pi, log_prob = sample(inputs)
        log_prob = log_prob.reshape(-1, 1)

        if self.ent_coef_optimizer is not None and self.log_ent_coef is not None:
            ent_coef = th.exp(self.log_ent_coef.detach())
            assert isinstance(self.target_entropy, float)
            ent_coef_loss = -(self.log_ent_coef * (log_prob + self.target_entropy).detach()).mean()
            losses["ent_coef_loss"].append(ent_coef_loss.detach())
            self.ent_coef_optimizer.zero_grad()
            ent_coef_loss.backward()
            self.ent_coef_optimizer.step()
        else:
            ent_coef = self.ent_coef_tensor
        losses["ent_coef"].append(ent_coef.reshape(()))

        with th.no_grad():
            next_actions, next_log_prob = sample(next_inputs)
            next_q_values = th.cat(target_q_values(next_inputs, next_actions), dim=1)
            next_q_values, _ = th.min(next_q_values, dim=1, keepdim=True)
            next_q_values = next_q_values - ent_coef * next_log_prob.reshape(-1, 1)
            target_q_values = replay_data.rewards + (1 - replay_data.dones) * discounts * next_q_values

        squashes = self._critic_squashes
        matching = self.squashed_critic_loss == "matching"
        with matching_squash_gradient(squashes, enabled=matching):
            current_q_values = q_values(inputs, replay_data.actions)
        if squashes and matching:
            # A soft target above 0 (an entropy bonus larger than the cost) is out of the squash's range: aim at 0,
            # where the pull fades as Q nears it, instead of a constant pull that would drag the shared weights.
            target_q_values = target_q_values.clamp(max=0.0)
        if squashes:
            saturated = th.cat(current_q_values, dim=1).detach() > SATURATED_Q
            losses["critic_saturated_fraction"].append(saturated.float().mean())
        critic_loss = 0.5 * sum(F.mse_loss(current_q, target_q_values) for current_q in current_q_values)
        assert isinstance(critic_loss, th.Tensor)
        losses["critic_loss"].append(critic_loss.detach())
        self.critic.optimizer.zero_grad()
        critic_loss.backward()
        self.critic.optimizer.step()

        # SB3 lets the actor loss fill the critics' gradients and discards them at the next critic step; frozen,
        # backward skips the critics' weight gradients (the actor's are unchanged).
        for parameter in critic_trained:
            parameter.requires_grad_(False)
        q_values_pi = th.cat(q_values(inputs, actions_pi), dim=1)
        min_qf_pi, _ = th.min(q_values_pi, dim=1, keepdim=True)
        actor_loss = (ent_coef * log_prob - min_qf_pi).mean()
        losses["actor_loss"].append(actor_loss.detach())
        self.actor.optimizer.zero_grad()
        actor_loss.backward()
        self.actor.optimizer.step()
        for parameter in critic_trained:
            parameter.requires_grad_(True)

    @th.no_grad()
    def _update_targets(self, critic_parameters: list[th.Tensor], target_parameters: list[th.Tensor]) -> None:
        """Polyak averaging ``target ← (1 − τ) target + τ online``, one fused op for all tensors."""
        th._foreach_lerp_(target_parameters, critic_parameters, self.tau)
        # Batch-norm running statistics are copied, as SB3 does (GH issue #996).
        for statistic, target_statistic in zip(self.batch_norm_stats, self.batch_norm_stats_target):
            target_statistic.copy_(statistic)

    def _record_losses(self, losses: dict[str, list[th.Tensor]]) -> None:
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        for key, values in losses.items():
            if values:
                self.logger.record(f"train/{key}", float(th.stack(values).mean()))


__all__ = ["ConcatExtractor", "FastSAC", "is_flat_box_dict"]
