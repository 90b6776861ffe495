"""FastSAC: SB3's SAC update with less overhead, same results."""

from __future__ import annotations

from collections import defaultdict

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, CombinedExtractor
from stable_baselines3.common.type_aliases import DictReplayBufferSamples
from stable_baselines3.sac.policies import Actor
from stable_baselines3.sac.policies import MlpPolicy as SACMlpPolicy
from stable_baselines3.sac.policies import MultiInputPolicy as SACMultiInputPolicy

import sb3_hits_envs  # noqa: F401
from sb3_hits import HAC, HiTS
from sb3_hits.fast_sac import ConcatExtractor, FastSAC
from sb3_hits.policies import LogSigmoidSquash, critic_squashes, matching_squash_gradient, negative_critic_policy


def _trained(algorithm_class: type[SAC], **kwargs: object) -> SAC:
    model = algorithm_class(
        kwargs.pop("policy", "MultiInputPolicy"),  # type: ignore[arg-type]
        gym.make("MomentumGate-v1"),
        learning_starts=200,
        batch_size=64,
        policy_kwargs={"net_arch": [16, 16], **kwargs.pop("policy_kwargs", {})},  # type: ignore[dict-item]
        seed=3,
        **kwargs,  # type: ignore[arg-type]
    )
    return model.learn(300)


def _parameters(model: SAC) -> list[np.ndarray]:
    modules = (model.actor, model.critic, model.critic_target)
    return [parameter.detach().numpy().copy() for module in modules for parameter in module.parameters()]


@pytest.mark.parametrize("ent_coef", ["auto", 0.1])
def test_same_updates_as_sb3_sac(ent_coef: object) -> None:
    reference = _trained(SAC, ent_coef=ent_coef)
    # Unfused Adam: the only remaining difference is the rounding of the target update.
    fast = _trained(FastSAC, ent_coef=ent_coef, policy_kwargs={"optimizer_kwargs": {"fused": False}})
    assert reference._n_updates == fast._n_updates == 100
    for expected, actual in zip(_parameters(reference), _parameters(fast)):
        np.testing.assert_allclose(actual, expected, rtol=0, atol=1e-5)
    assert not np.allclose(_parameters(reference)[0], _parameters(_trained(SAC, ent_coef=ent_coef, tau=0.5))[0])


def test_a_critic_layer_frozen_by_the_user_stays_frozen() -> None:
    def frozen_first_layer(algorithm_class: type[SAC]) -> SAC:
        model = algorithm_class(
            "MultiInputPolicy",
            gym.make("MomentumGate-v1"),
            learning_starts=200,
            batch_size=64,
            policy_kwargs={"net_arch": [16, 16], "optimizer_kwargs": {"fused": False}},
            seed=3,
        )
        for q_network in model.critic.q_networks:
            q_network[0].weight.requires_grad_(False)
        return model.learn(300)

    reference, fast = frozen_first_layer(SAC), frozen_first_layer(FastSAC)
    assert not any(q_network[0].weight.requires_grad for q_network in fast.critic.q_networks)
    assert all(q_network[0].bias.requires_grad for q_network in fast.critic.q_networks)
    for expected, actual in zip(_parameters(reference), _parameters(fast)):
        np.testing.assert_allclose(actual, expected, rtol=0, atol=1e-5)


def test_critics_are_trainable_again_after_an_exception_in_the_actor_step() -> None:
    model = _trained(FastSAC)

    def failing_step(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    model.actor.optimizer.step = failing_step  # type: ignore[method-assign]
    with pytest.raises(KeyboardInterrupt):
        model.train(1, 64)
    assert all(parameter.requires_grad for parameter in model.critic.parameters())


def test_fused_adam_tracks_sb3_sac() -> None:
    reference, fast = _trained(SAC), _trained(FastSAC)
    assert fast.actor.optimizer.defaults["fused"] is True
    for expected, actual in zip(_parameters(reference), _parameters(fast)):
        np.testing.assert_allclose(actual, expected, rtol=0, atol=1e-4)


def test_concat_extractor_matches_combined_extractor() -> None:
    space = spaces.Dict({"b": spaces.Box(-1, 1, (2,)), "a": spaces.Box(-1, 1, (3,)), "c": spaces.Box(-1, 1, (1,))})
    observation = {key: th.as_tensor(np.stack([sub.sample() for _ in range(4)])) for key, sub in space.spaces.items()}
    extractor = ConcatExtractor(space)
    assert extractor.features_dim == 6
    th.testing.assert_close(extractor(observation), CombinedExtractor(space)(observation))
    with pytest.raises(ValueError, match="1-D Box"):
        ConcatExtractor(spaces.Dict({"image": spaces.Box(0, 255, (8, 8, 3), dtype=np.uint8)}))


def test_defaults_leave_user_choices_alone() -> None:
    model = FastSAC(
        "MultiInputPolicy",
        gym.make("MomentumGate-v1"),
        policy_kwargs={"features_extractor_class": CombinedExtractor, "optimizer_kwargs": {"fused": False}},
    )
    assert isinstance(model.actor.features_extractor, CombinedExtractor)
    assert model.actor.optimizer.defaults["fused"] is False


def test_hierarchy_defaults_reach_fast_sac_levels() -> None:
    # The hierarchies pass defaults only to arguments the level's constructor names: FastSAC must name SAC's.
    hits = HiTS("MultiInputPolicy", gym.make("MomentumGate-v1"), subgoal_budget=None, delta_t_max=50)
    assert (hits.low.gamma, hits.high.gamma) == (0.99, 0.97)
    assert hits.high.policy_kwargs["net_arch"] == [64, 64] and hits.high.learning_rate == 3e-4
    hac = HAC("MultiInputPolicy", gym.make("MomentumGate-v1"), subgoal_budget=10)
    assert [level.gamma for level in hac.levels] == [0.99, 0.97]  # below the top, at the top


def test_hits_levels_are_fast_sac_and_reload(tmp_path) -> None:
    model = HiTS("MultiInputPolicy", gym.make("MomentumGate-v1"), subgoal_budget=None, delta_t_max=50, seed=0)
    assert all(type(level) is FastSAC for level in model.levels)
    model.learn(300)
    model.save(tmp_path / "model")
    loaded = HiTS.load(tmp_path / "model", env=gym.make("MomentumGate-v1"))
    assert all(type(level) is FastSAC for level in loaded.levels)
    # The direct update path is set up again on load (the levels' Dict observations are concatenated).
    assert [level._feature_keys for level in loaded.levels] == [level._feature_keys for level in model.levels]
    assert all(isinstance(level._feature_keys, list) for level in loaded.levels)
    for expected, actual in zip(_parameters(model.levels[0]), _parameters(loaded.levels[0])):
        np.testing.assert_array_equal(actual, expected)


def test_squash_gradient_hand_values() -> None:
    # x = 0: Q = -ln 2, Q - y = 1 - ln 2 = 0.306853; x = 10: Q = -softplus(-10) = -4.53989e-5.
    # Loss 0.5 · mean((Q - y)²) over 2 inputs: dL/dx = (Q - y) / 2 · (sigmoid(-x) for "mse", 1 for "matching").
    squash = th.nn.Sequential(LogSigmoidSquash())
    expected = {False: [0.306853 * 0.5 / 2, 0.9999546 * 4.539787e-5 / 2], True: [0.306853 / 2, 0.9999546 / 2]}
    for matching, gradient in expected.items():
        pre_squash = th.tensor([0.0, 10.0], requires_grad=True)
        with matching_squash_gradient(critic_squashes(squash), enabled=matching):
            q_values = squash(pre_squash)
        np.testing.assert_allclose(q_values.detach().numpy(), [-0.6931472, -4.539890e-5], rtol=1e-5)
        (0.5 * ((q_values + 1.0) ** 2).mean()).backward()
        assert pre_squash.grad is not None
        np.testing.assert_allclose(pre_squash.grad.numpy(), gradient, rtol=1e-5)
    assert not squash[0].matching_gradient  # the block restores the plain gradient


def _trained_from_saturated_critic(squashed_critic_loss: str) -> FastSAC:
    """Train a squashed-critic FastSAC whose Q-heads start saturated (bias +30, Q = -1e-13); rewards are 0/-1."""
    model = FastSAC(
        negative_critic_policy(SACMultiInputPolicy),
        gym.make("MomentumGate-v1"),
        learning_starts=200,
        batch_size=64,
        learning_rate=1e-2,
        policy_kwargs={"net_arch": [16, 16]},
        squashed_critic_loss=squashed_critic_loss,
        seed=0,
    )
    for critic in (model.critic, model.critic_target):
        for q_network in critic.q_networks:
            th.nn.init.constant_(q_network[-2].bias, 30.0)
    return model.learn(300)


def _q_bias(model: FastSAC) -> float:
    return float(model.critic.q_networks[0][-2].bias.detach())


def test_matching_gradient_pulls_a_saturated_critic_back() -> None:
    # 100 Adam steps of lr 1e-2: the matching gradient (≈ Q - y, far from 0) moves the bias by ≈ 0.5; through the
    # plain squash the gradient is ≈ e^-30 · (Q - y), below Adam's eps, and the bias does not move.
    assert _q_bias(_trained_from_saturated_critic("matching")) < 29.8
    stuck = _trained_from_saturated_critic("mse")
    assert _q_bias(stuck) > 29.999
    stuck.train(gradient_steps=2, batch_size=64)
    assert stuck.logger.name_to_value["train/critic_saturated_fraction"] == 1.0


def test_unsquashed_critics_log_no_saturation() -> None:
    model = _trained(FastSAC)
    model.train(gradient_steps=2, batch_size=64)
    assert "train/critic_loss" in model.logger.name_to_value
    assert "train/critic_saturated_fraction" not in model.logger.name_to_value


def _model_and_terminal_batch(
    squashed_critic_loss: str, rewards: list[float]
) -> tuple[FastSAC, DictReplayBufferSamples]:
    """A squashed-critic FastSAC with a Q-head saturated (bias +30) and one batch of terminal transitions."""
    env = gym.make("MomentumGate-v1")
    model = FastSAC(
        negative_critic_policy(SACMultiInputPolicy),
        env,
        policy_kwargs={"net_arch": [16, 16]},
        squashed_critic_loss=squashed_critic_loss,
        seed=0,
    )
    th.nn.init.constant_(model.critic.q_networks[0][-2].bias, 30.0)  # Q = log σ(30 + w·h) ≈ -1e-13 here
    observation, _ = env.reset(seed=0)
    batch = {key: th.as_tensor(np.stack([value] * len(rewards))) for key, value in observation.items()}
    replay_data = DictReplayBufferSamples(
        observations=batch,
        actions=th.zeros(len(rewards), 1),
        next_observations=batch,
        dones=th.ones(len(rewards), 1),
        rewards=th.tensor(rewards).reshape(-1, 1),
    )
    return model, replay_data


def _one_gradient_step(model: FastSAC, replay_data: DictReplayBufferSamples) -> None:
    losses: dict[str, list[th.Tensor]] = defaultdict(list)
    model._gradient_step(replay_data, losses, [p for p in model.critic.parameters() if p.requires_grad])


def _critic_bias_gradient(squashed_critic_loss: str, rewards: list[float]) -> float:
    """Gradient on the saturated Q-head's output bias after one update on terminal transitions with these rewards."""
    model, replay_data = _model_and_terminal_batch(squashed_critic_loss, rewards)
    _one_gradient_step(model, replay_data)
    bias = model.critic.q_networks[0][-2].bias
    assert bias.grad is not None
    return float(bias.grad)


def test_only_the_critic_loss_takes_the_matching_gradient(monkeypatch: pytest.MonkeyPatch) -> None:
    modes: list[bool] = []
    forward = LogSigmoidSquash.forward

    def recording_forward(self: LogSigmoidSquash, input: th.Tensor) -> th.Tensor:
        modes.append(self.matching_gradient)
        return forward(self, input)

    monkeypatch.setattr(LogSigmoidSquash, "forward", recording_forward)
    model, replay_data = _model_and_terminal_batch("matching", [-1.0, -1.0])
    _one_gradient_step(model, replay_data)
    # Two Q-heads each: the target critic's forward (plain, no gradient), the critic loss's (matching), then the
    # actor loss's (plain).
    assert modes == [False, False, True, True, False, False]
    squashes = critic_squashes(model.critic)
    with pytest.raises(RuntimeError), matching_squash_gradient(squashes):
        raise RuntimeError("inside the block")
    assert not any(squash.matching_gradient for squash in squashes)


def test_matching_gradient_aims_targets_above_zero_at_zero() -> None:
    # Terminal targets y = (+1, -1), Q ≈ 0 for both. Loss 0.5 · mean((Q - y)²): matching gradient on the bias is
    # mean(Q - min(y, 0)) = (0 + 1) / 2 = 0.5 (unclipped it would be (-1 + 1) / 2 = 0); the plain gradient carries
    # sigmoid(-30) ≈ 1e-13 and is 0 at float precision.
    np.testing.assert_allclose(_critic_bias_gradient("matching", [1.0, -1.0]), 0.5, atol=1e-6)
    np.testing.assert_allclose(_critic_bias_gradient("matching", [-0.5, -1.0]), 0.75, atol=1e-6)
    assert abs(_critic_bias_gradient("mse", [1.0, -1.0])) < 1e-9


def test_squashed_critic_loss_is_checked() -> None:
    with pytest.raises(ValueError, match=r"squashed_critic_loss='huber'.*'matching'"):
        FastSAC("MultiInputPolicy", gym.make("MomentumGate-v1"), squashed_critic_loss="huber")


def test_mse_squashed_critic_loss_matches_sb3_sac() -> None:
    policy = negative_critic_policy(SACMultiInputPolicy)
    reference = _trained(SAC, policy=policy)
    unfused = {"optimizer_kwargs": {"fused": False}}
    plain = _trained(FastSAC, policy=policy, squashed_critic_loss="mse", policy_kwargs=unfused)
    for expected, actual in zip(_parameters(reference), _parameters(plain)):
        np.testing.assert_allclose(actual, expected, rtol=0, atol=1e-5)
    matching = _trained(FastSAC, policy=policy, policy_kwargs=unfused)
    assert not all(np.allclose(a, b, atol=1e-5) for a, b in zip(_parameters(reference), _parameters(matching)))


def _trained_on_one_path(direct: bool, env_id: str, policy: str, log_std_bias: float | None = None) -> FastSAC:
    model = FastSAC(
        policy,
        gym.make(env_id),
        learning_starts=200,
        batch_size=64,
        policy_kwargs={"net_arch": [16, 16]},
        seed=3,
    )
    if log_std_bias is not None:
        th.nn.init.constant_(model.actor.log_std.bias, log_std_bias)  # type: ignore[union-attr]
    if not direct:
        model._feature_keys = False  # every network call builds its own features, through torch.distributions
    samples = 0
    actor_sample = model._actor_sample

    def counting_actor_sample(features: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        nonlocal samples
        samples += 1
        return actor_sample(features)

    model._actor_sample = counting_actor_sample  # type: ignore[method-assign]
    model.learn(300)
    # Two actor samples per update (current and next observations) on the direct path, none on the generic one.
    assert samples == (2 * model._n_updates if direct else 0)
    return model


@pytest.mark.parametrize(("env_id", "policy"), [("MomentumGate-v1", "MultiInputPolicy"), ("Pendulum-v1", "MlpPolicy")])
def test_direct_update_path_gives_the_generic_paths_numbers(env_id: str, policy: str) -> None:
    direct = _trained_on_one_path(True, env_id, policy)
    dict_keys = ["achieved_goal", "desired_goal", "observation"]
    assert direct._feature_keys == (dict_keys if policy == "MultiInputPolicy" else None)
    generic = _trained_on_one_path(False, env_id, policy)
    assert direct._n_updates == generic._n_updates == 100
    for expected, actual in zip(_parameters(generic), _parameters(direct)):
        np.testing.assert_allclose(actual, expected, rtol=0, atol=1e-6)


def test_direct_path_matches_where_the_log_std_clamp_binds() -> None:
    # A log-std layer biased to 10 is clamped to 2 (SB3's LOG_STD_MAX): the clamp's zero gradient must match too.
    direct = _trained_on_one_path(True, "Pendulum-v1", "MlpPolicy", log_std_bias=10.0)
    generic = _trained_on_one_path(False, "Pendulum-v1", "MlpPolicy", log_std_bias=10.0)
    for expected, actual in zip(_parameters(generic), _parameters(direct)):
        np.testing.assert_allclose(actual, expected, rtol=0, atol=1e-6)


class _ShiftedLogProbActor(Actor):
    def action_log_prob(self, obs: th.Tensor) -> tuple[th.Tensor, th.Tensor]:  # type: ignore[override]
        actions, log_prob = super().action_log_prob(obs)
        return actions, log_prob + 1.0


class _ShiftedLogProbPolicy(SACMlpPolicy):
    def make_actor(self, features_extractor: BaseFeaturesExtractor | None = None) -> Actor:
        actor_kwargs = self._update_features_extractor(self.actor_kwargs, features_extractor)
        return _ShiftedLogProbActor(**actor_kwargs).to(self.device)


def test_direct_path_only_for_parameter_free_features_and_stock_networks() -> None:
    env = gym.make("MomentumGate-v1")
    assert FastSAC("MultiInputPolicy", env, use_sde=True)._feature_keys is False
    combined = {"features_extractor_class": CombinedExtractor}
    assert FastSAC("MultiInputPolicy", env, policy_kwargs=combined)._feature_keys is False
    assert FastSAC("MlpPolicy", gym.make("Pendulum-v1"))._feature_keys is None
    # An actor that overrides action_log_prob keeps its own computation.
    assert FastSAC(_ShiftedLogProbPolicy, gym.make("Pendulum-v1"))._feature_keys is False


@pytest.mark.parametrize(
    ("env_id", "policy", "kwargs"),
    [
        ("MomentumGate-v1", "MultiInputPolicy", {}),
        ("Pendulum-v1", "MlpPolicy", {}),
        ("MomentumGate-v1", "MultiInputPolicy", {"use_sde": True}),  # no direct path: SB3's own call
    ],
)
def test_act_draws_the_policys_actions(env_id: str, policy: str, kwargs: dict[str, object]) -> None:
    env = gym.make(env_id)
    model = FastSAC(policy, env, policy_kwargs={"net_arch": [16, 16]}, seed=1, **kwargs)  # type: ignore[arg-type]
    if not kwargs:
        # Biased to 10, the log-std is clamped to 2 (SB3's LOG_STD_MAX) on both paths.
        th.nn.init.constant_(model.actor.log_std.bias[:1], 10.0)  # type: ignore[union-attr, index]
    env.observation_space.seed(0)
    observations = [env.observation_space.sample() for _ in range(5)]
    batch = model.policy.obs_to_tensor(
        {key: np.stack([obs[key] for obs in observations]) for key in observations[0]}
        if isinstance(observations[0], dict)
        else np.stack(observations)
    )[0]
    actions = {}
    for deterministic in (False, True):
        th.manual_seed(7)
        actions[deterministic] = model.act(batch, deterministic=deterministic)
        th.manual_seed(7)
        with th.no_grad():
            expected = model.policy._predict(batch, deterministic=deterministic)
        assert actions[deterministic].shape == (5, env.action_space.shape[0])  # type: ignore[index]
        assert th.equal(actions[deterministic], expected)
    assert not th.allclose(actions[False], actions[True])


class _MirroredActor(Actor):
    def forward(self, obs: th.Tensor, deterministic: bool = False) -> th.Tensor:
        return -super().forward(obs, deterministic)


class _MirroredPolicy(SACMlpPolicy):
    def make_actor(self, features_extractor: BaseFeaturesExtractor | None = None) -> Actor:
        actor_kwargs = self._update_features_extractor(self.actor_kwargs, features_extractor)
        return _MirroredActor(**actor_kwargs).to(self.device)


def test_act_keeps_an_actors_own_forward() -> None:
    model = FastSAC(_MirroredPolicy, gym.make("Pendulum-v1"), policy_kwargs={"net_arch": [16, 16]}, seed=1)
    assert model._feature_keys is None  # the update's direct path still applies: forward is not used there
    observations = th.tensor([[0.5, -0.5, 1.0], [1.0, 0.0, -2.0]])
    actions = model.act(observations, deterministic=True)
    assert th.equal(actions, model.policy._predict(observations, deterministic=True))
    mean, _ = model._mean_log_std(observations)
    assert th.equal(actions, -th.tanh(mean))
