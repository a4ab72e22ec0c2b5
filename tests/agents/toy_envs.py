"""
Toy environment with the maneuver-env contract of ``hrl_highway.envs`` (for the agent tests and benchmarks).

Contract: action ``MultiDiscrete([9, 9])`` = (steering index, acceleration index); observation
``Dict(lateral=Box(float32), longitudinal=Box(float32))``; ``info["rewards"] = {"lateral": r_lat,
"longitudinal": r_lon}`` with the scalar reward their sum; ``info`` also has ``crashed``,
``lane_departure``, ``speed`` (m/s) and, when ``report_success``, ``completed`` and at the episode end
``success``.

The task is two independent contextual bandits: each step draws a target steering index and a target
acceleration index; ``obs["lateral"][:9]`` is the one-hot steering target, ``obs["longitudinal"][:9]``
the one-hot acceleration target (the remaining entries are the episode progress, then zeros). The
lateral reward is 1 when the steering index hits its target, else 0, and likewise for the longitudinal
reward, so each learner can only earn its own reward (chance level: 1/9 per step).

Episodes last exactly ``episode_length`` steps. The episode counter of an env starts at the seed of
its first seeded reset, so with ``make_vec_env(seed=s)`` env ``i`` starts at ``s + i``; episode ``k``
crashes (terminates with ``crashed=True`` on its last step) when ``k % crash_period == crash_period - 1``
and departs its lane (``lane_departure=True`` on its first step, no termination) when
``k % lane_departure_period == lane_departure_period - 1``; all other episodes are truncated by the time
limit. With ``n_envs`` a multiple of both periods, each round of episodes therefore has crash rate
``1 / crash_period`` and lane-departure rate ``1 / lane_departure_period`` exactly, and with
``report_success`` the success rate is ``1 - 1 / crash_period``.
"""

import time
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

N_ACTIONS = 9
TOY_ENV_ID = "hrl_highway_toy/ToyManeuver-v0"


class ToyManeuverEnv(gym.Env):
    """
    See the module docstring.

    :param lateral_dim: Size of ``obs["lateral"]`` (at least 10)
    :param longitudinal_dim: Size of ``obs["longitudinal"]`` (at least 10)
    :param episode_length: Steps per episode
    :param crash_period: Every ``crash_period``-th episode crashes (0: never)
    :param lane_departure_period: Every ``lane_departure_period``-th episode departs its lane (0: never)
    :param report_success: Whether to report ``completed``/``success`` like a lane-change env
    :param speed: The constant ``info["speed"]`` in m/s
    :param step_cost_us: Busy-wait this many microseconds per step, to mimic the cost of the real env
    :param render_mode: Unused (no rendering)
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        lateral_dim: int = 12,
        longitudinal_dim: int = 10,
        episode_length: int = 5,
        crash_period: int = 4,
        lane_departure_period: int = 2,
        report_success: bool = False,
        speed: float = 25.0,
        step_cost_us: float = 0.0,
        render_mode: str | None = None,
    ):
        super().__init__()
        assert lateral_dim > N_ACTIONS and longitudinal_dim > N_ACTIONS
        self.observation_space = spaces.Dict(
            {
                "lateral": spaces.Box(-1.0, 1.0, shape=(lateral_dim,), dtype=np.float32),
                "longitudinal": spaces.Box(-1.0, 1.0, shape=(longitudinal_dim,), dtype=np.float32),
            }
        )
        self.action_space = spaces.MultiDiscrete([N_ACTIONS, N_ACTIONS])
        self.episode_length = episode_length
        self.crash_period = crash_period
        self.lane_departure_period = lane_departure_period
        self.report_success = report_success
        self.speed = speed
        self.step_cost_us = step_cost_us
        self.render_mode = render_mode
        self._episode = -1
        self._t = 0
        self._targets = np.zeros(2, dtype=np.int64)

    def _is_every(self, period: int) -> bool:
        return period > 0 and self._episode % period == period - 1

    def _observation(self) -> dict[str, np.ndarray]:
        obs = {}
        for i, key in enumerate(("lateral", "longitudinal")):
            vector = np.zeros(self.observation_space[key].shape, dtype=np.float32)
            vector[self._targets[i]] = 1.0
            vector[N_ACTIONS] = self._t / self.episode_length
            obs[key] = vector
        return obs

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._episode = seed if seed is not None else self._episode + 1
        self._t = 0
        self._targets = self.np_random.integers(N_ACTIONS, size=2)
        return self._observation(), {"speed": self.speed}

    def step(self, action: np.ndarray):
        if self.step_cost_us > 0:
            deadline = time.perf_counter() + self.step_cost_us * 1e-6
            while time.perf_counter() < deadline:
                pass
        hits = np.asarray(action) == self._targets
        r_lat, r_lon = float(hits[0]), float(hits[1])
        self._t += 1
        last_step = self._t >= self.episode_length
        crashed = last_step and self._is_every(self.crash_period)
        info: dict[str, Any] = {
            "rewards": {"lateral": r_lat, "longitudinal": r_lon},
            "crashed": crashed,
            "collision_kind": "rear_end" if crashed else None,
            "lane_departure": self._t == 1 and self._is_every(self.lane_departure_period),
            "speed": self.speed,
        }
        if self.report_success:
            info["completed"] = last_step and not crashed
            if last_step:
                info["success"] = not crashed
                info["courteous"] = self._is_every(2)  # every other change imposes on its new follower
        self._targets = self.np_random.integers(N_ACTIONS, size=2)
        return self._observation(), r_lat + r_lon, crashed, last_step and not crashed, info


if TOY_ENV_ID not in gym.registry:
    gym.register(TOY_ENV_ID, entry_point=ToyManeuverEnv)
