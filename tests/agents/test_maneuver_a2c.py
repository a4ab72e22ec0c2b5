"""Tests of the maneuver pair learner (``ManeuverA2C``) and the multi-env-per-worker ``VecEnv``."""

import csv
import os

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import A2C
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import DummyVecEnv
from toy_envs import N_ACTIONS, TOY_ENV_ID, ToyManeuverEnv

from hrl_highway.agents.maneuver_a2c import (
    LATERAL,
    LONGITUDINAL,
    ManeuverA2C,
    ManeuverEpisodeStatistics,
    PrefixedLogger,
)
from hrl_highway.agents.schedules import LinearToZero
from hrl_highway.agents.vec_env import MultiEnvSubprocVecEnv, make_maneuver_vec_env

th.set_num_threads(1)

N_ENVS = 8  # a multiple of the toy env's crash (4) and lane-departure (2) periods
# Higher than the paper's 1e-4 so that the toy task is learned in a couple of thousand steps
TEST_LEARNING_RATE = 1e-3


def make_env(n_envs: int = N_ENVS, seed: int = 0, vec_env: str = "dummy", **env_kwargs) -> "DummyVecEnv":
    return make_maneuver_vec_env(ToyManeuverEnv, n_envs=n_envs, seed=seed, vec_env=vec_env, env_kwargs=env_kwargs)


def make_model(env=None, seed: int = 0, **kwargs) -> ManeuverA2C:
    kwargs.setdefault("learning_rate", TEST_LEARNING_RATE)
    return ManeuverA2C(make_env(seed=seed) if env is None else env, seed=seed, **kwargs)


def hit_rates(model: ManeuverA2C, n_steps: int = 50, seed: int = 123) -> np.ndarray:
    """Fraction of steps where each learner's deterministic action hits its target (chance: 1/9)."""
    env = make_env(seed=seed)
    obs = env.reset()
    hits = np.zeros(2)
    for _ in range(n_steps):
        actions, _ = model.predict(obs, deterministic=True)
        targets = np.stack([obs[LATERAL][:, :N_ACTIONS].argmax(1), obs[LONGITUDINAL][:, :N_ACTIONS].argmax(1)], axis=1)
        hits += (actions == targets).mean(axis=0)
        obs, _, _, _ = env.step(actions)
    return hits / n_steps


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> tuple[ManeuverA2C, str]:
    """A pair trained briefly on the toy env, and the folder it was saved to."""
    model = make_model()
    model.learn(2400)
    folder = str(tmp_path_factory.mktemp("pair") / "toy_pair")
    model.save(folder)
    return model, folder


def test_each_learner_learns_its_own_reward(trained):
    model, _ = trained
    assert model.num_timesteps == 2400
    lateral_hits, longitudinal_hits = hit_rates(model)
    # Chance is 1/9 = 0.11 for each; a learner trained on the other's reward would stay there
    assert lateral_hits > 0.6, lateral_hits
    assert longitudinal_hits > 0.6, longitudinal_hits
    for learner in (model.lateral, model.longitudinal):
        assert learner.num_timesteps == 2400
        assert learner._n_updates == 2400 // (10 * N_ENVS)
        # per-learner returns of the last 100 training episodes (5 steps, reward 0/1): chance is 5/9
        assert np.mean([episode["r"] for episode in learner.ep_info_buffer]) > 1.5


def test_defaults_are_the_papers():
    model = ManeuverA2C(make_env(n_envs=4))
    for learner in model.learners.values():
        assert learner.learning_rate == 1e-4 and learner.n_steps == 10 and learner.gamma == 0.99
        assert learner.ent_coef == 0.01 and learner.vf_coef == 0.5 and learner.max_grad_norm == 0.5
        assert learner.gae_lambda == 1.0
        assert isinstance(learner.policy.optimizer, th.optim.RMSprop)
        assert learner.policy.optimizer.defaults["alpha"] == 0.99 and learner.policy.optimizer.defaults["eps"] == 1e-5
        assert learner.policy.net_arch == dict(pi=[256, 256], vf=[256, 256])
        assert learner.policy.activation_fn is th.nn.ELU
        assert learner.action_space == spaces.Discrete(9)
    assert model.lateral.observation_space.shape == (12,) and model.longitudinal.observation_space.shape == (10,)
    assert th.get_num_threads() == 1


def test_per_learner_overrides_and_shared_n_steps():
    model = ManeuverA2C(make_env(n_envs=4), lateral_kwargs=dict(ent_coef=0.05, learning_rate=3e-4))
    assert model.lateral.ent_coef == 0.05 and model.lateral.learning_rate == 3e-4
    assert model.longitudinal.ent_coef == 0.01 and model.longitudinal.learning_rate == 1e-4
    with pytest.raises(ValueError, match="n_steps"):
        ManeuverA2C(make_env(n_envs=4), longitudinal_kwargs=dict(n_steps=5))


def test_flat_baseline_same_26_vectors():
    env = make_env(n_envs=4, lateral_dim=26, longitudinal_dim=26)
    model = ManeuverA2C(env, seed=1, n_steps=5)
    model.learn(40)
    assert model.lateral.observation_space == model.longitudinal.observation_space == spaces.Box(-1, 1, (26,), np.float32)
    obs = env.reset()
    assert model.predict(obs)[0].shape == (4, 2)
    single = {key: value[0] for key, value in obs.items()}
    action, _ = model.predict(single, deterministic=True)
    assert action.shape == (2,) and env.action_space.contains(action)


def test_rejects_envs_without_the_contract():
    with pytest.raises(ValueError, match="Dict observation space"):
        ManeuverA2C(DummyVecEnv([lambda: __import__("gymnasium").make("CartPole-v1")]))


def test_save_load_round_trip_and_resume(trained):
    model, folder = trained
    assert sorted(os.listdir(folder)) == ["lateral.zip", "longitudinal.zip"]  # no temporary file left
    obs = make_env(seed=7).reset()
    expected, _ = model.predict(obs, deterministic=True)

    loaded = ManeuverA2C.load(folder)  # no env: prediction only
    assert loaded.num_timesteps == 2400
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], expected)

    # Each zip is a plain SB3 A2C model that predicts on its own sub-observation
    for index, key in enumerate((LATERAL, LONGITUDINAL)):
        plain = A2C.load(os.path.join(folder, f"{key}.zip"))
        assert plain.num_timesteps == 2400
        np.testing.assert_array_equal(plain.predict(obs[key], deterministic=True)[0], expected[:, index])

    # Resume training from the saved pair: the step count continues
    resumed = ManeuverA2C.load(folder + ".zip", env=make_env(n_envs=4, seed=3))  # ".zip" suffix is dropped
    resumed.learn(200, reset_num_timesteps=False)
    assert resumed.num_timesteps == 2400 + 200
    assert resumed.lateral.num_timesteps == resumed.longitudinal.num_timesteps == 2600
    assert resumed.lateral._n_updates == 2400 // (10 * N_ENVS) + 200 // (10 * 4)


def test_sb3_evaluation_and_parameter_helpers(trained):
    model, folder = trained
    mean_reward, _ = evaluate_policy(model, make_env(n_envs=4, seed=5), n_eval_episodes=8, deterministic=True)
    assert mean_reward > 5.0  # two learners, 5 steps, chance level 2 * 5 / 9
    parameters = model.get_parameters()
    assert sorted(parameters) == [
        "lateral.policy", "lateral.policy.optimizer", "longitudinal.policy", "longitudinal.policy.optimizer"
    ]
    fresh = ManeuverA2C(make_env(), seed=9)
    fresh.set_parameters(parameters)
    obs = make_env(seed=8).reset()
    np.testing.assert_array_equal(fresh.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


def test_load_rejects_space_mismatch(trained):
    _, folder = trained
    other_env = make_env(lateral_dim=13)
    with pytest.raises(ValueError) as error:
        ManeuverA2C.load(folder, env=other_env)
    message = str(error.value)
    assert os.path.join(folder, "lateral.zip") in message
    assert "(12,)" in message and "(13,)" in message


def test_load_names_missing_or_truncated_file(trained, tmp_path):
    _, folder = trained
    with open(os.path.join(folder, "lateral.zip"), "rb") as file:
        lateral_bytes = file.read()
    with open(os.path.join(folder, "longitudinal.zip"), "rb") as file:
        longitudinal_bytes = file.read()

    missing = tmp_path / "missing"
    missing.mkdir()
    (missing / "lateral.zip").write_bytes(lateral_bytes)
    with pytest.raises(FileNotFoundError, match=str(missing / "longitudinal.zip")):
        ManeuverA2C.load(missing)

    truncated = tmp_path / "truncated"
    truncated.mkdir()
    (truncated / "lateral.zip").write_bytes(lateral_bytes)
    (truncated / "longitudinal.zip").write_bytes(longitudinal_bytes[: len(longitudinal_bytes) // 2])
    with pytest.raises(ValueError, match=str(truncated / "longitudinal.zip")):
        ManeuverA2C.load(truncated)


def test_load_rejects_files_not_saved_together(trained, tmp_path):
    model, folder = trained
    model.save(tmp_path / "early")
    later = ManeuverA2C.load(folder, env=make_env(n_envs=4))
    later.learn(40, reset_num_timesteps=False)
    later.save(tmp_path / "late")
    os.replace(tmp_path / "late" / "longitudinal.zip", tmp_path / "early" / "longitudinal.zip")
    with pytest.raises(ValueError, match="not saved together"):
        ManeuverA2C.load(tmp_path / "early")


def test_entropy_schedule_decays_one_learner_s_weight_and_survives_save_and_load(tmp_path):
    """``longitudinal_kwargs=dict(ent_coef=LinearToZero(0.05))``: before each update the longitudinal learner's
    ``ent_coef`` is the schedule at the pair's progress (logged), the lateral learner keeps its float, and a saved
    pair brings its schedule back from the zip and goes on with it when training resumes."""
    rollout = 10 * N_ENVS
    model = make_model(longitudinal_kwargs=dict(ent_coef=LinearToZero(0.05)))
    assert model.longitudinal.ent_coef == pytest.approx(0.05)  # a float for SB3's A2C from the start
    model.set_logger(configure(str(tmp_path / "first"), ["csv"]))
    model.learn(2 * rollout, log_interval=1)
    # SB3 dumps a rollout's logs before its update: the first row has no weight yet, the second the first update's
    logged = [row["longitudinal/train/ent_coef"] for row in read_csv_log(tmp_path / "first")]
    assert logged[0] == "" and float(logged[1]) == pytest.approx(0.05 * 0.5)  # progress remaining 1 - 80/160
    assert model.longitudinal.ent_coef == 0.0  # the last update's, at the end of the budget
    assert model.lateral.ent_coef == 0.01 and model.lateral.ent_coef_schedule is None
    assert "lateral/train/ent_coef" not in read_csv_log(tmp_path / "first")[-1]

    model.save(tmp_path / "pair")
    loaded = ManeuverA2C.load(tmp_path / "pair", env=make_env())
    assert isinstance(loaded.longitudinal.ent_coef_schedule, LinearToZero)
    assert loaded.longitudinal.ent_coef_schedule.start == 0.05
    assert loaded.lateral.ent_coef_schedule is None
    loaded.set_logger(configure(str(tmp_path / "resumed"), ["csv"]))
    loaded.learn(2 * rollout, reset_num_timesteps=False, log_interval=1)  # SB3: steps 160-320 of a budget of 320
    logged = [row["longitudinal/train/ent_coef"] for row in read_csv_log(tmp_path / "resumed")]
    assert logged[0] == "" and float(logged[1]) == pytest.approx(0.05 * (1 - 240 / 320))
    assert loaded.longitudinal.ent_coef == 0.0
    assert loaded.lateral.ent_coef == 0.01


def read_csv_log(folder) -> list[dict[str, str]]:
    with open(os.path.join(folder, "progress.csv")) as file:
        return list(csv.DictReader(file))


def test_logged_keys_and_driving_statistics(tmp_path):
    env = make_env(report_success=True)
    model = make_model(env)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(4 * 10 * N_ENVS, log_interval=1)
    rows = read_csv_log(tmp_path)
    assert len(rows) == 4
    last = rows[-1]
    for key in (LATERAL, LONGITUDINAL):
        for name in ("policy_loss", "entropy_loss", "value_loss", "explained_variance", "learning_rate", "n_updates"):
            assert last[f"{key}/train/{name}"] != "", f"{key}/train/{name}"
        assert last[f"{key}/ep_rew_mean"] != ""
    assert not [column for column in last if column.startswith("train/")]  # every loss belongs to its learner
    # The toy env's known frequencies: 1 crash in 4 episodes, 1 lane departure in 2, success = no crash
    assert float(last["rollout/crash_rate"]) == 0.25
    assert float(last["rollout/lane_departure_rate"]) == 0.5
    assert float(last["rollout/lane_change_success_rate"]) == 0.75
    assert float(last["rollout/collision_rear_end_rate"]) == 0.25  # every crash of the toy env is a rear-end one
    assert float(last["rollout/collision_side_rate"]) == 0.0
    assert float(last["rollout/courteous_lane_change_success_rate"]) == 0.25  # successes (3 in 4) and courteous (1 in 2)
    assert float(last["rollout/mean_speed_kmh"]) == pytest.approx(25.0 * 3.6)
    assert float(last["rollout/ep_len_mean"]) == 5
    assert float(last["time/fps"]) > 0
    # The scalar return is the sum of the learners' returns
    assert float(last["rollout/ep_rew_mean"]) == pytest.approx(
        float(last["lateral/ep_rew_mean"]) + float(last["longitudinal/ep_rew_mean"])
    )


def test_tensorboard_log_has_prefixed_scalars(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    model = make_model(make_env(n_envs=4), tensorboard_log=str(tmp_path))
    model.learn(2 * 10 * 4, log_interval=1)
    run_folder = tmp_path / "ManeuverA2C_1"
    accumulator = EventAccumulator(str(run_folder))
    accumulator.Reload()
    tags = set(accumulator.Tags()["scalars"])
    assert {"lateral/train/policy_loss", "longitudinal/train/value_loss", "lateral/ep_rew_mean", "rollout/crash_rate",
            "time/fps"} <= tags
    assert "lateral/train/n_updates" not in tags  # excluded from TensorBoard, as SB3 does


def test_prefixed_logger_rewrites_keys():
    target = configure(None, [""])
    logger = PrefixedLogger(target, "lateral")
    logger.record("train/policy_loss", 1.0)
    logger.record("train/n_updates", 3, exclude="tensorboard")
    logger.record("n_updates", 4)
    assert dict(target.name_to_value) == {"lateral/train/policy_loss": 1.0, "lateral/train/n_updates": 3,
                                          "lateral/n_updates": 4}
    assert target.name_to_excluded["lateral/train/n_updates"] == ("tensorboard",)


def test_episode_statistics_weigh_an_options_decision_by_its_steps():
    statistics = ManeuverEpisodeStatistics(n_envs=2)
    # an options env's decision of 3 steps (its info holds the speed of the last) and one plain step
    statistics.update([{"speed": 10.0, "option_steps": 3}, {"speed": 30.0}], np.array([False, False]))
    logger = configure(None, [""])
    statistics.record(logger)
    assert logger.name_to_value["rollout/mean_speed_kmh"] == pytest.approx(3.6 * (3 * 10.0 + 30.0) / 4)


class RecordingCallback(BaseCallback):
    def __init__(self, stop_after_calls: int | None = None):
        super().__init__()
        self.stop_after_calls = stop_after_calls
        self.rollout_ends = 0
        self.seen_locals: set[str] = set()

    def _on_step(self) -> bool:
        self.seen_locals |= set(self.locals)
        return self.stop_after_calls is None or self.n_calls < self.stop_after_calls

    def _on_rollout_end(self) -> None:
        self.rollout_ends += 1


def test_sb3_callbacks(tmp_path):
    model = make_model(make_env(n_envs=4))
    recorder = RecordingCallback()
    checkpoints = CheckpointCallback(save_freq=10, save_path=str(tmp_path), name_prefix="pair")
    model.learn(3 * 10 * 4, callback=CallbackList([recorder, checkpoints]))
    assert recorder.n_calls == 30 and recorder.rollout_ends == 3 and recorder.num_timesteps == 120
    expected_locals = {"actions", "new_obs", "rewards", "dones", "infos", "learner_actions", "learner_rewards", "values",
                       "log_probs", "total_timesteps"}
    assert expected_locals <= recorder.seen_locals
    # CheckpointCallback saves "pair_<steps>_steps.zip": the pair goes to the folder of that name
    checkpoint = tmp_path / "pair_80_steps"
    assert sorted(os.listdir(checkpoint)) == ["lateral.zip", "longitudinal.zip"]
    assert ManeuverA2C.load(checkpoint).num_timesteps == 80

    stopper = RecordingCallback(stop_after_calls=3)
    model.learn(1000, callback=stopper)
    assert model.num_timesteps == 3 * 4


def test_env_id_string_and_gym_env():
    model = ManeuverA2C(TOY_ENV_ID, n_envs=4, vec_env="dummy", env_kwargs=dict(lateral_dim=11), seed=0)
    assert model.env.num_envs == 4 and model.lateral.observation_space.shape == (11,)
    model.learn(40)
    single = ManeuverA2C(ToyManeuverEnv(), n_steps=5)  # a gym.Env is wrapped in Monitor + DummyVecEnv, as in SB3
    single.learn(10)
    assert single.num_timesteps == 10


def test_missing_learner_rewards_is_explained():
    class NoRewards(ToyManeuverEnv):
        def step(self, action):
            obs, reward, terminated, truncated, info = super().step(action)
            del info["rewards"]
            return obs, reward, terminated, truncated, info

    model = ManeuverA2C(DummyVecEnv([NoRewards]), n_steps=2)
    with pytest.raises(KeyError, match="info\\['rewards'\\]"):
        model.learn(4)


def test_training_on_multi_env_worker_layout():
    env = make_env(n_envs=4, vec_env="multi")
    try:
        assert isinstance(env, MultiEnvSubprocVecEnv) and env.n_workers == 2 and len(env.processes) == 1
        model = make_model(env)
        model.learn(80)
        assert model.num_timesteps == 80
    finally:
        env.close()


@pytest.mark.parametrize("step_in_process", [True, False])
def test_multi_env_worker_vec_env_matches_dummy(step_in_process):
    n_envs = 5  # uneven blocks: 3 + 2
    env_kwargs = dict(episode_length=3)
    multi = MultiEnvSubprocVecEnv([lambda: ToyManeuverEnv(**env_kwargs) for _ in range(n_envs)], n_workers=2,
                                  step_in_process=step_in_process)
    dummy = DummyVecEnv([lambda: ToyManeuverEnv(**env_kwargs) for _ in range(n_envs)])
    try:
        assert len(multi.processes) == (1 if step_in_process else 2)
        for vec_env in (multi, dummy):
            vec_env.seed(11)
            vec_env.set_options({"unused": True})
        obs_multi, obs_dummy = multi.reset(), dummy.reset()
        for key in obs_dummy:
            np.testing.assert_array_equal(obs_multi[key], obs_dummy[key])
        assert multi.reset_infos == dummy.reset_infos
        rng = np.random.default_rng(0)
        n_done = n_terminated = 0
        for _ in range(10):
            actions = rng.integers(N_ACTIONS, size=(n_envs, 2))
            obs_m, rewards_m, dones_m, infos_m = multi.step(actions)
            obs_d, rewards_d, dones_d, infos_d = dummy.step(actions)
            for key in obs_d:
                np.testing.assert_array_equal(obs_m[key], obs_d[key])
            np.testing.assert_array_equal(rewards_m, rewards_d)
            np.testing.assert_array_equal(dones_m, dones_d)
            for info_m, info_d in zip(infos_m, infos_d, strict=True):
                assert info_m.keys() == info_d.keys()
                assert info_m["TimeLimit.truncated"] == info_d["TimeLimit.truncated"]
                if "terminal_observation" in info_d:
                    for key in obs_d:
                        np.testing.assert_array_equal(info_m["terminal_observation"][key], info_d["terminal_observation"][key])
            assert multi.reset_infos == dummy.reset_infos
            n_done += int(dones_d.sum())
            n_terminated += sum(info["crashed"] for info in infos_d)
        assert n_done > 0 and n_terminated > 0  # auto-reset after truncation and after termination were exercised

        assert multi.get_attr("episode_length") == [3] * n_envs
        multi.set_attr("speed", 30.0, indices=[1, 4])
        assert multi.get_attr("speed", indices=[4, 0, 1]) == [30.0, 25.0, 30.0]
        assert multi.env_method("_is_every", 1, indices=[3]) == [True]
        assert multi.has_attr("crash_period") and not multi.has_attr("no_such_attribute")
        with pytest.raises(AttributeError, match="no_such_attribute"):
            multi.get_attr("no_such_attribute", indices=[2])
    finally:
        multi.close()
        dummy.close()


def test_worker_errors_are_reraised_with_their_type():
    class Failing(ToyManeuverEnv):
        fail = False

        def step(self, action):
            if self.fail:
                raise ArithmeticError("boom in step")
            return super().step(action)

    actions = np.zeros((4, 2), dtype=np.int64)
    for step_in_process in (True, False):
        env = MultiEnvSubprocVecEnv([Failing] * 4, n_workers=2, step_in_process=step_in_process)
        try:
            env.reset()
            env.set_attr("fail", True, indices=[0])  # only the first block fails
            with pytest.raises(ArithmeticError, match="boom in step"):
                env.step(actions)
            # Every worker's answer was collected: the next commands get their own answers
            env.set_attr("fail", False)
            assert env.get_attr("fail") == [False] * 4
            obs, rewards, dones, infos = env.step(actions)
            assert rewards.shape == (4,) and len(infos) == 4
        finally:
            env.close()
