"""Simulation speed: ``hrl-highway bench-env`` (``make bench``, :func:`run`).

:func:`run` prints two tables measured in one run, in this one process (one core):

1. every scenario with uniformly random actions, resets included, against stock highway-env's ``highway-v0``
   configured like our world (2 lanes, 20 cars, 40 Hz simulation and 40 Hz policy steps): steps/s and the
   ratio to the stock configuration;
2. every stage's training env (the ``default`` profile's env config, the shipped networks where a stage
   hands over to or drives earlier stages' networks) as its learner sees it: learner-visible steps/s (for the
   master: decisions/s and the 40 Hz inner steps/s they drive), hand-overs and options included, for one env
   alone (``single``) and for a block of ``n_envs`` envs stepped by one worker, one env after the other
   (``multi``, the shipped layout) and together with their frozen networks batched (``batched``,
   :func:`hrl_highway.agents.vec_env.prepare_steps`). The envs are driven by the shipped policies of their
   stage (a lane change's own networks complete their changes, so that the hand-overs are driven as in
   training); the master's decisions are random among the allowed maneuvers. Only the env's step is timed,
   not the choice of the action.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from threadpoolctl import ThreadpoolController

import hrl_highway.envs  # noqa: F401  (registration)
from hrl_highway.agents.numpy_policy import NumpyPolicy
from hrl_highway.agents.policy_store import pretrained_folder
from hrl_highway.agents.vec_env import make_maneuver_vec_env
from hrl_highway.config import load_config
from hrl_highway.envs import registry
from hrl_highway.envs.road import LANE_NAMES, LEFT
from hrl_highway.pipeline import stage_env_config
from hrl_highway.run_folder import load_stage_policy
from hrl_highway.tables import markdown_table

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
#: the stages whose training envs ``bench-env`` measures (the master last)
BENCH_STAGES: Mapping[str, registry.Stage] = registry.Derived(lambda: dict(
    sorted(registry.STAGES.items(), key=lambda item: item[1].option_policy)))
#: layouts of the stage table: one env alone, and a worker's block of envs without and with batched networks
ENV_LAYOUTS = ("single", "multi", "batched")

#: how ``bench-env`` chooses a block's actions: ``policy(observations, masks) -> actions``, a batch at a time
BatchPolicy = Callable[[Any, Any], np.ndarray]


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


def stage_env(stage_name: str, profile: str = "default") -> tuple[str, dict[str, Any]]:
    """A stage's training env id and config under ``profile``, with the shipped networks of earlier stages.

    :param stage_name: a stage of :data:`hrl_highway.config.STAGES`
    :param profile: the profile whose env config is used
    :return: ``(env_id, config)``
    """
    stage = load_config(profile).stages[stage_name]
    return stage.env_id, stage_env_config(stage, pretrained_folder())


def stage_batch_policy(stage_name: str, seed: int) -> BatchPolicy:
    """How ``bench-env`` drives a stage's env: ``policy(observations, masks) -> actions`` for a batch of
    observations (a dict of arrays, or an array for the master) and the master's action masks.

    :param stage_name: the stage
    :param seed: seed of the master's random choices
    """
    if registry.STAGES[stage_name].option_policy:
        rng = np.random.default_rng(seed)
        return lambda obs, masks: np.array([rng.choice(np.flatnonzero(m)) for m in masks])

    policy = load_stage_policy(pretrained_folder(), stage_name)
    if isinstance(policy, NumpyPolicy):  # one network deciding both increments (the shipped flat baseline)
        return lambda obs, masks: policy.predict(obs)
    lateral, longitudinal = policy.lateral, policy.longitudinal
    return lambda obs, masks: np.stack([lateral.predict(obs["lateral"]), longitudinal.predict(obs["longitudinal"])], 1)


def env_throughput(stage_name: str, layout: str, n_envs: int, steps: int, seed: int = 0,
                   profile: str = "default") -> dict[str, float]:
    """Learner-visible steps/s of a stage's training env (for the master also inner 40 Hz steps/s).

    :param stage_name: the stage
    :param layout: one of :data:`ENV_LAYOUTS`
    :param n_envs: envs of the block (``multi``, ``batched``; ``single`` steps one env)
    :param steps: learner steps timed, all envs together
    :param seed: seed of the envs (env ``i`` gets ``seed + i``) and of the master's choices
    :param profile: the profile whose env config is used
    :return: ``steps_per_s``, ``inner_steps_per_s`` (= ``steps_per_s`` but for the master) and ``episodes``
    """
    if layout not in ENV_LAYOUTS:
        raise ValueError(f"layout: got {layout!r}, allowed: {', '.join(ENV_LAYOUTS)}")
    env_id, config = stage_env(stage_name, profile)
    policy = stage_batch_policy(stage_name, seed)
    master = registry.STAGES[stage_name].option_policy
    n = 1 if layout == "single" else n_envs
    venv = make_maneuver_vec_env(env_id, n_envs=n, n_workers=1, env_kwargs={"config": config}, seed=seed,
                                 vec_env="batched" if layout == "batched" else "multi")
    # one BLAS thread, as in an env worker: OpenBLAS would split the policy's batched products over threads whose
    # spinning then slows the timed steps (measured: a block of 16 lane changes at half the steps/s of one env)
    limit = ThreadpoolController().limit(limits=1, user_api="blas")
    try:
        obs = venv.reset()
        elapsed, done_steps, inner, episodes = 0.0, 0, 0, 0
        while done_steps < steps:
            masks = np.array(venv.env_method("action_masks")) if master else None
            actions = policy(obs, masks)
            start = time.perf_counter()
            obs, _, dones, infos = venv.step(actions)
            elapsed += time.perf_counter() - start
            done_steps += n
            episodes += int(dones.sum())
            inner += sum(info["option_steps"] for info in infos) if master else n
    finally:
        limit.restore_original_limits()
        venv.close()
    return {"steps_per_s": done_steps / elapsed, "inner_steps_per_s": inner / elapsed, "episodes": episodes}


def run(steps: int = 20_000, stock_steps: int = 2_000, noise_scale: float = 1.0, stage_steps: int = 4_000,
        master_decisions: int = 400, n_envs: int = 16, stages: Sequence[str] = BENCH_STAGES,
        layouts: Sequence[str] = ENV_LAYOUTS, seed: int = 0) -> dict[str, Any]:
    """Measure and print both tables of ``bench-env`` (module docstring).

    :param steps: random-action steps per scenario (first table)
    :param stock_steps: steps of stock ``highway-v0``
    :param noise_scale: M of the scenarios of the first table
    :param stage_steps: learner steps per stage and layout (second table), all envs together
    :param master_decisions: the master's decisions per layout
    :param n_envs: envs of a worker's block (the training layouts' 32 envs over 2 workers: 16)
    :param stages: stages of the second table
    :param layouts: layouts of the second table
    :param seed: seed of the envs and of the master's choices
    :return: ``scenarios``: ``[(name, steps/s)]``; ``stages``: ``{stage: {layout: env_throughput(...)}}``
    """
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
          f"{steps} steps per scenario, {stock_steps} for stock, one process, random actions)")
    measured: dict[str, dict[str, dict[str, float]]] = {}
    for stage in stages:
        count = master_decisions if registry.STAGES[stage].option_policy else stage_steps
        measured[stage] = {layout: env_throughput(stage, layout, n_envs, count, seed) for layout in layouts}
    print()
    print(format_stage_table(measured, reference, n_envs))
    return {"scenarios": results, "stages": measured, "stock": reference}


def format_stage_table(measured: dict[str, dict[str, dict[str, float]]], stock: float, n_envs: int) -> str:
    """The stage table of ``bench-env`` (Markdown).

    :param measured: ``{stage: {layout: env_throughput(...)}}``
    :param stock: stock ``highway-v0`` steps/s of the same run
    :param n_envs: envs of a block
    """
    layouts = list(next(iter(measured.values())))
    lines = [
        f"Training envs, learner-visible steps/s (master: decisions/s, inner 40 Hz steps/s); one process; "
        f"single = 1 env, multi/batched = a block of {n_envs} envs (batched: frozen networks batched); stock "
        f"highway-v0 {stock:.0f} steps/s",
        "",
    ]
    lk = measured.get(registry.lane_keeping_stage(LANE_NAMES[LEFT]), {}).get("batched", {}).get("steps_per_s")
    table = []
    for stage, rows in measured.items():
        cells = []
        for layout in layouts:
            row = rows[layout]
            cell = f"{row['steps_per_s']:.0f}"
            if registry.STAGES[stage].option_policy:
                cell += f" ({row['inner_steps_per_s']:.0f} inner)"
            cells.append(cell)
        ratio = (rows["batched"]["steps_per_s"] / rows["multi"]["steps_per_s"]
                 if "batched" in rows and "multi" in rows else float("nan"))
        best = rows.get("batched", rows[layouts[-1]])
        cells += [f"{ratio:.2f}", f"{best['inner_steps_per_s'] / stock:.1f}"]
        table.append([stage, *cells])
    lines += markdown_table(["stage", *layouts, "batched / multi", "x stock (batched)"], table,
                            ["---"] + ["---:"] * (len(layouts) + 2))
    if lk:
        lines.append("")
        lines.append("lane changes / driving in lane (left), batched: " + ", ".join(
            f"{stage} {rows['batched']['steps_per_s'] / lk:.2f}" for stage, rows in measured.items()
            if registry.STAGES[stage].changes_lane and "batched" in rows))
    return "\n".join(lines)


# ---------------------------------------------------------------------- command line
def _bench_env(args: argparse.Namespace) -> int:
    run(steps=args.steps, stock_steps=args.stock_steps, noise_scale=args.noise_scale,
                  stage_steps=args.stage_steps, master_decisions=args.master_decisions, n_envs=args.n_envs,
                  stages=args.stages)
    return 0


def add_bench_env_parser(subparsers: argparse._SubParsersAction) -> None:
    """The command ``bench-env`` (``make bench``)."""
    bench = subparsers.add_parser("bench-env", help="steps/s of every scenario against stock highway-env")
    bench.add_argument("--steps", type=int, default=20_000, help="steps per scenario (default 20000)")
    bench.add_argument("--stock-steps", type=int, default=2_000, help="steps of stock highway-v0 (default 2000)")
    bench.add_argument("--noise-scale", type=float, default=1.0, help="M of the scenarios (default 1)")
    bench.add_argument("--stage-steps", type=int, default=4_000,
                       help="learner steps per training env and layout (default 4000)")
    bench.add_argument("--master-decisions", type=int, default=400, help="master decisions per layout (default 400)")
    bench.add_argument("--n-envs", type=int, default=16, help="envs of a worker's block (default 16)")
    bench.add_argument("--stages", nargs="+", default=list(BENCH_STAGES),
                       choices=list(BENCH_STAGES),
                       help="training envs to measure (default: all)")
    bench.set_defaults(func=_bench_env)
