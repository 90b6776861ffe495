"""How the results tables read a reproduction run's record: defaults version, learner, settings, command."""

from __future__ import annotations

import json
import pathlib
import sys
import zipfile

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent / "benchmarks"))

import run_records


def saved_model(path: pathlib.Path, data: dict[str, object]) -> pathlib.Path:
    """A zip holding an SB3-style ``data`` entry."""
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("data", json.dumps(data))
    return path


def test_the_recorded_version_comes_first_then_the_saved_models(tmp_path: pathlib.Path) -> None:
    versioned = saved_model(tmp_path / "v2.zip", {"defaults_version": 2, "num_timesteps": 10})
    unversioned = saved_model(tmp_path / "none.zip", {"num_timesteps": 10})
    assert run_records.defaults_version_of({"defaults_version": 3}, versioned) == 3
    assert run_records.defaults_version_of({"algo": "hits"}, versioned) == 2
    assert run_records.defaults_version_of({"algo": "hits"}, unversioned) == 1
    assert run_records.defaults_version_of({"algo": "hits"}, tmp_path / "missing.zip") == 1
    assert run_records.defaults_version_of({"algo": "hits"}) == 1
    assert run_records.saved_defaults_version(unversioned) is None


def test_sac_her_records_before_versions_are_read_from_their_hindsight_draw() -> None:
    copies = {"algo": "sac", "hindsight_sampling": [{"hindsight_sampling": "copies"}]}
    assert run_records.defaults_version_of(copies) == 2
    assert run_records.defaults_version_of({**copies, "hindsight_sampling": [{"hindsight_sampling": "pair"}]}) == 1
    assert run_records.defaults_version_of({"algo": "sac"}) == 1


def test_current_means_at_least_the_current_version() -> None:
    current = run_records.DEFAULTS_VERSION
    assert run_records.is_current(current) and run_records.is_current(current + 1)
    assert not run_records.is_current(current - 1)


def test_learner_labels() -> None:
    assert run_records.learner_label({"learner": "jax"}) == "JaxSAC (JAX)"
    assert run_records.learner_label({"learner": "FastSAC"}) == "FastSAC (torch)"
    assert run_records.learner_label({}) == "SB3 SAC (torch)"  # recorded before FastSAC existed


def test_settings_are_defaults_or_the_exact_flags() -> None:
    assert run_records.settings_label({"overrides": [], "env_kwargs": {}}) == "defaults"
    record = {
        "overrides": ["high_kwargs.ent_coef=0.3", "learner_kwargs.policy_kwargs={net_arch: [8]}"],
        "env_kwargs": {"original_platform1_velocity": True},
        "hyperparams": "my.yml",
    }
    assert run_records.settings_label(record) == (
        "--set high_kwargs.ent_coef=0.3 --set 'learner_kwargs.policy_kwargs={net_arch: [8]}' "
        "--env-kwarg original_platform1_velocity=true --hyperparams my.yml"
    )


def test_settings_say_when_the_entry_changed_since_the_run_started() -> None:
    settings = {"subgoal_budget": 5, "learner_kwargs": {"policy_kwargs": {"net_arch": [32, 32]}}}
    # SB3 wrote use_sde into the policy_kwargs of records made before they were copied: not a change.
    recorded = {"subgoal_budget": 5, "learner_kwargs": {"policy_kwargs": {"net_arch": [32, 32], "use_sde": False}}}
    assert run_records.settings_label({"settings": recorded}, settings) == "defaults"
    assert run_records.settings_label({"settings": {**recorded, "subgoal_budget": 6}}, settings) == (
        "defaults (the yml entry has changed since)"
    )
    # Records without settings, and entries that cannot be built today, are not compared.
    assert run_records.settings_label({}, settings) == "defaults"
    assert run_records.settings_label({"settings": recorded}, None) == "defaults"


def test_seeds_commands_merge_where_only_the_seed_differs() -> None:
    command = "python benchmarks/reproduce.py run --algo hits --env E --seeds {} --steps {}"
    commands = {2: command.format(2, 500), 0: command.format(0, 500), 1: command.format(1, 800)}
    assert run_records.merged_command(commands) == f"{command.format('0 2', 500)}; {command.format(1, 800)}"
    assert run_records.merged_command({0: command.format(0, 500)}) == command.format(0, 500)


def test_runs_on_an_earlier_version_count_as_current_where_their_settings_fix_the_changes_since(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(run_records, "DEFAULTS_VERSION", 3)
    paper_entry = {"subgoal_budget": 22, "learner_kwargs": {"gradient_steps": 0.07}}
    assert run_records.is_current(3, "hits", {}) and run_records.is_current(4, "hac")
    # Version 3 changed HiTS's gradient steps and budget: an entry that sets both runs as it did on version 2.
    assert run_records.is_current(2, "hits", paper_entry)
    assert run_records.is_current(2, "hits", {"subgoal_budget": None, "learner_kwargs": {"gradient_steps": 0.5}})
    assert run_records.is_current(2, "hits", {"subgoal_budget": 5, "low_kwargs": {"gradient_steps": 1.0},
                                              "high_kwargs": {"gradient_steps": 0.5}})  # fmt: skip
    assert not run_records.is_current(2, "hits", {"subgoal_budget": 5, "low_kwargs": {"gradient_steps": 1.0}})
    assert not run_records.is_current(2, "hits", {"learner_kwargs": {"gradient_steps": 0.07}})
    assert run_records.is_current(2, "hac", {}) and run_records.is_current(2, "sac", {})
    # Version 2 drew HiTS's higher-level batches as stored copies: only a run that asked for them fixes it. HAC's
    # and SAC+HER's version 2 changes are fixed by nothing; a record without settings counts by its version alone.
    assert not run_records.is_current(1, "hits", paper_entry)
    for copies in ({"hindsight_sampling": "copies"}, {"stored_copies": True}):
        assert run_records.is_current(1, "hits", {**paper_entry, "high_kwargs": copies})
    assert not run_records.is_current(1, "hits", {**paper_entry, "high_kwargs": {"hindsight_sampling": "pair"}})
    assert not run_records.is_current(1, "hac", {"high_kwargs": {"hindsight_sampling": "copies"}})
    assert not run_records.is_current(1, "sac", {})
    assert not run_records.is_current(2, "hits", None)
    record = {"algo": "hits", "defaults_version": 2, "settings": paper_entry}
    assert run_records.on_current_defaults(record)
    assert not run_records.on_current_defaults({**record, "settings": {}})
