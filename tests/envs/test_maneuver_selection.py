"""Tests of ``hrl_highway/ManeuverSelection-v0``: the master's options env over the driving task."""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3 import A2C
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import hrl_highway.envs  # noqa: F401  (registration)
from hrl_highway.agents import policy_store as store
from hrl_highway.agents.numpy_policy import NumpyPolicy
from hrl_highway.agents.policy_store import MANEUVER_STAGES
from hrl_highway.envs import maneuver_selection as ms
from hrl_highway.envs.controllers import LaneChangeController, RuleBasedMaster, stand_in_policies
from hrl_highway.envs.indicators import (
    INPUT_OFFSET,
    INPUT_SCALE,
    MAX_NOISE,
    NAMES,
    SUBSETS,
    box,
    from_network_input,
    network_input,
)
from hrl_highway.envs.maneuver_selection import ManeuverSelectionEnv
from hrl_highway.envs.road import LANE_NAMES, LEFT, RIGHT

th.set_num_threads(1)

ENV_ID = "hrl_highway/ManeuverSelection-v0"
LIGHT = {"traffic_density": 5.0}  # [cars/km/lane]


def make(seed: int = 0, **config) -> ManeuverSelectionEnv:
    config.setdefault("maneuver_policies", stand_in_policies())
    env = ManeuverSelectionEnv(config)
    env.reset(seed=seed)
    return env


def lateral_step(env: ManeuverSelectionEnv) -> float:
    """Lateral distance the car covers in one 40 Hz step at its current motion [m]."""
    car = env.task.vehicle
    return abs(car.u * math.sin(car.psi) + car.v_lat * math.cos(car.psi)) * env.task.dt


# ---------------------------------------------------------------------- API, spaces, masks
def test_gymnasium_and_sb3_env_checkers():
    env = ManeuverSelectionEnv({"maneuver_policies": stand_in_policies()})
    gym_check_env(env, skip_render_check=True)
    sb3_check_env(env)
    made = gym.make(ENV_ID, config={"maneuver_policies": stand_in_policies()})
    gym_check_env(made.unwrapped, skip_render_check=True)


def test_spaces_are_discrete_3_and_the_honest_26_box():
    env = make(noise_scale=2.0)
    assert env.action_space == spaces.Discrete(3)
    expected = box(SUBSETS["master"], env.task.bounds_low, env.task.bounds_high, 2.0)
    assert env.observation_space == expected and env.observation_space.shape == (26,)
    obs, _, _, _, _ = env.step(0)
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)
    true = np.array([env.indicators()[name] for name in NAMES])
    noise = np.abs(from_network_input(obs, SUBSETS["master"]) - true)
    assert np.all(noise <= 2.0 * MAX_NOISE + 1e-3 * np.maximum(1.0, np.abs(true)))  # noise of M = 2 (float32)
    assert np.any(noise > 0.1 * MAX_NOISE)  # and noise it is


@pytest.mark.parametrize("lane, masks", [("right", [True, True, False]), ("left", [True, False, True])])
def test_action_masks_follow_the_lane(lane, masks):
    env = make(start_lane=lane)
    assert env.action_masks().dtype == bool
    assert env.action_masks().tolist() == masks


def test_reset_options_reconfigure_as_in_highway_env():
    env = make(start_lane="right")
    env.reset(seed=0, options={"config": {"start_lane": "left"}})
    assert env.config["start_lane"] == "left" and env.action_masks().tolist() == [True, False, True]


def test_masks_flip_after_a_completed_lane_change():
    env = make(seed=3, start_lane="right", **LIGHT)
    _, _, _, _, info = env.step(ms.LEFT_LANE_CHANGE)
    assert info["option_end"] == ms.COMPLETED
    assert env.action_masks().tolist() == [True, False, True]


def test_unavailable_maneuver_is_driven_as_driving_in_lane():
    env = make(start_lane="left", lane_keeping_duration=10)
    _, _, _, _, info = env.step(ms.LEFT_LANE_CHANGE)
    assert info["maneuver"] == "lane_keeping_left" and info["maneuver_available"] is False
    assert info["option_steps"] == 10 and env.task.current_lane() == LEFT


def test_invalid_actions_are_rejected():
    env = make()
    for action in (3, -1, 1.5, [0, 1]):
        with pytest.raises(ValueError, match="action"):
            env.step(action)


# ---------------------------------------------------------------------- options
@pytest.mark.parametrize(
    "start, action, target, before, after",
    [("right", ms.LEFT_LANE_CHANGE, LEFT, 0.5, 1.0), ("left", ms.RIGHT_LANE_CHANGE, RIGHT, 1.0, 0.5)],
)
def test_lane_change_option_ends_at_completion_with_the_semi_mdp_return(start, action, target, before, after):
    gamma = 0.95
    env = make(seed=1, start_lane=start, gamma=gamma, lane_change_handover_steps=0, **LIGHT)
    y_mid = env.task.road.line_y[1]
    _, reward, terminated, truncated, info = env.step(action)
    k = info["option_steps"]
    assert info["option_end"] == ms.COMPLETED and not (terminated or truncated) and info["handover_steps"] == 0
    assert info["maneuver"] == f"lane_change_{'left' if target == LEFT else 'right'}"
    assert env.task.current_lane() == target and k > 1
    # completion is the first step whose end has the centre across the middle line
    y = env.task.vehicle.y
    assert (y < y_mid) if target == LEFT else (y > y_mid)
    assert abs(y - y_mid) <= 1.05 * lateral_step(env) + 1e-6
    # task rewards: the source lane's per-step reward until the last step, which ends in the target lane
    assert info["option_rewards"] == [before] * (k - 1) + [after]
    hand = before * (1 - gamma ** (k - 1)) / (1 - gamma) + after * gamma ** (k - 1)
    assert reward == pytest.approx(hand, rel=1e-12)
    assert info["option_return_undiscounted"] == pytest.approx(before * (k - 1) + after)


@pytest.mark.parametrize("start, action, target", [("right", ms.LEFT_LANE_CHANGE, LEFT), ("left", ms.RIGHT_LANE_CHANGE, RIGHT)])
def test_lane_change_option_drives_the_new_lanes_hand_over_after_completion(start, action, target):
    handover = ms.ManeuverSelectionEnv.default_config()["lane_change_handover_steps"]
    assert handover == 200  # the lane-change scenarios' 5 s
    calls: list[str] = []

    def recorded(stage, policy):
        return lambda observation: calls.append(stage) or policy(observation)

    policies = {stage: recorded(stage, policy) for stage, policy in stand_in_policies().items()}
    short = make(seed=1, start_lane=start, lane_change_handover_steps=0, **LIGHT)
    full = make(seed=1, start_lane=start, maneuver_policies=policies, **LIGHT)
    _, _, _, _, at_completion = short.step(action)
    _, _, terminated, truncated, info = full.step(action)
    k0, name = at_completion["option_steps"], LANE_NAMES[target]
    assert info["option_end"] == ms.COMPLETED and not (terminated or truncated)
    assert info["option_steps"] == k0 + handover and info["handover_steps"] == handover
    assert info["option_rewards"][:k0] == at_completion["option_rewards"]
    # the change drives to completion, then the new lane's driving in lane for the hand-over
    assert calls == [f"lane_change_{name}"] * k0 + [f"lane_keeping_{name}"] * handover
    centre = full.task.road.lane_center(target)
    assert abs(full.task.vehicle.y - centre) < 0.5 < abs(short.task.vehicle.y - centre)


def test_reward_scale_scales_the_learner_reward_and_not_the_infos():
    plain, scaled = make(seed=3, gamma=0.9), make(seed=3, gamma=0.9, reward_scale=0.01)
    for action in (ms.DRIVING_IN_LANE, ms.DRIVING_IN_LANE):
        _, r_plain, _, _, info_plain = plain.step(action)
        _, r_scaled, _, _, info_scaled = scaled.step(action)
        assert r_plain > 0 and r_scaled == pytest.approx(0.01 * r_plain, rel=1e-12)
        assert info_scaled["option_rewards"] == info_plain["option_rewards"]
        assert info_scaled["option_return_undiscounted"] == info_plain["option_return_undiscounted"]


def test_driving_in_lane_option_lasts_its_duration():
    env = make(start_lane="left", lane_keeping_duration=25, gamma=0.9)
    _, reward, _, _, info = env.step(ms.DRIVING_IN_LANE)
    assert info["option_end"] == ms.DURATION and info["option_steps"] == 25
    assert info["maneuver"] == "lane_keeping_left" and env.task.steps == 25
    assert reward == pytest.approx((1 - 0.9**25) / (1 - 0.9), rel=1e-12)  # +1 per step in the left lane


def test_lane_change_timeout_ends_an_unfinished_change():
    env = make(start_lane="right", lane_change_timeout=6)
    _, _, terminated, _, info = env.step(ms.LEFT_LANE_CHANGE)
    assert info["option_end"] == ms.TIMEOUT and info["option_steps"] == 6 and not terminated
    assert env.task.current_lane() == RIGHT


def test_option_ends_when_the_task_terminates_at_the_destination():
    env = make(start_lane="right", destination_lane="same", destination_distance=[30.0, 30.0],
               lane_keeping_duration=1000, gamma=0.99)
    _, reward, terminated, truncated, info = env.step(ms.DRIVING_IN_LANE)
    k = info["option_steps"]
    assert terminated and not truncated and info["option_end"] == ms.TERMINATED
    assert info["reached_destination"] and 1 < k < 1000
    assert info["option_rewards"] == [0.5] * (k - 1) + [200.0]
    assert reward == pytest.approx(0.5 * (1 - 0.99 ** (k - 1)) / 0.01 + 200.0 * 0.99 ** (k - 1))


def test_option_ends_when_the_task_is_truncated():
    env = make(duration=15, lane_keeping_duration=40)
    _, _, terminated, truncated, info = env.step(ms.DRIVING_IN_LANE)
    assert truncated and not terminated and info["option_end"] == ms.TRUNCATED and info["option_steps"] == 15


def test_info_carries_the_driving_task_info():
    env = make()
    _, _, _, _, info = env.step(ms.DRIVING_IN_LANE)
    for key in ("reached_destination", "crashed", "lane_departure", "speed", "rewards", "lane"):
        assert key in info
    assert info["speed"] == env.task.vehicle.u and info["master_action"] == 0


def test_seeded_resets_are_reproducible_and_seeds_matter():
    def rollout(seed):
        env = make(seed=seed, **LIGHT)
        out = [env.reset(seed=seed)[0]]
        for _ in range(4):
            masks = env.action_masks()
            obs, reward, *_ = env.step(1 if masks[1] else 2)
            out += [obs, np.array([reward])]
        return np.concatenate(out)

    assert np.array_equal(rollout(7), rollout(7))
    assert not np.array_equal(rollout(7), rollout(8))


def test_stand_in_lane_changes_complete_in_light_traffic():
    completed = 0
    for seed in range(10):
        env = make(seed=seed, start_lane="right" if seed % 2 else "left", **LIGHT)
        masks = env.action_masks()
        _, _, _, _, info = env.step(ms.LEFT_LANE_CHANGE if masks[1] else ms.RIGHT_LANE_CHANGE)
        completed += info["option_end"] == ms.COMPLETED and not info["crashed"]
    assert completed >= 9


def test_lane_change_controller_waits_for_a_gap():
    controller = LaneChangeController("left")
    names = [NAMES[i] for i in SUBSETS["lane_change_left"]]
    indices = SUBSETS["lane_change_left"]  # the subset's inputs from its values
    state = {name: 0.0 for name in names}
    state.update({"V": 90.0, "D_M": 1.875, "V_LU": 120.0, "V_LL": 100.0, "D_LF": 150.0, "V_LF": 110.0,
                  "D_LB": 150.0, "V_LB": 110.0, "D_RF": 150.0, "V_RF": 90.0})
    obs = (np.array([state[n] for n in names]) - INPUT_OFFSET[indices]) / INPUT_SCALE[indices]
    steer_free, _ = controller({"lateral": obs, "longitudinal": obs})
    assert steer_free < 4  # free target lane: steer left (negative increment)
    state["D_LB"] = -2.0  # a car alongside in the target lane
    obs = (np.array([state[n] for n in names]) - INPUT_OFFSET[indices]) / INPUT_SCALE[indices]
    steer_blocked, _ = controller({"lateral": obs, "longitudinal": obs})
    assert steer_blocked == 4  # waits at the source lane centre
    state.update({"D_LB": 30.0, "V_LB": 140.0})  # 30 m behind but 50 km/h faster: cannot brake in time
    obs = (np.array([state[n] for n in names]) - INPUT_OFFSET[indices]) / INPUT_SCALE[indices]
    assert controller({"lateral": obs, "longitudinal": obs})[0] == 4
    state.update({"D_LB": 30.0, "V_LB": 95.0})  # the same gap at 5 km/h closing speed is fine
    obs = (np.array([state[n] for n in names]) - INPUT_OFFSET[indices]) / INPUT_SCALE[indices]
    assert controller({"lateral": obs, "longitudinal": obs})[0] < 4


# ---------------------------------------------------------------------- config
@pytest.mark.parametrize(
    "config, key",
    [
        ({"no_such_key": 1}, "no_such_key"),
        ({"lane_keeping_duration": 0}, "lane_keeping_duration"),
        ({"lane_change_timeout": "10"}, "lane_change_timeout"),
        ({"gamma": 1.5}, "gamma"),
        ({"reward_scale": 0.0}, "reward_scale"),
        ({"reward_scale": "0.01"}, "reward_scale"),
        ({"noise_scale": -1.0}, "noise_scale"),
        ({"start_lane": "middle"}, "start_lane"),
        ({"maneuver_policies": 3}, "maneuver_policies"),
        ({"maneuver_policies": "runs"}, "maneuver_policies.*not a file path.*load_maneuver_policies"),
        ({"maneuver_policies": Path("runs")}, "maneuver_policies.*not a file path.*load_maneuver_policies"),
    ],
)
def test_bad_config_fails_at_construction_naming_the_key(config, key):
    config.setdefault("maneuver_policies", stand_in_policies())
    with pytest.raises(ValueError, match=key):
        ManeuverSelectionEnv(config)


def test_stand_in_dict_must_have_every_stage_callable():
    policies = stand_in_policies()
    del policies["lane_change_right"]
    with pytest.raises(ValueError, match="lane_change_right"):
        ManeuverSelectionEnv({"maneuver_policies": policies})
    policies = stand_in_policies()
    policies["lane_keeping_left"] = "not callable"
    with pytest.raises(ValueError, match="lane_keeping_left"):
        ManeuverSelectionEnv({"maneuver_policies": policies})


def test_no_maneuver_policies_is_refused_naming_the_key_and_the_ways_to_get_them():
    for make_env in (ManeuverSelectionEnv, lambda: gym.make(ENV_ID), lambda: ManeuverSelectionEnv({"gamma": 0.9})):
        with pytest.raises(ValueError) as error:
            make_env()
        message = str(error.value)
        assert "'maneuver_policies': got None" in message
        assert "load_maneuver_policies" in message and "stand_in_policies()" in message


def test_the_options_env_drives_the_policies_it_is_given():
    policies = store.load_maneuver_policies()  # the shipped networks
    env = make(maneuver_policies=policies)
    assert env.policies == policies and env.policies is not policies  # its own dict of the same policies
    env.reset(options={"config": {"lane_keeping_duration": 10}})  # a reconfiguration keeps them
    assert all(env.policies[stage] is policies[stage] for stage in MANEUVER_STAGES)


def test_missing_shipped_policies_explain_how_to_get_them(tmp_path, monkeypatch):
    folder = tmp_path / "pretrained"
    monkeypatch.setattr(store, "pretrained_folder", lambda: folder)
    with pytest.raises(FileNotFoundError) as error:
        store.load_maneuver_policies()
    message = str(error.value)
    assert str(folder) in message and "make train-all" in message and "hrl-highway train" in message
    assert "stand_in_policies()" in message


def test_pretrained_folder_is_inside_the_installed_package():
    import hrl_highway

    assert store.pretrained_folder() == Path(hrl_highway.__file__).parent / "pretrained"


# ---------------------------------------------------------------------- trained networks (random here)
class SpacesEnv(gym.Env):
    def __init__(self, n_obs: int, n_actions: int):
        self.observation_space = spaces.Box(-np.inf, np.inf, (n_obs,), np.float32)
        self.action_space = spaces.Discrete(n_actions)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), 0.0, True, False, {}


def random_model(n_obs: int, n_actions: int = 9, seed: int = 0) -> A2C:
    """An untrained A2C with the paper's 2 x 256 ELU networks, perturbed so that actions vary."""
    model = A2C("MlpPolicy", SpacesEnv(n_obs, n_actions), seed=seed, device="cpu",
                policy_kwargs=dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), activation_fn=th.nn.ELU))
    gen = th.Generator().manual_seed(seed)
    with th.no_grad():
        for p in model.policy.parameters():
            p.add_(0.05 * th.randn(p.shape, generator=gen))
    return model


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    """A run folder of random A2C pairs for the four stages, and the models."""
    folder = tmp_path_factory.mktemp("run")
    models = {}
    for s, stage in enumerate(MANEUVER_STAGES):
        (folder / stage).mkdir()
        for r, role in enumerate(store.ROLES):
            n_obs, n_actions = store.stage_spaces(stage, role)
            models[stage, role] = random_model(n_obs, n_actions, seed=10 * s + r)
            models[stage, role].save(folder / stage / f"{role}.zip")
    return folder, models


def stage_obs(stage: str, role: str, n: int, seed: int) -> np.ndarray:
    """Random observations of the stage network's size, O(1) so that random networks vary their actions."""
    n_obs, _ = store.stage_spaces(stage, role)
    return (3.0 * np.random.default_rng(seed).standard_normal((n, n_obs))).astype(np.float32)


def test_loaded_networks_act_as_sb3_predict(run_folder):
    folder, models = run_folder
    env = make(maneuver_policies=store.load_maneuver_policies(folder), start_lane="right")
    for stage in MANEUVER_STAGES:
        networks = env.policies[stage]
        assert isinstance(networks, store.ManeuverNetworks)
        for role in store.ROLES:
            assert networks.files[role] == folder / stage / f"{role}.zip"
            obs = stage_obs(stage, role, 500, seed=len(stage) + len(role))
            expected, _ = models[stage, role].predict(obs, deterministic=True)
            actual = getattr(networks, role).predict(obs)
            assert len(set(expected.tolist())) > 1  # the test would be weak on constant actions
            assert np.array_equal(actual, expected)
        lateral, longitudinal = stage_obs(stage, "lateral", 20, 1), stage_obs(stage, "longitudinal", 20, 2)
        for lat, lon in zip(lateral, longitudinal, strict=True):
            action = networks({"lateral": lat, "longitudinal": lon})
            assert action.tolist() == [int(models[stage, "lateral"].predict(lat, deterministic=True)[0]),
                                       int(models[stage, "longitudinal"].predict(lon, deterministic=True)[0])]
    _, _, _, _, info = env.step(ms.LEFT_LANE_CHANGE)  # random networks drive; the step must run
    assert info["option_steps"] >= 1 and info["maneuver"] == "lane_change_left"


def test_npz_exports_beside_the_zips_are_preferred_unless_older(run_folder, tmp_path):
    folder, models = run_folder
    copy = tmp_path / "run"
    shutil.copytree(folder, copy)
    other = random_model(6, seed=99)  # same spaces as lane_keeping_left's lateral, other weights
    npz = copy / "lane_keeping_left" / "lateral.npz"
    NumpyPolicy.from_model(other).save_npz(npz)
    zip_file = copy / "lane_keeping_left" / "lateral.zip"
    os.utime(zip_file, (1_000_000, 1_000_000))
    obs = stage_obs("lane_keeping_left", "lateral", 300, seed=5)
    env = make(maneuver_policies=store.load_maneuver_policies(copy))
    assert env.policies["lane_keeping_left"].files["lateral"] == npz
    assert np.array_equal(env.policies["lane_keeping_left"].lateral.predict(obs), other.predict(obs, deterministic=True)[0])
    os.utime(npz, (500_000, 500_000))  # a stale export: the zip wins
    env = make(maneuver_policies=store.load_maneuver_policies(copy))
    assert env.policies["lane_keeping_left"].files["lateral"] == zip_file
    expected = models["lane_keeping_left", "lateral"].predict(obs, deterministic=True)[0]
    assert np.array_equal(env.policies["lane_keeping_left"].lateral.predict(obs), expected)


@pytest.mark.parametrize(
    "n_obs, n_actions, needed, found",
    [(17, 9, "Box(shape=(6,))", "Box(shape=(17,))"), (6, 5, "Discrete(9)", "Discrete(5)")],
)
def test_a_network_of_the_wrong_spaces_is_refused_naming_both_and_the_file(run_folder, tmp_path, n_obs, n_actions,
                                                                          needed, found):
    folder, _ = run_folder
    copy = tmp_path / "run"
    shutil.copytree(folder, copy)
    wrong = copy / "lane_keeping_left" / "lateral.zip"
    random_model(n_obs, n_actions).save(wrong)
    with pytest.raises(ValueError) as error:
        store.load_maneuver_policies(copy)
    message = str(error.value)
    assert str(wrong) in message and needed in message and found in message


def test_missing_files_and_folders_are_named(run_folder, tmp_path):
    folder, _ = run_folder
    copy = tmp_path / "run"
    shutil.copytree(folder, copy)
    (copy / "lane_change_right" / "longitudinal.zip").unlink()
    with pytest.raises(FileNotFoundError, match=str(copy / "lane_change_right" / "longitudinal.zip")):
        store.load_maneuver_policies(copy)
    shutil.rmtree(copy / "lane_change_right")
    with pytest.raises(FileNotFoundError, match=str(copy / "lane_change_right")):
        store.load_maneuver_policies(copy)


def test_env_with_npz_exports_runs_without_torch(run_folder, tmp_path):
    folder, _ = run_folder
    for stage in MANEUVER_STAGES:
        (tmp_path / stage).mkdir()
        for role in store.ROLES:
            NumpyPolicy.from_zip(folder / stage / f"{role}.zip").save_npz(tmp_path / stage / f"{role}.npz")
    code = textwrap.dedent(
        f"""
        import sys, gymnasium as gym
        import hrl_highway.envs
        from hrl_highway.agents.policy_store import load_maneuver_policies
        env = gym.make("{ENV_ID}", config={{"maneuver_policies": load_maneuver_policies({str(tmp_path)!r})}})
        env.reset(seed=0)
        obs, reward, terminated, truncated, info = env.step(0)
        print(info["option_steps"] >= 1, "torch" in sys.modules)
        """
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["True", "False"]


# ---------------------------------------------------------------------- rendering
def test_rgb_array_render_and_option_frames_for_a_video_recorder():
    env = ManeuverSelectionEnv({"maneuver_policies": stand_in_policies(), "lane_keeping_duration": 12},
                               render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8

    class Recorder:
        recording = True
        frames_per_sec = 0

        def __init__(self):
            self.frames = 0

        def _capture_frame(self):
            self.frames += 1
            env.render()

    recorder = Recorder()
    env.set_record_video_wrapper(recorder)
    env.step(ms.DRIVING_IN_LANE)
    assert recorder.frames == 11  # every step of the option but its last, which the wrapper itself records


# ---------------------------------------------------------------------- the rule-based master
class _LaneMasks:
    """Stands for an options env: ``unwrapped.action_masks()`` of a car in ``lane``."""

    def __init__(self, lane: int) -> None:
        self.unwrapped, self.lane = self, lane

    def action_masks(self) -> np.ndarray:
        return np.array([True, self.lane == RIGHT, self.lane == LEFT])


def _master_obs(**values: float) -> np.ndarray:
    indicators = dict.fromkeys(NAMES, 0.0)
    indicators.update({"V": 90.0, "D_LF": 150.0, "D_LB": 150.0, "D_RF": 150.0, "D_RB": 150.0, "V_LF": 110.0,
                       "V_LB": 110.0, "V_RF": 90.0, "V_RB": 90.0, "L_D": RIGHT, "D_D": 900.0})
    indicators.update(values)
    return network_input(np.array([indicators[name] for name in NAMES]), SUBSETS["master"])


def test_rule_based_master_changes_left_only_into_a_gap_and_far_from_the_destination():
    rule, blind = RuleBasedMaster(approach=450.0, gap=15.0, margin=300.0), RuleBasedMaster(approach=450.0)
    right = _LaneMasks(RIGHT)
    assert rule(_master_obs(L_C=RIGHT), right) == ms.LEFT_LANE_CHANGE
    # a faster car 20 m behind in the left lane closes in at 20 km/h: 15 m + 2 s x 5.6 m/s > 20 m
    alongside = _master_obs(L_C=RIGHT, D_LB=20.0, V_LB=110.0)
    assert rule(alongside, right) == ms.DRIVING_IN_LANE and blind(alongside, right) == ms.LEFT_LANE_CHANGE
    assert rule(_master_obs(L_C=RIGHT, D_LB=30.0, V_LB=110.0), right) == ms.LEFT_LANE_CHANGE
    # 600 m to go: beyond the approach, within approach + margin, so it stays in the destination lane
    assert rule(_master_obs(L_C=RIGHT, D_D=600.0), right) == ms.DRIVING_IN_LANE
    assert blind(_master_obs(L_C=RIGHT, D_D=600.0), right) == ms.LEFT_LANE_CHANGE


def test_rule_based_master_returns_to_the_destination_lane_when_there_is_room():
    rule, left = RuleBasedMaster(approach=450.0, gap=15.0, margin=300.0), _LaneMasks(LEFT)
    assert rule(_master_obs(L_C=LEFT, D_D=900.0), left) == ms.DRIVING_IN_LANE
    assert rule(_master_obs(L_C=LEFT, D_D=400.0), left) == ms.RIGHT_LANE_CHANGE
    # closing in at 40 km/h on a car 30 m ahead in the right lane: 15 m + 2 s x 11.1 m/s > 30 m
    assert rule(_master_obs(L_C=LEFT, D_D=400.0, V=110.0, D_RF=30.0, V_RF=70.0), left) == ms.DRIVING_IN_LANE
    assert rule(_master_obs(L_C=LEFT, D_D=400.0, D_RB=10.0), left) == ms.DRIVING_IN_LANE
    assert rule(_master_obs(L_C=LEFT, D_D=400.0, L_D=LEFT), left) == ms.DRIVING_IN_LANE
