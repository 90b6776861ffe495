"""The `sb3-hits` command line (train, enjoy, tune, plot) and rl-zoo's own scripts through `python -m sb3_hits.zoo`."""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("rl_zoo3")
pytest.importorskip("optuna")

from sb3_hits.cli import main

ROOT = pathlib.Path(__file__).resolve().parent.parent
# Tiny budgets: few gradient steps on small batches, small buffers.
FAST = ["-params", "gradient_steps:0.05", "batch_size:32", "buffer_size:5000"]
FAST_SAC = ["-params", "train_freq:20", "batch_size:32", "buffer_size:5000"]  # SB3 counts whole gradient steps
ENV = ["--env", "MomentumGate-v1"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> pathlib.Path:
    """Two HiTS runs (seeds 0 and 1) on MomentumGate-v1 with evaluations and checkpoints."""
    logs = tmp_path_factory.mktemp("logs")
    for seed, steps in ((0, 2000), (1, 1000)):
        arguments = ["train", "--algo", "hits", *ENV, "-n", str(steps), "--seed", str(seed), "-f", str(logs)]
        assert main([*arguments, "--eval-freq", "500", "--eval-episodes", "2", "--save-freq", "1000", *FAST]) == 0
    return logs


def test_train_writes_model_evaluations_and_checkpoints(runs: pathlib.Path) -> None:
    run = runs / "hits" / "MomentumGate-v1_1"
    assert (run / "MomentumGate-v1.zip").is_file()
    assert (run / "best_model.zip").is_file()
    assert (run / "rl_model_1000_steps.zip").is_file()
    assert (run / "MomentumGate-v1" / "config.yml").is_file()
    evaluations = np.load(run / "evaluations.npz")
    assert evaluations["timesteps"].tolist() == [500, 1000, 1500, 2000]
    assert evaluations["successes"].shape == (4, 2)


@pytest.mark.parametrize("algo", ["hac", "sac"])
def test_enjoy_names_the_algorithm_a_zip_holds(runs: pathlib.Path, algo: str, capsys: pytest.CaptureFixture) -> None:
    model = runs / "hits" / "MomentumGate-v1_1" / "MomentumGate-v1.zip"
    assert main(["enjoy", "--algo", algo, *ENV, "--model", str(model), "-n", "1"]) == 2
    assert f"holds a hits model, not {algo}: use --algo hits" in capsys.readouterr().err


def test_enjoy_runs_the_saved_model(runs: pathlib.Path, tmp_path: pathlib.Path, capsys: pytest.CaptureFixture) -> None:
    video = tmp_path / "hits.gif"
    arguments = ["enjoy", "--algo", "hits", *ENV, "-f", str(runs), "--exp-id", "1", "-n", "2", "--video", str(video)]
    assert main(arguments) == 0
    output = capsys.readouterr().out
    assert "episode 2: return" in output
    assert "2 episodes: success rate" in output
    assert video.is_file()
    from PIL import Image

    with Image.open(video) as gif:
        assert gif.n_frames > 2
    assert main(["enjoy", "--algo", "hits", *ENV, "-f", str(runs), "--load-checkpoint", "1000", "-n", "1"]) == 0
    assert (
        main(
            [
                "enjoy",
                "--algo",
                "hits",
                *ENV,
                "--model",
                str(runs / "hits" / "MomentumGate-v1_1" / "best_model.zip"),
                "-n",
                "1",
            ]
        )
        == 0
    )


def test_plot_shows_mean_and_std_over_runs(runs: pathlib.Path, tmp_path: pathlib.Path, capsys) -> None:
    output = tmp_path / "curves.png"
    assert main(["plot", *ENV, "--algo", "hits", "-f", str(runs), "-o", str(output)]) == 0
    assert output.is_file() and output.stat().st_size > 1000
    # The two runs share the evaluations up to 1000 steps.
    assert "MomentumGate-v1 hits: 2 runs, 2 evaluations, at 1000 steps" in capsys.readouterr().out


def test_train_sac_and_hac(tmp_path: pathlib.Path) -> None:
    for algo in ("sac", "hac"):
        arguments = ["train", "--algo", algo, *ENV, "-n", "300", "-f", str(tmp_path), "--eval-freq", "-1"]
        assert main([*arguments, "--no-progress", "--verbose", "0", *(FAST_SAC if algo == "sac" else FAST)]) == 0
        assert (tmp_path / algo / "MomentumGate-v1_1" / "MomentumGate-v1.zip").is_file()
        assert main(["enjoy", "--algo", algo, *ENV, "-f", str(tmp_path), "-n", "1"]) == 0


def test_tune_reports_the_best_parameters(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture) -> None:
    arguments = ["tune", "--algo", "hits", *ENV, "-n", "400", "--n-trials", "2", "--n-seeds", "2"]
    arguments += ["--n-evaluations", "2", "--eval-episodes", "2", "-f", str(tmp_path), *FAST]
    assert main(arguments) == 0
    output = capsys.readouterr().out
    assert "2 trials (2 complete)" in output
    assert "Best trial: #" in output
    assert "high_learning_rate:" in output and "delta_t_cost:" in output
    best = tmp_path / "hits" / "best_hits-MomentumGate-v1.yml"
    assert best.is_file()
    import optuna
    import yaml

    entry = yaml.safe_load(best.read_text())["MomentumGate-v1"]
    assert {"learning_rate", "tau", "ent_coef"} <= set(entry["high_kwargs"])
    # The default storage is a SQLite file; a second call only reports on it.
    storage = tmp_path / "hits" / "MomentumGate-v1_optuna.db"
    study = optuna.load_study(study_name="hits-MomentumGate-v1", storage=f"sqlite:///{storage}")
    assert all(len(trial.user_attrs["seeds"]) == 2 for trial in study.trials)
    assert main(["tune", "--algo", "hits", *ENV, "--n-trials", "0", "-f", str(tmp_path)]) == 0
    assert "2 trials (2 complete)" in capsys.readouterr().out


@pytest.mark.slow
def test_rl_zoo_scripts_with_the_algorithms_registered(tmp_path: pathlib.Path) -> None:
    environment = {**os.environ, "PYTHONPATH": str(ROOT)}
    # No --gym-packages: the installed project's gymnasium.envs entry point registers the env.
    train = [sys.executable, "-m", "sb3_hits.zoo", "train", "--algo", "hits", *ENV]
    train += ["--conf-file", str(ROOT / "rl_zoo_hyperparams" / "hits.yml"), "-n", "300", "--eval-freq", "150"]
    train += ["--eval-episodes", "1", "-f", str(tmp_path / "logs"), *FAST]
    result = subprocess.run(train, cwd=tmp_path, env=environment, capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "logs" / "hits" / "MomentumGate-v1_1" / "MomentumGate-v1.zip").is_file()
    assert "Eval num_timesteps=300" in result.stdout
    enjoy = [sys.executable, "-m", "sb3_hits.zoo", "enjoy", "--algo", "hits", *ENV]
    enjoy += ["-f", str(tmp_path / "logs"), "--no-render", "-n", "150"]
    result = subprocess.run(enjoy, cwd=tmp_path, env=environment, capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stderr
    assert "Episode Reward" in result.stdout


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["train", "--algo", "hitz", *ENV], "invalid choice: 'hitz' (choose from 'hits', 'hac', 'sac')"),
        (["train", "--algo", "hits", "--env", "Drawbridge-v2"], "Unknown environment 'Drawbridge-v2' (did you mean"),
        (["train", "--algo", "hits", "--env", "CartPole-v1"], "has no entry for CartPole-v1"),
        (["train", "--algo", "hits", *ENV, "-params", "high.taw:0.1"], "Unknown hyperparameter 'taw' for level high"),
        (["train", "--algo", "hits", *ENV, "-params", "learnin_rate:0.1"], "in the -params overrides (did you mean"),
        (["train", "--algo", "hits", *ENV, "-conf", "missing.yml"], "Hyperparameter file missing.yml not found"),
        (["train", "--algo", "hits", *ENV, "-params", "tau"], "Expected key:value, got 'tau'"),
        (
            ["train", "--algo", "hits", *ENV, "-n", "100", "-params", "subgoal_budget:abc"],
            "HiTS: subgoal_budget must be an int or None, got 'abc' (str)",
        ),
        (["enjoy", "--algo", "hits", *ENV, "-f", "nowhere"], "No saved hits model for MomentumGate-v1 under nowhere"),
        (
            ["tune", "--algo", "hits", *ENV, "--n-trials", "0", "--storage", "absent.log"],
            "No Optuna storage at absent.log",
        ),
        (["tune", "--algo", "hits", *ENV, "--storage", "no/such/dir/s.db"], "The folder no/such/dir of the Optuna"),
        (["tune", "--algo", "hits", *ENV, "-n", "100", "--objective-range", "500", "900"], "No evaluation falls"),
        (["plot", *ENV, "-f", "nowhere"], "No evaluations.npz found for MomentumGate-v1"),
    ],
)
def test_errors_name_the_problem(
    arguments: list[str], message: str, tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    monkeypatch.chdir(tmp_path)
    try:
        status = main(arguments)
    except SystemExit as exit_:  # argparse
        status = exit_.code
    assert status == 2
    assert message in capsys.readouterr().err


def test_bad_yaml_key_in_a_file(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture) -> None:
    conf = tmp_path / "mine.yml"
    conf.write_text("MomentumGate-v1:\n  n_timesteps: 100\n  policy: MultiInputPolicy\n  subgoal_budgett: 3\n")
    assert main(["train", "--algo", "hits", *ENV, "-conf", str(conf), "-f", str(tmp_path)]) == 2
    error = capsys.readouterr().err
    assert f"Unknown hyperparameter 'subgoal_budgett' for hits in {conf} (did you mean 'subgoal_budget'?)" in error


def test_python_m_sb3_hits_is_the_same_command() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "sb3_hits", "--help"],
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 0
    assert "{train,enjoy,tune,plot,check-env,diagnose}" in result.stdout


def test_default_hyperparameter_files_are_the_checkout_top_level_folder() -> None:
    # A source checkout reads rl_zoo_hyperparams/ at the top; tests/test_packaging.py checks the wheel's copy.
    from sb3_hits.cli import HYPERPARAMS_DIR

    assert HYPERPARAMS_DIR == ROOT / "rl_zoo_hyperparams"
    assert sorted(path.name for path in HYPERPARAMS_DIR.glob("*.yml")) == ["hac.yml", "hits.yml", "sac.yml"]
