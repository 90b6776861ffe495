"""JaxSAC: FastSAC's update on JAX (SBX's networks), as a hierarchy level."""

from __future__ import annotations

import pathlib
import sys
from functools import partial
from typing import Any

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import DictReplayBufferSamples
from stable_baselines3.common.vec_env import DummyVecEnv
from stable_baselines3.sac.policies import MultiInputPolicy

pytest.importorskip("sbx")
jax = pytest.importorskip("jax")
jnp = pytest.importorskip("jax.numpy")

import sb3_hits_envs  # noqa: E402, F401
from sb3_hits import HiTS  # noqa: E402
from sb3_hits.common import SpacesEnv, learner_class_named  # noqa: E402
from sb3_hits.fast_sac import FastSAC  # noqa: E402
from sb3_hits.jax_sac import (  # noqa: E402
    ACTION_NOISE_BLOCK,
    OPTIONAL_STATE_PREFIX,
    ActionNoiseStream,
    JaxSAC,
    JaxSACPolicy,
    SACBatch,
    SACStates,
    actor_loss,
    critic_loss,
    critic_targets,
    sac_update,
)
from sb3_hits.policies import negative_critic_policy  # noqa: E402

OBSERVATION_SPACE = spaces.Dict(
    {
        "observation": spaces.Box(-5.0, 5.0, shape=(4,), dtype=np.float32),
        "desired_goal": spaces.Box(-5.0, 5.0, shape=(2,), dtype=np.float32),
    }
)
ACTION_SPACE = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
BATCH = 32
NOISE_SEED = 11


@pytest.fixture(scope="module", autouse=True)
def compilation_cache(tmp_path_factory: pytest.TempPathFactory) -> None:
    """A persistent compilation cache for this module: learners of equal shapes compile once, not once each."""
    jax.config.update("jax_compilation_cache_dir", str(tmp_path_factory.mktemp("jax_cache")))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)


def _spaces_env() -> DummyVecEnv:
    return DummyVecEnv([lambda: SpacesEnv(OBSERVATION_SPACE, ACTION_SPACE)])


def _pair(squashed: bool, loss: str, ent_coef: Any) -> tuple[FastSAC, JaxSAC]:
    """A FastSAC and a JaxSAC learner with the same weights (the torch ones copied into the flax parameters)."""
    common = {"ent_coef": ent_coef, "squashed_critic_loss": loss, "policy_kwargs": {"net_arch": [16, 16]}, "seed": 0}
    torch_policy = negative_critic_policy(MultiInputPolicy) if squashed else MultiInputPolicy
    jax_policy = negative_critic_policy(JaxSACPolicy) if squashed else JaxSACPolicy
    fast = FastSAC(torch_policy, _spaces_env(), tau=0.1, **common)
    learner = JaxSAC(jax_policy, _spaces_env(), tau=0.1, **common)
    with th.no_grad():
        for q_network in fast.critic.q_networks:
            # Q about -0.01 (saturation starts): where the matching gradient and the plain one differ most.
            q_network[4].bias.fill_(4.6)
        fast.critic_target.load_state_dict(fast.critic.state_dict())
    actor_params = {
        **{f"latent_pi_{index}": _dense(fast.actor.latent_pi[2 * index]) for index in range(2)},
        "mu": _dense(fast.actor.mu),
        "log_std": _dense(fast.actor.log_std),  # type: ignore[arg-type]
    }
    critic_params = {
        f"Dense_{index}": {
            name: jnp.stack([_dense(q_network[2 * index])[name] for q_network in fast.critic.q_networks])
            for name in ("kernel", "bias")
        }
        for index in range(3)
    }
    critic = {"params": {"VmapContinuousCritic_0": critic_params}}
    learner.policy.actor_state = learner.policy.actor_state.replace(params={"params": actor_params})
    learner.policy.qf_state = learner.policy.qf_state.replace(params=critic, target_params=critic)
    return fast, learner


def _dense(linear: th.nn.Linear) -> dict[str, jax.Array]:
    return {"kernel": jnp.asarray(linear.weight.detach().numpy().T), "bias": jnp.asarray(linear.bias.detach().numpy())}


def _replay_batch(squashed: bool) -> DictReplayBufferSamples:
    generator = np.random.default_rng(5)

    def observations() -> dict[str, th.Tensor]:
        return {
            key: th.as_tensor(generator.normal(size=(BATCH, *space.shape)), dtype=th.float32)
            for key, space in OBSERVATION_SPACE.spaces.items()
        }

    rewards = -generator.uniform(0.0, 2.0, size=(BATCH, 1)) if squashed else generator.normal(size=(BATCH, 1))
    return DictReplayBufferSamples(
        observations=observations(),
        actions=th.as_tensor(generator.uniform(-1.0, 1.0, size=(BATCH, 2)), dtype=th.float32),
        next_observations=observations(),
        dones=th.as_tensor(generator.uniform(size=(BATCH, 1)) < 0.2, dtype=th.float32),
        rewards=th.as_tensor(rewards, dtype=th.float32),
    )


def _jax_batch(learner: JaxSAC, replay_data: DictReplayBufferSamples, gamma: float) -> SACBatch:
    def flat(observations: dict[str, th.Tensor]) -> jax.Array:
        return jnp.asarray(learner._flat_observations({key: value.numpy() for key, value in observations.items()}))

    return SACBatch(
        observations=flat(replay_data.observations),
        actions=jnp.asarray(replay_data.actions.numpy()),
        next_observations=flat(replay_data.next_observations),
        rewards=jnp.asarray(replay_data.rewards.numpy()),
        dones=jnp.asarray(replay_data.dones.numpy()),
        discounts=jnp.full((BATCH, 1), gamma, dtype=jnp.float32),
    )


def _torch_step(fast: FastSAC, replay_data: DictReplayBufferSamples) -> dict[str, float]:
    """One FastSAC gradient step with seeded draws; its losses (the gradients stay in the parameters' ``grad``)."""
    losses: dict[str, list[th.Tensor]] = {
        key: [] for key in ("ent_coef", "actor_loss", "critic_loss", "ent_coef_loss", "critic_saturated_fraction")
    }
    critic_trained = [parameter for parameter in fast.critic.parameters() if parameter.requires_grad]
    th.manual_seed(NOISE_SEED)
    fast._gradient_step(replay_data, losses, critic_trained)
    return {key: float(values[0]) for key, values in losses.items() if values}


def _torch_noise() -> tuple[jax.Array, jax.Array]:
    """FastSAC's two draws of a step: the batch's actions, then the next actions."""
    th.manual_seed(NOISE_SEED)
    noise_pi = th.empty(BATCH, 2).normal_()
    noise_next = th.empty(BATCH, 2).normal_()
    return jnp.asarray(noise_pi.numpy()), jnp.asarray(noise_next.numpy())


def _flax_gradients_as_torch(gradients: dict[str, Any], prefix: str) -> list[np.ndarray]:
    """Flax gradients in the order and layout of the torch parameters."""
    params = gradients["params"]
    if prefix == "actor":
        layers = [params["latent_pi_0"], params["latent_pi_1"], params["mu"], params["log_std"]]
        return [array for layer in layers for array in (np.asarray(layer["kernel"]).T, np.asarray(layer["bias"]))]
    critic = params["VmapContinuousCritic_0"]
    return [
        array
        for critic_index in range(2)
        for index in range(3)
        for array in (
            np.asarray(critic[f"Dense_{index}"]["kernel"][critic_index]).T,
            np.asarray(critic[f"Dense_{index}"]["bias"][critic_index]),
        )
    ]


CASES = [(False, "matching", "auto"), (True, "matching", "auto"), (True, "mse", "auto"), (True, "matching", 0.1)]


@pytest.mark.slow  # compiles the update once per case
@pytest.mark.parametrize(("squashed", "loss", "ent_coef"), CASES)
def test_losses_and_gradients_equal_fast_sac(squashed: bool, loss: str, ent_coef: Any) -> None:
    fast, learner = _pair(squashed, loss, ent_coef)
    replay_data = _replay_batch(squashed)
    batch = _jax_batch(learner, replay_data, fast.gamma)
    noise_pi, noise_next = _torch_noise()
    key = jax.random.PRNGKey(0)
    states = SACStates(learner.policy.actor_state, learner.policy.qf_state, learner.ent_coef_state)
    settings, actor_def, critic_def = learner._update_settings, learner._actor_def, learner._critic_def
    new_states, metrics = sac_update(
        states, batch, noise_pi, noise_next, key, jnp.int32(0), settings, actor_def, critic_def
    )
    expected = _torch_step(fast, replay_data)

    assert set(metrics) == set(expected)
    for name, value in expected.items():
        assert float(metrics[name]) == pytest.approx(value, abs=1e-5), name
    if squashed:
        assert 0.0 < expected["critic_saturated_fraction"] < 1.0  # the case the two squash gradients differ in

    # The gradients each network's optimizer stepped with, in torch's layout.
    ent_coef = metrics["ent_coef"]
    targets = critic_targets(states, batch, ent_coef, noise_next, key, settings, actor_def, critic_def)
    critic_gradients = jax.grad(critic_loss, has_aux=True)(
        states.critic.params, batch, targets, key, settings, critic_def
    )[0]
    for actual, parameter in zip(_flax_gradients_as_torch(critic_gradients, "critic"), fast.critic.parameters()):
        np.testing.assert_allclose(actual, parameter.grad.numpy(), rtol=0, atol=1e-5)
    actor_gradients = jax.grad(actor_loss)(
        states.actor.params, new_states.critic.params, batch.observations, ent_coef, noise_pi, key, settings,
        actor_def, critic_def,
    )  # fmt: skip
    for actual, parameter in zip(_flax_gradients_as_torch(actor_gradients, "actor"), fast.actor.parameters()):
        np.testing.assert_allclose(actual, parameter.grad.numpy(), rtol=0, atol=1e-5)


def test_the_squash_gradients_differ_where_the_critic_saturates() -> None:
    gradients = {}
    for loss in ("matching", "mse"):
        _, learner = _pair(True, loss, "auto")
        batch = _jax_batch(learner, _replay_batch(True), 0.99)
        states = SACStates(learner.policy.actor_state, learner.policy.qf_state, learner.ent_coef_state)
        key, settings = jax.random.PRNGKey(0), learner._update_settings
        noise = _torch_noise()[1]
        targets = critic_targets(states, batch, 1.0, noise, key, settings, learner._actor_def, learner._critic_def)
        gradients[loss] = jax.grad(critic_loss, has_aux=True)(
            states.critic.params, batch, targets, key, settings, learner._critic_def
        )[0]
    last = ("params", "VmapContinuousCritic_0", "Dense_2", "bias")

    def pick(tree: dict[str, Any]) -> np.ndarray:
        for name in last:
            tree = tree[name]
        return np.asarray(tree)

    # At outputs ≈ 0 (pre-squash ≈ 4.6), the plain gradient keeps about sigmoid(-4.6) ≈ 1% of the matching one.
    assert np.all(np.abs(pick(gradients["mse"])) < 0.2 * np.abs(pick(gradients["matching"])))


def _learner_on_momentum_gate(seed: int) -> JaxSAC:
    import gymnasium as gym

    return JaxSAC(
        negative_critic_policy(JaxSACPolicy),
        gym.make("MomentumGate-v1"),
        learning_starts=100,
        batch_size=32,
        policy_kwargs={"net_arch": [16, 16]},
        seed=seed,
    )


def _flat_parameters(learner: JaxSAC) -> list[np.ndarray]:
    return [value.numpy() for value in learner.jax_parameters.state_dict().values()]


@pytest.mark.slow
def test_same_seed_same_parameters_after_200_updates() -> None:
    runs = [_learner_on_momentum_gate(seed).learn(300) for seed in (4, 4, 5)]
    assert [run._n_updates for run in runs] == [200, 200, 200]
    first, again, other = (_flat_parameters(run) for run in runs)
    for expected, actual in zip(first, again):
        np.testing.assert_array_equal(actual, expected)
    assert not all(np.array_equal(a, b) for a, b in zip(first, other))


@pytest.mark.slow
def test_train_chunks_any_length_with_one_executable_and_logs_fast_sac_keys() -> None:
    learner = _learner_on_momentum_gate(0).learn(150)
    records: dict[str, float] = {}
    learner.logger.record = lambda key, value, exclude=None: records.__setitem__(key, value)  # type: ignore[method-assign]
    updates, compiles = learner._n_updates, learner._train_calls.compiles
    assert compiles <= 1  # none where the module's compilation cache already held this update
    for steps in (1, 7, 64, 65, 130):
        learner.train(steps, 32)
    assert learner._n_updates == updates + 1 + 7 + 64 + 65 + 130
    assert learner._train_calls.compiles == compiles
    assert learner.compile_seconds > 0.0 and records["train/compile_seconds"] == learner.compile_seconds
    keys = {"actor_loss", "critic_loss", "ent_coef", "ent_coef_loss", "critic_saturated_fraction", "learning_rate"}
    assert {f"train/{key}" for key in keys} <= set(records)
    assert 0.0 <= records["train/critic_saturated_fraction"] <= 1.0


def test_torch_activation_classes_are_translated_and_unknown_ones_refused() -> None:
    learner = JaxSAC("MultiInputPolicy", _spaces_env(), policy_kwargs={"activation_fn": th.nn.Tanh})
    observations = np.zeros((1, 6), dtype=np.float32)
    mean, _ = learner._actor_def.apply(learner.policy.actor_state.params, observations, method="gaussian")
    assert np.all(np.abs(np.asarray(mean)) < 1e3)
    assert learner.policy.activation_fn is jax.nn.tanh or learner.policy.activation_fn.__name__ == "tanh"
    with pytest.raises(ValueError, match="no JAX counterpart"):
        JaxSAC("MultiInputPolicy", _spaces_env(), policy_kwargs={"activation_fn": th.nn.Softsign})
    with pytest.raises(ValueError, match="squashed_critic_loss"):
        JaxSAC("MultiInputPolicy", _spaces_env(), squashed_critic_loss="huber")  # type: ignore[arg-type]


@pytest.mark.parametrize("activation_fn", [th.nn.ReLU, th.nn.Tanh, th.nn.ELU, th.nn.SiLU, th.nn.LeakyReLU, "gelu"])
def test_numpy_actor_computes_the_flax_actor(activation_fn: Any) -> None:
    # gelu has no NumPy counterpart here: the NumPy actor applies the JAX function eagerly.
    activation = jax.nn.gelu if activation_fn == "gelu" else activation_fn
    learner = JaxSAC("MultiInputPolicy", _spaces_env(), policy_kwargs={"activation_fn": activation}, seed=3)
    observations = np.random.default_rng(0).normal(scale=3.0, size=(64, 6)).astype(np.float32)
    params = learner.policy.actor_state.params
    expected = learner._actor_def.apply(params, observations, method="gaussian")
    actual = learner._current_numpy_actor().gaussian(observations)
    for expected_part, actual_part in zip(expected, actual):
        np.testing.assert_allclose(actual_part, np.asarray(expected_part), rtol=1e-5, atol=1e-5)
        assert actual_part.dtype == np.float32


def test_action_noise_stream_continues_across_blocks_and_from_its_state() -> None:
    seed_words = np.array([7, 9], dtype=np.uint32)
    generator = np.random.default_rng(seed_words)
    first_block = generator.standard_normal(ACTION_NOISE_BLOCK, dtype=np.float32)
    second_seed = generator.integers(0, 2**32, size=2, dtype=np.uint32)
    second_block = np.random.default_rng(second_seed).standard_normal(ACTION_NOISE_BLOCK, dtype=np.float32)

    stream = ActionNoiseStream(seed_words)
    np.testing.assert_array_equal(stream.draw((1000, 4)), first_block[:4000].reshape(1000, 4))
    np.testing.assert_array_equal(
        stream.draw((50, 4)), np.concatenate([first_block[4000:], second_block[:104]]).reshape(50, 4)
    )
    assert stream.used == 104 and list(stream.seed_words) == list(second_seed)
    assert stream.draw((0, 4)).shape == (0, 4) and stream.used == 104
    resumed = ActionNoiseStream(stream.seed_words, stream.used)
    np.testing.assert_array_equal(resumed.draw((3, 2)), stream.draw((3, 2)))
    # Draws beyond a whole block keep the order too.
    np.testing.assert_array_equal(
        ActionNoiseStream(seed_words).draw((2 * ACTION_NOISE_BLOCK,))[ACTION_NOISE_BLOCK:], second_block
    )
    with pytest.raises(ValueError, match="not 4097 used"):
        ActionNoiseStream(seed_words, ACTION_NOISE_BLOCK + 1)


def test_sampled_rows_take_the_stream_noise_and_deterministic_rows_none() -> None:
    learner = JaxSAC("MultiInputPolicy", _spaces_env(), seed=2)
    generator = np.random.default_rng(1)
    observations = {
        key: generator.normal(size=(4, *space.shape)).astype(np.float32)
        for key, space in OBSERVATION_SPACE.spaces.items()
    }
    mean, log_std = (
        np.asarray(part)
        for part in learner._actor_def.apply(
            learner.policy.actor_state.params, learner._flat_observations(observations), method="gaussian"
        )
    )
    noise = ActionNoiseStream(learner._action_noise.seed_words, learner._action_noise.used).draw((2, 2))

    used = learner._action_noise.used
    np.testing.assert_allclose(learner.act_numpy(observations, True), np.tanh(mean), atol=1e-6)
    assert learner._action_noise.used == used  # evaluation leaves the training noise where it was
    actions = learner.act_numpy(observations, np.array([True, False, True, False]))
    np.testing.assert_allclose(actions[[0, 2]], np.tanh(mean[[0, 2]]), atol=1e-6)
    np.testing.assert_allclose(actions[[1, 3]], np.tanh(mean[[1, 3]] + noise * np.exp(log_std[[1, 3]])), atol=1e-6)
    assert learner._action_noise.used == used + 4


def test_predict_acts_in_numpy_as_sbx_policy_does_in_the_env_range() -> None:
    action_space = spaces.Box(np.array([0.0, -4.0], np.float32), np.array([2.0, 4.0], np.float32))
    env = DummyVecEnv([lambda: SpacesEnv(OBSERVATION_SPACE, action_space)])
    learner = JaxSAC("MultiInputPolicy", env, seed=8)
    generator = np.random.default_rng(2)
    batch = {
        key: generator.normal(size=(3, *space.shape)).astype(np.float32)
        for key, space in OBSERVATION_SPACE.spaces.items()
    }
    single = {key: value[0] for key, value in batch.items()}
    expected, _ = learner.policy.predict(batch, deterministic=True)  # SBX's compiled path
    actions, state = learner.predict(batch, deterministic=True)
    np.testing.assert_allclose(actions, expected, atol=1e-5)
    assert state is None and actions.shape == (3, 2)
    np.testing.assert_allclose(learner.predict(single, deterministic=True)[0], expected[0], atol=1e-5)

    used = learner._action_noise.used
    sampled, _ = learner.predict(batch, deterministic=False)
    assert learner._action_noise.used == used + 6
    assert np.all(sampled >= action_space.low) and np.all(sampled <= action_space.high)
    assert not np.allclose(sampled, expected)


def test_saved_models_resume_the_noise_and_older_ones_load_without_it(tmp_path: Any) -> None:
    learner = JaxSAC("MultiInputPolicy", _spaces_env(), seed=4)
    observations = {key: np.zeros((3, *space.shape), np.float32) for key, space in OBSERVATION_SPACE.spaces.items()}
    learner.act_numpy(observations, False)
    learner.save(tmp_path / "learner.zip")
    loaded = JaxSAC.load(tmp_path / "learner.zip", env=_spaces_env())
    np.testing.assert_array_equal(loaded.act_numpy(observations, False), learner.act_numpy(observations, False))

    state = learner.jax_parameters.state_dict()
    older = {name: value for name, value in state.items() if not name.startswith(OPTIONAL_STATE_PREFIX)}
    assert len(older) == len(state) - 2
    fresh = JaxSAC("MultiInputPolicy", _spaces_env(), seed=5)
    fresh.jax_parameters.load_state_dict(older)
    for name, value in fresh.jax_parameters.state_dict().items():
        if name in older:
            np.testing.assert_array_equal(value.numpy(), older[name].numpy())
    with pytest.raises(ValueError, match="missing"):
        fresh.jax_parameters.load_state_dict({name: value for name, value in older.items() if "actor" not in name})


def test_learner_names() -> None:
    assert learner_class_named("torch") is FastSAC
    assert learner_class_named("jax") is JaxSAC
    with pytest.raises(ValueError, match="'torch' \\(FastSAC\\) or 'jax'"):
        learner_class_named("tensorflow")


def _hits(**kwargs: Any) -> HiTS:
    return HiTS(
        "MultiInputPolicy",
        "MomentumGate-v1",
        learner="jax",
        seed=1,
        learner_kwargs={"policy_kwargs": {"net_arch": [16, 16]}, "batch_size": 32, "learning_starts": 200},
        **kwargs,
    )


@pytest.mark.slow
def test_hits_with_the_jax_learner_trains_saves_and_loads(tmp_path: Any) -> None:
    model = _hits()
    assert [type(level) for level in model.levels] == [JaxSAC, JaxSAC]
    assert [level.squashed_critic for level in model.levels] == [False, True]
    before = [_flat_parameters(level) for level in model.levels]
    model.learn(600)
    assert all(level._n_updates > 0 for level in model.levels)
    for level, parameters in zip(model.levels, before):
        assert not all(np.array_equal(a, b) for a, b in zip(parameters, _flat_parameters(level)))

    model.save(tmp_path / "hits.zip")
    loaded = HiTS.load(tmp_path / "hits.zip")
    assert loaded.learner == "jax" and [type(level) for level in loaded.levels] == [JaxSAC, JaxSAC]
    for level, loaded_level in zip(model.levels, loaded.levels):
        for expected, actual in zip(_flat_parameters(level), _flat_parameters(loaded_level)):
            np.testing.assert_array_equal(actual, expected)
    observations = {
        key: np.stack([space.sample() for _ in range(5)]) for key, space in model.observation_space.spaces.items()
    }
    for level in range(2):
        level_observations = observations if level == 1 else _low_observations(model, observations)
        np.testing.assert_array_equal(
            loaded._level_actions(level, level_observations, True, explore=False),
            model._level_actions(level, level_observations, True, explore=False),
        )
        # Sampled actions too: the random keys were saved with the networks.
        np.testing.assert_array_equal(
            loaded._level_actions(level, level_observations, False, explore=False),
            model._level_actions(level, level_observations, False, explore=False),
        )


def _low_observations(model: HiTS, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    space = model.level_0.observation_space
    assert isinstance(space, spaces.Dict)
    n_rows = len(next(iter(observations.values())))
    return {key: np.stack([entry.sample() for _ in range(n_rows)]) for key, entry in space.spaces.items()}


def test_without_the_extra_the_error_says_how_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "sbx", None)  # `import sbx` now fails as if it were not installed
    monkeypatch.delitem(sys.modules, "sb3_hits.jax_sac")
    with pytest.raises(ImportError, match=r'pip install "sb3-hits\[jax\]"'):
        learner_class_named("jax")
    with pytest.raises(ImportError, match=r'pip install "sb3-hits\[jax\]"'):
        _hits()


def test_zoo_entries_choose_the_learner_and_check_its_keys() -> None:
    from sb3_hits.zoo.hyperparams import ZooError, level_classes_of, prepare_hyperparams

    entry = {"policy": "MultiInputPolicy", "learner": "jax", "qf_learning_rate": 1e-3}
    prepared = prepare_hyperparams("hits", entry)
    assert prepared["learner"] == "jax"
    assert prepared["low_kwargs"]["qf_learning_rate"] == prepared["high_kwargs"]["qf_learning_rate"] == 1e-3
    assert level_classes_of("hac", {"learner": "jax", "n_levels": 3}) == [JaxSAC] * 3
    with pytest.raises(ZooError, match="qf_learning_rate"):
        prepare_hyperparams("hits", {**entry, "learner": "torch"})
    with pytest.raises(ZooError, match="'torch' \\(FastSAC\\) or 'jax'"):
        prepare_hyperparams("hits", {**entry, "learner": "flax"})


def test_the_acting_benchmark_times_two_paths_that_give_the_same_action() -> None:
    level_speed = _level_speed_benchmark()
    learner = JaxSAC("MultiInputPolicy", _spaces_env(), seed=6)
    observation = {key: np.full((1, *space.shape), 0.5, np.float32) for key, space in OBSERVATION_SPACE.spaces.items()}
    compiled = jax.jit(partial(level_speed.compiled_act, actor_def=learner._actor_def))
    flat = learner._flat_observations(observation)
    actions, _ = compiled(learner.policy.actor_state.params, flat, jax.random.PRNGKey(0), np.array([True]))
    np.testing.assert_allclose(learner.act_numpy(observation, True), np.asarray(actions), atol=1e-6)
    calls = level_speed.level_calls(learner, deterministic=False)
    times = level_speed.best_microseconds(calls, n_calls=3, rounds=2)
    assert set(times) == {"numpy", "compiled"} and all(0.0 < value < 1e6 for value in times.values())


def test_the_sampling_benchmark_times_two_gathers_that_give_the_same_chunk() -> None:
    level_speed = _level_speed_benchmark()
    learner = _hits().levels[0]
    level_speed.fill_buffer(learner, n_transitions=600, episode_length=50)
    assert learner.replay_buffer.size() == 600
    chunks = []
    for gather in (None, level_speed.fancy_rows_at):
        np.random.seed(3)
        if gather is None:
            chunks.append(next(iter(learner._replay_chunks(2, 32)))[2])
        else:
            with level_speed.gathering_with(gather):
                chunks.append(next(iter(learner._replay_chunks(2, 32)))[2])
    for taken, fancy in zip(*chunks):
        np.testing.assert_array_equal(np.asarray(taken)[:2], np.asarray(fancy)[:2])


def _level_speed_benchmark() -> Any:
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent / "benchmarks"))
    import level_speed

    return level_speed
