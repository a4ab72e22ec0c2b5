"""Simulation speed benchmark: steps/s of every scenario against stock highway-env.

The reference is highway-env's ``highway-v0`` configured like our world (2 lanes, 20 cars,
40 Hz simulation and 40 Hz policy steps). Every env runs the same number of steps with random
actions, resets included, in this one process (one core), and the table gives each
scenario's steps/s and its ratio to the reference measured in the same run.
"""

from __future__ import annotations

import time

import gymnasium as gym

import hrl_highway.envs  # noqa: F401  (registration)

SCENARIO_IDS = (
    "hrl_highway/LaneKeeping-v0",
    "hrl_highway/LaneChangeLeft-v0",
    "hrl_highway/LaneChangeRight-v0",
    "hrl_highway/DrivingTask-v0",
)
STOCK_ID = "highway-v0"
STOCK_CONFIG = {
    "lanes_count": 2,
    "vehicles_count": 20,
    "simulation_frequency": 40,  # [Hz]
    "policy_frequency": 40,  # [Hz]
}


def steps_per_second(env: gym.Env, steps: int, seed: int = 0) -> float:
    """Run ``steps`` random-action steps (resetting at episode ends) and return steps/s."""
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(steps)]
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def run(steps: int = 20_000, stock_steps: int = 2_000, noise_scale: float = 1.0) -> list[tuple[str, float]]:
    """Measure every scenario and the stock configuration; print and return ``(name, steps/s)``."""
    import highway_env  # noqa: F401  (registers highway-v0)

    results = []
    stock = gym.make(STOCK_ID, config=STOCK_CONFIG)
    results.append((f"{STOCK_ID} (2 lanes, 20 cars, 40/40 Hz)", steps_per_second(stock, stock_steps)))
    for env_id in SCENARIO_IDS:
        env = gym.make(env_id, config={"noise_scale": noise_scale})
        results.append((env_id, steps_per_second(env, steps)))
    reference = results[0][1]
    width = max(len(name) for name, _ in results)
    print(f"{'env':<{width}}  {'steps/s':>9}  {'x stock':>8}")
    for name, rate in results:
        print(f"{name:<{width}}  {rate:9.0f}  {rate / reference:8.1f}")
    slowest = min(rate for _, rate in results[1:])
    print(f"slowest scenario: {slowest / reference:.1f}x stock (noise_scale={noise_scale}, "
          f"{steps} steps per scenario, {stock_steps} for stock, one process)")
    return results


if __name__ == "__main__":
    run()
