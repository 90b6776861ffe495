"""
Check an env for hierarchical use before training on it: what HiTS and HAC need beyond Gymnasium's API.

:func:`check_env` runs Gymnasium's own checker, then checks the goal-based spaces, a vectorised
``compute_reward`` that agrees with the env's rewards, the ``SubgoalSpec`` against the states random actions
visit (does its space cover them, are its thresholds on the scale of the state), and the time scales (does
``subgoal_budget × Δt_max`` cover the time limit T). Every message says what to fix.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_hits_envs.core import SubgoalSpec

# Share of visited states outside the subgoal space above which the space is too narrow.
OUTSIDE_SHARE = 0.01
# A threshold at or above this share of its group's extent counts (nearly) every subgoal as achieved.
LOOSE_THRESHOLD_SHARE = 0.5
# A group moving by more than this multiple of its threshold per step passes its subgoals rather than hits them.
STEP_OVER_THRESHOLD = 2.0


class EnvCheckError(ValueError):
    """The env cannot be used by a hierarchy as it is; the message lists every problem and its fix."""


@dataclass
class EnvCheckReport:
    """
    What :func:`check_env` found.

    :param env_id: the env's id (or class name)
    :param errors: problems that keep a hierarchy from training on the env
    :param warnings: choices that are allowed but are likely to make training fail or slow
    :param notes: what to keep in mind about the settings, not a problem by itself
    :param measured: the figures the checks used (visited ranges, step sizes, time scales)
    """

    env_id: str
    errors: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    measured: dict[str, object] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """No errors and no warnings."""
        return not self.errors and not self.warnings

    def __str__(self) -> str:
        lines = [f"{self.env_id}: {len(self.errors)} error(s), {len(self.warnings)} warning(s)"]
        lines += [f"- error: {message}" for message in self.errors]
        lines += [f"- warning: {message}" for message in self.warnings]
        lines += [f"- note: {message}" for message in self.notes]
        if self.ok:
            lines.append("- nothing to fix")
        lines += [f"  {name}: {value}" for name, value in self.measured.items()]
        return "\n".join(lines)


@dataclass
class _Rollout:
    """Random-action episodes: flat observations, goals and the env's rewards, terminations and lengths."""

    observations: list[np.ndarray] = field(default_factory=list)
    next_observations: list[np.ndarray] = field(default_factory=list)
    achieved_goals: list[np.ndarray] = field(default_factory=list)
    desired_goals: list[np.ndarray] = field(default_factory=list)
    rewards: list[float] = field(default_factory=list)
    terminated: list[bool] = field(default_factory=list)
    episode_lengths: list[int] = field(default_factory=list)


def _random_rollout(env: gym.Env, n_steps: int, seed: int) -> _Rollout:
    rollout = _Rollout()
    env.action_space.seed(seed)
    observation, _ = env.reset(seed=seed)
    length = 0
    for _ in range(n_steps):
        next_observation, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        rollout.observations.append(np.asarray(observation["observation"], dtype=np.float64))
        rollout.next_observations.append(np.asarray(next_observation["observation"], dtype=np.float64))
        rollout.achieved_goals.append(np.asarray(next_observation["achieved_goal"]))
        rollout.desired_goals.append(np.asarray(next_observation["desired_goal"]))
        rollout.rewards.append(float(reward))
        rollout.terminated.append(bool(terminated))
        length += 1
        observation = next_observation
        if terminated or truncated:
            rollout.episode_lengths.append(length)
            observation, length = env.reset()[0], 0
    return rollout


def _check_spaces(env: gym.Env, report: EnvCheckReport) -> bool:
    observation_space = env.observation_space
    required = ("observation", "achieved_goal", "desired_goal")
    if not isinstance(observation_space, spaces.Dict) or any(key not in observation_space.spaces for key in required):
        report.errors.append(
            f"The observation space must be a gymnasium.spaces.Dict with the keys {required}, got "
            f"{observation_space!r}: expose the state under 'observation' and the goal the env rewards under "
            "'achieved_goal' / 'desired_goal' (SB3's HerReplayBuffer needs the same)."
        )
        return False
    for key in required:
        sub_space = observation_space[key]
        if not isinstance(sub_space, spaces.Box) or len(sub_space.shape) != 1:
            report.errors.append(f"observation_space['{key}'] must be a 1-D Box, got {sub_space!r}: flatten it.")
    action_space = env.action_space
    if not isinstance(action_space, spaces.Box) or not np.all(np.isfinite([action_space.low, action_space.high])):
        report.errors.append(
            f"The action space must be a Box with finite bounds (the levels are SAC-style learners), got "
            f"{action_space!r}."
        )
    return not report.errors


def _check_compute_reward(env: gym.Env, rollout: _Rollout, report: EnvCheckReport) -> None:
    compute_reward = getattr(env.unwrapped, "compute_reward", None)
    if compute_reward is None:
        report.errors.append(
            "The env has no compute_reward(achieved_goal, desired_goal, info): the hierarchies relabel goals in "
            "hindsight and need it (0 when the goal is reached, -1 otherwise), vectorised over a batch."
        )
        return
    achieved, desired = np.stack(rollout.achieved_goals), np.stack(rollout.desired_goals)
    try:
        batch_rewards = np.asarray(compute_reward(achieved, desired, [{}] * len(achieved)))
    except Exception as error:  # whatever it raises, the user must see it with the fix
        report.errors.append(
            f"compute_reward failed on a batch of {len(achieved)} goals ({type(error).__name__}: {error}): vectorise "
            "it over the leading axis, e.g. -(np.linalg.norm(achieved_goal - desired_goal, axis=-1) >= threshold)."
        )
        return
    if batch_rewards.shape != (len(achieved),):
        report.errors.append(
            f"compute_reward returned shape {batch_rewards.shape} for a batch of {len(achieved)} goals; it must "
            f"return one reward per goal, shape ({len(achieved)},)."
        )
        return
    step_rewards = np.array(rollout.rewards)
    disagree = int(np.sum(~np.isclose(batch_rewards, step_rewards)))
    if disagree:
        report.warnings.append(
            f"compute_reward differs from the reward step() returned in {disagree} of {len(step_rewards)} random "
            "steps: hindsight goals are rewarded by compute_reward, so it should give the env's (goal) reward."
        )
    successes = batch_rewards == 0.0
    unterminated = int(np.sum(successes & ~np.array(rollout.terminated)))
    if unterminated:
        report.warnings.append(
            f"In {unterminated} random steps the goal was reached (reward 0) but the episode went on: end it with "
            "terminated=True at success, so that the higher level's value of reaching the goal is 0, not a return "
            "that depends on what happens after."
        )


def _check_subgoal_coverage(spec: SubgoalSpec, rollout: _Rollout, report: EnvCheckReport) -> None:
    achieved = spec.achieved_subgoal(np.stack(rollout.next_observations))
    previous = spec.achieved_subgoal(np.stack(rollout.observations))
    low, high = spec.space.low.astype(np.float64), spec.space.high.astype(np.float64)
    outside = np.mean((achieved < low) | (achieved > high), axis=0)
    visited_low, visited_high = achieved.min(axis=0), achieved.max(axis=0)
    report.measured["visited subgoal range"] = [
        (round(float(a), 3), round(float(b), 3)) for a, b in zip(visited_low, visited_high)
    ]
    for dim in np.flatnonzero(outside > OUTSIDE_SHARE):
        report.warnings.append(
            f"Subgoal dimension {dim}: {outside[dim]:.0%} of the states random actions reach lie outside the subgoal "
            f"space [{low[dim]:g}, {high[dim]:g}] (visited {visited_low[dim]:.3g} to {visited_high[dim]:.3g}): the "
            "higher level cannot ask for them. Widen SubgoalSpec.space to the states the agent can reach."
        )
    for group, threshold in zip(spec.groups, spec.thresholds):
        extent = float(np.linalg.norm(high[group] - low[group]))
        step = np.linalg.norm(achieved[:, group] - previous[:, group], axis=-1)
        typical_step = float(np.median(step[step > 0])) if np.any(step > 0) else 0.0
        report.measured[f"group {group}: threshold / extent / median step"] = (
            float(threshold),
            round(extent, 4),
            round(typical_step, 4),
        )
        if threshold >= LOOSE_THRESHOLD_SHARE * extent:
            report.warnings.append(
                f"Subgoal group {group}: its threshold {threshold:g} is {threshold / extent:.0%} of the group's extent "
                f"in the subgoal space ({extent:.3g}): nearly every subgoal counts as achieved. Lower it."
            )
        if typical_step > STEP_OVER_THRESHOLD * threshold:
            report.warnings.append(
                f"Subgoal group {group}: the state moves {typical_step:.3g} per step (median under random actions), "
                f"more than {STEP_OVER_THRESHOLD:g}× its threshold {threshold:g}: a timed subgoal is then achieved "
                "only by passing through it at the right step. Raise the threshold (or use a scaled state)."
            )


def _check_time_scales(
    max_episode_steps: int | None,
    subgoal_budget: int | None,
    delta_t_max: float | None,
    report: EnvCheckReport,
) -> None:
    from sb3_hits.hits import SUBGOALS_PER_EPISODE_WITHOUT_BUDGET

    report.measured["T (max_episode_steps)"] = max_episode_steps
    if max_episode_steps is None:
        if delta_t_max is None:
            report.errors.append(
                "The env has no time limit T (register it with max_episode_steps=) and no delta_t_max is given: "
                "HiTS derives Δt_max from T. Pass max_episode_steps= or delta_t_max=."
            )
        return
    if delta_t_max is None:
        delta_t_max = max_episode_steps / (subgoal_budget or SUBGOALS_PER_EPISODE_WITHOUT_BUDGET)
    report.measured["delta_t_max"] = round(float(delta_t_max), 3)
    if delta_t_max < 1:
        report.errors.append(
            f"Δt_max = {delta_t_max:g} env steps is below 1: raise delta_t_max (or T) or lower subgoal_budget."
        )
        return
    if subgoal_budget is not None and subgoal_budget * delta_t_max < max_episode_steps:
        report.warnings.append(
            f"subgoal_budget × Δt_max = {subgoal_budget} × {delta_t_max:g} = {subgoal_budget * delta_t_max:g} env "
            f"steps is less than T = {max_episode_steps}: every episode ends before the time limit, even with the "
            "longest subgoals. Raise delta_t_max or subgoal_budget, or pass subgoal_budget=None."
        )
    elif subgoal_budget is not None:
        report.notes.append(
            f"With subgoal_budget={subgoal_budget}, an episode ends after {subgoal_budget} subgoals, "
            f"{subgoal_budget} × {delta_t_max / 2:g} ≈ {subgoal_budget * delta_t_max / 2:g} steps while the higher "
            "level still explores "
            f"(Δt uniform in [0, {delta_t_max:g}]), out of T = {max_episode_steps}. If the task needs the whole "
            "episode (a wait, a late opening), pass subgoal_budget=None."
        )
    if delta_t_max > max_episode_steps:
        report.warnings.append(
            f"Δt_max = {delta_t_max:g} is longer than the episode (T = {max_episode_steps}): the longest subgoals "
            "never come due. Lower delta_t_max to at most T."
        )


def _time_limit(env: gym.Env) -> int | None:
    """T from a ``TimeLimit`` wrapper or the env's registration."""
    try:
        return int(env.get_wrapper_attr("_max_episode_steps"))
    except AttributeError:
        return None if env.spec is None else env.spec.max_episode_steps


def check_env(
    env: gym.Env | str,
    subgoal_spec: SubgoalSpec | None = None,
    subgoal_budget: int | None = None,
    delta_t_max: float | None = None,
    max_episode_steps: int | None = None,
    n_steps: int = 2000,
    seed: int = 0,
    gymnasium_checks: bool = True,
    warn: bool = True,
) -> EnvCheckReport:
    """
    Check an env for HiTS (and HAC): spaces, a vectorised ``compute_reward``, the ``SubgoalSpec`` against the
    states ``n_steps`` random actions visit, and the time scales of the settings you intend to train with.

    :param env: the env or its id
    :param subgoal_spec: the spec (default: ``env.unwrapped.subgoal_spec``)
    :param subgoal_budget: the budget you will give HiTS (``None``: none, HiTS's default)
    :param delta_t_max: the Δt_max you will give HiTS (default: HiTS's, from T and the budget)
    :param max_episode_steps: T (default: the env's registered time limit)
    :param n_steps: random-action steps used to measure the visited states
    :param seed: seed of the random episodes
    :param gymnasium_checks: also run Gymnasium's ``check_env`` on the unwrapped env
    :param warn: issue the warnings as ``UserWarning`` as well as returning them
    :return: the report; raises :class:`EnvCheckError` listing every error when there is one
    """
    if isinstance(env, str):
        from sb3_hits.checks import resolve_env

        env = resolve_env(env)
    env_id = env.spec.id if env.spec is not None else type(env.unwrapped).__name__
    report = EnvCheckReport(env_id)
    if gymnasium_checks:
        from gymnasium.utils.env_checker import check_env as gymnasium_check_env

        gymnasium_check_env(env.unwrapped, skip_render_check=True)
    if _check_spaces(env, report):
        rollout = _random_rollout(env, n_steps, seed)
        _check_compute_reward(env, rollout, report)
        spec = subgoal_spec if subgoal_spec is not None else getattr(env.unwrapped, "subgoal_spec", None)
        if spec is None:
            report.errors.append(
                "No SubgoalSpec: set env.unwrapped.subgoal_spec = SubgoalSpec(space, thresholds, indices=...) or pass "
                "subgoal_spec= (the part of the state a higher level may set as a subgoal)."
            )
        else:
            try:
                spec.check_observation_space(env.observation_space)
            except ValueError as error:
                report.errors.append(str(error))
            else:
                _check_subgoal_coverage(spec, rollout, report)
    if max_episode_steps is None:
        max_episode_steps = _time_limit(env)
    _check_time_scales(max_episode_steps, subgoal_budget, delta_t_max, report)
    if warn:
        for message in report.warnings:
            warnings.warn(message, UserWarning, stacklevel=2)
    if report.errors:
        raise EnvCheckError(str(report))
    return report


__all__ = ["EnvCheckError", "EnvCheckReport", "check_env"]
