"""
The higher level's squashed critic, Q = log σ(x): where its values sit and what its soft targets are made of.

``inspect`` reads a run of ``reproduce.py`` (its checkpoint and replay buffers) and splits the higher level's SAC
targets ``y = r + (1 - done) · γ · (min Q'(s', a') - α log π(a'|s'))`` into the reward, the bootstrapped value and
the entropy part, on replay samples, and gives the make-up of its replay batches (testing penalties, relabeled
and real goals) under SB3's uniform draw and as the original's buffer of stored hindsight copies drew them
(``stored_copies``); it writes ``benchmarks/results/<env>/critic_<run>.md``:

    python benchmarks/investigations/critic_saturation.py inspect --env Platforms-v1 --run hits_seed0

``track`` trains a fresh HiTS run (the yml's settings, optionally overridden) and, every ``--chunk`` env steps,
records the pre-squash outputs ``x`` of the higher level's first Q-head on 2,048 replay samples (median, extremes,
share with x > 10, where the plain gradient through the squash is below 5e-5 of the error's) and the largest
target; it writes ``benchmarks/results/<env>/critic_track_<name>.csv``:

    python benchmarks/investigations/critic_saturation.py track --env Drawbridge-v1 --seed 0 --steps 42000 \\
        --name matching
    python benchmarks/investigations/critic_saturation.py track --env Drawbridge-v1 --seed 0 --steps 42000 --name mse \\
        --set learner_kwargs.squashed_critic_loss=mse
"""

from __future__ import annotations

import argparse
import csv
import json
import pathlib
import sys
from typing import TYPE_CHECKING, Any

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))  # benchmarks/, for reproduce

import reproduce

if TYPE_CHECKING:
    from sb3_hits.buffers import HierarchicalReplayBuffer

TRACK_SAMPLES = 2048


def pre_squash_outputs(critic: Any, observations: Any, actions: Any) -> Any:
    """The first Q-head's output before its log-sigmoid, for a batch."""
    import torch as th

    features = critic.extract_features(observations, critic.features_extractor)
    hidden = th.cat([features, actions], dim=1)
    for layer in list(critic.q_networks[0])[:-1]:
        hidden = layer(hidden)
    return hidden.squeeze(1)


def target_parts(learner: Any, samples: Any) -> dict[str, np.ndarray]:
    """Per sample: Q(s, a), its pre-squash output, and the target's reward, bootstrap and entropy parts."""
    import torch as th

    with th.no_grad():
        q_values = th.cat(learner.critic(samples.observations, samples.actions), dim=1).min(dim=1).values
        pre_squash = pre_squash_outputs(learner.critic, samples.observations, samples.actions)
        next_actions, next_log_prob = learner.actor.action_log_prob(samples.next_observations)
        next_q = th.cat(learner.critic_target(samples.next_observations, next_actions), dim=1).min(dim=1).values
        log_ent_coef = getattr(learner, "log_ent_coef", None)
        alpha = float(log_ent_coef.exp()) if log_ent_coef is not None else float(learner.ent_coef_tensor)
        not_done = 1.0 - samples.dones.squeeze(1)
        discounts = samples.discounts.squeeze(1) if samples.discounts is not None else learner.gamma
        _, log_std, _ = learner.actor.get_action_dist_params(samples.observations)
        _, log_prob = learner.actor.action_log_prob(samples.observations)
    return {
        "Q(s, a)": q_values.numpy(),
        "pre-squash x": pre_squash.numpy(),
        "reward r": samples.rewards.squeeze(1).numpy(),
        "bootstrap γ·min Q'": (not_done * discounts * next_q).numpy(),
        "entropy part -γ·α·log π": (-not_done * discounts * alpha * next_log_prob.reshape(-1)).numpy(),
        "log π(a|s)": log_prob.reshape(-1).numpy(),
        "log-std per dimension": log_std.numpy(),
        "alpha": np.array([alpha]),
    }


# The original's actors clamp the pre-tanh mean to ±3 and σ to [1e-3, 6]; SB3's clamp only log σ, to [-20, 2].
ORIGINAL_MEAN_LIMIT = 3.0
ORIGINAL_LOG_STD_RANGE = (float(np.log(1e-3)), float(np.log(6.0)))


def actor_extremes(learner: Any, n_samples: int) -> str:
    """
    One markdown row: how far a level's actor goes past the original's clamps on its own replay samples.

    :param learner: one level's SAC
    :param n_samples: replay samples to evaluate the actor on
    """
    import torch as th

    samples = learner.replay_buffer.sample(n_samples, env=None)
    with th.no_grad():
        mean, log_std, _ = learner.actor.get_action_dist_params(samples.observations)
    mean_size = mean.abs().cpu().numpy()
    log_std = log_std.cpu().numpy()
    low, high = ORIGINAL_LOG_STD_RANGE
    outside = np.mean((log_std < low) | (log_std > high))
    return (
        f"| {np.percentile(mean_size, 99):.3g} | {np.mean(mean_size > ORIGINAL_MEAN_LIMIT):.2%} "
        f"| {log_std.min():.3g} … {log_std.max():.3g} | {outside:.2%} |"
    )


def batch_composition(buffer: HierarchicalReplayBuffer, n_samples: int, stored_copies: bool) -> dict[str, float]:
    """
    Shares of a level's replay batches that are testing penalties, relabeled (hindsight goal) entries and real-goal
    entries, drawn as the buffer draws them with ``stored_copies`` set as given (the buffer's own setting is kept).

    :param buffer: the level's replay buffer
    :param n_samples: entries to draw
    :param stored_copies: draw as a buffer holding ``min(k, m)`` hindsight copies of each transition
    :return: the three shares, summing to 1
    """
    from sb3_hits.buffers import HindsightSampling

    own = buffer.hindsight_sampling
    buffer.hindsight_sampling = HindsightSampling.COPIES if stored_copies else HindsightSampling.TRANSITION
    try:
        buffer.check_sampling_options()
        batch_indices, _, relabel = buffer._sample_future_indices(buffer.draw_positions(n_samples))
    finally:
        buffer.hindsight_sampling = own
    penalties = float(np.mean(~buffer.hindsight[batch_indices, 0]))
    relabeled = float(np.mean(relabel))
    return {"testing penalties": penalties, "relabeled": relabeled, "real goal": 1.0 - penalties - relabeled}


def inspect_run(env_id: str, run: str, n_samples: int, folder: str = "") -> str:
    """
    Markdown of :func:`target_parts` for the higher level of a saved run.

    :param env_id: the run's env
    :param run: the run's name, e.g. ``hits_seed0``
    :param n_samples: replay samples to split
    :param folder: a subfolder of ``benchmarks/results/<env>`` holding the run (an archive), or ``""``
    """
    import torch as th

    results = reproduce.RESULTS / env_id / folder
    record = json.loads((results / f"{run}.json").read_text())
    checkpoint = results / "checkpoints" / run
    if not reproduce.buffer_path(checkpoint).exists():
        raise SystemExit(
            f"{run} has no replay buffers at {reproduce.buffer_path(checkpoint)}: they stay on the machine that "
            "trained the run (not in git). Inspect a run trained on this machine."
        )
    model = reproduce.load_checkpoint(
        record["algo"], env_id, checkpoint, record.get("learner", "SAC"), record.get("env_kwargs", {})
    )
    learner = model.levels[-1]
    # After the checkpoint's RNG states: SB3's buffers sample from NumPy's global generator.
    th.manual_seed(0)
    np.random.seed(0)  # noqa: NPY002
    samples = learner.replay_buffer.sample(n_samples, env=None)
    parts = target_parts(learner, samples)
    targets = parts["reward r"] + parts["bootstrap γ·min Q'"] + parts["entropy part -γ·α·log π"]
    lines = [
        f"# {env_id} `{run}`: the higher level's critic at {model.num_timesteps:,} steps",
        "",
        f"{n_samples:,} replay samples; α = {parts['alpha'][0]:.4g}, γ = {learner.gamma}. Produced by "
        f"`python benchmarks/investigations/critic_saturation.py inspect --env {env_id} --run {run}"
        + (f" --folder {folder}`." if folder else "`."),
        "",
        "| quantity | 5% | median | 95% |",
        "|---|---|---|---|",
    ]
    for name in ("Q(s, a)", "pre-squash x", "reward r", "bootstrap γ·min Q'", "entropy part -γ·α·log π", "log π(a|s)"):
        low, median, high = np.percentile(parts[name], [5, 50, 95])
        lines.append(f"| {name} | {low:.4g} | {median:.4g} | {high:.4g} |")
    log_std = ", ".join(f"{value:.2f}" for value in parts["log-std per dimension"].mean(axis=0))
    lines += [
        "",
        f"- targets above 0: {np.mean(targets > 0):.1%}; Q-values above -0.01: {np.mean(parts['Q(s, a)'] > -0.01):.1%}",
        f"- the policy's mean log-std per action dimension: {log_std}",
        "",
        "Each level's actor on its own replay samples, against the original's clamps (pre-tanh mean within ±3,",
        "σ within [1e-3, 6], i.e. log σ within [−6.91, 1.79]; SB3 clamps log σ to [−20, 2] only):",
        "",
        "| level | 99% of pre-tanh mean size | share beyond ±3 | log σ range | share outside [−6.91, 1.79] |",
        "|---|---|---|---|---|",
    ]
    lines += [f"| {index} " + actor_extremes(level, n_samples) for index, level in enumerate(model.levels)]
    buffer = learner.replay_buffer
    lines += [
        "",
        f"The higher level's replay batches ({buffer.n_sampleable:,} stored transitions; the run draws with",
        f"`stored_copies={buffer.stored_copies}`): SB3's uniform draw against one as the original's buffer, which",
        "stored min(k, m) hindsight copies beside each transition (`stored_copies=True`):",
        "",
        "| draw | testing penalties | relabeled goals | real goals |",
        "|---|---|---|---|",
    ]
    for stored, name in ((False, "uniform over transitions"), (True, "stored copies")):
        try:
            share = batch_composition(buffer, n_samples, stored)
        except ValueError:
            continue  # no stored copies beside pair sampling or a goal filter (Tennis2D's top level)
        lines.append(
            f"| {name} | {share['testing penalties']:.1%} | {share['relabeled']:.1%} | {share['real goal']:.1%} |"
        )
    return "\n".join(lines) + "\n"


def track(env_id: str, seed: int, steps: int, chunk: int, overrides: list[str]) -> list[dict[str, float]]:
    """Train a fresh HiTS run and record the higher level's pre-squash outputs every ``chunk`` steps."""
    import torch as th

    th.set_num_threads(1)
    settings = reproduce.apply_overrides(reproduce.load_settings("hits", env_id), overrides)
    model = reproduce.make_model("hits", env_id, seed, settings)
    rows = []
    while model.num_timesteps < steps:
        model.learn(min(chunk, steps - model.num_timesteps), reset_num_timesteps=False)
        buffer = model.high.replay_buffer
        if buffer.size() == 0:
            continue
        parts = target_parts(model.high, buffer.sample(TRACK_SAMPLES, env=None))
        pre_squash = parts["pre-squash x"]
        targets = parts["reward r"] + parts["bootstrap γ·min Q'"] + parts["entropy part -γ·α·log π"]
        row = {
            "steps": model.num_timesteps,
            "x_median": float(np.median(pre_squash)),
            "x_min": float(pre_squash.min()),
            "x_max": float(pre_squash.max()),
            "x_above_10": float(np.mean(pre_squash > 10)),
            "target_max": float(targets.max()),
        }
        rows.append(row)
        print(", ".join(f"{key} {value:.4g}" for key, value in row.items()), flush=True)
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    inspect_parser = commands.add_parser("inspect", help="split a saved run's higher-level targets")
    inspect_parser.add_argument("--env", required=True)
    inspect_parser.add_argument("--run", required=True, help="e.g. hits_seed0 or hits-autoalpha_seed0")
    inspect_parser.add_argument("--samples", type=int, default=8192)
    inspect_parser.add_argument("--folder", default="", help="an archive subfolder of benchmarks/results/<env>")
    track_parser = commands.add_parser("track", help="train a fresh HiTS run and track its higher-level critic")
    track_parser.add_argument("--env", required=True)
    track_parser.add_argument("--seed", type=int, default=0)
    track_parser.add_argument("--steps", type=int, required=True)
    track_parser.add_argument("--chunk", type=int, default=2000, help="env steps between records")
    track_parser.add_argument("--name", required=True, help="names the CSV: critic_track_<name>.csv")
    track_parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args(argv)

    results = reproduce.RESULTS / args.env
    results.mkdir(parents=True, exist_ok=True)
    if args.command == "inspect":
        text = inspect_run(args.env, args.run, args.samples, args.folder)
        print(text)
        (results / args.folder / f"critic_{args.run}.md").write_text(text)
        return
    rows = track(args.env, args.seed, args.steps, args.chunk, args.overrides)
    with (results / f"critic_track_{args.name}.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


if __name__ == "__main__":
    main()
