"""rl-zoo integration: hyperparameter files, per-level keys, samplers, storages, budget-aware evaluation."""

from __future__ import annotations

import argparse
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("rl_zoo3")
optuna = pytest.importorskip("optuna")

import sb3_hits_envs  # noqa: E402
from sb3_hits import HAC, HiTS  # noqa: E402
from sb3_hits.cli import HYPERPARAMS_DIR  # noqa: E402
from sb3_hits.common import DEFAULT_LEVEL_KWARGS  # noqa: E402
from sb3_hits.zoo import HierarchyExperimentManager, ZooError, prepare_hyperparams  # noqa: E402
from sb3_hits.zoo.evaluation import default_metric, evaluate_model, failure_return  # noqa: E402
from sb3_hits.zoo.hyperparams import cap_buffer_sizes, read_entries, read_entry  # noqa: E402
from sb3_hits.zoo.samplers import convert_level_params, sample_hac_params, sample_hits_params  # noqa: E402
from sb3_hits.zoo.storage import open_storage  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parent.parent
HYPERPARAMS = HYPERPARAMS_DIR
ALGOS = ("hits", "hac", "sac")


def make_manager(algo: str, env_id: str, folder: pathlib.Path, **kwargs) -> HierarchyExperimentManager:
    """An rl-zoo experiment manager as `sb3-hits train` builds it (no evaluation, small buffers)."""
    defaults = dict(
        config=str(HYPERPARAMS / f"{algo}.yml"),
        eval_freq=-1,
        verbose=0,
        seed=0,
        log_interval=-1,
        hyperparams={"buffer_size": 1000},
    )
    defaults.update(kwargs)
    return HierarchyExperimentManager(argparse.Namespace(env_kwargs=None), algo, env_id, str(folder), **defaults)


@pytest.mark.parametrize("algo", ALGOS)
def test_every_env_has_an_entry(algo: str) -> None:
    entries = read_entries(HYPERPARAMS / f"{algo}.yml")
    assert set(sb3_hits_envs.ENV_IDS) <= set(entries)
    assert "MomentumGate-v1" in entries
    for entry in entries.values():
        assert entry["policy"] == "MultiInputPolicy"
        assert int(entry["n_timesteps"]) > 0


@pytest.mark.parametrize("env_id", sb3_hits_envs.ENV_IDS)
@pytest.mark.parametrize("algo", ALGOS)
def test_entry_builds_a_model(algo: str, env_id: str, tmp_path: pathlib.Path) -> None:
    if env_id == "BallInCup-v1":
        pytest.importorskip("dm_control")
    if env_id in ("PlatformsBox2D-v1", "Tennis2DBox2D-v1"):
        pytest.importorskip("Box2D")
    manager = make_manager(algo, env_id, tmp_path)
    model, saved = manager.setup_experiment()
    try:
        expected = {"hits": HiTS, "hac": HAC}.get(algo)
        if expected is not None:
            assert isinstance(model, expected)
        else:
            from stable_baselines3 import HerReplayBuffer

            assert isinstance(model.replay_buffer, HerReplayBuffer)
        entry = read_entry(HYPERPARAMS / f"{algo}.yml", env_id)
        if algo == "hits":
            # The per-level values of the file reach the learners.
            assert model.high.gamma == entry["high_kwargs"]["gamma"]
            assert model.low.tau == pytest.approx(entry["learner_kwargs"].get("tau", DEFAULT_LEVEL_KWARGS["tau"]))
            assert model.subgoal_budget == entry["subgoal_budget"]
            assert model.delta_t_cost == pytest.approx(entry.get("delta_t_cost", 0.0))
        assert "n_timesteps" in saved
    finally:
        model.env.close()


def test_paper_values_reach_the_levels(tmp_path: pathlib.Path) -> None:
    model, _ = make_manager("hits", "Tennis2D-v1", tmp_path).setup_experiment()
    assert model.low.target_entropy == pytest.approx(-3.0)
    assert model.high.target_entropy == pytest.approx(-9.7)
    assert model.low.batch_size == 1024
    assert model.hierarchy_levels[0].gradient_steps == pytest.approx(0.07)
    assert model.high.policy.actor.latent_pi[0].out_features == 64
    model, _ = make_manager("hits", "PendulumHAC-v1", tmp_path).setup_experiment()
    assert model.high.gamma == pytest.approx(0.99)
    assert model.high.ent_coef_tensor.item() == pytest.approx(2.525)


def test_level_keys_are_folded_into_the_levels() -> None:
    entry = {"policy": "MultiInputPolicy", "high_kwargs": {"gamma": 0.97}, "learning_rate": 1e-3, "high.tau": 0.02}
    prepared = prepare_hyperparams("hits", entry)
    assert prepared["low_kwargs"] == {"learning_rate": 1e-3}
    assert prepared["high_kwargs"] == {"gamma": 0.97, "learning_rate": 1e-3, "tau": 0.02}
    assert "learning_rate" not in prepared
    # HiTS's own arguments stay where they are, although SAC has them too.
    assert prepare_hyperparams("hits", {"train_freq": 10})["train_freq"] == 10
    hac = prepare_hyperparams("hac", {"n_levels": 3, "level_1.ent_coef": 0.5, "high.gamma": 0.9, "tau": 0.01})
    assert hac["level_kwargs"] == [{"tau": 0.01}, {"ent_coef": 0.5, "tau": 0.01}, {"gamma": 0.9, "tau": 0.01}]
    assert prepare_hyperparams("hits", {"high.policy_kwargs": "dict(net_arch=[8])"})["high_kwargs"] == {
        "policy_kwargs": {"net_arch": [8]}
    }
    # The default learner's own arguments are level keys too.
    assert prepare_hyperparams("hits", {"high.squashed_critic_loss": "mse"})["high_kwargs"] == {
        "squashed_critic_loss": "mse"
    }


def test_learner_class_names_resolve(tmp_path: pathlib.Path) -> None:
    from sb3_contrib import TQC

    manager = make_manager("hits", "MomentumGate-v1", tmp_path, hyperparams={"high_class": "tqc", "buffer_size": 100})
    model, saved = manager.setup_experiment()
    assert isinstance(model.high, TQC)
    assert saved["high_class"] == "tqc"  # the saved config stays plain yaml


@pytest.mark.parametrize(
    ("entry", "message"),
    [
        (
            {"subgoal_budgett": 3},
            "Unknown hyperparameter 'subgoal_budgett' for hits in test (did you mean 'subgoal_budget'?)",
        ),
        ({"learnin_rate": 3}, "did you mean 'learning_rate'?"),
        (
            {"high_kwargs": {"taw": 0.1}},
            "Unknown hyperparameter 'taw' for level high (FastSAC) of hits in test (did you mean 'tau'?)",
        ),
        ({"mid.tau": 0.1}, "Unknown level 'mid' in 'mid.tau'"),
        ({"seed": 1}, "'seed' in test: it is set on the command line (--seed)."),
        ({"learner_kwargs": {"gama": 0.9}}, "learner_kwargs of hits in test (did you mean 'gamma'?)"),
    ],
)
def test_bad_keys_are_named(entry: dict, message: str) -> None:
    with pytest.raises(ZooError) as error:
        prepare_hyperparams("hits", {"policy": "MultiInputPolicy", **entry}, source="test")
    assert message in str(error.value)


def test_bad_files_are_named(tmp_path: pathlib.Path) -> None:
    with pytest.raises(ZooError, match="does not exist"):
        read_entries(tmp_path / "missing.yml")
    broken = tmp_path / "broken.yml"
    broken.write_text("Drawbridge-v1: [unclosed\n")
    with pytest.raises(ZooError, match="not valid yaml"):
        read_entries(broken)
    with pytest.raises(ZooError, match="has no entry for Drawbridg-v1 \\(did you mean 'Drawbridge-v1'\\?\\)"):
        read_entry(HYPERPARAMS / "hits.yml", "Drawbridg-v1")
    with pytest.raises(ZooError, match="level_kwargs has 3 entries"):
        prepare_hyperparams("hac", {"level_kwargs": [{}, {}, {}]})
    with pytest.raises(ZooError, match="Unknown learner class 'sack'"):
        prepare_hyperparams("hits", {"high_class": "sack"})


def test_buffers_are_capped_for_tuning() -> None:
    capped = cap_buffer_sizes("hits", prepare_hyperparams("hits", {"learner_kwargs": {"buffer_size": 10**6}}), 500)
    assert capped["low_kwargs"]["buffer_size"] == capped["high_kwargs"]["buffer_size"] == 500
    assert cap_buffer_sizes("sac", {}, 300)["buffer_size"] == 300


def test_samplers_cover_both_levels_and_convert_back() -> None:
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    for _ in range(6):
        trial = study.ask()
        sampled = sample_hits_params(trial, 1, 1, {"level_action_dims": [1, 3], "tune_budget": (2, 6)})
        assert {"low.learning_rate", "high.learning_rate", "low.tau", "high.tau", "delta_t_cost"} <= set(sampled)
        assert 2 <= sampled["subgoal_budget"] <= 6
        for level, dim in (("low", 1), ("high", 3)):
            if trial.params[f"{level}_ent_mode"] == "auto":
                assert sampled[f"{level}.ent_coef"] == "auto"
                assert -3.0 * dim <= sampled[f"{level}.target_entropy"] <= 0.0
            else:
                assert 1e-4 <= sampled[f"{level}.ent_coef"] <= 10.0
        assert convert_level_params(trial.params) == sampled
        study.tell(trial, 0.0)
    sampled = sample_hac_params(study.ask(), 2, 1, {"n_levels": 3})
    assert {"low.tau", "level_1.tau", "high.tau"} <= set(sampled)
    assert "delta_t_cost" not in sampled


def test_hits_sampler_tunes_the_subgoal_cost_of_the_return_form() -> None:
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    trial = study.ask()
    sampled = sample_hits_params(trial, 1, 1, {"level_action_dims": [1, 3], "high_reward": "return"})
    assert "delta_t_cost" not in sampled
    assert sampled["subgoal_cost"] == trial.params["subgoal_cost"]
    assert 1e-2 <= sampled["subgoal_cost"] <= 10.0
    assert convert_level_params(trial.params) == sampled


def test_the_tuner_tells_the_sampler_the_entrys_reward_form(tmp_path: pathlib.Path) -> None:
    pytest.importorskip("dm_control")
    for env_id, reward_form in (("BallInCup-v1", "return"), ("MomentumGate-v1", "goal")):
        manager = make_manager("hits", env_id, tmp_path)
        model, _ = manager.setup_experiment()
        model.env.close()
        assert manager.sampler_args()["high_reward"] == reward_form


def test_metric_and_failure_return_per_env() -> None:
    assert default_metric("Drawbridge-v1") == default_metric("BallInCup-v1") == "return"
    assert default_metric("Platforms-v1") == "success"
    assert failure_return("Drawbridge-v1") == -1000.0
    assert failure_return("MomentumGate-v1") is None


def test_evaluation_ends_episodes_at_the_budget() -> None:
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    model = HiTS("MultiInputPolicy", "MomentumGate-v1", subgoal_budget=2, delta_t_max=10.0, seed=0)
    env = DummyVecEnv([lambda: gym.make("MomentumGate-v1")] * 2)
    result = evaluate_model(model, env, n_eval_episodes=3)
    assert len(result["lengths"]) == 3
    assert max(result["lengths"]) <= 20  # two timed subgoals of at most 10 steps
    assert result["success_rate"] == 0.0
    assert evaluate_model(model, env, 2, failure_return=-100.0)["returns"] == [-100.0, -100.0]


def test_storages(tmp_path: pathlib.Path) -> None:
    from optuna.storages import JournalStorage, RDBStorage

    assert isinstance(open_storage(str(tmp_path / "study.db")), RDBStorage)
    assert isinstance(open_storage(f"sqlite:///{tmp_path / 'other.db'}"), RDBStorage)
    assert isinstance(open_storage(str(tmp_path / "study.log")), JournalStorage)
    with pytest.raises(ZooError, match=r"folder .* does not exist"):
        open_storage(str(tmp_path / "missing" / "study.db"))
    with pytest.raises(ZooError, match="No Optuna storage at"):
        open_storage(str(tmp_path / "absent.log"), must_exist=True)
    with pytest.raises(ZooError, match="Cannot tell the kind of storage"):
        open_storage(str(tmp_path / "study.txt"))
    with pytest.raises(ZooError, match="Cannot open the Optuna storage 'nosuchdb://"):
        open_storage("nosuchdb://user@localhost/db")


def test_a_trial_whose_worker_died_is_failed_and_its_parameters_run_again(tmp_path: pathlib.Path) -> None:
    import time

    import optuna
    from optuna.distributions import FloatDistribution
    from optuna.storages import RetryHeartbeatStaleTrialCallback
    from optuna.trial import TrialState

    storage = open_storage(str(tmp_path / "study.db"), stale_trial_seconds=1)
    study = optuna.create_study(storage=storage, study_name="resumed", direction="maximize")
    # A worker started a trial, wrote one heartbeat and was killed.
    dead = study.ask({"learning_rate": FloatDistribution(1e-4, 1e-2, log=True)})
    storage.record_heartbeat(dead._trial_id)
    time.sleep(2.5)  # the storage keeps heartbeats to the second
    # The same command run again: its first trial fails the dead one and runs its parameters.
    seen: list[float] = []
    study.optimize(lambda trial: seen.append(trial.suggest_float("learning_rate", 1e-4, 1e-2, log=True)) or 1.0, 1)
    states = [trial.state for trial in study.trials]
    assert states == [TrialState.FAIL, TrialState.COMPLETE]
    assert seen == [dead.params["learning_rate"]]
    assert RetryHeartbeatStaleTrialCallback.retried_trial_number(study.trials[1]) == dead.number


@pytest.mark.slow
def test_two_tune_workers_share_one_study(tmp_path: pathlib.Path) -> None:
    journal = tmp_path / "study.log"
    command = [
        sys.executable,
        "-m",
        "sb3_hits",
        "tune",
        "--algo",
        "hits",
        "--env",
        "MomentumGate-v1",
        "-n",
        "200",
        "--n-trials",
        "2",
        "--n-seeds",
        "1",
        "--n-evaluations",
        "1",
        "--eval-episodes",
        "1",
        "--storage",
        str(journal),
        "--study-name",
        "shared",
        "-f",
        str(tmp_path / "logs"),
        "--no-progress",
        "-params",
        "gradient_steps:0.02",
        "batch_size:16",
        "buffer_size:200",
    ]
    environment = {**os.environ, "PYTHONPATH": str(ROOT)}
    workers = [
        subprocess.Popen(command, cwd=tmp_path, env=environment, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        for _ in range(2)
    ]
    outputs = [worker.communicate(timeout=240)[0].decode() for worker in workers]
    for worker, output in zip(workers, outputs):
        assert worker.returncode == 0, output
        assert "Best trial" in output
    study = optuna.load_study(study_name="shared", storage=open_storage(str(journal)))
    trials = study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    assert len(trials) == 4
    assert len({trial.user_attrs["worker"] for trial in trials}) == 2
    assert np.isfinite(study.best_value)
