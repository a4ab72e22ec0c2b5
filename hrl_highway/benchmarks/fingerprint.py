"""Trajectory fingerprints: ``hrl-highway fingerprint`` (:func:`run`).

A change meant to make the simulator or the frozen networks faster without changing what they compute is checked by
running this before and after it: the digests must be equal. Each digest hashes what a stage's learner sees from its
training env (the ``default`` profile's env config, the shipped networks driving where the stage hands over to or
drives earlier stages' networks): the observations, rewards, dones and infos of ``steps`` learner steps of a block of
envs. The actions are the shipped policy's of the stage, one in ``random_share`` of them replaced by a uniformly random
action, so that the trajectories leave the shipped policies' path (failures, crashes, resets); the master's decisions
are random among its allowed maneuvers. The Monitor's wall time (``info["episode"]["t"]``) is left out: it is the only
part of a step that is not a function of the seeds.

Bit-identity is what the digests test, so they depend on the machine: another CPU's kernels may round differently
(``docs/training_speed.md``). Compare digests printed on one machine.
"""

from __future__ import annotations

import argparse
import hashlib
from collections.abc import Sequence
from typing import Any

import numpy as np
from threadpoolctl import ThreadpoolController

from hrl_highway.agents.vec_env import VEC_ENV_LAYOUTS, make_maneuver_vec_env
from hrl_highway.benchmarks.simulation import BENCH_STAGES, stage_batch_policy, stage_env
from hrl_highway.envs import registry

#: learner steps by default: of a lane change (longer, since its hand-overs are the point), of the master (decisions),
#: of the other stages
LANE_CHANGE_STEPS, MASTER_DECISIONS, OTHER_STEPS = 600, 40, 300


def default_steps(stage_name: str) -> int:
    """The learner steps :func:`run` fingerprints a stage's env with by default."""
    stage = registry.STAGES[stage_name]
    return MASTER_DECISIONS if stage.option_policy else LANE_CHANGE_STEPS if stage.changes_lane else OTHER_STEPS


def _feed(digest: Any, value: Any) -> None:
    """Hash ``value`` (nested dicts, lists, arrays, numbers, strings, None) into ``digest``, keys in sorted order."""
    if isinstance(value, dict):
        for key in sorted(value, key=str):
            digest.update(str(key).encode())
            _feed(digest, value[key])
    elif isinstance(value, (list, tuple)):
        digest.update(f"[{len(value)}".encode())
        for item in value:
            _feed(digest, item)
    elif isinstance(value, str):
        digest.update(value.encode())
    elif value is None:
        digest.update(b"None")
    else:
        array = np.asarray(value)
        digest.update(str(array.dtype).encode())
        digest.update(np.ascontiguousarray(array).tobytes())


def _learner_view(info: dict) -> dict:
    """An info without its terminal observation's duplicate and the Monitor's wall time."""
    info = {key: value for key, value in info.items() if key != "terminal_observation"}
    if "episode" in info:
        info["episode"] = {key: value for key, value in info["episode"].items() if key != "t"}
    return info


def trajectory_fingerprint(stage_name: str, layout: str = "multi", n_envs: int = 1, steps: int = 300, seed: int = 123,
                           random_share: float = 0.1, profile: str = "default") -> str:
    """The digest of ``steps`` learner steps of a stage's training env (module docstring).

    :param stage_name: a stage of :data:`hrl_highway.envs.registry.STAGES`
    :param layout: the vec env layout (:data:`~hrl_highway.agents.vec_env.VEC_ENV_LAYOUTS`), one worker
    :param n_envs: envs of the block (env ``i`` seeded ``seed + i``)
    :param steps: learner steps (master: decisions), all envs together at each
    :param seed: seed of the envs, of the random actions and of the master's choices
    :param random_share: share of the maneuvers' actions replaced by uniformly random ones
    :param profile: the profile whose env config is used
    :return: 16 hex digits
    """
    if layout not in VEC_ENV_LAYOUTS:
        raise ValueError(f"layout: got {layout!r}, allowed: {', '.join(VEC_ENV_LAYOUTS)}")
    env_id, config = stage_env(stage_name, profile)
    policy = stage_batch_policy(stage_name, seed)
    master = registry.STAGES[stage_name].option_policy
    rng = np.random.default_rng(seed)
    digest = hashlib.sha256()
    # one BLAS thread, as in an env worker
    limit = ThreadpoolController().limit(limits=1, user_api="blas")
    venv = make_maneuver_vec_env(env_id, n_envs=n_envs, n_workers=1, env_kwargs={"config": config}, seed=seed,
                                 vec_env=layout)
    try:
        obs = venv.reset()
        _feed(digest, obs)
        for _ in range(steps):
            masks = np.array(venv.env_method("action_masks")) if master else None
            actions = np.array(policy(obs, masks))
            if not master:
                replaced = rng.random(n_envs) < random_share
                highs = np.asarray(venv.action_space.nvec) if actions.ndim > 1 else int(venv.action_space.n)
                actions[replaced] = rng.integers(0, highs, size=(int(replaced.sum()), *actions.shape[1:]))
            obs, rewards, dones, infos = venv.step(actions)
            _feed(digest, [obs, rewards, dones, [_learner_view(info) for info in infos]])
    finally:
        venv.close()
        limit.restore_original_limits()
    return digest.hexdigest()[:16]


def run(stages: Sequence[str] = tuple(BENCH_STAGES), layouts: Sequence[tuple[str, int]] = (("multi", 1), ("batched", 8)),
        steps: int | None = None, seed: int = 123) -> dict[tuple[str, str, int], str]:
    """Print and return the fingerprint of every stage's training env for every ``(layout, n_envs)``.

    :param stages: the stages
    :param layouts: ``(layout, n_envs)`` pairs
    :param steps: learner steps of every stage (default: :func:`default_steps`)
    :param seed: the seed of all of them
    """
    digests = {}
    for stage in stages:
        count = steps if steps is not None else default_steps(stage)
        for layout, n_envs in layouts:
            digests[stage, layout, n_envs] = digest = trajectory_fingerprint(stage, layout, n_envs, count, seed)
            print(f"{stage:<20} {layout:<8} {n_envs:>3} envs {count:>5} steps  {digest}", flush=True)
    return digests


# ---------------------------------------------------------------------- command line
def _layout(text: str) -> tuple[str, int]:
    layout, _, n = text.partition(":")
    if layout not in VEC_ENV_LAYOUTS or not n.isdigit() or int(n) < 1:
        raise argparse.ArgumentTypeError(f"expected LAYOUT:N_ENVS with LAYOUT one of {', '.join(VEC_ENV_LAYOUTS)} "
                                         f"and N_ENVS at least 1, got {text!r}")
    return layout, int(n)


def _fingerprint(args: argparse.Namespace) -> int:
    run(stages=args.stages, layouts=args.layouts, steps=args.steps, seed=args.seed)
    return 0


def add_fingerprint_parser(subparsers: argparse._SubParsersAction) -> None:
    """The command ``fingerprint``."""
    parser = subparsers.add_parser(
        "fingerprint", help="digests of every stage's training env trajectories, to compare before and after a change")
    parser.add_argument("--stages", nargs="+", default=list(BENCH_STAGES), choices=list(BENCH_STAGES),
                        help="training envs (default: all)")
    parser.add_argument("--layouts", nargs="+", type=_layout, default=[("multi", 1), ("batched", 8)],
                        metavar="LAYOUT:N_ENVS", help="vec env layouts and their envs (default: multi:1 batched:8)")
    parser.add_argument("--steps", type=int, default=None,
                        help=f"learner steps per stage (default: {LANE_CHANGE_STEPS} for a lane change, "
                             f"{MASTER_DECISIONS} decisions for the master, {OTHER_STEPS} for the others)")
    parser.add_argument("--seed", type=int, default=123, help="seed of envs, random actions and choices (default 123)")
    parser.set_defaults(func=_fingerprint)
