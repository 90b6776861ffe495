"""
Training throughput of HiTS, HAC and SAC+HER at equal update work, against a pure-torch floor.

    python benchmarks/throughput.py                      # Drawbridge and Platforms, n_envs 1 and 4 (~20 min)
    python benchmarks/throughput.py --envs Drawbridge-v1 --n-envs 1 --steps 2000
    python benchmarks/throughput.py --envs Drawbridge-v1 --algos hits --learners FastSAC --n-envs 1 \
        --compile-trial --output throughput_compile    # also a torch.compile'd floor update (~1 min per level)
    python benchmarks/throughput.py --memory             # RSS of HiTS on Platforms with 5e6-transition buffers
    python benchmarks/throughput.py --pairs hits:JaxSAC hits:FastSAC sac:SAC --n-envs 1 --rounds 2 \
        --output throughput_jax                          # the JAX learner against FastSAC and SB3's SAC+HER

Every configuration runs in its own process with one torch thread (peak RSS is per configuration). All three
algorithms get the paper's net size and batch size of HiTS on the env, and the same number of gradient steps per
env step counted over all levels (HiTS's: Drawbridge 1.0 per level, Platforms 0.5 per level). Each learner class
is run with SB3's ``SAC``, :class:`~sb3_hits.fast_sac.FastSAC` (the hierarchies' default) and
:class:`~sb3_hits.jax_sac.JaxSAC` (``learner="jax"``, one XLA thread; its compile time, spent in the warm-up, is
reported beside the rate; ``--pairs`` picks configurations, ``--rounds`` repeats them interleaved). After a warm-up
that fills the replay buffers, ``--steps`` env steps are timed and split into updates (of which buffer sampling),
policy inference, env steps and the rest (bookkeeping: hindsight relabeling at episode ends, buffers, logging).

The floor is a SAC update written directly in eager torch with the same networks and batch size (fused Adam,
fused target update, tensors already in memory): what one gradient step costs without any framework around it.
Results go to ``benchmarks/results/<output>.md`` (table) and ``<output>.json`` (all figures; ``--output``,
default ``throughput``).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import resource
import subprocess
import sys
import time
from collections import defaultdict
from collections.abc import Callable
from typing import Any

ROOT = pathlib.Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"

# HiTS's paper settings per env (SPEC §5): net, batch, update ratio and a fixed entropy coefficient (its lower
# level's); the other algorithms get the same update work.
ENV_SETTINGS: dict[str, dict[str, Any]] = {
    "Drawbridge-v1": {
        "net_arch": [32, 32],
        "batch_size": 256,
        "gradient_steps_per_level": 1.0,
        "budget": 5,
        "ent_coef": 0.0541,
    },
    "Platforms-v1": {
        "net_arch": [32, 32],
        "batch_size": 512,
        "gradient_steps_per_level": 0.5,
        "budget": 10,
        "ent_coef": 0.00419,
    },
}
ALGOS = ("hits", "hac", "sac")
# Every algorithm trains every TRAIN_FREQ env steps, so that a timed window holds all the updates of its steps
# (the hierarchies' default, training after each episode, would leave a 1000-step Drawbridge episode untrained).
TRAIN_FREQ = 50
# SB3's SAC, FastSAC (the hierarchies' default) and JaxSAC (learner="jax", needs the `jax` extra).
LEARNERS = ("SAC", "FastSAC", "JaxSAC")
# The reference every run is also compared with: SB3's own SAC with its HerReplayBuffer.
REFERENCE = ("sac", "SAC")


# ---------------------------------------------------------------------------------------------------------------
# One configuration (runs in a child process)
# ---------------------------------------------------------------------------------------------------------------


class Timers:
    """Wall-clock seconds spent inside wrapped methods, per bucket."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)

    def wrap(self, owner: Any, name: str, bucket: str) -> None:
        """Replace ``owner.name`` by a timed call of the original (on this instance only)."""
        original: Callable[..., Any] = getattr(owner, name)

        def timed(*args: Any, **kwargs: Any) -> Any:
            start = time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                self.seconds[bucket] += time.perf_counter() - start
                self.calls[bucket] += 1

        setattr(owner, name, timed)

    def reset(self) -> None:
        self.seconds.clear()
        self.calls.clear()


def build_model(algo: str, env_id: str, learner_name: str, n_envs: int, seed: int = 0) -> Any:
    """A HiTS, HAC or SAC+HER model with equal update work per env step (see the module docstring)."""
    from stable_baselines3 import SAC, HerReplayBuffer
    from stable_baselines3.common.env_util import make_vec_env

    import sb3_hits_envs  # noqa: F401
    from sb3_hits import HAC, FastSAC, HiTS
    from sb3_hits.common import learner_class_named
    from sb3_hits.policies import resolve_level_policy

    settings = ENV_SETTINGS[env_id]
    learner_class = SAC if learner_name == "SAC" else FastSAC
    if learner_name == "JaxSAC":
        learner_class = learner_class_named("jax")
    env = make_vec_env(env_id, n_envs=n_envs, seed=seed)
    policy_kwargs = {"net_arch": settings["net_arch"]}
    per_level = settings["gradient_steps_per_level"]
    if algo == "sac":
        episode_length = env.get_attr("spec")[0].max_episode_steps
        return learner_class(
            resolve_level_policy(learner_class, "MultiInputPolicy", negative_critic=True),
            env,
            replay_buffer_class=HerReplayBuffer,
            batch_size=settings["batch_size"],
            # Two levels' worth of gradient steps per env step (train_freq counts vector steps of n_envs env steps).
            gradient_steps=round(2 * per_level * TRAIN_FREQ),
            train_freq=max(TRAIN_FREQ // n_envs, 1),
            # SB3's HER buffer samples only after an episode ended; learning_starts counts the steps of all envs.
            learning_starts=episode_length * n_envs,
            ent_coef=settings["ent_coef"],
            policy_kwargs=policy_kwargs,
            seed=seed,
        )
    learner_kwargs = {
        "batch_size": settings["batch_size"],
        "gradient_steps": per_level,
        "ent_coef": settings["ent_coef"],
        "policy_kwargs": policy_kwargs,
    }
    if algo == "hits":
        return HiTS(
            "MultiInputPolicy",
            env,
            subgoal_budget=settings["budget"],
            low_class=learner_class,
            high_class=learner_class,
            learner_kwargs=learner_kwargs,
            train_freq=TRAIN_FREQ,
            seed=seed,
        )
    return HAC(
        "MultiInputPolicy",
        env,
        subgoal_budget=settings["budget"],
        level_classes=[learner_class, learner_class],
        learner_kwargs=learner_kwargs,
        train_freq=TRAIN_FREQ,
        seed=seed,
    )


def instrument(model: Any, timers: Timers) -> list[Any]:
    """Wrap the methods whose time is reported; return the learners (levels, or the SAC model itself)."""
    learners = list(model.levels) if hasattr(model, "levels") else [model]
    for learner in learners:
        timers.wrap(learner, "train", "updates")
        if hasattr(learner, "_sample_numpy"):  # JaxSAC samples NumPy arrays, past the buffer's torch `sample`
            timers.wrap(learner, "_sample_numpy", "sampling")
        else:
            timers.wrap(learner.replay_buffer, "sample", "sampling")
    timers.wrap(model, "_level_actions" if hasattr(model, "levels") else "predict", "inference")
    env = model.get_env()
    timers.wrap(env, "step_async", "env")
    timers.wrap(env, "step_wait", "env")
    return learners


def run_configuration(algo: str, env_id: str, learner_name: str, n_envs: int, steps: int) -> dict[str, Any]:
    """Warm up, then time ``steps`` env steps of one configuration."""
    import torch as th

    th.set_num_threads(1)
    model = build_model(algo, env_id, learner_name, n_envs)
    timers = Timers()
    learners = instrument(model, timers)
    episode_length = model.get_env().get_attr("spec")[0].max_episode_steps
    # Every env finishes an episode (SB3's HER buffer and HAC's top level need one) and the levels train a while.
    warmup = episode_length * n_envs + 1000
    model.learn(warmup)
    updates_before = [learner._n_updates for learner in learners]
    timesteps_before = model.num_timesteps
    timers.reset()
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    total = time.perf_counter() - start
    env_steps = model.num_timesteps - timesteps_before
    gradient_steps = [learner._n_updates - before for learner, before in zip(learners, updates_before)]
    seconds = dict(timers.seconds)
    # JaxSAC compiles its update once per process (during the warm-up here).
    compile_seconds = sum(getattr(learner, "compile_seconds", 0.0) for learner in learners)
    return {
        "algo": algo,
        "env": env_id,
        "learner": learner_name,
        "n_envs": n_envs,
        "env_steps": env_steps,
        "seconds": total,
        "steps_per_second": env_steps / total,
        "compile_seconds": compile_seconds,
        "xla_flags": os.environ.get("XLA_FLAGS"),
        # What a long run takes, its one-off compilation included.
        "hours_per_million_steps": (1e6 * total / env_steps + compile_seconds) / 3600,
        "gradient_steps": gradient_steps,
        "gradient_steps_per_env_step": sum(gradient_steps) / env_steps,
        "update_ms_per_gradient_step": 1e3 * seconds.get("updates", 0.0) / max(sum(gradient_steps), 1),
        "sampling_ms_per_gradient_step": 1e3 * seconds.get("sampling", 0.0) / max(sum(gradient_steps), 1),
        "split": {
            "updates": seconds.get("updates", 0.0) - seconds.get("sampling", 0.0),
            "sampling": seconds.get("sampling", 0.0),
            "inference": seconds.get("inference", 0.0),
            "env": seconds.get("env", 0.0),
            "bookkeeping": total
            - seconds.get("updates", 0.0)
            - seconds.get("inference", 0.0)
            - seconds.get("env", 0.0),
        },
        "level_dims": [level_dims(learner) for learner in learners],
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "same_process_update_over_floor": [
            same_process_ratio(learner, ENV_SETTINGS[env_id]["net_arch"], train_call_steps(algo, env_id))
            for learner in learners
        ],
    }


def train_call_steps(algo: str, env_id: str) -> int:
    """Gradient steps per ``train`` call in the timed runs (each level's share of ``TRAIN_FREQ`` env steps)."""
    per_call = round(ENV_SETTINGS[env_id]["gradient_steps_per_level"] * TRAIN_FREQ)
    return 2 * per_call if algo == "sac" else per_call


def same_process_ratio(learner: Any, net_arch: list[int], chunk: int, rounds: int = 6) -> float:
    """
    One learner's ``train`` (sampling included) against the floor update of its size, alternated in this process.

    Both see the same CPU state (caches, frequency, other load), so the ratio isolates the update path; the
    best round of each is compared.

    :param learner: one level's learner (or the SAC+HER model)
    :param net_arch: hidden layer widths of the floor's networks
    :param chunk: gradient steps per ``train`` call, as in the timed run
    :param rounds: alternations
    :return: best ``train`` time over best floor time for ``chunk`` steps
    """
    dims = level_dims(learner)
    floor = floor_update(
        dims["observation_dim"], dims["action_dim"], net_arch, learner.batch_size, dims["negative_critic"]
    )
    learner_seconds, floor_seconds = [], []
    for _ in range(rounds):
        start = time.perf_counter()
        learner.train(chunk, learner.batch_size)
        learner_seconds.append(time.perf_counter() - start)
        start = time.perf_counter()
        for _ in range(chunk):
            floor()
        floor_seconds.append(time.perf_counter() - start)
    return min(learner_seconds) / min(floor_seconds)


def level_dims(learner: Any) -> dict[str, Any]:
    """Flat observation and action sizes of a learner, and whether its critic is log-sigmoid squashed."""
    from stable_baselines3.common.preprocessing import get_action_dim, get_flattened_obs_dim

    from sb3_hits.policies import LogSigmoidCriticMixin

    return {
        "observation_dim": int(get_flattened_obs_dim(learner.observation_space)),
        "action_dim": int(get_action_dim(learner.action_space)),
        "negative_critic": isinstance(learner.policy, LogSigmoidCriticMixin),
    }


def buffer_memory(env_id: str, buffer_size: int) -> dict[str, Any]:
    """
    Peak RSS of a HiTS model whose two replay buffers hold ``buffer_size`` transitions each, fully committed.

    NumPy allocates buffers lazily, so a fresh model's RSS says nothing; every storage array is written once
    (as a full run would) before the RSS is read.
    """
    import numpy as np
    import torch as th

    import sb3_hits_envs  # noqa: F401
    from sb3_hits import HiTS

    th.set_num_threads(1)
    rss_start = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    settings = ENV_SETTINGS[env_id]
    model = HiTS(
        "MultiInputPolicy",
        env_id,
        subgoal_budget=settings["budget"],
        learner_kwargs={"buffer_size": buffer_size, "policy_kwargs": {"net_arch": settings["net_arch"]}},
    )
    levels = []
    for learner in model.levels:
        arrays = [value for value in vars(learner.replay_buffer).values() if isinstance(value, np.ndarray)]
        arrays += [
            array
            for attribute in ("observations", "next_observations")
            for array in getattr(learner.replay_buffer, attribute).values()
        ]
        for array in arrays:
            array.fill(0)
        nbytes = sum(array.nbytes for array in arrays)
        levels.append({"bytes_per_transition": nbytes / buffer_size, "gib": nbytes / 2**30})
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {
        "env": env_id,
        "buffer_size": buffer_size,
        "levels": levels,
        "rss_before_mb": rss_start,
        "peak_rss_mb": peak,
        "checkpoints": buffer_checkpoints(model, buffer_size),
    }


def buffer_checkpoints(model: Any, buffer_size: int) -> list[dict[str, Any]]:
    """
    Size and seconds of ``save_replay_buffer`` / ``load_replay_buffer`` with a fifth of the buffers written (as a
    checkpoint a fifth into a run) and with them full.
    """
    import tempfile

    results = []
    for label, stored in (("a fifth written", buffer_size // 5), ("full", buffer_size)):
        for learner in model.levels:
            learner.replay_buffer.pos, learner.replay_buffer.full = stored % buffer_size, stored == buffer_size
        with tempfile.TemporaryDirectory() as folder:
            path = pathlib.Path(folder) / "buffers.pkl"
            start = time.perf_counter()
            model.save_replay_buffer(path)
            saved = time.perf_counter()
            model.load_replay_buffer(path)
            loaded = time.perf_counter()
            size = path.stat().st_size
        results.append(
            {"buffers": label, "stored": stored, "gib": size / 2**30, "save_s": saved - start, "load_s": loaded - saved}
        )
    return results


# ---------------------------------------------------------------------------------------------------------------
# The pure-torch floor
# ---------------------------------------------------------------------------------------------------------------


def floor_update(
    observation_dim: int,
    action_dim: int,
    net_arch: list[int],
    batch_size: int,
    negative_critic: bool,
    compiled: bool = False,
) -> Callable[[], None]:
    """One SAC gradient step in plain torch (critics, actor, target update) on fixed random tensors."""
    import torch as th
    from torch import nn
    from torch.nn import functional as F

    def mlp(inputs: int, outputs: int, squash: bool = False) -> nn.Sequential:
        layers: list[nn.Module] = []
        for width in net_arch:
            layers += [nn.Linear(inputs, width), nn.ReLU()]
            inputs = width
        layers.append(nn.Linear(inputs, outputs))
        if squash:
            layers.append(nn.LogSigmoid())
        return nn.Sequential(*layers)

    actor = mlp(observation_dim, 2 * action_dim)
    critics = nn.ModuleList([mlp(observation_dim + action_dim, 1, negative_critic) for _ in range(2)])
    targets = nn.ModuleList([mlp(observation_dim + action_dim, 1, negative_critic) for _ in range(2)])
    targets.load_state_dict(critics.state_dict())
    actor_optimizer = th.optim.Adam(actor.parameters(), lr=3e-4, fused=True)
    critic_optimizer = th.optim.Adam(critics.parameters(), lr=3e-4, fused=True)
    critic_parameters, target_parameters = list(critics.parameters()), list(targets.parameters())
    observations, next_observations = th.randn(batch_size, observation_dim), th.randn(batch_size, observation_dim)
    actions, rewards, dones = th.rand(batch_size, action_dim) * 2 - 1, th.randn(batch_size, 1), th.zeros(batch_size, 1)
    alpha, gamma, tau = 0.05, 0.99, 0.01

    def sample_actions(observation: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        mean, log_std = actor(observation).chunk(2, dim=-1)
        log_std = log_std.clamp(-20, 2)
        std = log_std.exp()
        pre_tanh = mean + std * th.randn_like(mean)
        action = th.tanh(pre_tanh)
        gaussian = -0.5 * ((pre_tanh - mean) / std) ** 2 - log_std - 0.5 * float(th.log(th.tensor(2 * th.pi)))
        log_prob = gaussian.sum(-1, keepdim=True) - th.log(1 - action**2 + 1e-6).sum(-1, keepdim=True)
        return action, log_prob

    def q_values(networks: nn.ModuleList, observation: th.Tensor, action: th.Tensor) -> th.Tensor:
        inputs = th.cat([observation, action], dim=1)
        return th.min(networks[0](inputs), networks[1](inputs))

    def critic_loss() -> th.Tensor:
        with th.no_grad():
            next_actions, next_log_prob = sample_actions(next_observations)
            next_q = q_values(targets, next_observations, next_actions) - alpha * next_log_prob
            target_q = rewards + gamma * (1 - dones) * next_q
        inputs = th.cat([observations, actions], dim=1)
        return 0.5 * (F.mse_loss(critics[0](inputs), target_q) + F.mse_loss(critics[1](inputs), target_q))

    def actor_loss() -> th.Tensor:
        actions_pi, log_prob = sample_actions(observations)
        return (alpha * log_prob - q_values(critics, observations, actions_pi)).mean()

    critic_step, actor_step = critic_optimizer.step, actor_optimizer.step
    if compiled:
        # Losses (forward and backward through AOTAutograd) and optimizer steps compiled separately: compiling the
        # whole step breaks the graph at backward() and is slower than eager.
        critic_loss, actor_loss = th.compile(critic_loss), th.compile(actor_loss)  # type: ignore[assignment]
        critic_step, actor_step = th.compile(critic_step), th.compile(actor_step)  # type: ignore[assignment]

    def step() -> None:
        critic_optimizer.zero_grad()
        critic_loss().backward()
        critic_step()
        actor_optimizer.zero_grad()
        actor_loss().backward()
        actor_step()
        with th.no_grad():
            th._foreach_lerp_(target_parameters, critic_parameters, tau)

    return step


def time_call(function: Callable[[], None], repeats: int = 600, rounds: int = 3) -> float:
    """Best-of-``rounds`` mean seconds per call."""
    for _ in range(50):
        function()
    best = float("inf")
    for _ in range(rounds):
        start = time.perf_counter()
        for _ in range(repeats):
            function()
        best = min(best, (time.perf_counter() - start) / repeats)
    return best


def run_floor(dims: dict[str, Any], net_arch: list[int], batch_size: int, compile_trial: bool) -> dict[str, Any]:
    """Floor time of one level's update, eager and (optionally) compiled."""
    import torch as th

    th.set_num_threads(1)
    step = floor_update(dims["observation_dim"], dims["action_dim"], net_arch, batch_size, dims["negative_critic"])
    result: dict[str, Any] = {**dims, "eager_ms": 1e3 * time_call(step)}
    if compile_trial:
        compiled = floor_update(
            dims["observation_dim"], dims["action_dim"], net_arch, batch_size, dims["negative_critic"], compiled=True
        )
        start = time.perf_counter()
        for _ in range(3):  # the first calls compile (the optimizers' state appears after the first step)
            compiled()
        result["compile_seconds"] = time.perf_counter() - start
        result["compiled_ms"] = 1e3 * time_call(compiled)
    return result


# ---------------------------------------------------------------------------------------------------------------
# Driver
# ---------------------------------------------------------------------------------------------------------------


def in_child(payload: dict[str, Any]) -> dict[str, Any]:
    """Run one configuration or floor in a fresh interpreter (own peak RSS, one thread) and parse its JSON."""
    command = [sys.executable, __file__, "--child", json.dumps(payload)]
    output = subprocess.run(command, check=True, capture_output=True, text=True).stdout
    return json.loads(output.strip().splitlines()[-1])


def child_main(payload: dict[str, Any]) -> None:
    if payload["kind"] == "memory":
        result = buffer_memory(payload["env"], payload["buffer_size"])
    elif payload["kind"] == "floor":
        result = run_floor(payload["dims"], payload["net_arch"], payload["batch_size"], payload["compile_trial"])
    else:
        result = run_configuration(
            payload["algo"], payload["env"], payload["learner"], payload["n_envs"], payload["steps"]
        )
    print(json.dumps(result))


def jax_versions(runs: list[dict[str, Any]]) -> str:
    """``, JAX x, SBX y (XLA_FLAGS ...)`` when a run used JaxSAC, else nothing."""
    jax_runs = [run for run in runs if run["learner"] == "JaxSAC"]
    if not jax_runs:
        return ""
    import jax
    import sbx

    return f", JAX {jax.__version__}, SBX {sbx.__version__} (XLA_FLAGS {jax_runs[0].get('xla_flags')!r})"


def median_round(config_rounds: list[dict[str, Any]]) -> dict[str, Any]:
    """The round of median env steps/s (the lower middle one for an even count), with every round's rate."""
    ordered = sorted(config_rounds, key=lambda run: run["steps_per_second"])
    median = dict(ordered[(len(ordered) - 1) // 2])
    median["rounds_steps_per_second"] = [run["steps_per_second"] for run in config_rounds]
    return median


def format_split(split: dict[str, float]) -> str:
    total = sum(split.values())
    return " / ".join(
        f"{100 * split[key] / total:.0f}" for key in ("updates", "sampling", "inference", "env", "bookkeeping")
    )


def write_report(runs: list[dict[str, Any]], floors: dict[str, list[dict[str, Any]]], command: str) -> str:
    lines = [
        "# Training throughput",
        "",
        f"Command: `{command}`",
        f"Machine: {platform.processor() or platform.machine()}, one torch thread per run; torch "
        f"{__import__('torch').__version__}, stable-baselines3 {__import__('stable_baselines3').__version__}"
        f"{jax_versions(runs)}.",
        "",
        "Equal update work: every algorithm runs HiTS's net and batch size and the same gradient steps per env step,",
        "counted over all levels (`grad/step`, measured). Split = % of wall-clock in updates / buffer sampling /",
        "policy inference / env steps / the rest. `update` = ms per gradient step including sampling; `floor` = the",
        "pure-torch update of the same size (mean over levels, weighted by each level's gradient steps), timed in its",
        "own process. `same process` = each level's `train` call (as many steps as in the timed run, sampling",
        "included) against as many floor steps of its size, alternated in the run's process after the timed steps",
        "(best of 6 rounds each): the update path alone, under the same CPU conditions. `compile s` = seconds",
        "JaxSAC spent compiling (once per process, in the warm-up: not in the timed steps); `h per 1e6 steps` = the",
        "wall-clock of a 1e6-step run at this rate, compilation included. With `--rounds`, env steps/s is the median",
        "round (range in brackets), `vs SB3 SAC+HER` the ratio of medians (each round's own ratio in brackets), and",
        "the other columns are the median round's.",
        "",
    ]
    for env_id in ENV_SETTINGS:
        env_runs = [run for run in runs if run["env"] == env_id]
        if not env_runs:
            continue
        settings = ENV_SETTINGS[env_id]
        lines += [
            f"## {env_id}: net {settings['net_arch']}, batch {settings['batch_size']}, "
            f"{settings['gradient_steps_per_level']} gradient steps per env step per level",
            "",
            "| algo | learner | n_envs | env steps/s | vs SAC+HER (same learner) | vs SB3 SAC+HER | compile s | "
            "h per 1e6 steps | grad/step | update ms | update / floor | same process, per level | split % | "
            "peak RSS MB |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for run in env_runs:
            reference = next(
                (
                    other
                    for other in env_runs
                    if (other["algo"], other["learner"]) == REFERENCE and other["n_envs"] == run["n_envs"]
                ),
                None,
            )
            reference_ratio = f"{run['steps_per_second'] / reference['steps_per_second']:.2f}" if reference else "–"
            if reference and len(run.get("rounds_steps_per_second", [])) > 1:
                # Rounds run at different loads: each round's own ratio says more than the ratio of medians.
                per_round = zip(run["rounds_steps_per_second"], reference["rounds_steps_per_second"])
                reference_ratio += " (" + ", ".join(f"{own / other:.2f}" for own, other in per_round) + ")"
            hours = run.get("hours_per_million_steps", 1e6 / run["steps_per_second"] / 3600)
            rates = run.get("rounds_steps_per_second", [run["steps_per_second"]])
            spread = f" ({min(rates):.0f}–{max(rates):.0f})" if len(rates) > 1 else ""
            baseline = next(
                (
                    other
                    for other in env_runs
                    if other["algo"] == "sac"
                    and other["learner"] == run["learner"]
                    and other["n_envs"] == run["n_envs"]
                ),
                None,
            )
            ratio = f"{run['steps_per_second'] / baseline['steps_per_second']:.2f}" if baseline else "–"
            floor_ms = weighted_floor(run, floors.get(env_id, []))
            floor_ratio = f"{run['update_ms_per_gradient_step'] / floor_ms:.2f}" if floor_ms else "–"
            same_process = " / ".join(f"{value:.2f}" for value in run.get("same_process_update_over_floor", []))
            lines.append(
                f"| {run['algo']} | {run['learner']} | {run['n_envs']} | {run['steps_per_second']:.0f}{spread} | "
                f"{ratio} | "
                f"{reference_ratio} | {run.get('compile_seconds', 0.0):.1f} | {hours:.2f} | "
                f"{run['gradient_steps_per_env_step']:.2f} | {run['update_ms_per_gradient_step']:.2f} | "
                f"{floor_ratio} | {same_process or '–'} | {format_split(run['split'])} | {run['peak_rss_mb']:.0f} |"
            )
        lines += [
            "",
            "Floor per level (HiTS's levels): " + "; ".join(describe_floor(floor) for floor in floors.get(env_id, [])),
            "",
        ]
    return "\n".join(lines) + "\n"


def describe_floor(floor: dict[str, Any]) -> str:
    text = f"obs {floor['observation_dim']}, action {floor['action_dim']}: eager {floor['eager_ms']:.2f} ms"
    if "compiled_ms" in floor:
        text += (
            f", torch.compile {floor['compiled_ms']:.2f} ms (speed-up {floor['eager_ms'] / floor['compiled_ms']:.2f}×, "
            f"{floor['compile_seconds']:.0f} s to compile)"
        )
    return text


def weighted_floor(run: dict[str, Any], floors: list[dict[str, Any]]) -> float | None:
    """The floor of this run's levels, weighted by each level's gradient steps (None if not measured)."""
    by_dims = {(floor["observation_dim"], floor["action_dim"], floor["negative_critic"]): floor for floor in floors}
    total, weight = 0.0, 0
    for dims, gradient_steps in zip(run["level_dims"], run["gradient_steps"]):
        floor = by_dims.get((dims["observation_dim"], dims["action_dim"], dims["negative_critic"]))
        if floor is None:
            return None
        total += floor["eager_ms"] * gradient_steps
        weight += gradient_steps
    return total / weight if weight else None


def report_memory(env_id: str, buffer_size: int) -> None:
    """Measure HiTS's replay-buffer memory and write ``benchmarks/results/memory.md``."""
    result = in_child({"kind": "memory", "env": env_id, "buffer_size": buffer_size})
    lines = [
        "# Replay-buffer memory",
        "",
        "Command: `python benchmarks/throughput.py --memory`",
        "",
        f"HiTS on {env_id}, both levels' buffers sized {buffer_size:,} transitions (a {buffer_size:.0e}-step run "
        "never drops a lower-level transition), every storage array written once:",
        "",
        "| level | bytes per transition | buffer GiB |",
        "|---|---|---|",
    ]
    lines += [
        f"| {level} | {entry['bytes_per_transition']:.0f} | {entry['gib']:.2f} |"
        for level, entry in enumerate(result["levels"])
    ]
    lines += [
        "",
        f"Peak RSS of the process: {result['peak_rss_mb'] / 1024:.2f} GiB (interpreter, torch and env before the "
        f"buffers: {result['rss_before_mb'] / 1024:.2f} GiB).",
        "",
        "Checkpoints (`save_replay_buffer`, both levels in one file; a buffer that is not full pickles its written "
        "rows only):",
        "",
        "| buffers | transitions stored per level | file GiB | save s | load s |",
        "|---|---|---|---|---|",
        *(
            f"| {entry['buffers']} | {entry['stored']:,} | {entry['gib']:.2f} | {entry['save_s']:.1f} "
            f"| {entry['load_s']:.1f} |"
            for entry in result["checkpoints"]
        ),
        "",
    ]
    (RESULTS / "memory.md").write_text("\n".join(lines))
    print("\n".join(lines))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=list(ENV_SETTINGS), choices=list(ENV_SETTINGS))
    parser.add_argument("--algos", nargs="+", default=list(ALGOS), choices=ALGOS)
    parser.add_argument("--learners", nargs="+", default=list(LEARNERS), choices=LEARNERS)
    parser.add_argument(
        "--pairs",
        nargs="+",
        metavar="ALGO:LEARNER",
        help="configurations to run instead of every algo with every learner, e.g. hits:JaxSAC sac:SAC",
    )
    parser.add_argument("--n-envs", nargs="+", type=int, default=[1, 4])
    parser.add_argument("--rounds", type=int, default=1, help="interleaved rounds; the table shows each median")
    parser.add_argument("--steps", type=int, default=3000, help="timed env steps per configuration")
    parser.add_argument("--compile-trial", action="store_true", help="also time a torch.compile'd floor update")
    parser.add_argument("--output", default="throughput", help="results file stem under benchmarks/results/")
    parser.add_argument("--memory", action="store_true", help="only measure RSS with 5e6-transition buffers")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child_main(json.loads(args.child))
        return
    if args.memory:
        report_memory("Platforms-v1", 5_000_000)
        return
    command = "python benchmarks/throughput.py " + " ".join(sys.argv[1:])
    pairs = [tuple(pair.split(":")) for pair in args.pairs] if args.pairs else None
    if pairs is None:
        pairs = [(algo, learner) for algo in args.algos for learner in args.learners]
    configurations = [
        {"kind": "run", "algo": algo, "env": env_id, "learner": learner, "n_envs": n_envs}
        for env_id in args.envs
        for algo, learner in pairs
        for n_envs in args.n_envs
    ]
    rounds: dict[str, list[dict[str, Any]]] = defaultdict(list)
    # Rounds interleave the configurations, so that a change of the machine's load spreads over all of them.
    for round_index in range(args.rounds):
        for payload in configurations:
            try:
                run = in_child({**payload, "steps": args.steps})
            except subprocess.CalledProcessError as error:
                print(f"{payload} failed:\n{error.stderr[-2000:]}", flush=True)
                continue
            rounds[json.dumps(payload, sort_keys=True)].append(run)
            print(
                f"round {round_index + 1}: {payload['env']} {payload['algo']:4s} {payload['learner']:7s} "
                f"n_envs={payload['n_envs']}: {run['steps_per_second']:6.1f} env steps/s, "
                f"{run['gradient_steps_per_env_step']:.2f} grad/step, {run['update_ms_per_gradient_step']:.2f} "
                f"ms/update (sampling {run['sampling_ms_per_gradient_step']:.2f}), compile "
                f"{run['compile_seconds']:.1f} s, split {format_split(run['split'])}, peak RSS "
                f"{run['peak_rss_mb']:.0f} MB",
                flush=True,
            )
    runs = [median_round(config_rounds) for config_rounds in rounds.values()]
    floors: dict[str, list[dict[str, Any]]] = {}
    for env_id in args.envs:
        settings = ENV_SETTINGS[env_id]
        hits_dims = next((run["level_dims"] for run in runs if run["env"] == env_id and run["algo"] == "hits"), [])
        other_dims = [dims for run in runs if run["env"] == env_id for dims in run["level_dims"]]
        unique_dims = list({json.dumps(dims, sort_keys=True): dims for dims in hits_dims + other_dims}.values())
        floors[env_id] = []
        for dims in unique_dims:
            floor = in_child(
                {
                    "kind": "floor",
                    "dims": dims,
                    "net_arch": settings["net_arch"],
                    "batch_size": settings["batch_size"],
                    "compile_trial": args.compile_trial,
                }
            )
            floors[env_id].append(floor)
            print(f"{env_id} floor {describe_floor(floor)}", flush=True)
    report = write_report(runs, floors, command)
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / f"{args.output}.md").write_text(report)
    results = {"command": command, "runs": runs, "floors": floors}
    (RESULTS / f"{args.output}.json").write_text(json.dumps(results, indent=1))
    print(report)


if __name__ == "__main__":
    main()
