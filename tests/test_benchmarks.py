"""Helpers of the benchmark scripts: hyperparameter overrides, the budget sweep's run names, Fig. S3 timing."""

from __future__ import annotations

import argparse
import json
import pathlib
import shlex
import sys
from typing import Any

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent / "benchmarks"))

import budget_sweep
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
    record_path = csv_path.with_suffix(".json")
    record = json.loads(record_path.read_text())
    assert record["defaults_version"] == reproduce.DEFAULTS_VERSION and record["learner"] == "FastSAC"
    # A run recorded before records held the version gets it from its saved model when it resumes.
    del record["defaults_version"]
    record_path.write_text(json.dumps(record))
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
    resumed = json.loads(record_path.read_text())
    assert resumed["steps"] == 450 and resumed["defaults_version"] == reproduce.DEFAULTS_VERSION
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
            starts = [level.learning_starts for level in model.hierarchy_levels]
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
    assert [level.learning_starts for level in model.hierarchy_levels] == [150, 150]
    assert [level.uniform_warmup for level in model.hierarchy_levels] == [True, True]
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


def test_overview_draws_runs_on_the_current_defaults_else_the_earlier_ones_the_status_table_reported() -> None:
    rows = [{"steps": 1000.0, "success_rate": 0.0}]
    history_names = ["hits", "hits-released", "hits-copies", "hits-ent2", "hac", "hac-sb3sac", "sac-x"]
    history = {name: {seed: rows for seed in range(len(name))} for name in history_names}  # seeds: name's length
    # Platforms without current runs: the released code's testing and the stored copies for HiTS, untagged HAC.
    drawn = reproduce.overview_runs("Platforms-v1", {}, history, set())
    assert [(name, algo, len(seeds), on_current) for name, algo, seeds, on_current in drawn] == [
        ("hits-released", "hits", 13, False),
        ("hits-copies", "hits", 11, False),
        ("hac", "hac", 3, False),
    ]
    # Current runs on the file's settings replace an algorithm's earlier ones, every learner; flagged ones do not.
    current = {"hits-v2": {0: rows}, "hits-v2-jax": {0: rows, 1: rows}, "hits-transition": {0: rows}}
    drawn = reproduce.overview_runs("Drawbridge-v1", current, history, {"hits-transition"})
    assert [(name, on_current) for name, _, _, on_current in drawn] == [
        ("hits-v2", True),
        ("hits-v2-jax", True),
        ("hac", False),
    ]
    assert reproduce.overview_runs("Tennis2D-v1", {}, {"hits": history["hits"]}, set()) == []


def test_overview_has_a_panel_for_each_of_the_papers_seven_envs(
    tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(reproduce, "RESULTS", tmp_path)
    assert reproduce.OVERVIEW_ENVS == (
        "Platforms-v1", "Drawbridge-v1", "Tennis2D-v1", "PendulumHAC-v1", "UR5Reacher-v1", "AntFourRooms-v1",
        "BallInCup-v1",
    )  # fmt: skip
    assert set(reproduce.OVERVIEW_ENVS) <= set(reproduce.PAPER)
    assert reproduce.PAPER["BallInCup-v1"] == (3e5, {"hits": 960, "hac": 910, "sac": 970})
    reproduce.overview()  # no runs at all: every panel says so
    assert (tmp_path / "overview.png").stat().st_size > 0


def test_shades_of_an_algorithms_colour() -> None:
    assert reproduce.shade("#ff0000", 0) == (1.0, 0.0, 0.0)
    assert reproduce.shade("#ff0000", 1) == pytest.approx((0.6, 0.0, 0.0))
    assert reproduce.shade("#ff0000", 2) == pytest.approx((1.0, 0.45, 0.45))
    assert reproduce.shade("#ff0000", 3) == (1.0, 0.0, 0.0)


@pytest.fixture
def results_folder(tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch) -> pathlib.Path:
    """An empty results folder for MomentumGate-v1, where ``reproduce`` reads and writes runs."""
    monkeypatch.setattr(reproduce, "RESULTS", tmp_path)
    folder = tmp_path / "MomentumGate-v1"
    folder.mkdir()
    return folder


def write_run(folder: pathlib.Path, run: str, record: dict[str, Any], successes: list[float]) -> None:
    """A run's CSV (evaluations at 1000, 2000, ... steps, 60 s per 1000) and JSON record."""
    rows = "".join(f"{1000 * (k + 1)},{value},-1.0,{60.0 * (k + 1)}\n" for k, value in enumerate(successes))
    (folder / f"{run}.csv").write_text("steps,success_rate,mean_return,wall_seconds\n" + rows)
    (folder / f"{run}.json").write_text(json.dumps(record))


def test_the_table_puts_runs_on_earlier_defaults_in_a_history_section_naming_learner_settings_and_command(
    results_folder: pathlib.Path,
) -> None:
    folder = results_folder
    settings = reproduce.load_settings("hits", "MomentumGate-v1")
    base = {"algo": "hits", "env": "MomentumGate-v1", "steps": 2000, "eval_every": 1000, "eval_episodes": 1}
    for seed in (0, 1):
        record = {**base, "seed": seed, "learner": "jax", "tag": "v2-jax", "overrides": [], "settings": settings}
        record |= {"defaults_version": reproduce.DEFAULTS_VERSION, "command": reproduce.command_of(record)}
        write_run(folder, f"hits-v2-jax_seed{seed}", record, [0.0, 1.0 - seed])
    # Recorded before versions (and learners) were: SB3's SAC on the defaults of its time, with a flag.
    old = {**base, "seed": 0, "tag": "wide", "overrides": ["learner_kwargs.tau=0.1"]}
    write_run(folder, "hits-wide_seed0", {**old, "command": reproduce.command_of({**old, "learner": "SAC"})}, [0.5])
    # On the current defaults, but the file's entry has changed since.
    changed = {**base, "seed": 0, "learner": "FastSAC", "tag": "", "overrides": []}
    changed["defaults_version"] = reproduce.DEFAULTS_VERSION
    changed |= {"settings": {**settings, "subgoal_budget": 3}, "command": reproduce.command_of(changed)}
    write_run(folder, "hits_seed0", changed, [1.0])
    current, history = reproduce.split_by_defaults("MomentumGate-v1", reproduce.read_runs("MomentumGate-v1"))
    assert sorted(current) == ["hits", "hits-v2-jax"] and sorted(history) == ["hits-wide"]
    reproduce.report("MomentumGate-v1")
    table = (folder / "table.md").read_text()
    main_part, history_part = table.split("## History (earlier defaults)")
    assert f"## On the current defaults (version {reproduce.DEFAULTS_VERSION})" in main_part
    command = (
        "python benchmarks/reproduce.py run --algo hits --env MomentumGate-v1 --seeds 0 1 --steps 2000 "
        "--eval-every 1000 --eval-episodes 1 --learner jax --tag v2-jax"
    )
    # Seeds at 2,000 steps: 1.0 and 0.0; each seed's last evaluations 0.5 and 0.0; 60 s per 1000 steps: 100 min per 1e5.
    assert (
        "| hits-v2-jax | JaxSAC (JAX) | defaults | 2 | 2,000, 2,000 | 2,000, – | 0.500 ± 0.500 at 2,000 "
        f"| 0.500, 0.000 | – | 100.0, 100.0 min | – | `{command}` |"
    ) in main_part
    assert "| hits | FastSAC (torch) | defaults (the yml entry has changed since) | 1 |" in main_part
    assert (
        "| hits-wide | SB3 SAC (torch) | --set learner_kwargs.tau=0.1 | 1 | 1,000 | 1,000 | 0.500 ± 0.000 at 1,000 "
    ) in history_part
    assert "hits-wide" not in main_part and "hits-v2-jax" not in history_part


def test_learner_comparison_groups_runs_by_recorded_learner_over_their_shared_steps(
    results_folder: pathlib.Path,
) -> None:
    folder = results_folder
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
        low_kwargs=dict(hindsight_sampling="pair", fractional_time_left=True),
        high_kwargs=dict(hindsight_sampling="transition"),
    )
    pairs_and_fractions = {"hindsight_sampling": "pair", "fractional_time_left": True}
    both_off = {"hindsight_sampling": "transition", "fractional_time_left": False}
    assert reproduce.hindsight_sampling(hits) == [pairs_and_fractions, both_off]
    # Records from before the options (and buffers lost on a fresh machine): those runs sampled as SB3 does.
    reproduce.set_hindsight_sampling(hits, None)
    assert reproduce.hindsight_sampling(hits) == [both_off, both_off]
    reproduce.set_hindsight_sampling(hits, [pairs_and_fractions, both_off])
    assert reproduce.hindsight_sampling(hits) == [pairs_and_fractions, both_off]
    copies = {**both_off, "hindsight_sampling": "copies"}
    # Records of the boolean options' time name the same draws.
    earlier_copies = {"future_pairs": False, "fractional_time_left": False, "stored_copies": True}
    earlier_pairs = {"future_pairs": True, "fractional_time_left": True}
    reproduce.set_hindsight_sampling(hits, [earlier_pairs, earlier_copies])
    assert reproduce.hindsight_sampling(hits) == [pairs_and_fractions, copies] and hits.high.replay_buffer.stored_copies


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


def test_recorded_env_kwargs_are_read_from_the_run_record(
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


def test_a_run_whose_settings_fix_the_later_defaults_changes_stays_with_the_current_runs(
    tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import run_records

    monkeypatch.setattr(reproduce, "RESULTS", tmp_path)
    for module in (reproduce, run_records):
        monkeypatch.setattr(module, "DEFAULTS_VERSION", 3)
    folder = tmp_path / "MomentumGate-v1"
    folder.mkdir()
    # The entry sets the gradient steps and the budget (none), which version 3 changed.
    settings = reproduce.load_settings("hits", "MomentumGate-v1")
    record = {"algo": "hits", "env": "MomentumGate-v1", "seed": 0, "steps": 1000, "eval_every": 1000}
    record |= {"eval_episodes": 1, "learner": "jax", "tag": "v2-jax", "overrides": [], "settings": settings}
    record |= {"defaults_version": 2, "command": reproduce.command_of(record)}
    write_run(folder, "hits-v2-jax_seed0", record, [1.0])
    without_budget = {key: value for key, value in settings.items() if key != "subgoal_budget"}
    write_run(folder, "hits-old_seed0", {**record, "tag": "old", "settings": without_budget}, [0.0])
    current, history = reproduce.split_by_defaults("MomentumGate-v1", reproduce.read_runs("MomentumGate-v1"))
    assert list(current) == ["hits-v2-jax"] and list(history) == ["hits-old"]
    _, labels, _ = reproduce.run_labels("MomentumGate-v1", "hits-v2-jax", current["hits-v2-jax"])
    assert labels == "defaults (made on defaults version 2; its settings fix the changes since)"


def test_the_overview_draws_runs_whose_settings_are_the_entry_of_today() -> None:
    entry = reproduce.load_settings("hits", "Drawbridge-v1", None)
    by_flags = {"algo": "hits", "env": "Drawbridge-v1", "settings": entry, "overrides": ["subgoal_budget=null"]}
    assert reproduce.on_entry_settings(by_flags)
    assert not reproduce.on_entry_settings({**by_flags, "settings": {**entry, "subgoal_budget": 5}})
    assert not reproduce.on_entry_settings({**by_flags, "env_kwargs": {"bridge_opens_at": 400}})
    # Records from before settings were recorded count when they name no flags.
    assert reproduce.on_entry_settings({"algo": "hits", "env": "Drawbridge-v1"})
    assert not reproduce.on_entry_settings({"algo": "hits", "env": "Drawbridge-v1", "overrides": ["tau=0.1"]})
    # Tables say so of a run whose flags set today's entry, and not of one on the entry without flags.
    assert reproduce.entry_note(by_flags) == " (today's entry)"
    assert reproduce.entry_note({**by_flags, "overrides": []}) == ""
    assert reproduce.entry_note({**by_flags, "settings": {**entry, "subgoal_budget": 5}}) == ""


def test_a_table_row_takes_its_mean_over_the_finished_seeds_while_another_trains(
    results_folder: pathlib.Path,
) -> None:
    folder = results_folder
    record = {"algo": "hits", "env": "MomentumGate-v1", "steps": 3000, "eval_every": 1000, "eval_episodes": 1}
    write_run(folder, "hits-t_seed0", {**record, "seed": 0}, [0.0, 1.0, 1.0])
    write_run(folder, "hits-t_seed1", {**record, "seed": 1}, [0.0, 0.0, 0.5])
    write_run(folder, "hits-t_seed2", {**record, "seed": 2}, [0.0])  # still training
    seeds = reproduce.read_runs("MomentumGate-v1")["hits-t"]
    assert sorted(reproduce.finished_seeds("MomentumGate-v1", "hits-t", seeds)) == [0, 1]
    finished, steps, mean, std = reproduce.finished_mean_curve("MomentumGate-v1", "hits-t", seeds, "success_rate")
    assert sorted(finished) == [0, 1] and steps.tolist() == [1000, 2000, 3000]
    assert mean.tolist() == [0.0, 0.5, 0.75] and std.tolist() == [0.0, 0.5, 0.25]
    row = reproduce.table_row("MomentumGate-v1", "hits-t", seeds, "success_rate", compare_entry=False)
    # Seeds 0 and 1 at 3000 steps: (1.0 + 0.5) / 2 ± 0.25; seed 2's single evaluation stays in its own columns.
    assert "| 0.750 ± 0.250 at 3,000 (2 finished seeds) |" in row
    assert "| 3,000, 3,000, 1,000 |" in row
    # Before any seed has finished, the mean is over all of them at their last common evaluation.
    early = {seed: rows[:1] for seed, rows in seeds.items()}
    assert "| 0.000 ± 0.000 at 1,000 |" in reproduce.table_row("MomentumGate-v1", "hits-t", early, "success_rate")
