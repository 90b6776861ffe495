"""
A hierarchy level learner on JAX: SBX's SAC networks with FastSAC's update, many gradient steps per compiled call.

Needs the ``jax`` extra (``pip install "sb3-hits[jax]"``: SBX and JAX). Importing this module before JAX sets
``XLA_FLAGS`` to one XLA thread per process unless the variable is already set: runs that share a machine's cores
then do not compete inside each process.
"""

from __future__ import annotations

import math
import os

# Read by XLA when its CPU backend starts (the first JAX computation), so this must come before any.
SINGLE_THREAD_XLA_FLAGS = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
os.environ.setdefault("XLA_FLAGS", SINGLE_THREAD_XLA_FLAGS)

from collections import OrderedDict  # noqa: E402
from collections.abc import Callable, Iterator, Mapping, Sequence  # noqa: E402
from functools import partial  # noqa: E402
from typing import Any, ClassVar, Literal, NamedTuple, cast  # noqa: E402

import flax.linen as nn  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import optax  # noqa: E402
import torch as th  # noqa: E402
from flax.training.train_state import TrainState  # noqa: E402
from gymnasium import spaces  # noqa: E402
from sbx import SAC as SbxSAC  # noqa: E402
from sbx.common.distributions import TanhTransformedDistribution  # noqa: E402
from sbx.common.type_aliases import RLTrainState  # noqa: E402
from sbx.sac.policies import SACPolicy as SbxSACPolicy  # noqa: E402
from stable_baselines3.common.buffers import ReplayBuffer  # noqa: E402
from stable_baselines3.common.noise import ActionNoise  # noqa: E402
from stable_baselines3.common.type_aliases import GymEnv, Schedule  # noqa: E402
from stable_baselines3.sac.policies import LOG_STD_MAX, LOG_STD_MIN  # noqa: E402
from tensorflow_probability.substrates import jax as tfp  # noqa: E402

from sb3_hits.fast_sac import LOG_SQRT_2PI, SAMPLE_CHUNK, SATURATED_Q, SQUASHED_CRITIC_LOSSES, TANH_EPSILON  # noqa: E402
from sb3_hits.policies import LogSigmoidCriticMixin  # noqa: E402

# How a critic's outputs are squashed: not, log σ with its own gradient, or log σ with the matching gradient.
SquashMode = Literal["none", "plain", "matching"]

# torch activation classes (as in SB3 policy_kwargs) and the flax functions computing the same.
TORCH_ACTIVATIONS: dict[type[th.nn.Module], Callable[[jax.Array], jax.Array]] = {
    th.nn.ReLU: nn.relu,
    th.nn.Tanh: nn.tanh,
    th.nn.ELU: nn.elu,
    th.nn.SiLU: nn.silu,
    th.nn.LeakyReLU: partial(nn.leaky_relu, negative_slope=0.01),
}

# The same activations in NumPy, for acting without a compiled call.
NUMPY_ACTIVATIONS: dict[Callable[[jax.Array], jax.Array], Callable[[np.ndarray], np.ndarray]] = {
    nn.relu: lambda features: np.maximum(features, 0.0),
    nn.tanh: np.tanh,
    nn.elu: lambda features: np.where(features > 0.0, features, np.expm1(np.minimum(features, 0.0))),
    nn.silu: lambda features: features / (1.0 + np.exp(-features)),
    TORCH_ACTIVATIONS[th.nn.LeakyReLU]: lambda features: np.where(features >= 0.0, features, 0.01 * features),
}

# Standard normal draws per block of the acting noise (one generator call per block, not per action).
ACTION_NOISE_BLOCK = 4096


def jax_activation(activation_fn: Any) -> Callable[[jax.Array], jax.Array]:
    """A flax activation function for SB3's ``activation_fn`` (a torch module class) or a JAX function as given."""
    if isinstance(activation_fn, type) and issubclass(activation_fn, th.nn.Module):
        if activation_fn not in TORCH_ACTIVATIONS:
            names = ", ".join(f"nn.{cls.__name__}" for cls in TORCH_ACTIVATIONS)
            raise ValueError(
                f"activation_fn={activation_fn.__name__} has no JAX counterpart here: use one of {names} or pass a "
                "JAX function such as flax.linen.relu."
            )
        return TORCH_ACTIVATIONS[activation_fn]
    return activation_fn


class GaussianActor(nn.Module):
    """
    SB3's SAC actor (``latent_pi``, ``mu``, ``log_std`` layers, log-std clamped to [-20, 2]) in flax.

    Called, it returns SBX's tanh-squashed Gaussian (what SBX's policy samples from); :meth:`gaussian` gives the
    mean and log-std that the update uses directly.

    :param net_arch: hidden layer widths
    :param action_dim: action size
    :param activation_fn: hidden activation
    """

    net_arch: Sequence[int]
    action_dim: int
    activation_fn: Callable[[jax.Array], jax.Array] = nn.relu
    log_std_min: float = LOG_STD_MIN
    log_std_max: float = LOG_STD_MAX

    def setup(self) -> None:
        self.latent_pi = [nn.Dense(width) for width in self.net_arch]
        self.mu = nn.Dense(self.action_dim)
        self.log_std = nn.Dense(self.action_dim)

    def gaussian(self, observations: jax.Array) -> tuple[jax.Array, jax.Array]:
        """The Gaussian before the tanh: mean and clamped log-std, shape ``(batch, action_dim)`` each."""
        features = observations.reshape((observations.shape[0], -1))
        for layer in self.latent_pi:
            features = self.activation_fn(layer(features))
        return self.mu(features), jnp.clip(self.log_std(features), self.log_std_min, self.log_std_max)

    def __call__(self, observations: jax.Array) -> TanhTransformedDistribution:
        mean, log_std = self.gaussian(observations)
        normal = tfp.distributions.MultivariateNormalDiag(loc=mean, scale_diag=jnp.exp(log_std))
        return TanhTransformedDistribution(normal)

    def get_std(self) -> jax.Array:
        # SBX's policies call this (gSDE's exploration matrix); there is none here.
        return jnp.array(0.0)


class JaxSACPolicy(SbxSACPolicy):
    """
    SBX's SAC policy with :class:`GaussianActor` and SB3-style ``activation_fn`` (torch classes are translated).

    The arguments are SBX's :class:`sbx.sac.policies.SACPolicy`'s.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: Any = nn.relu,
        actor_class: type[nn.Module] = GaussianActor,
        **kwargs: Any,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            net_arch=net_arch,
            activation_fn=jax_activation(activation_fn),
            actor_class=actor_class,
            **kwargs,
        )


# ---------------------------------------------------------------------------------------------------------------
# The update, as pure functions (the losses and their order are FastSAC's, see sb3_hits.fast_sac)
# ---------------------------------------------------------------------------------------------------------------


class SACStates(NamedTuple):
    """What one gradient step changes: the actor's, the critics' (with targets) and the entropy coefficient's."""

    actor: TrainState
    critic: RLTrainState
    ent_coef: TrainState


class SACBatch(NamedTuple):
    """One replay batch as arrays: observations flattened, rewards, dones and discounts of shape ``(batch, 1)``."""

    observations: jax.Array
    actions: jax.Array
    next_observations: jax.Array
    rewards: jax.Array
    dones: jax.Array
    discounts: jax.Array


class UpdateSettings(NamedTuple):
    """The constants of a learner's update (static: compiled into it)."""

    tau: float
    target_entropy: float
    learn_ent_coef: bool
    squashed_critic: bool
    matching_gradient: bool
    target_update_interval: int


@jax.custom_vjp
def log_sigmoid_matching(pre_squash: jax.Array) -> jax.Array:
    """``log(sigmoid(x))``, its gradient the output's unchanged (as :class:`~sb3_hits.policies.LogSigmoidSquash`)."""
    return jax.nn.log_sigmoid(pre_squash)


def _matching_forward(pre_squash: jax.Array) -> tuple[jax.Array, None]:
    return jax.nn.log_sigmoid(pre_squash), None


def _matching_backward(_: None, output_gradient: jax.Array) -> tuple[jax.Array]:
    return (output_gradient,)


log_sigmoid_matching.defvjp(_matching_forward, _matching_backward)


def actor_sample(
    actor_def: GaussianActor, params: Any, observations: jax.Array, noise: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """
    A reparametrised action and its log-probability with SB3's tanh correction (``FastSAC._actor_sample``).

    :param actor_def: the actor module
    :param params: its variables
    :param observations: flat observations
    :param noise: standard normal draws, shape ``(batch, action_dim)``
    :return: actions in [-1, 1] and log-probabilities, shape ``(batch,)``
    """
    mean, log_std = cast(tuple[jax.Array, jax.Array], actor_def.apply(params, observations, method="gaussian"))
    scale = jnp.exp(log_std)
    gaussian = mean + noise * scale
    actions = jnp.tanh(gaussian)
    log_prob = (-((gaussian - mean) ** 2) / (2 * scale**2) - jnp.log(scale) - LOG_SQRT_2PI).sum(axis=1)
    return actions, log_prob - jnp.log(1 - actions**2 + TANH_EPSILON).sum(axis=1)


def q_values(
    critic_def: nn.Module,
    params: Any,
    observations: jax.Array,
    actions: jax.Array,
    squash: SquashMode,
    dropout_key: jax.Array,
) -> jax.Array:
    """
    Every critic's Q-values, shape ``(n_critics, batch, 1)``.

    :param squash: ``"none"``; ``"plain"``: ``log(sigmoid(x))``; ``"matching"``: the same values with the matching
        gradient
    """
    outputs = cast(jax.Array, critic_def.apply(params, observations, actions, rngs={"dropout": dropout_key}))
    if squash == "plain":
        return jax.nn.log_sigmoid(outputs)
    if squash == "matching":
        return log_sigmoid_matching(outputs)
    return outputs


def critic_targets(
    states: SACStates,
    batch: SACBatch,
    ent_coef: jax.Array,
    noise_next: jax.Array,
    dropout_key: jax.Array,
    settings: UpdateSettings,
    actor_def: GaussianActor,
    critic_def: nn.Module,
) -> jax.Array:
    """Soft TD targets ``r + (1 − done) γ (min target Q − α log π)``, aimed at 0 where the squash cannot reach them."""
    next_actions, next_log_prob = actor_sample(actor_def, states.actor.params, batch.next_observations, noise_next)
    squash: SquashMode = "plain" if settings.squashed_critic else "none"
    next_q = q_values(
        critic_def, states.critic.target_params, batch.next_observations, next_actions, squash, dropout_key
    )
    next_q = next_q.min(axis=0) - ent_coef * next_log_prob[:, None]
    targets = batch.rewards + (1 - batch.dones) * batch.discounts * next_q
    if settings.squashed_critic and settings.matching_gradient:
        targets = jnp.minimum(targets, 0.0)
    return jax.lax.stop_gradient(targets)


def critic_loss(
    params: Any,
    batch: SACBatch,
    targets: jax.Array,
    dropout_key: jax.Array,
    settings: UpdateSettings,
    critic_def: nn.Module,
) -> tuple[jax.Array, jax.Array]:
    """Half the sum over critics of their mean squared errors; and the share of saturated Q-values (aux)."""
    squash: SquashMode = "none"
    if settings.squashed_critic:
        squash = "matching" if settings.matching_gradient else "plain"
    current_q = q_values(critic_def, params, batch.observations, batch.actions, squash, dropout_key)
    saturated = jnp.mean(jax.lax.stop_gradient(current_q) > SATURATED_Q)
    return 0.5 * ((current_q - targets[None]) ** 2).mean(axis=(1, 2)).sum(), saturated


def actor_loss(
    params: Any,
    critic_params: Any,
    observations: jax.Array,
    ent_coef: jax.Array,
    noise: jax.Array,
    dropout_key: jax.Array,
    settings: UpdateSettings,
    actor_def: GaussianActor,
    critic_def: nn.Module,
) -> jax.Array:
    """``mean(α log π − min Q)`` through the critics' plain squash (they are not trained by it)."""
    actions, log_prob = actor_sample(actor_def, params, observations, noise)
    squash: SquashMode = "plain" if settings.squashed_critic else "none"
    critic_params = jax.lax.stop_gradient(critic_params)
    min_q = q_values(critic_def, critic_params, observations, actions, squash, dropout_key).min(axis=0)
    return (ent_coef * log_prob[:, None] - min_q).mean()


def sac_update(
    states: SACStates,
    batch: SACBatch,
    noise_pi: jax.Array,
    noise_next: jax.Array,
    dropout_key: jax.Array,
    step_index: jax.Array,
    settings: UpdateSettings,
    actor_def: GaussianActor,
    critic_def: nn.Module,
) -> tuple[SACStates, dict[str, jax.Array]]:
    """
    One SAC gradient step in SB3's order: entropy coefficient, critics, actor, then the target critics.

    :param noise_pi: standard normal draws of the batch's actions (``FastSAC``'s first draw)
    :param noise_next: draws of the next actions (its second)
    :param dropout_key: the critics' dropout key (unused without dropout)
    :param step_index: index of the step in its ``train`` call (targets move every ``target_update_interval``)
    :return: the new states and the step's logged values
    """
    _, log_prob = actor_sample(actor_def, states.actor.params, batch.observations, noise_pi)
    log_prob = jax.lax.stop_gradient(log_prob)
    metrics: dict[str, jax.Array] = {}
    ent_coef_state = states.ent_coef
    if settings.learn_ent_coef:
        ent_coef = jnp.exp(ent_coef_state.params["log_ent_coef"])

        def ent_coef_loss(params: Any) -> jax.Array:
            return -(params["log_ent_coef"] * (log_prob + settings.target_entropy)).mean()

        metrics["ent_coef_loss"], gradients = jax.value_and_grad(ent_coef_loss)(ent_coef_state.params)
        ent_coef_state = ent_coef_state.apply_gradients(grads=gradients)
    else:
        ent_coef = jnp.asarray(ent_coef_state.apply_fn({"params": ent_coef_state.params}), dtype=jnp.float32)
    metrics["ent_coef"] = ent_coef

    target_key, current_key, actor_key = jax.random.split(dropout_key, 3)
    targets = critic_targets(states, batch, ent_coef, noise_next, target_key, settings, actor_def, critic_def)
    (metrics["critic_loss"], saturated), gradients = jax.value_and_grad(critic_loss, has_aux=True)(
        states.critic.params, batch, targets, current_key, settings, critic_def
    )
    if settings.squashed_critic:
        metrics["critic_saturated_fraction"] = saturated
    critic_state = states.critic.apply_gradients(grads=gradients)

    metrics["actor_loss"], gradients = jax.value_and_grad(actor_loss)(
        states.actor.params,
        critic_state.params,
        batch.observations,
        ent_coef,
        noise_pi,
        actor_key,
        settings,
        actor_def,
        critic_def,
    )
    actor_state = states.actor.apply_gradients(grads=gradients)

    moved = optax.incremental_update(critic_state.params, critic_state.target_params, settings.tau)
    if settings.target_update_interval > 1:
        update_now = step_index % settings.target_update_interval == 0
        moved = jax.tree_util.tree_map(partial(jnp.where, update_now), moved, critic_state.target_params)
    critic_state = critic_state.replace(target_params=moved)
    return SACStates(actor_state, critic_state, ent_coef_state), metrics


def train_chunk(
    states: SACStates,
    batches: SACBatch,
    n_steps: jax.Array,
    key: jax.Array,
    first_index: jax.Array,
    settings: UpdateSettings,
    actor_def: GaussianActor,
    critic_def: nn.Module,
) -> tuple[SACStates, jax.Array, dict[str, jax.Array]]:
    """
    ``n_steps`` gradient steps on the first ``n_steps`` of stacked batches (leading axis: one batch per step).

    The loop's length is an input, not a shape: every call with batches of the same size reuses one executable.

    :param n_steps: steps to take, at most the number of stacked batches
    :param key: the random key, split per step into the two action draws and the dropout key
    :param first_index: the first step's index in its ``train`` call
    :return: the new states, the next key and the logged values summed over the steps
    """

    def one_step(
        step: jax.Array, carry: tuple[SACStates, jax.Array, dict[str, jax.Array]]
    ) -> tuple[SACStates, jax.Array, dict[str, jax.Array]]:
        step_states, step_key, sums = carry
        batch = jax.tree_util.tree_map(lambda array: jax.lax.dynamic_index_in_dim(array, step, keepdims=False), batches)
        step_key, pi_key, next_key, dropout_key = jax.random.split(step_key, 4)
        noise_pi = jax.random.normal(pi_key, batch.actions.shape, dtype=batch.actions.dtype)
        noise_next = jax.random.normal(next_key, batch.actions.shape, dtype=batch.actions.dtype)
        step_states, metrics = sac_update(
            step_states, batch, noise_pi, noise_next, dropout_key, first_index + step, settings, actor_def, critic_def
        )
        return step_states, step_key, jax.tree_util.tree_map(jnp.add, sums, metrics)

    zeros = {name: jnp.zeros((), dtype=jnp.float32) for name in metric_names(settings)}
    return jax.lax.fori_loop(0, n_steps, one_step, (states, key, zeros))


def metric_names(settings: UpdateSettings) -> list[str]:
    """The values :func:`sac_update` logs under these settings."""
    names = ["ent_coef", "critic_loss", "actor_loss"]
    if settings.learn_ent_coef:
        names.append("ent_coef_loss")
    if settings.squashed_critic:
        names.append("critic_saturated_fraction")
    return names


def numpy_activation(activation_fn: Callable[[jax.Array], jax.Array]) -> Callable[[np.ndarray], np.ndarray]:
    """The NumPy counterpart of a flax activation; any other JAX function is applied eagerly (slower, same result)."""
    if activation_fn in NUMPY_ACTIVATIONS:
        return NUMPY_ACTIVATIONS[activation_fn]
    return lambda features: np.asarray(activation_fn(jnp.asarray(features)))


class NumpyActor:
    """
    :class:`GaussianActor`'s forward pass in NumPy, on a copy of its weights.

    The hierarchies act one env step at a time, and at one row a compiled call's dispatch costs more than this
    forward pass (``benchmarks/level_speed.py``).

    :param params: the actor's flax variables
    :param actor_def: its module (layer count, activation, log-std range)
    """

    def __init__(self, params: Any, actor_def: GaussianActor) -> None:
        layers = params["params"]

        def weights(name: str) -> tuple[np.ndarray, np.ndarray]:
            return np.asarray(layers[name]["kernel"]), np.asarray(layers[name]["bias"])

        self.hidden = [weights(f"latent_pi_{index}") for index in range(len(actor_def.net_arch))]
        self.mean_layer, self.log_std_layer = weights("mu"), weights("log_std")
        self.activation = numpy_activation(actor_def.activation_fn)
        self.log_std_range = (actor_def.log_std_min, actor_def.log_std_max)

    def gaussian(self, observations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean and clamped log-std of the Gaussian before the tanh, shape ``(batch, action_dim)`` each."""
        features = observations.reshape(len(observations), -1)
        for kernel, bias in self.hidden:
            features = self.activation(features @ kernel + bias)
        mean = features @ self.mean_layer[0] + self.mean_layer[1]
        log_std = np.clip(features @ self.log_std_layer[0] + self.log_std_layer[1], *self.log_std_range)
        return mean, log_std


class ActionNoiseStream:
    """
    Standard normal draws for sampled actions, made in blocks by a NumPy generator.

    Its whole state is the seed of the current block and how many of its draws are used: the learner saves both
    with its JAX state, so a resumed run draws the same noise.

    :param seed_words: the first block's seed (``uint32`` words)
    :param used: draws of that block already taken
    """

    def __init__(self, seed_words: np.ndarray, used: int = 0) -> None:
        self.restore(seed_words, used)

    def restore(self, seed_words: np.ndarray, used: int) -> None:
        """
        Go to block ``seed_words`` with ``used`` of its draws taken.

        :param seed_words: the block's seed
        :param used: draws taken, ``0 <= used <= ACTION_NOISE_BLOCK``
        """
        if not 0 <= used <= ACTION_NOISE_BLOCK:
            raise ValueError(f"An action-noise block has {ACTION_NOISE_BLOCK} draws, not {used} used.")
        self.seed_words = np.array(seed_words, dtype=np.uint32)
        generator = np.random.default_rng(self.seed_words)
        self._block = generator.standard_normal(ACTION_NOISE_BLOCK, dtype=np.float32)
        self._block.flags.writeable = False  # draws are views of it
        self._next_seed_words = generator.integers(0, 2**32, size=self.seed_words.shape, dtype=np.uint32)
        self.used = used

    def draw(self, shape: tuple[int, ...]) -> np.ndarray:
        """
        The next standard normal draws, in order across blocks.

        :param shape: the draws' shape
        :return: float32 draws
        """
        needed = math.prod(shape)
        if self.used + needed <= ACTION_NOISE_BLOCK:  # the usual case: a slice of the current block
            self.used += needed
            return self._block[self.used - needed : self.used].reshape(shape)
        pieces = []
        while needed > 0:
            if self.used == ACTION_NOISE_BLOCK:
                self.restore(self._next_seed_words, 0)
            taken = min(needed, ACTION_NOISE_BLOCK - self.used)
            pieces.append(self._block[self.used : self.used + taken])
            self.used += taken
            needed -= taken
        return np.concatenate(pieces).reshape(shape)


# JAX's events of one compilation: tracing, lowering to MLIR, and XLA's compile.
COMPILE_EVENTS = (
    "/jax/core/compile/jaxpr_trace_duration",
    "/jax/core/compile/jaxpr_to_mlir_module_duration",
    "/jax/core/compile/backend_compile_duration",
)


class CompileClock:
    """Seconds and count of the compilations in this process, from JAX's monitoring events."""

    seconds = 0.0
    backend_compiles = 0

    @classmethod
    def listen(cls, event: str, duration: float, **kwargs: Any) -> None:
        if event in COMPILE_EVENTS:
            cls.seconds += duration
            cls.backend_compiles += event == COMPILE_EVENTS[-1]


jax.monitoring.register_event_duration_secs_listener(CompileClock.listen)  # type: ignore[arg-type]


class CompiledCalls:
    """
    One jitted function (JAX's C++ dispatch: cheaper per call than an ahead-of-time executable), with the time its
    calls spent compiling and how many compilations they caused.
    """

    def __init__(self, function: Callable[..., Any]) -> None:
        self.function = jax.jit(function)
        self.compile_seconds = 0.0
        self.compiles = 0

    def __call__(self, *args: Any) -> Any:
        seconds, compiles = CompileClock.seconds, CompileClock.backend_compiles
        try:
            return self.function(*args)
        finally:
            self.compile_seconds += CompileClock.seconds - seconds
            self.compiles += CompileClock.backend_compiles - compiles


# Leaves of the saved JAX state that older saved models do not have.
OPTIONAL_STATE_PREFIX = "['action_noise']"


class JaxParameters:
    """
    A learner's JAX state seen as a torch ``state_dict``, so that SB3's zip saves and loads it like a module.

    Keys are the pytree paths (``actor.params['params']['mu']['kernel']``, ...), values CPU tensors.

    :param learner: the learner whose states it reads and writes
    """

    def __init__(self, learner: JaxSAC) -> None:
        self.learner = learner

    def state_dict(self) -> OrderedDict[str, th.Tensor]:
        leaves, _ = jax.tree_util.tree_flatten_with_path(self.learner._jax_state())
        return OrderedDict(
            (jax.tree_util.keystr(path), th.from_numpy(np.array(leaf, dtype=_stored_dtype(leaf))))
            for path, leaf in leaves
        )

    def load_state_dict(self, state_dict: Mapping[str, th.Tensor], strict: bool = True) -> None:
        current = self.learner._jax_state()
        leaves, treedef = jax.tree_util.tree_flatten_with_path(current)
        names = [jax.tree_util.keystr(path) for path, _ in leaves]
        missing, unexpected = set(names) - set(state_dict), set(state_dict) - set(names)
        # Models saved before acting had its own noise stream lack it: they keep the freshly seeded one.
        missing = {name for name in missing if not name.startswith(OPTIONAL_STATE_PREFIX)}
        if strict and (missing or unexpected):
            raise ValueError(
                f"The saved JAX state does not fit this learner (missing {sorted(missing)}, unexpected "
                f"{sorted(unexpected)}): was it saved with other networks or entropy settings?"
            )
        new_leaves = []
        for name, (_, leaf) in zip(names, leaves):
            if name not in state_dict:
                new_leaves.append(leaf)
                continue
            value = state_dict[name].numpy()
            if value.shape != np.shape(leaf):
                raise ValueError(f"Saved {name} has shape {value.shape}, the learner's {np.shape(leaf)}.")
            new_leaves.append(jnp.asarray(value.astype(np.asarray(leaf).dtype)))
        self.learner._set_jax_state(jax.tree_util.tree_unflatten(treedef, new_leaves))


def strongly_typed(leaf: Any) -> jax.Array:
    """A leaf as a JAX array of its own dtype, not weakly typed (as Python scalars become)."""
    return jnp.array(leaf, dtype=jnp.asarray(leaf).dtype)


def _stored_dtype(leaf: Any) -> np.dtype:
    """Unsigned keys are stored as int64 (torch has few unsigned types)."""
    dtype = np.asarray(leaf).dtype
    return np.dtype(np.int64) if np.issubdtype(dtype, np.unsignedinteger) else dtype


class JaxSAC(SbxSAC):
    """
    Soft Actor-Critic on JAX for the hierarchies' levels: SBX's SAC (networks, policy, optimizers) with the
    update of :class:`~sb3_hits.fast_sac.FastSAC` written as one compiled function.

    - The losses and their order are FastSAC's (entropy coefficient, critics, actor, target update: SB3's), with
      SB3's tanh correction of the log-probability; levels whose policy is a
      :class:`~sb3_hits.policies.LogSigmoidCriticMixin` (rewards ≤ 0) get the log-sigmoid squashed critic with
      ``squashed_critic_loss`` as FastSAC defines it. Tested equal to FastSAC's on a fixed batch.
    - ``train(gradient_steps)`` draws up to 64 batches per buffer call and runs them in one compiled loop whose
      length is an input, so calls of any length reuse one executable per batch size; the time spent compiling
      is in :attr:`compile_seconds` and logged as ``train/compile_seconds``.
    - Dict observations are concatenated in key order (as FastSAC's ``ConcatExtractor``); :meth:`act_numpy`
      gives the hierarchies' rollouts actions from NumPy observations, computed in NumPy (:class:`NumpyActor`,
      noise from :class:`ActionNoiseStream`): per env step that is cheaper than a compiled call.
    - Saved through SB3's zip as a ``state_dict`` (:class:`JaxParameters`: networks, targets, optimizer states,
      entropy coefficient and random keys), also inside a hierarchy's zip.

    Compiling takes seconds per learner (tens on a loaded machine); JAX's persistent cache
    (``JAX_COMPILATION_CACHE_DIR=<folder>``) lets later processes with the same shapes skip it.
    ``benchmarks/reproduce.py`` sets one under ``benchmarks/checkpoints/``.

    The parameters are SB3 SAC's (see :class:`~stable_baselines3.SAC`; gSDE is not supported), and:

    :param qf_learning_rate: SBX's learning rate of the critics (default: ``learning_rate``'s schedule)
    :param squashed_critic_loss: FastSAC's: ``"matching"`` (default): for a log-sigmoid squashed critic, the
        gradient with respect to the pre-squash output is ``Q - min(y, 0)``; ``"mse"``: the plain gradient
    """

    policy_aliases: ClassVar[dict[str, type[SbxSACPolicy]]] = {  # type: ignore[assignment]
        "MlpPolicy": JaxSACPolicy,
        "MultiInputPolicy": JaxSACPolicy,
    }

    def __init__(
        self,
        policy: str | type[SbxSACPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 3e-4,
        qf_learning_rate: float | None = None,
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
        n_steps: int = 1,
        ent_coef: str | float = "auto",
        target_update_interval: int = 1,
        target_entropy: Literal["auto"] | float = "auto",
        use_sde: bool = False,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: str | th.device = "auto",
        squashed_critic_loss: Literal["matching", "mse"] = "matching",
        _init_setup_model: bool = True,
    ) -> None:
        if use_sde:
            raise ValueError("JaxSAC does not support gSDE (use_sde=True): use FastSAC (learner='torch') for it.")
        if not (isinstance(target_update_interval, int) and target_update_interval >= 1):
            raise ValueError(f"target_update_interval must be a positive int, got {target_update_interval!r}.")
        self.squashed_critic_loss = squashed_critic_loss
        self.target_update_interval = target_update_interval
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            qf_learning_rate=qf_learning_rate,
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
            n_steps=n_steps,
            ent_coef=ent_coef,
            target_entropy=target_entropy,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            _init_setup_model=_init_setup_model,
        )

    # ------------------------------------------------------------------ construction
    def _setup_model(self) -> None:
        super()._setup_model()
        # SB3's entropy optimizer follows the learning-rate schedule: the same injectable Adam as the networks.
        self.ent_coef_state = TrainState.create(
            apply_fn=self.ent_coef.apply,
            params=self.ent_coef_state.params,
            tx=optax.inject_hyperparams(optax.adam)(learning_rate=self.lr_schedule(1)),
        )
        self.squashed_critic = issubclass(self.policy_class, LogSigmoidCriticMixin)
        self.learn_ent_coef = isinstance(self.ent_coef_init, str) and self.ent_coef_init.startswith("auto")
        if isinstance(self.observation_space, spaces.Dict):
            self._observation_keys: list[str] | None = list(self.observation_space.spaces)
        else:
            self._observation_keys = None
        # Sampled actions draw their noise from a NumPy stream of their own (saved with the keys); a loaded model's
        # `action_noise` state replaces this one.
        self.key, noise_key = jax.random.split(self.key)
        self._action_noise = ActionNoiseStream(np.asarray(jax.random.key_data(noise_key)))
        self._numpy_actor: NumpyActor | None = None
        self._numpy_actor_params: Any = None
        # Strongly typed leaves: a loaded state (never weakly typed) then fits the executables compiled before.
        self._set_jax_state(jax.tree_util.tree_map(strongly_typed, self._jax_state()))
        # Unjitted module definitions (SBX replaces the policy's `apply` by jitted ones).
        self._actor_def: GaussianActor = cast(GaussianActor, self.policy.actor.clone())
        self._critic_def: nn.Module = self.policy.qf.clone()
        self._build_update()

    def _build_update(self) -> None:
        """The update's constants and its compiled calls (rebuilt when ``squashed_critic_loss`` changes)."""
        self._update_settings = UpdateSettings(
            tau=float(self.tau),
            target_entropy=float(self.target_entropy),
            learn_ent_coef=self.learn_ent_coef,
            squashed_critic=self.squashed_critic,
            matching_gradient=self.squashed_critic_loss == "matching",
            target_update_interval=self.target_update_interval,
        )
        update = partial(
            train_chunk, settings=self._update_settings, actor_def=self._actor_def, critic_def=self._critic_def
        )
        previous = getattr(self, "_train_calls", None)
        self._train_calls = CompiledCalls(update)
        if previous is not None:  # the time spent on the replaced executables still counts
            self._train_calls.compile_seconds = previous.compile_seconds

    @property
    def squashed_critic_loss(self) -> Literal["matching", "mse"]:
        """``"matching"`` or ``"mse"``: the gradient through a log-sigmoid squashed critic (see FastSAC)."""
        return self._squashed_critic_loss

    @squashed_critic_loss.setter
    def squashed_critic_loss(self, value: Literal["matching", "mse"]) -> None:
        if value not in SQUASHED_CRITIC_LOSSES:
            raise ValueError(
                f"squashed_critic_loss={value!r} is not one of {SQUASHED_CRITIC_LOSSES}: use 'matching' (gradient "
                "Q - y through the critic's squash) or 'mse' (the plain gradient)."
            )
        changed = value != getattr(self, "_squashed_critic_loss", value)
        self._squashed_critic_loss = value
        if changed and hasattr(self, "_train_calls"):
            self._build_update()

    def _excluded_save_params(self) -> list[str]:
        # The networks, optimizer states and keys go through `jax_parameters`; the rest is rebuilt at setup.
        return [
            *super()._excluded_save_params(),
            "policy",
            "actor",
            "qf",
            "ent_coef",
            "ent_coef_state",
            "key",
            "_train_calls",
            "_action_noise",
            "_numpy_actor",
            "_numpy_actor_params",
            "_actor_def",
            "_critic_def",
            "_update_settings",
            "_observation_keys",
            "squashed_critic",
            "learn_ent_coef",
        ]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["jax_parameters"], []

    @property
    def jax_parameters(self) -> JaxParameters:
        """The learner's JAX state with a torch module's ``state_dict`` / ``load_state_dict``."""
        return JaxParameters(self)

    def _jax_state(self) -> dict[str, Any]:
        return {
            "actor": self.policy.actor_state,
            "critic": self.policy.qf_state,
            "ent_coef": self.ent_coef_state,
            "key": self.key,
            "policy_key": self.policy.key,
            "action_noise": {
                "seed_words": jnp.asarray(self._action_noise.seed_words),
                "used": jnp.asarray(self._action_noise.used, dtype=jnp.int32),
            },
        }

    def _set_jax_state(self, state: dict[str, Any]) -> None:
        self.policy.actor_state, self.policy.qf_state = state["actor"], state["critic"]
        self.ent_coef_state, self.key, self.policy.key = state["ent_coef"], state["key"], state["policy_key"]
        noise = state["action_noise"]
        self._action_noise.restore(np.asarray(noise["seed_words"]), int(noise["used"]))

    @property
    def compile_seconds(self) -> float:
        """Seconds spent compiling the update (once per batch size)."""
        calls = getattr(self, "_train_calls", None)
        return calls.compile_seconds if calls is not None else 0.0

    # ------------------------------------------------------------------ acting
    def act_numpy(
        self, observations: dict[str, np.ndarray] | np.ndarray, deterministic: np.ndarray | bool
    ) -> np.ndarray:
        """
        The policy's actions for a batch of NumPy observations, in the squashed range [-1, 1].

        :param observations: a Dict observation of arrays with a batch axis (or a flat array)
        :param deterministic: per row (or for all), the mean action instead of a sample
        :return: actions, shape ``(batch, action_dim)``
        """
        return self._flat_actions(self._flat_observations(observations), deterministic)

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """
        SB3's ``predict`` (the action in the env's range, batched or not), computed in NumPy as :meth:`act_numpy`
        is: SBX's policy would spend a compiled call and a key split on every env step of SAC's rollouts.

        :param observation: the observation (a Dict of arrays, or an array), with or without a batch axis
        :param state: unused (no recurrent state), returned as given
        :param episode_start: unused
        :param deterministic: the mean action instead of a sample
        :return: the actions and ``state``
        """
        flat, vectorized = self.policy.prepare_obs(observation)
        squashed = self._flat_actions(np.asarray(flat, dtype=np.float32), deterministic)
        actions = self.policy.unscale_action(np.clip(squashed, -1.0, 1.0)).reshape((-1, *self.action_space.shape))
        return (actions if vectorized else actions.squeeze(axis=0)), state

    def _flat_actions(self, flat_observations: np.ndarray, deterministic: np.ndarray | bool) -> np.ndarray:
        """:meth:`act_numpy` on flat float32 observations."""
        mean, log_std = self._current_numpy_actor().gaussian(flat_observations)
        # Only sampled rows take noise: evaluating does not move the training stream.
        sampled_rows = ~np.broadcast_to(np.asarray(deterministic, dtype=bool), (len(mean),))
        if sampled_rows.all():
            return np.tanh(mean + self._action_noise.draw(mean.shape) * np.exp(log_std))
        actions = np.tanh(mean)
        if sampled_rows.any():
            noise = self._action_noise.draw((int(sampled_rows.sum()), mean.shape[1]))
            actions[sampled_rows] = np.tanh(mean[sampled_rows] + noise * np.exp(log_std[sampled_rows]))
        return actions

    def _current_numpy_actor(self) -> NumpyActor:
        """The NumPy actor of the current weights (rebuilt after every update or load, which replace them)."""
        params = self.policy.actor_state.params
        if self._numpy_actor is None or self._numpy_actor_params is not params:
            self._numpy_actor, self._numpy_actor_params = NumpyActor(params, self._actor_def), params
        return self._numpy_actor

    def min_q_numpy(self, observations: dict[str, np.ndarray] | np.ndarray, actions: np.ndarray) -> np.ndarray:
        """
        The smaller of the critics' Q-values (squashed as in training) for a batch of NumPy observations and actions.

        :param observations: a Dict observation of arrays with a batch axis (or a flat array)
        :param actions: actions in [-1, 1], shape ``(batch, action_dim)``
        :return: shape ``(batch,)``
        """
        squash: SquashMode = "plain" if self.squashed_critic else "none"
        flat = jnp.asarray(self._flat_observations(observations))
        values = q_values(self._critic_def, self.policy.qf_state.params, flat, jnp.asarray(actions), squash, self.key)
        return np.asarray(values.min(axis=0)[:, 0])

    @property
    def entropy_coefficient(self) -> float:
        """The current entropy coefficient α."""
        coefficient = cast(jax.Array, self.ent_coef.apply({"params": self.ent_coef_state.params}))
        return float(np.asarray(coefficient))

    def _flat_observations(self, observations: dict[str, Any] | np.ndarray) -> np.ndarray:
        """Float32 observations, Dict entries concatenated in the space's key order."""
        parts = self._observation_parts(observations)
        if len(parts) == 1:
            return parts[0].astype(np.float32, copy=False)
        return np.concatenate(parts, axis=1, dtype=np.float32)

    def _observation_parts(self, observations: dict[str, Any] | np.ndarray) -> list[np.ndarray]:
        """The observation's arrays in the order of the flat observation, each as ``(batch, features)``."""
        if self._observation_keys is None:
            array = np.asarray(observations)
            return [array.reshape(len(array), -1)]
        assert isinstance(observations, Mapping)
        batch = len(observations[self._observation_keys[0]])
        return [np.asarray(observations[key]).reshape(batch, -1) for key in self._observation_keys]

    # ------------------------------------------------------------------ training
    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        self._set_learning_rates()
        states = SACStates(self.policy.actor_state, self.policy.qf_state, self.ent_coef_state)
        totals: dict[str, Any] = {}
        for first, n_steps, batches in self._replay_chunks(gradient_steps, batch_size):
            states, self.key, sums = self._train_calls(states, batches, np.int32(n_steps), self.key, np.int32(first))
            totals = sums if not totals else jax.tree_util.tree_map(jnp.add, totals, sums)
        self.policy.actor_state, self.policy.qf_state, self.ent_coef_state = states
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        for name, total in jax.device_get(totals).items():
            self.logger.record(f"train/{name}", float(total) / gradient_steps)
        self.logger.record("train/compile_seconds", self.compile_seconds)

    def _set_learning_rates(self) -> None:
        """The schedule's learning rate into every optimizer (SBX's optimizers take it as a hyperparameter)."""
        learning_rate = self.lr_schedule(self._current_progress_remaining)
        self.logger.record("train/learning_rate", learning_rate)
        critic_rate = self.initial_qf_learning_rate or learning_rate
        for state, rate in (
            (self.policy.actor_state, learning_rate),
            (self.policy.qf_state, critic_rate),
            (self.ent_coef_state, learning_rate),
        ):
            hyperparams = state.opt_state.hyperparams
            hyperparams["learning_rate"] = np.asarray(rate, dtype=hyperparams["learning_rate"].dtype)

    def _sample_numpy(self, n_rows: int) -> tuple[Any, np.ndarray, Any, np.ndarray, np.ndarray, np.ndarray]:
        """
        ``n_rows`` transitions as NumPy arrays: observations, actions, next observations, rewards, dones,
        discounts. The hierarchies' buffer gives arrays directly; SB3's buffers give tensors, converted here.
        """
        assert self.replay_buffer is not None
        sample_arrays = getattr(self.replay_buffer, "sample_arrays", None)
        if sample_arrays is not None:
            arrays = sample_arrays(n_rows, env=self._vec_normalize_env)
            discounts = np.full_like(arrays.rewards, self.gamma, dtype=np.float32)
            return (
                arrays.observations,
                arrays.actions,
                arrays.next_observations,
                arrays.rewards,
                arrays.dones,
                discounts,
            )
        samples = self.replay_buffer.sample(n_rows, env=self._vec_normalize_env)
        rewards = samples.rewards.numpy()
        return (
            _as_numpy(samples.observations),
            samples.actions.numpy(),
            _as_numpy(samples.next_observations),
            rewards,
            samples.dones.numpy(),
            # SB3's n-step buffers give the discounts; others discount every row by gamma.
            samples.discounts.numpy() if samples.discounts is not None else np.full_like(rewards, self.gamma),
        )

    def _replay_chunks(self, gradient_steps: int, batch_size: int) -> Iterator[tuple[int, int, SACBatch]]:
        """
        Batches for up to 64 gradient steps per buffer call, stacked into arrays of 64 batches (the rows past the
        drawn ones are never read): ``(first step, steps, batches)``.
        """
        assert self.replay_buffer is not None
        for first in range(0, gradient_steps, SAMPLE_CHUNK):
            n_batches = min(SAMPLE_CHUNK, gradient_steps - first)
            # Every entry of a sample is drawn independently: one draw of n·B is n batches of B.
            observations, actions, next_observations, rewards, dones, discounts = self._sample_numpy(
                n_batches * batch_size
            )
            fields = (
                self._observation_parts(observations),
                [actions],
                self._observation_parts(next_observations),
                [rewards],
                [dones],
                [discounts],
            )
            # NumPy arrays go to the jitted call as they are: its C++ dispatch moves them, where jnp.asarray would
            # dispatch a conversion per array from Python.
            chunks = [stacked_chunk(parts, n_batches, batch_size) for parts in fields]
            yield first, n_batches, SACBatch(*cast(list[jax.Array], chunks))


def stacked_chunk(parts: Sequence[np.ndarray], n_batches: int, batch_size: int) -> np.ndarray:
    """
    The parts' columns side by side (one copy), their ``n_batches · batch_size`` rows as the first of
    ``SAMPLE_CHUNK`` float32 batches.

    :param parts: arrays of ``n_batches · batch_size`` rows each
    :param n_batches: batches drawn
    :param batch_size: rows per batch
    :return: shape ``(SAMPLE_CHUNK, batch_size, total columns)``; the batches past the drawn ones are left unset
    """
    rows = n_batches * batch_size
    columns = [part.reshape(rows, -1) for part in parts]
    chunk = np.empty((SAMPLE_CHUNK, batch_size, sum(column.shape[1] for column in columns)), dtype=np.float32)
    np.concatenate(columns, axis=1, out=chunk[:n_batches].reshape(rows, -1), casting="same_kind")
    return chunk


def _as_numpy(observations: dict[str, th.Tensor] | th.Tensor) -> dict[str, np.ndarray] | np.ndarray:
    if isinstance(observations, dict):
        return {key: value.numpy() for key, value in observations.items()}
    return observations.numpy()


__all__ = ["SINGLE_THREAD_XLA_FLAGS", "GaussianActor", "JaxParameters", "JaxSAC", "JaxSACPolicy", "sac_update"]
