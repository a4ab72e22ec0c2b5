"""Inference speed of the frozen networks: :class:`~hrl_highway.agents.numpy_policy.NumpyPolicy` against SB3.

- :func:`benchmark_numpy_vs_torch`: one deterministic action on a single observation, ``NumpyPolicy.predict``
  against ``model.predict`` and the raw torch actor forward;
- :func:`benchmark_inference`: a 40 Hz option step of ``ManeuverSelection-v0`` with its maneuver networks run by
  NumpyPolicy, by SB3's ``model.predict`` and by the stand-in controllers (the env's own cost).

Run with ``hrl-highway bench-inference [--steps N] [--seed S] [--calls N]``.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import A2C

from hrl_highway.agents.numpy_policy import NumpyPolicy
from hrl_highway.agents.policy_store import load_maneuver_policies, stage_spaces
from hrl_highway.envs.controllers import stand_in_policies
from hrl_highway.envs.maneuver_selection import (
    DRIVING_IN_LANE,
    MANEUVER_STAGES,
    ManeuverPolicy,
    ManeuverSelectionEnv,
)
from hrl_highway.envs.registry import ROLES


def benchmark_numpy_vs_torch(n_calls: int = 2000, seed: int = 0, torch_threads: int = 1) -> dict[str, float]:
    """
    Time one deterministic action on a single observation, NumpyPolicy vs SB3, for the maneuver-network shape:
    17 inputs, policy net 2 x 256 ELU, ``MultiDiscrete([9, 9])`` actions (an untrained ``A2C`` ``MlpPolicy``).

    Prints and returns mean microseconds per call for
    ``NumpyPolicy.predict``, ``model.predict(obs, deterministic=True)`` and, as a lower bound for any torch path,
    the raw actor forward ``action_net(policy_net(x)).argmax`` under ``torch.inference_mode()``.

    :param n_calls: Timed calls per variant (after 100 warm-up calls)
    :param seed: Seed of the model and of the observations
    :param torch_threads: ``torch.set_num_threads`` value (env workers use 1)
    :return: ``{"numpy_us": ..., "sb3_predict_us": ..., "torch_forward_us": ...}``
    """
    th.set_num_threads(torch_threads)

    class _ManeuverShapedEnv(gym.Env):
        observation_space = spaces.Box(-np.inf, np.inf, (17,), np.float32)
        action_space = spaces.MultiDiscrete([9, 9])

        def reset(self, *, seed: int | None = None, options: dict | None = None):
            super().reset(seed=seed)
            return np.zeros(17, np.float32), {}

        def step(self, action):
            return np.zeros(17, np.float32), 0.0, True, False, {}

    model = A2C(
        "MlpPolicy",
        _ManeuverShapedEnv(),
        policy_kwargs=dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), activation_fn=th.nn.ELU),
        seed=seed,
        device="cpu",
    )
    np_policy = NumpyPolicy.from_model(model)
    observations = np.random.default_rng(seed).normal(size=(n_calls, 17)).astype(np.float32)

    def time_per_call(fn) -> float:
        for obs in observations[:100]:
            fn(obs)
        start = time.perf_counter()
        for obs in observations:
            fn(obs)
        return (time.perf_counter() - start) / n_calls * 1e6

    policy = model.policy

    def torch_forward(obs: np.ndarray) -> np.ndarray:
        with th.inference_mode():
            logits = policy.action_net(policy.mlp_extractor.policy_net(th.from_numpy(obs)[None]))
            return th.stack([s.argmax(dim=1) for s in th.split(logits, [9, 9], dim=1)], dim=1)[0].numpy()

    # Sanity check before timing: same actions
    for obs in observations[:200]:
        assert np.array_equal(np_policy.predict(obs), model.predict(obs, deterministic=True)[0])
    results = {
        "numpy_us": time_per_call(np_policy.predict),
        "sb3_predict_us": time_per_call(lambda obs: model.predict(obs, deterministic=True)),
        "torch_forward_us": time_per_call(torch_forward),
    }
    print(
        f"Single observation, 17 -> 256 -> 256 (ELU) -> MultiDiscrete([9, 9]), {n_calls} calls, "
        f"torch threads={torch_threads}, numpy {np.__version__}, torch {th.__version__}:\n"
        f"  NumpyPolicy.predict                      {results['numpy_us']:8.1f} us/call\n"
        f"  model.predict(deterministic=True)        {results['sb3_predict_us']:8.1f} us/call"
        f"  ({results['sb3_predict_us'] / results['numpy_us']:.1f}x)\n"
        f"  raw torch actor forward (inference_mode) {results['torch_forward_us']:8.1f} us/call"
        f"  ({results['torch_forward_us'] / results['numpy_us']:.1f}x)"
    )
    return results


def benchmark_inference(n_inner_steps: int = 20_000, seed: int = 0, torch_threads: int = 1) -> dict[str, float]:
    """Time per 40 Hz option step with the maneuver networks run by NumpyPolicy vs SB3's ``model.predict``.

    Untrained A2C pairs with the paper's networks (2 x 256 ELU, separate policy and value nets) for the four
    stages are saved to a temporary run folder; the policy store loads them for one env (NumpyPolicy), and a
    second env gets the same models as callables around ``model.predict(obs, deterministic=True)``. Both run the same seeded
    master steps (alternately driving in lane and the available lane change) until ``n_inner_steps`` 40 Hz
    steps are done; the stand-in controllers give the cost of the env itself.

    :param n_inner_steps: 40 Hz steps per variant
    :param seed: seed of the models and of the env resets
    :param torch_threads: ``torch.set_num_threads`` for SB3's predict
    :return: microseconds per 40 Hz step, keys ``numpy``, ``torch`` and ``stand_in``
    """
    th.set_num_threads(torch_threads)

    class _SpacesEnv(gym.Env):
        def __init__(self, n_obs: int, n_actions: int) -> None:
            self.observation_space = spaces.Box(-np.inf, np.inf, (n_obs,), np.float32)
            self.action_space = spaces.Discrete(n_actions)

    def sb3_pair(lateral: A2C, longitudinal: A2C) -> ManeuverPolicy:
        def policy(observation: dict[str, np.ndarray]) -> np.ndarray:
            return np.array([int(lateral.predict(observation["lateral"], deterministic=True)[0]),
                             int(longitudinal.predict(observation["longitudinal"], deterministic=True)[0])])

        return policy

    def run(policies: Any) -> float:
        env = ManeuverSelectionEnv({"maneuver_policies": policies})
        env.reset(seed=seed)
        inner, decision, start = 0, 0, time.perf_counter()
        while inner < n_inner_steps:
            masks = env.action_masks()
            action = DRIVING_IN_LANE if decision % 2 == 0 else int(np.flatnonzero(masks[1:])[0]) + 1
            _, _, terminated, truncated, info = env.step(action)
            inner += info["option_steps"]
            decision += 1
            if terminated or truncated:
                env.reset()
        return (time.perf_counter() - start) / inner * 1e6

    kwargs = dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), activation_fn=th.nn.ELU)
    with tempfile.TemporaryDirectory() as folder:
        models = {}
        for stage in MANEUVER_STAGES:
            os.makedirs(os.path.join(folder, stage))
            for role in ROLES:
                models[stage, role] = A2C("MlpPolicy", _SpacesEnv(*stage_spaces(stage, role)), seed=seed,
                                          device="cpu", policy_kwargs=kwargs)
                models[stage, role].save(os.path.join(folder, stage, f"{role}.zip"))
        return {
            "numpy": run(load_maneuver_policies(folder)),
            "torch": run({stage: sb3_pair(models[stage, "lateral"], models[stage, "longitudinal"]) for stage in MANEUVER_STAGES}),
            "stand_in": run(stand_in_policies()),
        }


def _bench_inference(args: argparse.Namespace) -> int:
    benchmark_numpy_vs_torch(args.calls, args.seed)
    times = benchmark_inference(args.steps, args.seed)
    for name, us in times.items():
        print(f"{name:>9}: {us:7.1f} us per 40 Hz option step ({1e6 / us:8.0f} steps/s)")
    print(f"NumpyPolicy saves {times['torch'] - times['numpy']:.1f} us per step "
          f"({times['torch'] / times['numpy']:.1f}x faster than model.predict)")
    return 0


def add_bench_inference_parser(subparsers: argparse._SubParsersAction) -> None:
    """The command ``bench-inference``."""
    parser = subparsers.add_parser("bench-inference", help="the frozen networks' NumpyPolicy against SB3's predict")
    parser.add_argument("--steps", type=int, default=20_000, help="40 Hz option steps per variant (default 20000)")
    parser.add_argument("--calls", type=int, default=2_000, help="single-observation calls per variant (default 2000)")
    parser.add_argument("--seed", type=int, default=0)
    parser.set_defaults(func=_bench_inference)
