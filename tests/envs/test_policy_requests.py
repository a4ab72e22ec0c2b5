"""Batched frozen networks: envs stepped together (``vec_env: batched``) give the trajectories of envs stepped alone."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import hrl_highway.envs  # noqa: F401  (registration)
from hrl_highway.agents.policy_store import (
    ManeuverNetworks,
    load_handover_policy,
    load_maneuver_policies,
    load_network,
    pretrained_folder,
)
from hrl_highway.agents.vec_env import (
    MultiEnvSubprocVecEnv,
    _requests_env,
    make_maneuver_vec_env,
    prepare_steps,
)
from hrl_highway.envs.policy_requests import PolicyRequest, drive, drive_lockstep
from hrl_highway.run_folder import recorded_env_config

N_ENVS = 6


def assert_same_obs(a, b) -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for key in a:
            np.testing.assert_array_equal(a[key], b[key])
    else:
        np.testing.assert_array_equal(a, b)


def assert_same_info(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key in a:
        if key == "terminal_observation":
            assert_same_obs(a[key], b[key])
        elif key == "episode":  # the Monitor's episode statistics: its wall-clock time differs
            assert a[key]["r"] == b[key]["r"] and a[key]["l"] == b[key]["l"]
        else:
            assert np.array_equal(np.asarray(a[key], dtype=object), np.asarray(b[key], dtype=object)), key


@pytest.fixture
def batch_sizes(monkeypatch):
    """The sizes of the batches that ManeuverNetworks.predict_batch answered."""
    sizes: list[int] = []
    original = ManeuverNetworks.predict_batch

    def recording(self, observations):
        sizes.append(len(observations))
        return original(self, observations)

    monkeypatch.setattr(ManeuverNetworks, "predict_batch", recording)
    return sizes


def lane_change_actions(networks: ManeuverNetworks, obs: dict[str, np.ndarray]) -> np.ndarray:
    """The shipped lane-change networks' actions for a batch of observations (they complete changes, so hand-overs
    are driven)."""
    return networks.predict_batch([{key: obs[key][i] for key in obs} for i in range(len(obs["lateral"]))])


@pytest.mark.parametrize("env_id", ["hrl_highway/LaneChangeLeft-v0", "hrl_highway/LaneChangeRight-v0"])
def test_batched_lane_change_hand_overs_give_the_single_env_trajectories(env_id, batch_sizes):
    stage = "lane_change_left" if env_id.endswith("Left-v0") else "lane_change_right"
    driver = ManeuverNetworks(*(load_network(pretrained_folder(), stage, role)[0] for role in ("lateral", "longitudinal")))
    # the shipped networks, on the car they learned on (its lateral-acceleration limiter, docs/decisions.md#d41)
    car = {k: v for k, v in recorded_env_config(pretrained_folder(), stage).items() if k == "lateral_acceleration_limit"}
    config = {"start_in_acceptable_gap": True, "handover_policy": load_handover_policy(stage), **car}
    batched = make_maneuver_vec_env(env_id, n_envs=N_ENVS, n_workers=1, env_kwargs={"config": config}, seed=5,
                                    vec_env="batched")
    singles = [gym.make(env_id, config=config) for _ in range(N_ENVS)]
    try:
        assert isinstance(batched, MultiEnvSubprocVecEnv) and batched.batch_policies and not batched.processes
        obs = batched.reset()
        single_obs = [env.reset(seed=5 + i)[0] for i, env in enumerate(singles)]
        for i in range(N_ENVS):
            assert_same_obs({k: obs[k][i] for k in obs}, single_obs[i])
        successes = failures = 0
        rng = np.random.default_rng(0)
        for _ in range(150):
            actions = lane_change_actions(driver, obs)
            wild = rng.random(N_ENVS) < 0.3  # hard steering at times
            actions[wild, 0] = 8 * rng.integers(0, 2, int(wild.sum()))
            actions[:2, 0] = (0, 8)  # two envs always steer hard, one of them to the far side: failures, whatever
            # the shipped networks do
            obs, rewards, dones, infos = batched.step(actions)
            for i, env in enumerate(singles):
                o, r, terminated, truncated, info = env.step(actions[i])
                assert r == rewards[i] and (terminated or truncated) == dones[i]
                assert_same_obs(o, infos[i]["terminal_observation"] if dones[i] else {k: obs[k][i] for k in obs})
                expected = {k: v for k, v in infos[i].items() if k not in ("terminal_observation", "TimeLimit.truncated", "episode")}
                assert_same_info(info, expected)
                if dones[i]:
                    successes += bool(info.get("success"))
                    failures += not info.get("success")
                    assert_same_obs(env.reset()[0], {k: obs[k][i] for k in obs})
        assert successes >= 10 and failures >= 1  # hand-overs and failures were driven
        assert max(batch_sizes) >= 2  # some hand-overs were driven together, their networks batched
    finally:
        batched.close()
        for env in singles:
            env.close()


def test_batched_options_give_the_single_env_trajectories(batch_sizes):
    env_id = "hrl_highway/ManeuverSelection-v0"
    config = {"maneuver_policies": load_maneuver_policies(), "mask": "safe", "destination_approach": 600.0}
    batched = make_maneuver_vec_env(env_id, n_envs=N_ENVS, n_workers=1, env_kwargs={"config": config}, seed=9,
                                    vec_env="batched")
    singles = [gym.make(env_id, config=config) for _ in range(N_ENVS)]
    try:
        obs = batched.reset()
        for i, env in enumerate(singles):
            assert_same_obs(env.reset(seed=9 + i)[0], obs[i])
        rng = np.random.default_rng(1)
        episodes = lane_changes = 0
        for _ in range(25):
            masks = np.array(batched.env_method("action_masks"))
            assert np.array_equal(masks, np.array([env.unwrapped.action_masks() for env in singles]))
            actions = np.array([rng.choice(np.flatnonzero(m)) for m in masks])
            obs, rewards, dones, infos = batched.step(actions)
            for i, env in enumerate(singles):
                o, r, terminated, truncated, info = env.step(actions[i])
                assert r == rewards[i] and (terminated or truncated) == dones[i]
                assert_same_obs(o, infos[i]["terminal_observation"] if dones[i] else obs[i])
                expected = {k: v for k, v in infos[i].items() if k not in ("terminal_observation", "TimeLimit.truncated", "episode")}
                assert_same_info(info, expected)
                lane_changes += info["maneuver"].startswith("lane_change")
                if dones[i]:
                    episodes += 1
                    assert_same_obs(env.reset()[0], obs[i])
        assert episodes >= 1 and lane_changes >= 5
        assert max(batch_sizes) >= 3
    finally:
        batched.close()
        for env in singles:
            env.close()


def test_a_row_of_a_batch_is_bitwise_the_single_observations_answer():
    policy = load_maneuver_policies(pretrained_folder())["lane_keeping_right"].lateral
    x = np.random.default_rng(2).normal(size=(17, policy.obs_shape[0])).astype(np.float32)
    batch = policy.logits(x)
    for i in range(len(x)):
        assert np.array_equal(policy.logits(x[i]), batch[i])
        assert np.array_equal(policy.logits(x[i : i + 2]), batch[i : i + 2])
    # BLAS kernels change with the number of rows (OpenBLAS's small-matrix kernels on some CPUs up to a few dozen)
    x = np.random.default_rng(3).normal(size=(96, policy.obs_shape[0])).astype(np.float32)
    batch = policy.logits(x)
    for rows in range(1, len(x) + 1):
        assert np.array_equal(policy.logits(x[:rows]), batch[:rows]), rows


def test_networks_are_loaded_once_per_process_and_shared():
    first = load_maneuver_policies(pretrained_folder())
    second = load_maneuver_policies(pretrained_folder())
    assert first["lane_change_left"] is not second["lane_change_left"]
    assert first["lane_change_left"].batch_key == second["lane_change_left"].batch_key
    assert first["lane_change_left"].batch_key != first["lane_change_right"].batch_key


class _Counting:
    """A policy answering the observation's ``x`` plus ``offset``; batchable if ``key`` is given."""

    def __init__(self, offset: int, key=None) -> None:
        self.offset, self.calls, self.batches = offset, 0, []
        if key is not None:
            self.batch_key = key

    def __call__(self, observation):
        self.calls += 1
        return observation["x"] + self.offset

    def predict_batch(self, observations):
        self.batches.append(len(observations))
        return [o["x"] + self.offset for o in observations]


def _requests(policy, n: int, start: int):
    total = 0
    for k in range(n):
        total += yield PolicyRequest(policy, {"x": start + k})
    return total


def test_drive_lockstep_batches_equal_keys_and_calls_the_others_alone():
    batchable, alone = _Counting(100, key="same"), _Counting(1000)
    generators = {0: _requests(batchable, 3, 0), 1: _requests(batchable, 1, 10), 2: _requests(alone, 2, 20),
                  3: _requests(batchable, 0, 0)}
    expected = {0: 300 + 0 + 1 + 2, 1: 110, 2: 2000 + 20 + 21, 3: 0}
    assert drive_lockstep(generators) == expected
    assert batchable.batches == [2] and batchable.calls == 2 and alone.calls == 2  # a batch of one: called
    assert drive(_requests(alone, 2, 20)) == expected[2]


def test_prepared_steps_only_through_transparent_wrappers():
    env = gym.make("hrl_highway/LaneChangeLeft-v0")
    clipped = gym.wrappers.ClipReward(gym.make("hrl_highway/LaneChangeLeft-v0"), -1.0, 1.0)
    assert _requests_env(env) is env.unwrapped
    assert _requests_env(clipped) is None  # not known to be transparent: stepped as usual
    env.reset(seed=0)
    clipped.reset(seed=0)
    assert prepare_steps([env, clipped], [np.array([4, 4]), np.array([4, 4])]) == 1
    assert env.unwrapped.prepared_step is not None and clipped.unwrapped.prepared_step is None
    prepared = env.unwrapped.prepared_step
    assert env.step(np.array([4, 4])) is prepared and env.unwrapped.prepared_step is None


def _trained_weights(layout: str) -> list[np.ndarray]:
    from hrl_highway.agents.maneuver_a2c import ManeuverA2C

    # the shipped hand-over networks, pickled with the config to the worker process of the second block of envs
    config = {"start_in_acceptable_gap": True, "handover_policy": load_handover_policy("lane_change_left")}
    model = ManeuverA2C("hrl_highway/LaneChangeLeft-v0", n_envs=4, vec_env=layout, n_workers=2, seed=3,
                        env_kwargs={"config": config},
                        policy_kwargs={"net_arch": [16]})
    try:
        model.learn(400)
        return [p.detach().numpy().copy() for role in ("lateral", "longitudinal")
                for p in model.learners[role].policy.parameters()]
    finally:
        model.env.close()


def test_maneuver_a2c_learns_the_same_weights_on_the_batched_layout():
    multi, batched = _trained_weights("multi"), _trained_weights("batched")
    assert len(multi) == len(batched)
    for a, b in zip(multi, batched, strict=True):
        np.testing.assert_array_equal(a, b)


def test_maskable_ppo_trains_on_the_batched_options_env():
    from sb3_contrib import MaskablePPO

    config = {"maneuver_policies": load_maneuver_policies(), "mask": "safe"}
    venv = make_maneuver_vec_env("hrl_highway/ManeuverSelection-v0", n_envs=2, env_kwargs={"config": config},
                                 seed=0, vec_env="batched")
    try:
        model = MaskablePPO("MlpPolicy", venv, n_steps=8, batch_size=16, n_epochs=1, seed=0,
                            policy_kwargs={"net_arch": [16]})
        model.learn(16)
        assert model.num_timesteps == 16
    finally:
        venv.close()


def test_an_env_that_raises_leaves_no_prepared_step_behind():
    from hrl_highway.agents.vec_env import _InProcessConnection

    def wrapped():  # behind a wrapper not known to be transparent: stepped as usual, after the other was prepared
        return gym.wrappers.ClipReward(gym.make("hrl_highway/LaneChangeLeft-v0"), -200.0, 200.0)

    def lane_change():
        return gym.make("hrl_highway/LaneChangeLeft-v0")

    block = _InProcessConnection([wrapped, lane_change], batch_policies=True)
    block.send(("reset", [(0, None), (1, None)]))
    assert block.recv()[0]
    assert [base is not None for base in block.block._request_bases] == [False, True]
    # the first env's action is invalid: its step raises before the second env's step returns its prepared result
    block.send(("step", [np.array([4, 99]), np.array([4, 4])]))
    ok, (error, _) = block.recv()
    assert not ok and isinstance(error, ValueError) and "outside MultiDiscrete" in str(error)
    assert block.block.envs[1].unwrapped.prepared_step is None
    steps = block.block.envs[1].unwrapped.steps
    block.send(("step", [np.array([4, 4]), np.array([4, 4])]))
    ok, (_, rewards, _, _, _) = block.recv()
    assert ok and rewards.shape == (2,) and block.block.envs[1].unwrapped.steps == steps + 1


def test_the_envs_of_a_worker_share_the_policies_of_their_config():
    """A config's policies reach a worker pickled once with its block of envs: they share them, so that their
    requests batch together."""
    config = {"handover_policy": load_handover_policy("lane_change_left")}
    venv = make_maneuver_vec_env("hrl_highway/LaneChangeLeft-v0", n_envs=3, n_workers=1, step_in_process=False,
                                 env_kwargs={"config": config}, vec_env="batched")
    try:
        assert len(venv.processes) == 1
        venv.reset()
        first, *others = venv.get_attr("handover_policy")  # the worker's one answer, pickled at once
        assert all(other is first for other in others) and first is not config["handover_policy"]
        assert first.files == config["handover_policy"].files
    finally:
        venv.close()
