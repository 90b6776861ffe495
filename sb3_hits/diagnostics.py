"""
Where a HiTS run stands, in numbers and in words: the measurements that explain a run that does not learn.

:func:`diagnose` runs episodes with the model's policy and measures what the two levels do: how often the lower
level achieves the timed subgoals that come due, which Δt the higher level chooses, how many episodes the subgoal
budget ends before the env's time limit, whether subgoals sit at the bounds of the subgoal space, and the higher
level's entropy coefficient and critic. :func:`findings` turns them into sentences that say what is wrong and
what to change. :class:`DiagnosticsCallback` logs them during training; ``sb3-hits diagnose`` prints them for a
saved model.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from sb3_hits.checks import check_single_env
from sb3_hits.hits import HiTS

# Thresholds of the findings, each a share of the measured episodes, subgoals or subgoal coordinates.
BUDGET_ENDED_SHARE = 0.3  # episodes the budget ends before T
LOW_ACHIEVEMENT = 0.5  # timed subgoals achieved when due
LONGEST_DELTA_T_SHARE = 0.5  # Δt within 5% of Δt_max
SHORTEST_DELTA_T_SHARE = 0.5  # Δt of at most two env steps
AT_BOUND_SHARE = 0.3  # subgoal coordinates within 2% of the space's bounds
# An entropy coefficient below this no longer makes the higher level explore.
COLLAPSED_ENTROPY_COEFFICIENT = 1e-3
# The critic "expects never to succeed" within this share of its return if the goal is never reached.
CRITIC_FLOOR_SHARE = 0.8
# Above this share of the never-reached return, a critic of a policy that does not succeed is optimistic.
OPTIMISTIC_CRITIC_SHARE = 0.5


@dataclass
class HiTSDiagnosis:
    """
    The measurements of :func:`diagnose` (shares in [0, 1]; ``None`` where nothing was there to measure).

    :param episodes: episodes run
    :param success_rate: share of episodes that reached the env goal
    :param mean_episode_length: env steps per episode
    :param budget_ended: share of episodes that the subgoal budget ended before the time limit T, unsuccessful
    :param subgoals_per_episode: timed subgoals the higher level emitted per episode
    :param subgoal_achievement_rate: share of the timed subgoals that came due (their Δt ran out before the
        episode ended) and were achieved at that step
    :param mean_delta_t: mean Δt chosen, in env steps
    :param longest_delta_t_share: share of Δt within 5% of Δt_max
    :param shortest_delta_t_share: share of Δt of at most two env steps
    :param subgoal_at_bound_share: share of subgoal coordinates within 2% of the subgoal space's bounds
    :param high_entropy_coefficient: the higher level's SAC entropy coefficient (``None``: not a torch SAC)
    :param high_initial_q: the higher level's critic at the episodes' first observation and its own action
    :param high_q_floor: the higher level's return if the goal is never reached, at the episodes' mean Δt:
        ``-(1 + w·Δt/Δt_max) / (1 - γ)`` (w: ``delta_t_cost``)
    :param high_gamma: the higher level's discount γ
    :param delta_t_max: Δt_max of the model
    :param subgoal_budget: the model's subgoal budget (``None``: none)
    :param max_episode_steps: T
    :param deterministic: whether the episodes used the mean actions
    """

    episodes: int
    success_rate: float
    mean_episode_length: float
    budget_ended: float
    subgoals_per_episode: float
    subgoal_achievement_rate: float | None
    mean_delta_t: float
    longest_delta_t_share: float
    shortest_delta_t_share: float
    subgoal_at_bound_share: float
    high_entropy_coefficient: float | None
    high_initial_q: float | None
    high_q_floor: float | None
    high_gamma: float
    delta_t_max: float
    subgoal_budget: int | None
    max_episode_steps: int | None
    deterministic: bool
    messages: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        """The measurements (without the messages), for logs and records."""
        values = asdict(self)
        values.pop("messages")
        return values


@dataclass
class _EpisodeRecord:
    """What one episode contributes to a :class:`HiTSDiagnosis`."""

    first_observation: dict[str, np.ndarray] = field(default_factory=dict)
    length: int = 0
    success: bool = False
    budget_ended: bool = False
    delta_ts: list[float] = field(default_factory=list)
    subgoals: list[np.ndarray] = field(default_factory=list)
    achieved_when_due: list[bool] = field(default_factory=list)


def _run_episode(model: HiTS, env: gym.Env, seed: int | None, deterministic: bool) -> _EpisodeRecord:
    """One episode with ``model.predict``, ended at the subgoal budget as training ends it."""
    assert model.subgoal_spec is not None
    spec = model.subgoal_spec
    observation, _ = env.reset(seed=seed)
    record = _EpisodeRecord(first_observation=observation)
    state: tuple[np.ndarray, ...] | None = None
    while True:
        previous = state
        action, state = model.predict(observation, state=state, deterministic=deterministic)
        assert state is not None
        if model.budget_exhausted(state)[0]:
            limit = model.max_episode_steps
            record.budget_ended = limit is None or record.length < limit
            return record
        started = model.started_subgoal(state, previous)
        if started is not None:
            subgoal, delta_t = started
            assert delta_t is not None
            record.delta_ts.append(delta_t)
            record.subgoals.append(np.array(subgoal))
        observation, reward, terminated, truncated, info = env.step(action)
        record.length += 1
        record.success |= bool(info.get("is_success", reward == 0))
        if float(state[1][0]) <= 0.0:
            achieved = spec.achieved_subgoal(np.asarray(observation["observation"]))
            record.achieved_when_due.append(bool(spec.is_achieved(achieved, state[0][0])))
        if terminated or truncated:
            return record


def _high_entropy_coefficient(model: HiTS) -> float | None:
    learner: Any = model.high
    if hasattr(learner, "min_q_numpy"):  # the JAX learner
        return float(learner.entropy_coefficient)
    log_coefficient = getattr(learner, "log_ent_coef", None)
    if isinstance(log_coefficient, th.Tensor):
        return float(log_coefficient.detach().exp().item())
    coefficient = getattr(learner, "ent_coef_tensor", None)
    if isinstance(coefficient, th.Tensor):
        return float(coefficient.item())
    return None


def _high_initial_q(model: HiTS, observations: list[dict[str, np.ndarray]]) -> float | None:
    """Mean of the higher level's (smaller) Q at these observations and its mean action."""
    learner: Any = model.high
    if not observations:
        return None
    batch = {key: np.stack([observation[key] for observation in observations]) for key in observations[0]}
    if hasattr(learner, "min_q_numpy"):  # the JAX learner
        return float(learner.min_q_numpy(batch, learner.act_numpy(batch, deterministic=True)).mean())
    critic, actor = getattr(learner, "critic", None), getattr(learner, "actor", None)
    if not isinstance(critic, th.nn.Module) or not isinstance(actor, th.nn.Module):
        return None
    with th.no_grad():
        tensors, _ = learner.policy.obs_to_tensor(batch)
        actions = actor(tensors, deterministic=True)
        q_values = th.cat(critic(tensors, actions), dim=1).min(dim=1).values
    return float(q_values.mean().item())


def diagnose(
    model: HiTS, env: gym.Env, n_episodes: int = 20, deterministic: bool = True, seed: int | None = 0
) -> HiTSDiagnosis:
    """
    Run ``n_episodes`` episodes with the model and measure what its levels do (see :class:`HiTSDiagnosis`); the
    result's ``messages`` are :func:`findings`.

    :param model: a HiTS model
    :param env: a single (not vectorized) env of the task
    :param n_episodes: episodes to run
    :param deterministic: mean actions at both levels (as the evaluations); ``False`` shows the exploring policy
    :param seed: seed of the first episode's reset (then ``seed + i``); ``None``: unseeded
    """
    if not isinstance(model, HiTS):
        raise TypeError(
            f"diagnose measures HiTS models (timed subgoals), got {type(model).__name__}; for HAC, read the "
            "rollout logs under hierarchy/."
        )
    check_single_env(env, "diagnose")
    assert model.subgoal_spec is not None and model.delta_t_max is not None
    records = [
        _run_episode(model, env, None if seed is None else seed + episode, deterministic)
        for episode in range(n_episodes)
    ]
    delta_ts = np.array([delta_t for record in records for delta_t in record.delta_ts])
    subgoals = np.array([subgoal for record in records for subgoal in record.subgoals])
    due = [achieved for record in records for achieved in record.achieved_when_due]
    space = model.subgoal_spec.space
    margin = 0.02 * (space.high - space.low)
    at_bound = (subgoals <= space.low + margin) | (subgoals >= space.high - margin)
    gamma = float(model.high.gamma)
    diagnosis = HiTSDiagnosis(
        episodes=n_episodes,
        success_rate=float(np.mean([record.success for record in records])),
        mean_episode_length=float(np.mean([record.length for record in records])),
        budget_ended=float(np.mean([record.budget_ended for record in records])),
        subgoals_per_episode=len(delta_ts) / n_episodes,
        subgoal_achievement_rate=float(np.mean(due)) if due else None,
        mean_delta_t=float(delta_ts.mean()),
        longest_delta_t_share=float(np.mean(delta_ts >= 0.95 * model.delta_t_max)),
        shortest_delta_t_share=float(np.mean(delta_ts <= 2.0)),
        subgoal_at_bound_share=float(at_bound.mean()),
        high_entropy_coefficient=_high_entropy_coefficient(model),
        high_initial_q=_high_initial_q(model, [record.first_observation for record in records]),
        high_q_floor=_never_reached_return(model, float(delta_ts.mean()), gamma),
        high_gamma=gamma,
        delta_t_max=float(model.delta_t_max),
        subgoal_budget=model.subgoal_budget,
        max_episode_steps=model.max_episode_steps,
        deterministic=deterministic,
    )
    diagnosis.messages = findings(diagnosis)
    return diagnosis


def findings(diagnosis: HiTSDiagnosis) -> list[str]:
    """
    What the measurements say is wrong with the run, and what to change, one sentence each (most important first);
    a single "nothing stands out" line when nothing does.

    :param diagnosis: the result of :func:`diagnose`
    """
    messages: list[str] = []
    d = diagnosis
    if d.success_rate >= 0.9:
        messages.append(f"The policy reaches the goal in {d.success_rate:.0%} of the episodes.")
    if d.budget_ended > BUDGET_ENDED_SHARE:
        covered = (d.subgoal_budget or 0) * d.mean_delta_t
        messages.append(
            f"The subgoal budget ends {d.budget_ended:.0%} of the episodes before the time limit "
            f"T={d.max_episode_steps}: "
            f"{d.subgoal_budget} subgoals of the chosen Δt (mean {d.mean_delta_t:.1f}) cover about {covered:.0f} "
            "steps, so the task is cut off before it can be done. Pass subgoal_budget=None (episodes run to T; "
            "the default) or raise subgoal_budget or delta_t_max."
        )
    if d.subgoal_achievement_rate is not None and d.subgoal_achievement_rate < LOW_ACHIEVEMENT:
        messages.append(
            f"The lower level achieves {d.subgoal_achievement_rate:.0%} of the timed subgoals that come due: the "
            "higher level asks for states it cannot reach in the time it gives, or the thresholds are tight for "
            "the state's scale (check them with sb3_hits.check_env). Early in training this is expected; if it "
            "stays low, give the lower level more gradient steps (low_kwargs=dict(gradient_steps=...)) or loosen "
            "the thresholds."
        )
    if d.longest_delta_t_share > LONGEST_DELTA_T_SHARE:
        messages.append(
            f"{d.longest_delta_t_share:.0%} of the subgoals use Δt = Δt_max ({d.delta_t_max:g} steps): the higher "
            "level wants longer subgoals than it may choose; raise delta_t_max."
        )
    if d.shortest_delta_t_share > SHORTEST_DELTA_T_SHARE:
        messages.append(
            f"{d.shortest_delta_t_share:.0%} of the subgoals last at most two steps: the higher level steers the "
            "lower level step by step instead of planning ahead; a larger delta_t_min or a delta_t_cost makes "
            "longer subgoals pay."
        )
    if d.subgoal_at_bound_share > AT_BOUND_SHARE:
        messages.append(
            f"{d.subgoal_at_bound_share:.0%} of the subgoal coordinates lie at the bounds of the subgoal space: the "
            "higher level's actions saturate. If it aims at states outside the space, widen SubgoalSpec.space; "
            "if the bounds are far wider than the reachable states, tighten them."
        )
    if d.high_entropy_coefficient is not None and d.high_entropy_coefficient < COLLAPSED_ENTROPY_COEFFICIENT:
        messages.append(
            f"The higher level's entropy coefficient is {d.high_entropy_coefficient:.1e}: it has stopped "
            "exploring. A fixed coefficient (high_kwargs=dict(ent_coef=0.05)) or a higher target_entropy keeps "
            "it exploring."
        )
    if (
        d.high_initial_q is not None
        and d.high_q_floor is not None
        and d.high_initial_q < CRITIC_FLOOR_SHARE * d.high_q_floor
        and d.success_rate < 0.9
    ):
        messages.append(
            f"The higher level's critic values the episodes' start at {d.high_initial_q:.1f}, near the lowest "
            f"return {d.high_q_floor:.1f}: it expects never to reach the goal, so it has not yet seen it reached "
            "(also in hindsight). More training, or a subgoal space in which the goal can be expressed, help."
        )
    if (
        d.high_initial_q is not None
        and d.high_q_floor is not None
        and d.success_rate < 0.1
        and d.high_initial_q > OPTIMISTIC_CRITIC_SHARE * d.high_q_floor
    ):
        messages.append(
            f"The higher level's critic values the episodes' start at {d.high_initial_q:.1f} (the goal about "
            f"{_decisions_to_goal(d.high_initial_q, d.high_q_floor, d.high_gamma):.0f} subgoals away), yet these "
            "episodes reach it "
            f"{d.success_rate:.0%} of the time: it is optimistic about a plan that fails, typically from hindsight "
            "goals near the real one. The exploring policy may still succeed: compare diagnose(..., "
            "deterministic=False); more training, or a higher entropy target for the higher level, help it find "
            "out."
        )
    achievement = d.subgoal_achievement_rate
    if d.success_rate < 0.1 and achievement is not None and achievement >= 0.8:
        messages.append(
            f"The lower level achieves {achievement:.0%} of its subgoals, yet the goal is reached in "
            f"{d.success_rate:.0%} of the episodes: the higher level's plan (where and when) is what fails. Give it "
            "time; if it does not improve, look at Δt and at the critic above."
        )
    if not messages:
        messages.append(
            f"Nothing stands out: success {d.success_rate:.0%}, subgoals achieved when due "
            f"{_share(achievement)}, mean Δt {d.mean_delta_t:.1f} of {d.delta_t_max:g}."
        )
    return messages


def _never_reached_return(model: HiTS, mean_delta_t: float, gamma: float) -> float | None:
    """
    The higher level's discounted return when no subgoal reaches the goal, each costing ``1 + w·Δt/Δt_max`` at the
    mean Δt; ``None`` where its critic is not squashed (its rewards can be positive) or γ is 1.
    """
    if not model.squashes_high_critic or gamma >= 1.0:
        return None
    assert model.delta_t_max is not None
    cost = 1.0 + model.delta_t_cost * mean_delta_t / model.delta_t_max
    return -cost / (1.0 - gamma)


def _decisions_to_goal(q_value: float, q_floor: float, gamma: float) -> float:
    """
    The n with ``q_floor · (1 - γⁿ) = q_value``: subgoals of the same cost until the goal, for ``q_floor`` the
    return of never reaching it.
    """
    return float(np.log(1.0 - q_value / q_floor) / np.log(gamma))


def _share(value: float | None) -> str:
    return "–" if value is None else f"{value:.0%}"


def format_diagnosis(diagnosis: HiTSDiagnosis) -> str:
    """The measurements as a small table, then the findings."""
    rows = [(name, value) for name, value in diagnosis.as_dict().items() if name not in ("deterministic",)]
    width = max(len(name) for name, _ in rows)
    lines = [f"{name:<{width}}  {_formatted(value)}" for name, value in rows]
    return "\n".join([*lines, "", *(f"- {message}" for message in diagnosis.messages)])


def _formatted(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.3g}"
    return "–" if value is None else str(value)


class DiagnosticsCallback(BaseCallback):
    """
    Every ``check_freq`` env steps, run :func:`diagnose` on ``eval_env`` and log the measurements under
    ``diagnostics/``; with ``verbose >= 1`` also print the findings.

    :param eval_env: a single env of the task (not the training env)
    :param check_freq: env steps between diagnoses
    :param n_episodes: episodes per diagnosis
    :param deterministic: mean actions (as evaluations); ``False``: the exploring policy
    :param verbose: 1 prints the findings
    """

    def __init__(
        self,
        eval_env: gym.Env,
        check_freq: int = 10_000,
        n_episodes: int = 10,
        deterministic: bool = True,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if check_freq < 1:
            raise ValueError(f"check_freq must be at least 1 env step, got {check_freq}.")
        self.eval_env = eval_env
        self.check_freq = check_freq
        self.n_episodes = n_episodes
        self.deterministic = deterministic
        self.last_diagnosis: HiTSDiagnosis | None = None
        self._next_check = check_freq

    def _on_step(self) -> bool:
        if self.num_timesteps < self._next_check:
            return True
        self._next_check += self.check_freq
        assert isinstance(self.model, HiTS)
        diagnosis = diagnose(self.model, self.eval_env, self.n_episodes, self.deterministic)
        self.last_diagnosis = diagnosis
        for name, value in diagnosis.as_dict().items():
            if isinstance(value, float):
                self.logger.record(f"diagnostics/{name}", value)
        if self.verbose >= 1:
            print(f"Diagnosis at {self.num_timesteps} steps:\n" + "\n".join(f"- {m}" for m in diagnosis.messages))
        return True


__all__ = ["DiagnosticsCallback", "HiTSDiagnosis", "diagnose", "findings", "format_diagnosis"]
