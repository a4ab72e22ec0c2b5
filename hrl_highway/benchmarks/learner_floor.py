"""The learners' floor: ``hrl-highway bench-floor`` (:func:`run_floor`).

How much CPU each stage's learner needs for its profile's budget if the simulator cost nothing. Each stage's
learner (the profile's class and hyperparameters, one torch thread as in training) learns on 32
:class:`FreeEnv` copies of its training env: the same observation and action spaces, zero observations and
rewards, no simulation. What it spends per learner step (its rollouts' forward passes, its buffers and its
updates: PPO's epochs over minibatches, A2C's one step per rollout) does not depend on what the env computes, so
that cost times the stage's ``total_timesteps`` is a lower bound on the CPU its training takes, whatever is done to
the simulator::

    hrl-highway bench-floor

The table's last lines compare the sum with what a run of ``train-all`` has on two cores: the stages' learners
alone, at one core each, cannot take less wall time than their sum over the cores, and a stage's learner is one
sequential process (its updates wait for its rollouts), so no run is shorter than the longest stage's floor.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from hrl_highway.agents.maneuver_a2c import ManeuverA2C
from hrl_highway.benchmarks.simulation import stage_env
from hrl_highway.config import learner_class, load_config
from hrl_highway.envs import registry
from hrl_highway.pipeline import learner_kwargs
from hrl_highway.tables import markdown_table

#: the stages of ``train-all``, in its order
FLOOR_STAGES = tuple(registry.STAGES)


class FreeEnv(gym.Env):
    """An env with given spaces that costs nothing: zero observations (inside the space), zero rewards, the info
    keys the learners read (``rewards`` of both networks, ``crashed``, ``lane_departure``, ``speed``), every action
    allowed (``action_masks``), episodes of ``episode_length`` steps, then truncated.

    :param observation_space: the space of the env it stands for
    :param action_space: the same
    :param episode_length: steps per episode
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Space, episode_length: int = 100):
        super().__init__()
        if episode_length < 1:
            raise ValueError(f"episode_length: got {episode_length!r}, allowed: an integer >= 1")
        self.observation_space = observation_space
        self.action_space = action_space
        self.episode_length = episode_length
        self._observation = self._inside(observation_space)
        self._t = 0

    @classmethod
    def _inside(cls, space: spaces.Space) -> Any:
        """Zeros clipped into the space's bounds."""
        if isinstance(space, spaces.Dict):
            return {key: cls._inside(sub) for key, sub in space.spaces.items()}
        if isinstance(space, spaces.Box):
            return np.clip(np.zeros(space.shape, dtype=space.dtype), space.low, space.high).astype(space.dtype)
        raise TypeError(f"FreeEnv: observation space {space!r} not supported (Box or Dict of Box)")

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        self._t = 0
        return self._observation, {"speed": 0.0}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        self._t += 1
        info = {"rewards": {role: 0.0 for role in registry.ROLES}, "crashed": False, "lane_departure": False,
                "speed": 0.0}
        return self._observation, 0.0, False, self._t >= self.episode_length, info

    def action_masks(self) -> np.ndarray:
        """Every action allowed (a discrete master's learner asks)."""
        n = self.action_space.n if isinstance(self.action_space, spaces.Discrete) else int(np.sum(self.action_space.nvec))
        return np.ones(n, dtype=bool)


def free_vec_env(stage_name: str, n_envs: int = 32, profile: str = "default") -> DummyVecEnv:
    """``n_envs`` :class:`FreeEnv` copies of the stage's training env (its spaces read off one real env), each in a
    ``Monitor``, in SB3's ``DummyVecEnv``."""
    env_id, config = stage_env(stage_name, profile)
    real = gym.make(env_id, config=config)
    observation_space, action_space = real.observation_space, real.action_space
    real.close()
    return DummyVecEnv([lambda: Monitor(FreeEnv(observation_space, action_space)) for _ in range(n_envs)])


def learner_floor(stage_name: str, timesteps: int, warmup_timesteps: int, n_envs: int = 32, seed: int = 0,
                  profile: str = "default") -> dict[str, Any]:
    """CPU per learner step of the stage's learner on :func:`free_vec_env`, and that times the stage's budget.

    :param stage_name: a stage of the registry
    :param timesteps: timed learner steps (the master's: decisions), all envs together
    :param warmup_timesteps: untimed steps before (the first rollout, torch's first calls)
    :param n_envs: envs of the vec env (the profiles' 32)
    :param seed: seed of the learner
    :param profile: the profile whose hyperparameters and budget are used
    :return: ``stage``, ``learner``, ``budget`` (the stage's ``total_timesteps``), ``cpu_us_per_step`` (this process's
        CPU time per learner step), ``steps_per_s`` (wall), ``floor_cpu_s`` (``budget`` times the CPU per step)
    """
    if timesteps < 1:
        raise ValueError(f"timesteps: got {timesteps!r}, allowed: an integer >= 1")
    th.set_num_threads(1)  # as the pipeline's learners
    stage = load_config(profile).stages[stage_name]
    venv = free_vec_env(stage_name, n_envs=n_envs, profile=profile)
    try:
        if stage.learner == "maneuver_a2c":
            model = ManeuverA2C(venv, seed=seed, **learner_kwargs(stage))
        else:
            model = learner_class(stage.learner)("MlpPolicy", venv, seed=seed, **learner_kwargs(stage))
        if warmup_timesteps > 0:
            model.learn(warmup_timesteps)
        start_steps = model.num_timesteps
        wall, cpu = time.perf_counter(), time.process_time()
        model.learn(timesteps, reset_num_timesteps=False)
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        steps = model.num_timesteps - start_steps
    finally:
        venv.close()
    cpu_per_step = cpu / steps
    return {"stage": stage_name, "learner": stage.learner, "budget": stage.total_timesteps,
            "cpu_us_per_step": 1e6 * cpu_per_step, "steps_per_s": steps / wall,
            "floor_cpu_s": stage.total_timesteps * cpu_per_step}


def format_floor_table(rows: list[dict[str, Any]], cores: int = 2) -> str:
    """The table of ``bench-floor`` (Markdown) and its bounds on a run's wall time with ``cores`` cores.

    :param rows: rows of :func:`learner_floor`
    :param cores: cores of the machine the bound is for
    """
    lines = ["The learners' floor: each stage's learner on 32 free envs (no simulation), one torch thread", ""]
    lines += markdown_table(
        ["stage", "learner", "budget (steps)", "CPU us per learner step", "learner steps/s", "floor (CPU s)"],
        [[row["stage"], row["learner"], f"{row['budget']}", f"{row['cpu_us_per_step']:.0f}",
          f"{row['steps_per_s']:.0f}", f"{row['floor_cpu_s']:.0f}"] for row in rows],
        ["---", "---"] + ["---:"] * 4)
    total = sum(row["floor_cpu_s"] for row in rows)
    longest = max(rows, key=lambda row: row["floor_cpu_s"])
    lines += ["", f"sum of the floors: {total:.0f} CPU s, at least {total / cores / 60:.1f} min of wall time on "
              f"{cores} cores; the longest stage alone ({longest['stage']}): at least "
              f"{longest['floor_cpu_s'] / 60:.1f} min, with no simulation at all"]
    return "\n".join(lines)


def run_floor(stages: Sequence[str] = FLOOR_STAGES, timesteps: int = 32_768, master_timesteps: int = 8_192,
              profile: str = "default", cores: int = 2) -> list[dict[str, Any]]:
    """Measure and print the table of ``bench-floor`` (module docstring).

    :param stages: stages to measure
    :param timesteps: timed learner steps of each stage but the master (after one untimed eighth of them)
    :param master_timesteps: timed decisions of the master (after one untimed rollout)
    :param profile: the profile whose hyperparameters and budgets are used
    :param cores: cores of the machine the printed bound is for
    :return: one row per stage
    """
    rows = []
    for stage in stages:
        option_policy = registry.STAGES[stage].option_policy
        timed = master_timesteps if option_policy else timesteps
        warmup = 2_048 if option_policy else timesteps // 8
        row = learner_floor(stage, timed, warmup, profile=profile)
        rows.append(row)
        print(f"  measured {stage}: {row['cpu_us_per_step']:.0f} CPU us per learner step, "
              f"{row['floor_cpu_s']:.0f} CPU s for {row['budget']} steps", flush=True)
    print(format_floor_table(rows, cores))
    return rows


def _bench_floor(args: argparse.Namespace) -> int:
    run_floor(args.stages, timesteps=args.timesteps, master_timesteps=args.master_timesteps, profile=args.profile,
              cores=args.cores)
    return 0


def add_bench_floor_parser(subparsers: argparse._SubParsersAction) -> None:
    """The command ``bench-floor``."""
    parser = subparsers.add_parser("bench-floor", help="CPU each stage's learner needs for its budget with a "
                                                       "simulator that costs nothing")
    parser.add_argument("--stages", nargs="+", default=list(FLOOR_STAGES), choices=list(FLOOR_STAGES),
                        help="stages (default: all, in train-all's order)")
    parser.add_argument("--timesteps", type=int, default=32_768,
                        help="timed learner steps of each stage but the master (default 32768)")
    parser.add_argument("--master-timesteps", type=int, default=8_192,
                        help="timed decisions of the master (default 8192)")
    parser.add_argument("--profile", default="default", help="profile whose hyperparameters and budgets are used")
    parser.add_argument("--cores", type=int, default=2, help="cores of the machine the printed bound is for")
    parser.set_defaults(func=_bench_floor)
