"""Short evaluations of trained stages: episodes with the deterministic policy, summary numbers.

A maneuver or flat policy is any callable from the env's observation dict to its action
(``ManeuverNetworks``, a ``ManeuverA2C``'s deterministic ``predict``, a stand-in controller); the
master is a maskable SB3 model driving ``ManeuverSelection-v0`` with its action masks.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

import hrl_highway.envs  # noqa: F401  (registration)


def run_episodes(
    env_id: str,
    env_config: dict[str, Any],
    act: Callable[[Any, gym.Env], Any],
    episodes: int,
    seed: int = 0,
) -> list[dict[str, Any]]:
    """Run ``episodes`` episodes (seeds ``seed``, ``seed + 1``, ...) and return one record each.

    :param env_id: gymnasium id
    :param env_config: the env's config
    :param act: ``act(observation, env) -> action``
    :param episodes: number of episodes
    :param seed: seed of the first episode
    :return: per episode: ``return``, ``length`` (env steps), ``duration_s`` (simulated), ``crashed``,
        ``lane_departure``, ``mean_speed_kmh`` and, where the env reports them, ``success``,
        ``reached_destination``
    """
    env = gym.make(env_id, config=env_config)
    records = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        total, length, speeds = 0.0, 0, []
        while True:
            obs, reward, terminated, truncated, info = env.step(act(obs, env))
            total += float(reward)
            length += 1
            speeds.append(float(info["speed"]) * 3.6)
            if terminated or truncated:
                break
        unwrapped = env.unwrapped
        simulation = unwrapped.task if hasattr(unwrapped, "task") else unwrapped  # options env: its task env
        steps = getattr(simulation, "steps", length)
        record = {
            "return": total,
            "length": length,
            "duration_s": steps / simulation.config["simulation_frequency"],
            "crashed": bool(info.get("crashed", False)),
            "lane_departure": bool(info.get("lane_departure", False)),
            "mean_speed_kmh": float(np.mean(speeds)),
        }
        for key in ("success", "reached_destination"):
            if key in info:
                record[key] = bool(info[key])
        records.append(record)
    env.close()
    return records


def summarize(records: list[dict[str, Any]]) -> dict[str, float]:
    """Rates and means over episode records (keys present in every record)."""
    summary: dict[str, float] = {"episodes": float(len(records))}
    if not records:
        return summary
    for key in ("return", "length", "duration_s", "mean_speed_kmh"):
        summary[f"mean_{key}" if not key.startswith("mean") else key] = float(np.mean([r[key] for r in records]))
    for key in ("crashed", "lane_departure", "success", "reached_destination"):
        values = [r[key] for r in records if key in r]
        if values:
            summary[f"{key}_rate"] = float(np.mean(values))
    return summary


def policy_actor(policy: Callable[[Any], Any]) -> Callable[[Any, gym.Env], Any]:
    """Adapt ``policy(observation) -> action`` to :func:`run_episodes`."""
    return lambda obs, env: policy(obs)


def masked_model_actor(model) -> Callable[[Any, gym.Env], Any]:
    """Adapt a maskable SB3 model (deterministic, with the env's action masks) to :func:`run_episodes`."""

    def act(obs, env):
        action, _ = model.predict(obs, deterministic=True, action_masks=env.unwrapped.action_masks())
        return int(action)

    return act
