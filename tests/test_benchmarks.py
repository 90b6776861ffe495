"""Helpers of the benchmark scripts: hyperparameter overrides, the budget sweep's run names, Fig. S3 timing."""

from __future__ import annotations

import argparse
import json
import pathlib
import shlex
import sys
import textwrap
from typing import Any

import numpy as np
import pytest
from gymnasium.utils import seeding

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent / "benchmarks"))

import budget_sweep
import critic_saturation
import platforms_exploration
import platforms_oracle
import reproduce
import tennis_timing


def test_overrides_set_top_level_and_nested_values_without_touching_the_input() -> None:
    settings = {"subgoal_budget": 10, "learner_kwargs": {"batch_size": 512, "tau": 0.02}}
    changed = reproduce.apply_overrides(settings, ["subgoal_budget=20", "learner_kwargs.batch_size=256", "w=0.5"])
    assert changed == {"subgoal_budget": 20, "learner_kwargs": {"batch_size": 256, "tau": 0.02}, "w": 0.5}
    assert settings == {"subgoal_budget": 10, "learner_kwargs": {"batch_size": 512, "tau": 0.02}}


def test_overrides_read_yaml_1_1_exponent_strings_as_floats() -> None:
    changed = reproduce.apply_overrides({}, ["learning_rate=1e-3", "ent_coef=5E-2", "name=abc", "net=[64, 64]"])
    assert changed == {"learning_rate": 0.001, "ent_coef": 0.05, "name": "abc", "net": [64, 64]}


def test_overrides_index_lists_of_per_level_settings() -> None:
    settings = {"level_kwargs": [{"ent_coef": 0.1}, {"ent_coef": "auto"}]}
    changed = reproduce.apply_overrides(settings, ["level_kwargs.1.target_entropy=-13.2"])
    assert changed == {"level_kwargs": [{"ent_coef": 0.1}, {"ent_coef": "auto", "target_entropy": -13.2}]}
    with pytest.raises(ValueError, match="must index a list of 2"):
        reproduce.apply_overrides(settings, ["level_kwargs.2.ent_coef=0.5"])


def test_recorded_command_survives_the_shell() -> None:
    job = {"algo": "hits", "env": "Platforms-v1", "seed": 2, "steps": 1000, "eval_every": 500, "eval_episodes": 3}
    override = "learner_kwargs.policy_kwargs={net_arch: [64, 64]}"
    command = reproduce.command_of({**job, "tag": "wide", "overrides": [override]})
    assert shlex.split(command)[-4:] == ["--tag", "wide", "--set", override]


def test_env_kwargs_are_parsed_recorded_and_given_to_the_env() -> None:
    env_kwargs = reproduce.parse_env_kwargs(["original_platform1_velocity=false", "render_mode=rgb_array"])
    assert env_kwargs == {"original_platform1_velocity": False, "render_mode": "rgb_array"}
    job = {"algo": "hits", "env": "PlatformsBox2D-v1", "seed": 1, "steps": 1000, "eval_every": 500, "eval_episodes": 3}
    command = reproduce.command_of({**job, "tag": "true", "env_kwargs": {"original_platform1_velocity": False}})
    words = shlex.split(command)
    assert words[-2:] == ["--env-kwarg", "original_platform1_velocity=false"]
    assert reproduce.parse_env_kwargs(words[-1:]) == {"original_platform1_velocity": False}
    # Values survive the round trip through the recorded command with their types.
    for value in (None, "yes", "1", 1, 0.5, True):
        recorded = shlex.split(reproduce.command_of({**job, "tag": "t", "env_kwargs": {"x": value}}))[-1]
        assert reproduce.parse_env_kwargs([recorded]) == {"x": value}
    # Without env kwargs the algorithms get the id, as before; with them an env made with them.
    assert reproduce.make_env("Platforms-v1") == "Platforms-v1"
    pytest.importorskip("Box2D")
    env = reproduce.make_env("PlatformsBox2D-v1", {"original_platform1_velocity": False})
    assert env.unwrapped.original_platform1_velocity is False
    with pytest.raises(ValueError, match="not NAME=VALUE"):
        reproduce.parse_env_kwargs(["original platform1=1"])


@pytest.mark.parametrize(("override", "message"), [("subgoal_budget", "not KEY=VALUE"), ("w.x=1", "not a nested")])
def test_bad_overrides_name_the_problem(override: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        reproduce.apply_overrides({"w": 2.0}, [override])


def test_budget_sweep_runs_every_budget_as_its_own_variant() -> None:
    args = argparse.Namespace(
        algos=["hits"], env="Platforms-v1", budgets=[5, 10], seeds=[0], steps=100, eval_every=50, eval_episodes=1
    )
    jobs = budget_sweep.sweep_jobs(args)
    assert [(job["tag"], job["overrides"]) for job in jobs] == [
        ("budget5", ["subgoal_budget=5"]),
        ("budget10", ["subgoal_budget=10"]),
    ]


def test_budget_sweep_refuses_an_env_whose_time_scale_is_fixed() -> None:
    budget_sweep.check_budget_scales_time("hits", "Platforms-v1")
    with pytest.raises(ValueError, match=r"fixes delta_t_max=50\.0"):
        budget_sweep.check_budget_scales_time("hits", "MomentumGate-v1")


def hits_state(time_left: float, used: int) -> tuple[np.ndarray, ...]:
    return np.zeros((1, 2), np.float32), np.array([time_left]), np.array([used])


def hac_state(lower_count: int, top_count: int) -> tuple[np.ndarray, ...]:
    return np.zeros((1, 1, 2), np.float32), np.array([[lower_count, top_count]]), np.zeros((1, 1), bool)


def test_hits_subgoal_is_due_delta_t_after_the_step_that_emitted_it() -> None:
    # A timed subgoal with Δt = 4.5 emitted at step 0 leaves time_left 3.5 after the call: due at 4.5.
    assert tennis_timing.subgoal_due_time(True, None, hits_state(3.5, 1), 0) == pytest.approx(4.5)
    assert tennis_timing.subgoal_due_time(True, hits_state(3.5, 1), hits_state(2.5, 1), 1) is None
    # The second one, Δt = 10, emitted at step 5.
    assert tennis_timing.subgoal_due_time(True, hits_state(-0.5, 1), hits_state(9.0, 2), 5) == pytest.approx(15.0)


def test_hac_subgoal_ends_at_the_step_the_lower_level_hands_control_back() -> None:
    assert tennis_timing.subgoal_due_time(False, None, hac_state(1, 0), 0) is None
    assert tennis_timing.subgoal_due_time(False, hac_state(3, 0), hac_state(4, 0), 3) is None
    assert tennis_timing.subgoal_due_time(False, hac_state(4, 0), hac_state(1, 1), 7) == 7.0


def test_episode_timing_records_every_budgeted_subgoal_with_the_real_predict_states() -> None:
    import gymnasium as gym

    import sb3_hits_envs  # noqa: F401
    from sb3_hits import HAC, HiTS

    env = gym.make("Tennis2D-v1")
    hac = HAC("MultiInputPolicy", "Tennis2D-v1", n_levels=2, subgoal_budget=8, max_actions=50, seed=0)
    due_times, _, length = tennis_timing.episode_timing(hac, env, seed=0)
    # An untrained lower level reaches none of its subgoals: each hands back after its 50 actions.
    assert due_times == [50.0 * k for k in range(1, 9)]
    assert length == 400

    hits = HiTS("MultiInputPolicy", "Tennis2D-v1", subgoal_budget=8, seed=0)
    due_times, _, length = tennis_timing.episode_timing(hits, env, seed=0)
    assert len(due_times) == 8 and np.all(np.diff(due_times) > 0)
    # The episode ends when the eighth timed subgoal's time runs out: after ceil(its due time) steps.
    assert length == int(np.ceil(due_times[-1]))


@pytest.mark.parametrize("thresholds", [[0.05, 0.2], [10.0, 10.0]])
def test_platforms_trace_lists_each_budgeted_subgoal_with_the_ball_when_it_was_due(
    thresholds: list[float], monkeypatch: pytest.MonkeyPatch
) -> None:
    import gymnasium as gym

    import sb3_hits_envs  # noqa: F401
    from sb3_hits import HiTS, SubgoalSpec

    class RecordingEnv(gym.Wrapper):
        """Keeps every observation of the episode, the reset's first."""

        def reset(self, **kwargs: Any) -> Any:
            observation, info = self.env.reset(**kwargs)
            self.observations = [observation["observation"]]
            return observation, info

        def step(self, action: Any) -> Any:
            result = self.env.step(action)
            self.observations.append(result[0]["observation"])
            return result

    env = RecordingEnv(gym.make("Platforms-v1"))
    spec = env.unwrapped.subgoal_spec
    # Thresholds of 10 exceed the subgoal box's diameter: every timed subgoal is achieved.
    spec = SubgoalSpec(spec.space, thresholds=thresholds, groups=[[0, 1], [2, 3]], indices=[0, 1, 2, 3])
    hits = HiTS("MultiInputPolicy", "Platforms-v1", subgoal_spec=spec, subgoal_budget=4, seed=0)
    subgoals_returned: list[np.ndarray] = []  # the subgoal in the state predict returned at each step
    predict = hits.predict

    def recording_predict(*args: Any, **kwargs: Any) -> Any:
        action, state = predict(*args, **kwargs)
        subgoals_returned.append(state[0][0].copy())
        return action, state

    monkeypatch.setattr(hits, "predict", recording_predict)
    traced = platforms_exploration.trace_episode(hits, env, seed=0)
    assert len(traced) == 4 and traced[0].emitted_step == 0
    for entry, following in zip(traced, [*traced[1:], None]):
        assert entry.due_step == entry.emitted_step + max(1, int(np.ceil(entry.delta_t)))
        if following is not None:  # the next subgoal is emitted at the step this one is due
            assert following.emitted_step == entry.due_step
        # The subgoal pursued over the whole segment, and the ball's state after the segment's last step.
        for step in range(entry.emitted_step, entry.due_step):
            np.testing.assert_array_equal(subgoals_returned[step], entry.subgoal)
        ball = spec.achieved_subgoal(env.observations[entry.due_step][None])
        np.testing.assert_array_equal(entry.achieved_subgoal, ball[0])
        assert entry.achieved == bool(spec.is_achieved(ball, entry.subgoal[None])[0])
    if thresholds[0] == 10.0:
        assert all(entry.achieved for entry in traced)
    lines = platforms_exploration.trace_lines(traced, seed=0)
    assert len(lines) == 4 + 4 and lines[4].startswith(f"| 0 | ({traced[0].subgoal[0]:.2f}, ")


def test_a_run_resumed_to_more_steps_records_the_new_command_with_its_original_settings(
    tmp_path: pathlib.Path,
) -> None:
    record = {
        "algo": "hits", "env": "Drawbridge-v1", "seed": 0, "steps": 100000, "eval_every": 10000, "eval_episodes": 5,
        "tag": "fastsac", "learner": "SAC", "overrides": ["tau=0.1"], "hyperparams": None,
    }  # fmt: skip
    path = tmp_path / "hits-fastsac_seed0.json"
    reproduce.record_target(record, 500000, path)
    saved = json.loads(path.read_text())
    assert saved["steps"] == 500000
    assert saved["command"] == (
        "python benchmarks/reproduce.py run --algo hits --env Drawbridge-v1 --seeds 0 --steps 500000 "
        "--eval-every 10000 --eval-episodes 5 --learner SAC --tag fastsac --set tau=0.1"
    )
    path.unlink()
    reproduce.record_target(saved, 500000, path)
    reproduce.record_target(saved, 200000, path)
    assert not path.exists()  # the same or a smaller target trains nothing more: the record is left as it is


def test_a_resumed_run_says_which_of_its_recorded_settings_the_command_cannot_change(
    capsys: pytest.CaptureFixture[str],
) -> None:
    record = {"learner": "FastSAC", "overrides": [], "hyperparams": None, "eval_every": 10000, "eval_episodes": 5}
    job = {"algo": "hits", "seed": 0, **record, "eval_every": 20000}
    reproduce.warn_if_settings_differ(record, job)
    printed = capsys.readouterr().out
    assert "recorded eval_every 10000" in printed and "20000" in printed
    assert "learner" not in printed and "eval_episodes" not in printed


def test_training_statistics_are_the_windows_of_the_last_chunk() -> None:
    from collections import deque
    from types import SimpleNamespace

    stats = SimpleNamespace(subgoal_achieved=deque([1.0, 0.0, 0.0]), delta_t=deque([10.0, 20.0, 33.0]))
    hierarchy = SimpleNamespace(ep_success_buffer=deque([1.0, 0.0, 0.0, 1.0]), _rollout=SimpleNamespace(stats=stats))
    assert reproduce.training_statistics(hierarchy) == [0.5, 0.3333, 21.0]
    # SAC+HER has no subgoals; a model that has not finished an episode has no success window.
    assert reproduce.training_statistics(SimpleNamespace(ep_success_buffer=deque([0.0]))) == [0.0, "", ""]
    assert reproduce.training_statistics(SimpleNamespace(ep_success_buffer=None)) == ["", "", ""]


def test_subgoal_figure_keeps_the_rows_and_runs_that_logged_subgoals(monkeypatch: pytest.MonkeyPatch) -> None:
    plotted: list[tuple[Any, ...]] = []
    monkeypatch.setattr(reproduce, "plot_seeds", lambda *args: plotted.append(args))
    nan = float("nan")
    runs = {
        "hits": {0: [{"steps": 1.0, "subgoal_achievement_rate": nan}, {"steps": 2.0, "subgoal_achievement_rate": 0.5}]},
        "sac": {0: [{"steps": 1.0, "subgoal_achievement_rate": nan}]},  # no subgoals: left out
        "hac": {1: [{"steps": 1.0}]},  # a CSV from before the column: left out
    }
    reproduce.plot_subgoal_achievement("Env-v1", runs)
    assert plotted == [
        (
            "Env-v1",
            {"hits": {0: [{"steps": 2.0, "subgoal_achievement_rate": 0.5}]}},
            "subgoal_achievement_rate",
            "subgoals.png",
            "subgoals achieved in training",
        )
    ]
    plotted.clear()
    reproduce.plot_subgoal_achievement("Env-v1", {"sac": runs["sac"]})
    assert plotted == []


def gate_run_job(
    tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch, algo: str, steps: int, eval_every: int, override: str
) -> dict[str, Any]:
    """A short MomentumGate-v1 run of ``reproduce.run_seed`` whose results and buffers go under ``tmp_path``."""
    monkeypatch.setattr(reproduce, "RESULTS", tmp_path / "results")
    monkeypatch.setattr(reproduce, "CHECKPOINTS", tmp_path / "checkpoints")
    return {
        "algo": algo, "env": "MomentumGate-v1", "seed": 0, "steps": steps, "eval_every": eval_every,
        "eval_episodes": 1, "tag": "", "overrides": [override], "hyperparams": None, "learner": "FastSAC",
    }  # fmt: skip


def test_a_run_stops_at_its_checkpoint_and_resumes_with_its_rows_and_training_columns(
    tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    job = gate_run_job(tmp_path, monkeypatch, "hits", 300, 150, "learner_kwargs.learning_starts=100")
    reproduce.run_seed(job)
    folder, csv_path = reproduce.run_paths("hits", "MomentumGate-v1", 0)
    assert (reproduce.checkpoint_files(folder) / "model.zip").exists() and reproduce.buffer_path(folder).exists()
    # A run recorded before the training columns existed: its old rows keep them empty after the resume.
    lines = csv_path.read_text().splitlines()
    assert lines[0].split(",") == list(reproduce.CSV_FIELDS + reproduce.TRAINING_FIELDS)
    old_rows = [",".join(line.split(",")[:4]) for line in lines[1:]]
    csv_path.write_text("\n".join([",".join(reproduce.CSV_FIELDS), *old_rows]) + "\n")
    reproduce.run_seed({**job, "steps": 450})
    rows = reproduce.read_runs("MomentumGate-v1")["hits"][0]
    assert [row["steps"] for row in rows] == [150, 300, 450]
    assert np.isnan(rows[0]["subgoal_achievement_rate"]) and np.isnan(rows[1]["mean_delta_t"])
    # MomentumGate's episodes are 100 steps: by 450 steps the windows hold episodes and timed subgoals.
    assert 0.0 <= rows[2]["train_success_rate"] <= 1.0 and 0.0 <= rows[2]["subgoal_achievement_rate"] <= 1.0
    assert 1.0 <= rows[2]["mean_delta_t"] <= 50.0
    assert json.loads(csv_path.with_suffix(".json").read_text())["steps"] == 450
    reproduce.report("MomentumGate-v1")
    written = sorted(path.name for path in (tmp_path / "results" / "MomentumGate-v1").glob("*.*"))
    assert written == ["curves.png", "hits_seed0.csv", "hits_seed0.json", "seeds.png", "subgoals.png", "table.md"]


@pytest.mark.parametrize("algo", ["hac", "sac"])
def test_hac_and_sac_runs_resume_with_their_replay_buffers(
    algo: str, tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    learning_starts = "learning_starts=100" if algo == "sac" else "learner_kwargs.learning_starts=100"
    job = gate_run_job(tmp_path, monkeypatch, algo, 200, 200, learning_starts)
    reproduce.run_seed(job)
    sizes_at_load: list[list[int]] = []
    load_checkpoint = reproduce.load_checkpoint

    def recording_load(*args: Any) -> Any:
        model = load_checkpoint(*args)
        learners = [model] if algo == "sac" else model.levels
        sizes_at_load.append([learner.replay_buffer.size() for learner in learners])
        return model

    monkeypatch.setattr(reproduce, "load_checkpoint", recording_load)
    reproduce.run_seed({**job, "steps": 300})
    # Empty buffers at the load would mean they were not restored. SAC's buffer holds every env step; HAC's
    # lower level stores a subgoal's steps when the subgoal ends, so the one under way at the stop is missing.
    if algo == "sac":
        assert sizes_at_load == [[200]]
    else:
        ((lower, higher),) = sizes_at_load
        assert 100 < lower <= 200 and higher > 0
    rows = reproduce.read_runs("MomentumGate-v1")[algo][0]
    assert [row["steps"] for row in rows] == [200, 300]
    folder, _ = reproduce.run_paths(algo, "MomentumGate-v1", 0)
    assert not reproduce.resume_note_path(folder).exists()  # no "resumed without buffers"


def test_a_hierarchy_resumed_without_buffers_refills_them_before_it_trains(
    tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    job = gate_run_job(tmp_path, monkeypatch, "hits", 200, 100, "learner_kwargs.learning_starts=150")
    reproduce.run_seed(job)
    folder, _ = reproduce.run_paths("hits", "MomentumGate-v1", 0)
    reproduce.buffer_path(folder).unlink()  # a fresh machine: the model and RNG states, no buffers
    updates_at_learn: list[tuple[int, list[int], list[bool]]] = []
    load_checkpoint = reproduce.load_checkpoint

    def recording_load(*args: Any) -> Any:
        model = load_checkpoint(*args)
        learn = model.learn

        def recording_learn(*learn_args: Any, **learn_kwargs: Any) -> Any:
            levels = model.levels
            starts = [level._hierarchy_learning_starts for level in levels]
            before = [level._n_updates for level in levels]
            result = learn(*learn_args, **learn_kwargs)
            changed = [level._n_updates > count for level, count in zip(levels, before)]
            updates_at_learn.append((model.num_timesteps, starts, changed))
            return result

        model.learn = recording_learn
        return model

    monkeypatch.setattr(reproduce, "load_checkpoint", recording_load)
    reproduce.run_seed({**job, "steps": 400})
    # From 200 steps both levels wait 150 more: no gradient step up to 300. The episode ending at 400 trains the
    # lower level (a level trains at the end of each 100-step episode once the steps reach learning_starts).
    assert [(steps, starts) for steps, starts, _ in updates_at_learn] == [(300, [350, 350]), (400, [350, 350])]
    assert updates_at_learn[0][2] == [False, False] and updates_at_learn[1][2][0]
    # Loaded again, the levels have the run's own warm-up.
    model = reproduce.load_checkpoint("hits", "MomentumGate-v1", folder, "FastSAC")
    assert [level._hierarchy_learning_starts for level in model.levels] == [150, 150]
    assert [level._hierarchy_uniform_warmup for level in model.levels] == [True, True]
    note = reproduce.resume_note_path(folder).read_text()
    refilled = "its trained levels refilled them for 150 steps before training"
    assert note == f"200: resumed without replay buffers (a fresh machine); {refilled}\n"
    assert reproduce.parse_resume_line(note.strip()) == (200, " (refilled for 150 steps before training)")


def test_first_success_is_the_first_evaluation_with_a_success() -> None:
    rows = [{"steps": 20000.0, "success_rate": 0.0}, {"steps": 40000.0, "success_rate": 0.1}]
    rows.append({"steps": 60000.0, "success_rate": 0.0})
    assert reproduce.first_success(rows) == "40,000"
    assert reproduce.first_success(rows[:1]) == "–"


def test_mean_curve_lines_runs_up_by_step_not_by_row() -> None:
    seeds = {
        0: [{"steps": 1000.0, "m": 0.0}, {"steps": 2000.0, "m": 1.0}, {"steps": 3000.0, "m": 1.0}],
        1: [{"steps": 2000.0, "m": 0.0}, {"steps": 4000.0, "m": 0.5}],  # another schedule: only 2000 is shared
    }
    steps, mean, std = reproduce.mean_curve(seeds, "m")
    np.testing.assert_array_equal(steps, [2000])
    np.testing.assert_allclose([mean[0], std[0]], [0.5, 0.5])
    with pytest.raises(ValueError, match="share no evaluation step"):
        reproduce.mean_curve({0: seeds[0][:1], 1: seeds[1]}, "m")


def test_overview_draws_the_runs_the_status_table_reports() -> None:
    rows = [{"steps": 1000.0, "success_rate": 0.0}]
    names = ["hits", "hits-released", "hits-copies", "hits-ent2", "hac", "hac-sb3sac", "sac-x"]
    runs = {name: {seed: rows for seed in range(len(name))} for name in names}  # seeds: the name's length
    # Platforms: the released code's testing and the stored copies for HiTS, untagged baselines; no sac run.
    drawn = reproduce.overview_runs("Platforms-v1", runs)
    assert [(name, algo, len(seeds)) for name, algo, seeds in drawn] == [
        ("hits-released", "hits", 13),
        ("hits-copies", "hits", 11),
        ("hac", "hac", 3),
    ]
    # Elsewhere every algorithm's untagged runs.
    assert [name for name, _, _ in reproduce.overview_runs("Drawbridge-v1", runs)] == ["hits", "hac"]
    assert reproduce.overview_runs("Tennis2D-v1", {"hits": runs["hits"]}) == []


def test_learner_comparison_groups_runs_by_recorded_learner_over_their_shared_steps(
    tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(reproduce, "RESULTS", tmp_path)
    folder = tmp_path / "MomentumGate-v1"
    folder.mkdir()
    runs = {  # name: (learner, overrides, success rates at 1k, 2k, 3k)
        "hits_seed0": ("FastSAC", [], [0.0, 0.5, 1.0]),
        "hits_seed1": ("FastSAC", [], [0.5, 0.5]),
        "hits-sb3sac_seed0": ("SAC", [], [0.0, 0.0, 0.5]),
        "hits-wide_seed0": ("FastSAC", ["w=2"], [1.0, 1.0, 1.0]),  # other settings: left out
        "hac_seed0": ("FastSAC", [], [1.0, 1.0, 1.0]),  # another algorithm: left out
    }
    for name, (learner, overrides, successes) in runs.items():
        rows = "".join(f"{1000 * (k + 1)},{value},-1.0,1.0\n" for k, value in enumerate(successes))
        (folder / f"{name}.csv").write_text("steps,success_rate,mean_return,wall_seconds\n" + rows)
        (folder / f"{name}.json").write_text(json.dumps({"learner": learner, "overrides": overrides}))
    (folder / "hits-orphan_seed0.csv").write_text("steps,success_rate,mean_return,wall_seconds\n1000,1.0,-1,1\n")
    assert "hits-orphan" not in reproduce.read_runs("MomentumGate-v1")
    groups = reproduce.runs_by_learner("MomentumGate-v1", "hits")  # the orphan CSV has no record: left out
    assert {learner: sorted(names) for learner, names in groups.items()} == {
        "FastSAC": ["hits_seed0", "hits_seed1"],
        "SAC": ["hits-sb3sac_seed0"],
    }
    only_untagged = reproduce.runs_by_learner("MomentumGate-v1", "hits", tags=[""])
    assert {learner: sorted(names) for learner, names in only_untagged.items()} == {
        "FastSAC": ["hits_seed0", "hits_seed1"]
    }
    reproduce.compare_learners("MomentumGate-v1", "hits")
    table = (folder / "learners.md").read_text()
    # Shared steps: 1k and 2k. FastSAC at 2k: 0.5 and 0.5; per-run means 0.25 and 0.5 -> 0.375 ± 0.125.
    assert "| 0.500 ± 0.000 at 2,000 | 0.250, 0.500 | 0.375 ± 0.125 |" in table
    assert "| 0.000 ± 0.000 at 2,000 | 0.000 | 0.000 ± 0.000 |" in table
    assert (folder / "learners.png").exists()


def test_oracle_waypoints_end_each_stage_and_split_long_ones() -> None:
    # Stage "a" covers steps 0-4 and "b" steps 5-7. With gaps of at most 2: "a" (5 steps from -1) in 3 pieces at
    # -1 + round(5k/3) = 1, 2, 4; "b" (3 steps from 4) in 2 pieces at 4 + round(1.5) = 6 and 7.
    stages = ["a"] * 5 + ["b"] * 3
    assert platforms_oracle.waypoint_steps(stages, max_gap=2) == [1, 2, 4, 6, 7]
    assert platforms_oracle.waypoint_steps(stages, max_gap=40) == [4, 7]
    with pytest.raises(ValueError, match="max_gap must be at least 1"):
        platforms_oracle.waypoint_steps(stages, max_gap=0)


def test_oracle_reference_is_the_scripted_solution() -> None:
    reference = platforms_oracle.scripted_reference(seed=0)
    assert reference.stages[0] == "approach" and reference.stages[-1] == "ledge"
    assert reference.states.shape == (len(reference.stages), 4)
    # The last state is at the goal: x = -0.5 ± 0.1, on the ledge (y = 0.45), within 0.05 of the goal.
    assert abs(reference.states[-1][1] - 0.45) < 0.01 and -0.65 < reference.states[-1][0] < -0.35


def test_platforms_inspections_use_the_env_the_run_was_trained_with(
    tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(reproduce, "RESULTS", tmp_path)
    (tmp_path / "Platforms-v1").mkdir()
    record = {"algo": "hits", "env": "Platforms-v1", "env_kwargs": {"original_platform1_velocity": True}}
    (tmp_path / "Platforms-v1" / "hits-origvelocity_seed1.json").write_text(json.dumps(record))
    (tmp_path / "Platforms-v1" / "hits_seed0.json").write_text(json.dumps({"algo": "hits", "env": "Platforms-v1"}))
    assert reproduce.recorded_env_kwargs("Platforms-v1", "hits-origvelocity_seed1") == {
        "original_platform1_velocity": True
    }
    assert reproduce.recorded_env_kwargs("Platforms-v1", "hits_seed0") == {}
    assert reproduce.recorded_env_kwargs("Platforms-v1", "hits_seed9") == {}
    # platform1's velocity only acts once the ball touches it: the script's two episodes agree until then.
    default = platforms_oracle.scripted_reference(seed=0)
    original = platforms_oracle.scripted_reference(seed=0, env_kwargs={"original_platform1_velocity": True})
    before_platform1 = default.stages.index("transfer")
    np.testing.assert_array_equal(default.states[:before_platform1], original.states[:before_platform1])
    common = min(len(default.stages), len(original.stages))
    assert not np.array_equal(default.states[:common], original.states[:common])


def test_resumed_runs_keep_the_squashed_critic_loss_they_started_with() -> None:
    import gymnasium as gym
    from stable_baselines3 import SAC

    import sb3_hits_envs  # noqa: F401
    from sb3_hits import HiTS

    hits = HiTS("MultiInputPolicy", gym.make("MomentumGate-v1"), subgoal_budget=None, delta_t_max=50)
    assert reproduce.critic_losses(hits) == ["matching", "matching"]
    reproduce.set_critic_losses(hits, ["matching", "mse"])
    assert reproduce.critic_losses(hits) == ["matching", "mse"]
    # Records from before the option: those runs trained with the plain gradient.
    reproduce.set_critic_losses(hits, None)
    assert reproduce.critic_losses(hits) == ["mse", "mse"]
    sac = SAC("MultiInputPolicy", gym.make("MomentumGate-v1"))
    reproduce.set_critic_losses(sac, None)
    assert reproduce.critic_losses(sac) == [None]


def test_resumed_runs_keep_the_hindsight_sampling_they_started_with() -> None:
    import gymnasium as gym

    import sb3_hits_envs  # noqa: F401
    from sb3_hits import HiTS

    hits = HiTS(
        "MultiInputPolicy",
        gym.make("MomentumGate-v1"),
        subgoal_budget=None,
        delta_t_max=50,
        low_kwargs=dict(future_pairs=True, fractional_time_left=True),
    )
    pairs_and_fractions = {"future_pairs": True, "fractional_time_left": True, "stored_copies": False}
    both_off = {"future_pairs": False, "fractional_time_left": False, "stored_copies": False}
    assert reproduce.hindsight_sampling(hits) == [pairs_and_fractions, both_off]
    # Records from before the options (and buffers lost on a fresh machine): those runs sampled with all off.
    reproduce.set_hindsight_sampling(hits, None)
    assert reproduce.hindsight_sampling(hits) == [both_off, both_off]
    reproduce.set_hindsight_sampling(hits, [pairs_and_fractions, both_off])
    assert reproduce.hindsight_sampling(hits) == [pairs_and_fractions, both_off]
    copies = {**both_off, "stored_copies": True}
    reproduce.set_hindsight_sampling(hits, [pairs_and_fractions, copies])
    assert reproduce.hindsight_sampling(hits) == [pairs_and_fractions, copies] and hits.high.replay_buffer.stored_copies


@pytest.mark.parametrize(
    ("steps", "message"),
    [
        ([], "must be steps"),
        ([-1, 5], "must be steps"),
        ([3, 10], "must be steps"),
        ([2, 2], "must increase"),
        ([2, 8], "Δt of 6, above the run's Δt_max of 5"),
    ],
)
def test_oracle_waypoints_are_checked(steps: list[int], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        platforms_oracle.check_waypoints(steps, reference_length=10, delta_t_max=5.0)
    platforms_oracle.check_waypoints([0, 4, 9], reference_length=10, delta_t_max=5.0)


def test_critic_inspection_splits_the_higher_levels_targets() -> None:
    import gymnasium as gym
    import torch as th

    import sb3_hits_envs  # noqa: F401
    from sb3_hits import HiTS

    model = HiTS("MultiInputPolicy", gym.make("MomentumGate-v1"), subgoal_budget=None, delta_t_max=50, seed=0)
    model.learn(400)
    samples = model.high.replay_buffer.sample(64, env=None)
    parts = critic_saturation.target_parts(model.high, samples)
    with th.no_grad():
        head = model.high.critic.q_networks[0]
        features = model.high.critic.extract_features(samples.observations, model.high.critic.features_extractor)
        first_head_q = head(th.cat([features, samples.actions], dim=1)).squeeze(1).numpy()
    # The recorded pre-squash output is what the head's log-sigmoid turns into its Q-value.
    np.testing.assert_allclose(-np.logaddexp(0.0, -parts["pre-squash x"]), first_head_q, rtol=1e-5, atol=1e-6)
    assert np.all(parts["Q(s, a)"] <= first_head_q + 1e-6)  # the minimum over both heads
    np.testing.assert_array_equal(parts["reward r"], samples.rewards.squeeze(1).numpy())
    # No entropy part and no bootstrap on terminal transitions.
    done = samples.dones.squeeze(1).numpy() > 0
    assert np.all(parts["entropy part -γ·α·log π"][done] == 0) and np.all(parts["bootstrap γ·min Q'"][done] == 0)


def test_batch_composition_counts_penalties_under_either_draw() -> None:
    from gymnasium import spaces

    from sb3_hits.buffers import HierarchicalReplayBuffer

    box = spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float32)
    space = spaces.Dict({"observation": box, "achieved_goal": box, "desired_goal": box})
    buffer = HierarchicalReplayBuffer(
        100, space, spaces.Box(-1, 1, shape=(1,)), n_sampled_goal=3, future_offset=1,
        goal_reward_fn=lambda achieved, goal, actions, steps: (-np.ones(len(goal)), np.zeros(len(goal), bool)),
    )  # fmt: skip

    def add(length: int, hindsight: bool) -> None:
        column = np.zeros((length, 1), dtype=np.float32)
        observation = {"observation": column, "achieved_goal": column, "desired_goal": column}
        buffer.add_episode(observation, observation, column, -np.ones(length), np.arange(length) == length - 1,
                           hindsight=np.full(length, hindsight))  # fmt: skip

    add(10, True)
    for _ in range(3):
        add(1, False)
    np.random.seed(0)
    uniform = critic_saturation.batch_composition(buffer, 100_000, stored_copies=False)
    stored = critic_saturation.batch_composition(buffer, 100_000, stored_copies=True)
    # Uniform: 3 of 13 are penalties, 3/4 of the 9 with a later goal relabeled; stored copies: 3 and 24 of 37.
    np.testing.assert_allclose([uniform["testing penalties"], uniform["relabeled"]], [3 / 13, 27 / 52], atol=0.006)
    np.testing.assert_allclose([stored["testing penalties"], stored["relabeled"]], [3 / 37, 24 / 37], atol=0.006)
    assert buffer.stored_copies is False  # the buffer's own setting is left as it was
    # Fill the buffer of 100: 8 more episodes (positions 13-92), 3 penalties (93-95), then an episode that wraps
    # (96-99, 0-5) and cuts the first one, whose rest (6-9) can no longer be drawn.
    for _ in range(8):
        add(10, True)
    for _ in range(3):
        add(1, False)
    add(10, True)
    assert buffer.full and buffer.n_sampleable == 100 - 4
    stored = critic_saturation.batch_composition(buffer, 200_000, stored_copies=True)
    # Left: 9 episodes of 34 stored entries each and 6 penalties: 6 of 312 entries.
    np.testing.assert_allclose(stored["testing penalties"], 6 / 312, atol=0.003)


def test_actor_extremes_measure_the_original_clamps() -> None:
    import gymnasium as gym
    import torch as th

    import sb3_hits_envs  # noqa: F401
    from sb3_hits import HiTS

    model = HiTS("MultiInputPolicy", gym.make("MomentumGate-v1"), subgoal_budget=None, delta_t_max=50, seed=0)
    model.learn(200)
    actor = model.low.actor
    with th.no_grad():
        # Constant outputs: mean 4 (past the original's ±3) and log σ -8 (below log 1e-3 = -6.91).
        actor.mu.weight.zero_()
        actor.mu.bias.fill_(4.0)
        actor.log_std.weight.zero_()
        actor.log_std.bias.fill_(-8.0)
    assert critic_saturation.actor_extremes(model.low, 32) == "| 4 | 100.00% | -8 … -8 | 100.00% |"
    with th.no_grad():
        actor.mu.bias.fill_(-2.5)
        actor.log_std.bias.fill_(1.5)
    assert critic_saturation.actor_extremes(model.low, 32) == "| 2.5 | 0.00% | 1.5 … 1.5 | 0.00% |"


def test_engine_comparison_runs_the_script_on_every_engine() -> None:
    pytest.importorskip("Box2D")
    import platforms_engines

    for name, make in platforms_engines.ENGINES.items():
        success, steps, on_platform1, gap = platforms_engines.run_episode(make(), 2.0, 0.0, seed=0)
        # The scripted controller's default launch phase solves every engine, riding platform1 on the way.
        assert success and on_platform1 and steps < 400, name
        assert 0.0 <= gap < 0.05
        # A launch far outside the window misses the elevator: no transfer, no success.
        success, steps, on_platform1, _ = platforms_engines.run_episode(make(), 3.4, 0.0, seed=0)
        assert not success and not on_platform1 and steps == 500, name
    table = platforms_engines.to_markdown(
        [
            {
                "engine": "e",
                "noise": 0.3,
                "episodes": 4,
                "success": 0.5,
                "onto_platform1": 0.75,
                "steps_to_goal": 350.0,
                "largest_gap": 0.012,
            }
        ],
        "python benchmarks/platforms_engines.py",
        [],
    )
    assert "| e | 0.3 | 4 | 0.50 | 0.75 | 350 | 0.012 |" in table and "Produced by" in table


def _write_stand_in_original(root: pathlib.Path, force_scale: float, tolerance: float) -> None:
    """
    A package named as the original's env module, holding PlatformsBox2D-v1 behind the original's old-gym API, with
    its force scaled by ``force_scale`` and success within ``tolerance`` of the goal (the env's own: 0.05).
    """
    package = root / "dyn_rl_benchmarks" / "envs"
    package.mkdir(parents=True)
    (root / "dyn_rl_benchmarks" / "__init__.py").write_text("")
    (package / "__init__.py").write_text("")
    (package / "platforms_env.py").write_text(
        textwrap.dedent(
            f"""
            import gym  # the stand-in installed by _gym_for_original
            import numpy as np
            from sb3_hits_envs.platforms_box2d import PlatformsBox2DEnv

            assert hasattr(gym, "GoalEnv") and hasattr(gym.spaces, "Box")


            class PlatformsEnv:
                def __init__(self):
                    self.env = PlatformsBox2DEnv()
                    self.episode = 0

                def _split(self, obs):
                    o = np.asarray(obs["observation"], dtype=np.float64)
                    parts = {{"position": o[:2], "velocity": o[2:4], "ang_vel": o[4:5]}}
                    parts.update(platform0=o[5:9], platform1=o[9:13])
                    return {{"observation": parts, "desired_goal": obs["desired_goal"]}}

                def reset(self):
                    obs, _ = self.env.reset(seed=self.episode)
                    self.episode += 1
                    return self._split(obs)

                def step(self, action):
                    obs, *_ = self.env.step(({force_scale} * np.asarray(action)).astype(np.float32))
                    distance = np.linalg.norm(obs["achieved_goal"] - obs["desired_goal"])
                    reward = 0.0 if distance <= {tolerance} else -1.0
                    return self._split(obs), reward, reward == 0.0, {{}}
            """
        )
    )


@pytest.mark.parametrize("variant", ["same", "weaker force", "wider goal", "narrower goal"])
def test_original_env_comparison(tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch, variant: str) -> None:
    pytest.importorskip("Box2D")
    import platforms_engines

    variants = {
        "same": (1.0, 0.05),
        "weaker force": (0.9, 0.05),
        "wider goal": (1.0, 0.1),
        "narrower goal": (1.0, 0.03),
    }
    force_scale, tolerance = variants[variant]
    _write_stand_in_original(tmp_path, force_scale, tolerance)
    monkeypatch.syspath_prepend(str(tmp_path))
    gym_before, random_state = sys.modules.get("gym"), np.random.get_state()[1].copy()
    try:
        results = {
            one_world: platforms_engines.original_difference(np.array([2.0, 3.4]), 0.0, 2, one_world)
            for one_world in (True, False)
        }
    finally:  # each parametrisation imports its own stand-in
        for name in [name for name in sys.modules if name.startswith("dyn_rl_benchmarks")]:
            del sys.modules[name]
    assert sys.modules.get("gym") is gym_before  # the stand-in is gone after the import
    np.testing.assert_array_equal(np.random.get_state()[1], random_state)  # NumPy's global generator untouched
    assert results[True] == results[False]  # the stand-in behaves the same whether or not it is rebuilt
    result = results[True]
    # Launch phase 2.0 solves (both seeds), 3.4 misses the elevator.
    expected = {
        "same": dict(agreeing=4, largest=0.0, mismatched_steps=0, solved_same_step=2, solved_different_steps=0),
        # The "original" reaches its wider goal first: one step with differing rewards per solved episode, after
        # which it stops and nothing more is compared.
        "wider goal": dict(agreeing=4, largest=0.0, mismatched_steps=2, solved_same_step=0, solved_different_steps=2),
    }
    if variant in expected:
        assert result == {"episodes": 4, **expected[variant], "solved_original_only": 0, "solved_twin_only": 0}
    elif variant == "narrower goal":
        # The twin solves first; the "original" goes on, driven by its own observations, and solves later or not.
        assert result["agreeing"] == 4 and result["largest"] == 0.0 and result["mismatched_steps"] == 2
        assert result["solved_different_steps"] + result["solved_twin_only"] == 2 and result["solved_same_step"] == 0
    else:
        # A 10% weaker force on the "original" side shows up in every episode's observations.
        assert result["episodes"] == 4 and result["agreeing"] == 0 and result["largest"] > 0.01
    text = platforms_engines.original_to_markdown(
        {"version": "1.0.3", "noise": 0.0, "seeds": 2, "one world": result, "a new world per episode": result}
    )
    assert f"agree to 1e-4 at every step in {result['agreeing']} of 4 episodes" in text
    assert f"at different steps {result['solved_different_steps']}" in text


def test_box2d_moves_the_ball_faster_than_the_clip_it_reports() -> None:
    pytest.importorskip("Box2D")
    import platforms_engines

    pymunk = platforms_engines.ground_motion(platforms_engines.ENGINES["pymunk (Platforms-v1)"]())
    box2d = platforms_engines.ground_motion(platforms_engines.ENGINES["Box2D, true platform1 velocity"]())
    # pymunk moves bodies with the velocity of the previous step: the clipped 0.9 m/s.
    assert pymunk["travel_speed"] == pytest.approx(0.9, abs=1e-3)
    # Box2D first adds the force's F/m·dt = 0.1 / (π·0.05²) / 60 = 0.2122 m/s, takes off at most the sliding
    # friction's μ·g·dt = 0.2·9.8 / 60 = 0.0327 m/s, moves the ball, and only then is the velocity clipped.
    assert box2d["travel_speed"] == pytest.approx(0.9 + 0.2122 - 0.0327, abs=0.01)
    assert pymunk["reported_speed"] == pytest.approx(0.9) and box2d["reported_speed"] == pytest.approx(0.9)


def test_tennis_engines_racket_speed_and_held_actions() -> None:
    pytest.importorskip("Box2D")
    import tennis_engines

    from sb3_hits_envs.tennis2d import Tennis2DEnv

    env = Tennis2DEnv()
    env.reset(seed=0)
    assert tennis_engines.racket_speed(env) == 0.0
    # The whole arm turning at 1 rad/s about its base (joint velocities 1, 0, 0): the racket's centre, at
    # (1.010607, 0.717713) in the initial pose, moves at its distance from the base, 0.717791 m/s.
    for body in env._links:
        body.angular_velocity = 1.0
    assert tennis_engines.racket_speed(env) == pytest.approx(0.717791, abs=1e-6)
    actions = tennis_engines.held_random_actions(seed=0, steps=25, hold=10)
    assert actions.shape == (25, 3)
    np.testing.assert_array_equal(actions[:10], np.repeat(actions[:1], 10, axis=0))
    assert not np.array_equal(actions[9], actions[10])
    statistics = tennis_engines.run_engine(Tennis2DEnv, episodes=2, hold=10)
    # The pymunk env applies the gun's spin, N(0, 5) drawn after height, speed and angle: none above 20 here.
    drawn = []
    for seed in (0, 1):
        rng = seeding.np_random(seed)[0]
        rng.normal(1.2, 0.1), rng.normal(5.4, 0.2), rng.uniform(-0.1 * np.pi, 0.1 * np.pi)
        drawn.append(abs(rng.normal(0.0, 5.0)))
    assert statistics["reset_spin_abs_median"] == pytest.approx(float(np.median(drawn)), rel=1e-5)
    assert statistics["fast_spin_share"] == 0.0
    assert statistics["racket_speed_p90"] >= statistics["racket_speed_median"] > 0.0


def test_the_table_names_runs_resumed_without_their_buffers(
    tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(reproduce, "RESULTS", tmp_path)
    (tmp_path / "Env-v1").mkdir()
    assert reproduce.resume_notes("Env-v1") == []
    (tmp_path / "Env-v1" / "hac_seed0.resumes.txt").write_text(
        "1080000: resumed without replay buffers (a fresh machine)\n20000: resumed without replay buffers\n"
    )
    assert reproduce.resume_notes("Env-v1")[1:] == [
        "Resumed without their replay buffers (the model and RNG states kept, the buffers refilled from empty):",
        "- `hac_seed0` at 20,000 steps; 1,080,000 steps",
    ]
