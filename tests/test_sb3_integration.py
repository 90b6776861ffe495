"""HiTS and HAC as SB3 algorithms: what SB3's callbacks and helpers read from a model."""

import pytest
from dynamic_goal_env import make_gate_env
from stable_baselines3.common.callbacks import BaseCallback, StopTrainingOnMaxEpisodes
from stable_baselines3.common.type_aliases import TrainFreq, TrainFrequencyUnit

from sb3_hits import HAC, HiTS

SMALL = dict(buffer_size=2000, batch_size=16, policy_kwargs=dict(net_arch=[8]))


def make_model(algo):
    if algo is HiTS:
        return HiTS("MultiInputPolicy", make_gate_env(), subgoal_budget=2, seed=0, learner_kwargs=SMALL)
    return HAC("MultiInputPolicy", make_gate_env(), subgoal_budget=2, seed=0, learner_kwargs=SMALL)


class StepRecorder(BaseCallback):
    """Reads the step variables SB3's own callbacks use."""

    def __init__(self) -> None:
        super().__init__()
        self.steps: list[dict] = []

    def _on_step(self) -> bool:
        self.steps.append({key: self.locals[key] for key in ("new_obs", "actions", "rewards", "dones", "infos")})
        return True


@pytest.mark.parametrize("algo", [HiTS, HAC])
def test_callbacks_see_each_steps_variables(algo):
    model = make_model(algo)
    recorder = StepRecorder()
    model.learn(120, callback=recorder)
    assert len(recorder.steps) == 120
    last = recorder.steps[-1]
    assert last["actions"].shape == (1, 1) and last["rewards"].shape == (1,) and len(last["infos"]) == 1
    assert set(last["new_obs"]) == {"observation", "achieved_goal", "desired_goal"}
    # `dones` marks every episode end, also those of the subgoal budget (the env never ends them itself).
    assert sum(int(step["dones"].sum()) for step in recorder.steps) == model._episode_num > 0


@pytest.mark.parametrize("algo", [HiTS, HAC])
def test_stop_training_on_max_episodes(algo):
    model = make_model(algo)
    model.learn(10_000, callback=StopTrainingOnMaxEpisodes(max_episodes=3))
    assert model._episode_num == 3
    assert model.num_timesteps < 10_000


def test_checkpoint_callback_saves_every_levels_replay_buffer(tmp_path):
    from stable_baselines3.common.callbacks import CheckpointCallback

    model = make_model(HiTS)
    model.learn(300, callback=CheckpointCallback(300, str(tmp_path), save_replay_buffer=True))
    sizes = [buffer.size() for buffer in model.replay_buffer]
    assert sizes[0] > 0 and sizes[1] > 0
    restored = HiTS.load(tmp_path / "rl_model_300_steps.zip", env=make_gate_env())
    assert [buffer.size() for buffer in restored.replay_buffer] == [0, 0]
    restored.load_replay_buffer(tmp_path / "rl_model_replay_buffer_300_steps.pkl")
    assert [buffer.size() for buffer in restored.replay_buffer] == sizes


@pytest.mark.parametrize(
    ("train_freq", "expected"),
    [
        ((1, "episode"), None),
        ([1, "episode"], None),
        ((4, "step"), 4),
        (TrainFreq(4, TrainFrequencyUnit.STEP), 4),
        (TrainFreq(1, TrainFrequencyUnit.EPISODE), None),
        (4, 4),
        (None, None),
    ],
)
def test_sb3_train_freq_forms(train_freq, expected):
    model = HiTS("MultiInputPolicy", make_gate_env(), subgoal_budget=2, train_freq=train_freq, learner_kwargs=SMALL)
    assert model.train_freq == expected


@pytest.mark.parametrize("train_freq", [(2, "episode"), (1, "hour"), 0, 1.5, True])
def test_bad_train_freq(train_freq):
    with pytest.raises(ValueError, match="train_freq"):
        HiTS("MultiInputPolicy", make_gate_env(), subgoal_budget=2, train_freq=train_freq, learner_kwargs=SMALL)


def test_gradient_steps_minus_one_is_one_per_env_step():
    model = HiTS("MultiInputPolicy", make_gate_env(), subgoal_budget=2, learner_kwargs=dict(SMALL, gradient_steps=-1))
    assert [level.gradient_steps for level in model.hierarchy_levels] == [1.0, 1.0]
    model.learn(200)
    assert model.low._n_updates > 0
    for bad in (-2, "many"):
        with pytest.raises(ValueError, match="gradient_steps of level 0 must be"):
            HiTS("MultiInputPolicy", make_gate_env(), subgoal_budget=2, low_kwargs=dict(gradient_steps=bad))
    from_config = HiTS("MultiInputPolicy", make_gate_env(), subgoal_budget=2, low_kwargs=dict(gradient_steps="-1"))
    assert from_config.hierarchy_levels[0].gradient_steps == 1.0


@pytest.mark.parametrize("key", ["train_freq", "sde_sample_freq", "use_sde_at_warmup"])
def test_rollout_loop_keys_are_refused_per_level(key):
    with pytest.raises(ValueError, match=f"`{key}` cannot be set for level 0"):
        HiTS("MultiInputPolicy", make_gate_env(), subgoal_budget=2, low_kwargs={key: 1})


def test_bad_subgoal_spec_and_her_k():
    with pytest.raises(TypeError, match="subgoal_spec must be a SubgoalSpec"):
        HiTS("MultiInputPolicy", make_gate_env(), subgoal_budget=2, subgoal_spec={"indices": [0]})
    with pytest.raises(ValueError, match="n_sampled_goal"):
        HiTS("MultiInputPolicy", make_gate_env(), subgoal_budget=2, learner_kwargs=dict(n_sampled_goal=-1))
