"""Training speed: ``hrl-highway bench-train`` (:func:`run_training`) and the vec-env layouts' throughput
(:func:`benchmark_training_throughput`, ``hrl-highway bench-layouts``).

:func:`run_training` prints each stage's training throughput: its learner (``ManeuverA2C``, the master's
``MaskablePPO`` or ``SemiMDPMaskableA2C``) with the profile's hyperparameters on its training vec env (32 envs,
each layout asked for), beside SB3's plain ``A2C`` on the same vec env as the ceiling (``MultiInputPolicy`` for the
maneuvers, ``MlpPolicy`` for the master), in learner steps/s (the master's: decisions/s).

:func:`benchmark_training_throughput` measures :class:`~hrl_highway.agents.maneuver_a2c.ManeuverA2C` against plain
SB3 ``A2C`` (``MultiInputPolicy``) on any maneuver env, for each vectorized-env layout of
:mod:`hrl_highway.agents.vec_env`::

    hrl-highway bench-layouts --env-id hrl_highway/LaneKeeping-v0 --env-kwargs '{"config": {"lane": "right"}}'

``--env-id`` also takes gymnasium's ``module:EnvId`` form, e.g. the toy env of the tests (from the repository
root): ``--env-id tests.agents.toy_envs:hrl_highway_toy/ToyManeuver-v0 --env-kwargs '{"step_cost_us": 175}'``.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import A2C
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv

from hrl_highway.agents.maneuver_a2c import ManeuverA2C, paper_policy_kwargs
from hrl_highway.agents.policy_store import pretrained_folder
from hrl_highway.agents.vec_env import VEC_ENV_LAYOUTS, make_maneuver_vec_env
from hrl_highway.benchmarks.simulation import BENCH_STAGES, stage_env
from hrl_highway.config import learner_class, load_config
from hrl_highway.envs import registry
from hrl_highway.envs.road import LANE_NAMES, LEFT
from hrl_highway.pipeline import learner_kwargs
from hrl_highway.tables import markdown_table

#: the stages whose training ``bench-train`` measures by default
TRAIN_BENCH_STAGES = (registry.lane_keeping_stage(LANE_NAMES[LEFT]), *map(registry.lane_change_stage, LANE_NAMES),
                      registry.option_stage().name)


def _timed_learn(model: BaseAlgorithm, total_timesteps: int, warmup_timesteps: int) -> float:
    """
    Env steps per second of ``model.learn`` (after a warm-up ``learn`` that is not timed).

    :param model: The algorithm
    :param total_timesteps: Timed steps
    :param warmup_timesteps: Untimed steps before
    :return: Steps per second, all envs together
    """
    if warmup_timesteps > 0:
        model.learn(warmup_timesteps)
    start_steps = model.num_timesteps
    start = time.perf_counter()
    model.learn(total_timesteps, reset_num_timesteps=False)
    return (model.num_timesteps - start_steps) / (time.perf_counter() - start)


def _env_only_throughput(env: VecEnv, n_steps: int, seed: int) -> float:
    """
    Env steps per second of ``env.step`` with uniformly random actions (no learning).

    :param env: The vectorized env
    :param n_steps: Calls of ``env.step``
    :param seed: Seed of the random actions
    :return: Steps per second, all envs together
    """
    rng = np.random.default_rng(seed)
    nvec = env.action_space.nvec  # type: ignore[attr-defined]
    actions = [rng.integers(nvec, size=(env.num_envs, len(nvec))) for _ in range(n_steps)]
    env.reset()
    start = time.perf_counter()
    for action in actions:
        env.step(action)
    return n_steps * env.num_envs / (time.perf_counter() - start)


def benchmark_training_throughput(
    env_id: str | Callable[..., gym.Env],
    env_kwargs: dict[str, Any] | None = None,
    n_envs: int = 32,
    total_timesteps: int = 32_000,
    layouts: Sequence[str] = ("multi", "subproc", "dummy"),
    n_workers: int | None = None,
    warmup_timesteps: int = 3_200,
    repeats: int = 1,
    seed: int = 0,
    step_in_process: bool = True,
    verbose: bool = True,
) -> list[dict[str, Any]]:
    """
    Measure training throughput (env steps per second, all envs together) of ``ManeuverA2C`` with its
    defaults and of plain SB3 ``A2C("MultiInputPolicy")`` with the same hyperparameters (``n_steps=10``,
    learning rate 1e-4, ``ent_coef=0.01``, 2x256 ELU networks) on the same env, for each layout; both
    run in this process with one torch thread. With ``repeats > 1`` the two are measured alternately
    and the best of the repeats is kept, which damps the noise of a shared machine.

    :param env_id: Env id (``"module:EnvId"`` imports ``module``) or env constructor
    :param env_kwargs: Env constructor arguments
    :param n_envs: Number of envs
    :param total_timesteps: Timed training steps per measurement
    :param layouts: Layouts of :func:`~hrl_highway.agents.vec_env.make_maneuver_vec_env` to measure
    :param n_workers: Parallel blocks of the ``"multi"`` layout (``None``: one per usable core)
    :param warmup_timesteps: Untimed training steps before each measurement
    :param repeats: Measurements per algorithm and layout (the best is kept)
    :param seed: Seed of the envs and algorithms
    :param step_in_process: ``"multi"`` layout: this process steps one block of envs itself
    :param verbose: Print the table
    :return: One row per layout: ``layout``, ``workers`` (subprocesses), ``env_fps``, ``maneuver_a2c_fps``,
        ``a2c_fps``, ``ratio``
    """
    th.set_num_threads(1)
    rows = []
    for layout in layouts:
        if layout not in VEC_ENV_LAYOUTS:
            raise ValueError(f"Unknown layout {layout!r}; choose from {VEC_ENV_LAYOUTS}")
        env = make_maneuver_vec_env(env_id, n_envs=n_envs, n_workers=n_workers, env_kwargs=env_kwargs, seed=seed,
                                    vec_env=layout, step_in_process=step_in_process)
        try:
            env_fps = _env_only_throughput(env, n_steps=max(1, total_timesteps // (4 * n_envs)), seed=seed)
            pair = ManeuverA2C(env, seed=seed)
            plain = A2C(
                "MultiInputPolicy", env, learning_rate=1e-4, n_steps=10, gamma=0.99, gae_lambda=1.0, ent_coef=0.01,
                policy_kwargs=paper_policy_kwargs(), seed=seed,
            )
            pair_fps, plain_fps = 0.0, 0.0
            for _ in range(repeats):
                pair_fps = max(pair_fps, _timed_learn(pair, total_timesteps, warmup_timesteps))
                plain_fps = max(plain_fps, _timed_learn(plain, total_timesteps, warmup_timesteps))
        finally:
            env.close()
        workers = {"dummy": 0, "subproc": n_envs}.get(layout, len(getattr(env, "processes", ())))
        rows.append(dict(layout=layout, workers=workers, env_fps=env_fps, maneuver_a2c_fps=pair_fps, a2c_fps=plain_fps,
                         ratio=pair_fps / plain_fps))
        if verbose:
            print(f"  measured {layout}: ManeuverA2C {pair_fps:.0f} steps/s, A2C {plain_fps:.0f} steps/s", flush=True)
    if verbose:
        print(format_layout_table(rows, n_envs))
    return rows


def format_layout_table(rows: list[dict[str, Any]], n_envs: int) -> str:
    """
    :param rows: The rows of :func:`benchmark_training_throughput`
    :param n_envs: Number of envs (for the title)
    :return: A Markdown table
    """
    lines = [
        f"Training throughput, env steps/s over all {n_envs} envs",
        "",
    ]
    lines += markdown_table(
        ["layout", "env subprocesses", "env only (random actions)", "ManeuverA2C", "A2C MultiInputPolicy", "ratio"],
        [[row["layout"], row["workers"], f"{row['env_fps']:.0f}", f"{row['maneuver_a2c_fps']:.0f}",
          f"{row['a2c_fps']:.0f}", f"{row['ratio']:.2f}"] for row in rows],
        ["---"] + ["---:"] * 5)
    return "\n".join(lines)


# ---------------------------------------------------------------------- the stages
def training_throughput(stage_name: str, layout: str, total_timesteps: int, warmup_timesteps: int,
                        n_envs: int = 32, seed: int = 0, profile: str = "default",
                        start: str = "fresh", n_workers: int | None = None) -> dict[str, float]:
    """Learner steps/s of a stage's learner and of plain SB3 ``A2C`` on the same vec env (layout ``layout``).

    :param stage_name: the stage
    :param layout: a layout of :data:`hrl_highway.agents.vec_env.VEC_ENV_LAYOUTS`
    :param total_timesteps: timed learner steps (the master's: decisions), all envs together
    :param warmup_timesteps: untimed steps before (process start-up, first rollout)
    :param n_envs: envs of the vec env
    :param seed: seed of envs and learners
    :param profile: the profile whose env config and hyperparameters are used
    :param start: ``"fresh"``: new learners (the start of a training); ``"shipped"``: a maneuver stage's
        ``ManeuverA2C`` continues from the shipped networks of the stage, so that its envs meet what late training
        meets (a lane change completes every 30 or so steps and drives its 200-step hand-over); no plain A2C then,
        since a fresh one would meet another env load
    :param n_workers: blocks of the ``multi`` and ``batched`` layouts (``None``: one per core)
    :return: ``learner_fps``, ``a2c_fps`` (nan with ``start="shipped"``), ``ratio``
    """
    if start not in ("fresh", "shipped"):
        raise ValueError(f"start: got {start!r}, allowed: fresh, shipped")
    th.set_num_threads(1)
    stage = load_config(profile).stages[stage_name]
    env_id, config = stage_env(stage_name, profile)
    venv = make_maneuver_vec_env(env_id, n_envs=n_envs, env_kwargs={"config": config}, seed=seed, vec_env=layout,
                                 n_workers=n_workers)
    try:
        if start == "shipped":
            if stage.learner != "maneuver_a2c":
                raise ValueError(f"start: 'shipped' is for the maneuver stages, not {stage_name!r}")
            learner = ManeuverA2C.load(pretrained_folder() / stage_name, env=venv, seed=seed)
            return {"learner_fps": _timed_learn(learner, total_timesteps, warmup_timesteps), "a2c_fps": float("nan"),
                    "ratio": float("nan")}
        if stage.learner == "maneuver_a2c":
            learner = ManeuverA2C(venv, seed=seed, **learner_kwargs(stage))
            plain = A2C("MultiInputPolicy", venv, learning_rate=1e-4, n_steps=10, gamma=0.99, gae_lambda=1.0,
                        ent_coef=0.01, policy_kwargs=paper_policy_kwargs(), seed=seed)
        else:
            learner = learner_class(stage.learner)("MlpPolicy", venv, seed=seed, **learner_kwargs(stage))
            plain = A2C("MlpPolicy", venv, learning_rate=1e-4, n_steps=10, gamma=0.99, gae_lambda=1.0, ent_coef=0.01,
                        policy_kwargs=paper_policy_kwargs(), seed=seed)
        learner_fps = _timed_learn(learner, total_timesteps, warmup_timesteps)
        plain_fps = _timed_learn(plain, total_timesteps, warmup_timesteps)
    finally:
        venv.close()
    return {"learner_fps": learner_fps, "a2c_fps": plain_fps, "ratio": learner_fps / plain_fps}


def run_training(stages: Sequence[str] = TRAIN_BENCH_STAGES,
                 layouts: Sequence[str] = ("multi", "batched"), total_timesteps: int = 16_000,
                 master_timesteps: int = 4_096, n_envs: int = 32, seed: int = 0,
                 shipped_start: bool = True, warmup_timesteps: int | None = None,
                 n_workers: int | None = None) -> list[dict[str, Any]]:
    """Measure and print the training-throughput table of ``bench-train`` (module docstring).

    :param stages: stages to measure
    :param layouts: vec-env layouts to measure each on
    :param total_timesteps: timed learner steps of the maneuver stages
    :param master_timesteps: timed decisions of the master
    :param n_envs: envs of the vec env (the profiles' 32)
    :param seed: seed of envs and learners
    :param shipped_start: also measure the lane changes continuing from their shipped networks (late training's
        hand-over load, :func:`training_throughput`'s ``start="shipped"``)
    :param warmup_timesteps: untimed steps before each measurement (default: a quarter of the maneuvers' timed
        steps, one 2048-decision rollout of the master)
    :param n_workers: blocks of the ``multi`` and ``batched`` layouts (``None``: one per core)
    :return: one row per stage, start and layout
    """
    rows = []
    for stage in stages:
        option_policy = registry.STAGES[stage].option_policy
        starts = ("fresh", "shipped") if shipped_start and registry.STAGES[stage].changes_lane else ("fresh",)
        for start in starts:
            for layout in layouts:
                timed = master_timesteps if option_policy else total_timesteps
                warmup = warmup_timesteps if warmup_timesteps is not None else (
                    2_048 if option_policy else total_timesteps // 4)
                row = {"stage": stage, "start": start, "layout": layout,
                       **training_throughput(stage, layout, timed, warmup, n_envs=n_envs, seed=seed, start=start,
                                             n_workers=n_workers)}
                rows.append(row)
                print(f"  measured {stage} ({start}) on {layout}: {row['learner_fps']:.0f} learner steps/s, plain A2C "
                      f"{row['a2c_fps']:.0f}", flush=True)
    print(format_training_table(rows, n_envs))
    return rows


def format_training_table(rows: list[dict[str, Any]], n_envs: int) -> str:
    """The table of ``bench-train`` (Markdown).

    :param rows: rows of :func:`run_training`
    :param n_envs: envs of the vec env
    """
    lines = [f"Training throughput, learner steps/s over {n_envs} envs (master: decisions/s), plain SB3 A2C on the "
             "same vec env as the ceiling", ""]
    table = []
    for row in rows:
        plain = "-" if row["a2c_fps"] != row["a2c_fps"] else f"{row['a2c_fps']:.0f}"  # nan: not measured
        ratio = "-" if row["ratio"] != row["ratio"] else f"{row['ratio']:.2f}"
        table.append([row["stage"], row.get("start", "fresh"), row["layout"], f"{row['learner_fps']:.0f}", plain, ratio])
    lines += markdown_table(["stage", "start", "layout", "stage learner", "plain A2C", "learner / A2C"], table,
                            ["---"] * 3 + ["---:"] * 3)
    lines.append("")
    lines.append("fresh: new learners (the start of a training); shipped: ManeuverA2C continuing from the shipped "
                 "networks (late training: a lane change completes every 30 or so steps and drives its hand-over)")
    return "\n".join(lines)



# ---------------------------------------------------------------------- command line
def _bench_train(args: argparse.Namespace) -> int:
    run_training(stages=args.stages, layouts=args.layouts, total_timesteps=args.timesteps,
                           master_timesteps=args.master_timesteps, shipped_start=not args.no_shipped_start,
                           n_workers=args.n_workers)
    return 0


def add_bench_train_parser(subparsers: argparse._SubParsersAction) -> None:
    """The command ``bench-train``."""
    bench_train = subparsers.add_parser("bench-train", help="training throughput of each stage's learner beside plain "
                                                          "SB3 A2C on the same vec env")
    bench_train.add_argument("--stages", nargs="+", default=list(TRAIN_BENCH_STAGES),
                             choices=list(BENCH_STAGES),
                             help=f"stages (default: {' '.join(TRAIN_BENCH_STAGES)})")
    bench_train.add_argument("--layouts", nargs="+", default=["multi", "batched"], choices=list(VEC_ENV_LAYOUTS),
                             help="vec-env layouts (default: multi batched)")
    bench_train.add_argument("--timesteps", type=int, default=16_000,
                             help="timed learner steps of a maneuver stage (default 16000)")
    bench_train.add_argument("--master-timesteps", type=int, default=4_096,
                             help="timed decisions of the master (default 4096)")
    bench_train.add_argument("--n-workers", type=int, default=None,
                             help="blocks of the multi and batched layouts (default: one per core)")
    bench_train.add_argument("--no-shipped-start", action="store_true",
                             help="skip the lane changes continuing from their shipped networks (late training's load)")
    bench_train.set_defaults(func=_bench_train)


def _bench_layouts(args: argparse.Namespace) -> int:
    benchmark_training_throughput(
        args.env_id, env_kwargs=args.env_kwargs, n_envs=args.n_envs, total_timesteps=args.total_timesteps,
        layouts=args.layouts, n_workers=args.n_workers, warmup_timesteps=args.warmup_timesteps, repeats=args.repeats,
        seed=args.seed, step_in_process=not args.no_step_in_process,
    )
    return 0


def add_bench_layouts_parser(subparsers: argparse._SubParsersAction) -> None:
    """The command ``bench-layouts``: :func:`benchmark_training_throughput` on any maneuver env."""
    parser = subparsers.add_parser("bench-layouts", help="ManeuverA2C against plain SB3 A2C on one env, for each "
                                                         "vec-env layout")
    parser.add_argument("--env-id", required=True, help="gymnasium env id, optionally as module:EnvId")
    parser.add_argument("--env-kwargs", type=json.loads, default=None, help="env constructor arguments as JSON")
    parser.add_argument("--n-envs", type=int, default=32)
    parser.add_argument("--total-timesteps", type=int, default=32_000)
    parser.add_argument("--warmup-timesteps", type=int, default=3_200)
    parser.add_argument("--layouts", nargs="+", default=["multi", "subproc", "dummy"], choices=VEC_ENV_LAYOUTS)
    parser.add_argument("--n-workers", type=int, default=None, help="parallel blocks of the multi layout")
    parser.add_argument("--no-step-in-process", action="store_true",
                        help="multi layout: step every block in a subprocess (none in this process)")
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.set_defaults(func=_bench_layouts)
