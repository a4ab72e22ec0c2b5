"""Export a finished run's policies into the package (``hrl_highway/pretrained/<stage>/``).

The exported models are the run's final models with a fresh (empty) optimizer state and their weights
stored in half precision (float16), a quarter of the run's files together: ``A2C.load`` and
:meth:`~hrl_highway.agents.NumpyPolicy.load_npz` cast them back to float32, so the shipped policies are
the trained ones with each weight rounded to about 3 significant digits (their evaluation numbers are
measured on the rounded weights). Each maneuver network stays a plain SB3
``A2C`` zip (``A2C.load``), with a ``.npz`` export of its actor beside it that the envs load without
torch, and the master a ``master.zip`` that loads with ``MaskableA2C.load`` (a master trained with
``MaskablePPO`` is shipped as a ``MaskableA2C`` file holding the same policy network: both algorithms
use sb3-contrib's ``MaskableActorCriticPolicy``, and inference needs nothing else). A stage learned as one network
(the flat baseline with ``PPO``) stays a ``PPO`` zip, ``policy.zip``, with its ``policy.npz`` beside it. Each stage
folder also
keeps the run's ``config.yaml``, ``evaluation.json`` and ``done.json``.
"""

from __future__ import annotations

import argparse
import shutil
from collections.abc import Sequence
from pathlib import Path

import gymnasium as gym
import numpy as np
from stable_baselines3 import A2C

from hrl_highway.agents.maskable_a2c import MaskableA2C
from hrl_highway.agents.numpy_policy import NumpyPolicy
from hrl_highway.config import STAGES, learner_class
from hrl_highway.envs import registry
from hrl_highway.run_folder import DONE, MASTER_FILE, model_file, replace_folder, stage_learner


def pretrained_dir() -> Path:
    """The package's folder of shipped policies."""
    return Path(__file__).resolve().parent / "pretrained"


def _for_shipping(model) -> None:
    """Weights in float16 (loading casts them back to float32), a fresh optimizer without state, and no
    TensorBoard folder: the run's, relative to where it trained, means nothing in the package (a user who goes on
    training a shipped model would find its logs in a folder of that name under the working directory)."""
    model.tensorboard_log = None
    policy = model.policy.half()
    policy.optimizer = policy.optimizer_class(policy.parameters(), lr=model.lr_schedule(1), **policy.optimizer_kwargs)


class _Spaces(gym.Env):
    """Only the spaces of an env (and every action available): what a model needs to be built, not to learn."""

    def __init__(self, observation_space: gym.Space, action_space: gym.Space) -> None:
        self.observation_space, self.action_space = observation_space, action_space

    def action_masks(self) -> np.ndarray:
        return np.ones(self.action_space.n, dtype=bool)


def as_maskable_a2c(model):
    """A ``MaskableA2C`` with ``model``'s policy network (its weights copied) and discount, fresh optimizer.

    :param model: a trained master: ``MaskableA2C`` (or a subclass) or sb3-contrib's ``MaskablePPO``
    """
    if isinstance(model, MaskableA2C):
        return model
    shipped = MaskableA2C(type(model.policy), _Spaces(model.observation_space, model.action_space),
                          gamma=model.gamma, policy_kwargs=model.policy_kwargs, device="cpu")
    shipped.policy.load_state_dict(model.policy.state_dict())
    return shipped


def export_run(run_dir: Path, destination: Path | None = None, stages: Sequence[str] | None = None) -> Path:
    """Copy every finished stage of ``run_dir`` into ``destination`` (default: the package's folder).

    :param stages: export only these stages and keep ``destination``'s others as they are (a stage retrained on its
        own, as the flat baseline, which needs no other stage); ``None``: every stage
    :raises FileNotFoundError: naming a stage that is not finished and the command that makes it, or, with
        ``stages``, a stage of ``destination`` that would be missing
    """
    destination = destination or pretrained_dir()
    chosen = list(STAGES) if stages is None else list(dict.fromkeys(stages))
    unknown = [stage for stage in chosen if stage not in STAGES]
    if unknown:
        raise ValueError(f"unknown stage(s) {unknown}; allowed: {list(STAGES)}")
    missing = [stage for stage in chosen if not (run_dir / stage / DONE).is_file()]
    if missing:
        command = "train-all" if stages is None else f"train {missing[0]}"
        raise FileNotFoundError(
            f"{run_dir} has no finished stage(s) {missing}; make them with: hrl-highway {command} --run-dir {run_dir}"
        )
    kept = [stage for stage in STAGES if stage not in chosen]
    absent = [stage for stage in kept if not (destination / stage / DONE).is_file()]
    if absent:
        raise FileNotFoundError(f"{destination} has no stage(s) {absent} to keep beside the exported {chosen}; "
                                f"export every stage of a finished run (without --stages)")
    staging = destination.with_name(destination.name + ".new")
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir(parents=True)
    for stage in kept:  # byte for byte
        shutil.copytree(destination / stage, staging / stage)
    for stage in chosen:
        source, target = run_dir / stage, staging / stage
        target.mkdir(parents=True)
        entry, learner = registry.STAGES[stage], stage_learner(run_dir, stage)
        if entry.option_policy:
            model = as_maskable_a2c(learner_class(learner).load(source / MASTER_FILE, device="cpu"))
            _for_shipping(model)
            model.save(target / MASTER_FILE)
        elif learner == registry.SINGLE_NETWORK_LEARNER:
            name = model_file(entry)
            model = learner_class(learner).load(source / name, device="cpu")
            _for_shipping(model)
            model.save(target / name)
            NumpyPolicy.from_model(model).save_npz(target / name.replace(".zip", ".npz"), storage_dtype=np.float16)
        else:
            for role in registry.ROLES:
                model = A2C.load(source / f"{role}.zip", device="cpu")
                _for_shipping(model)
                model.save(target / f"{role}.zip")
                # written after the zip, so the envs load it (no torch in env workers)
                NumpyPolicy.from_model(model).save_npz(target / f"{role}.npz", storage_dtype=np.float16)
        for name in ("config.yaml", "evaluation.json", DONE):
            shutil.copy2(source / name, target / name)
    replace_folder(staging, destination)  # a kill leaves the old or the new folder, never a half-written one
    return destination


# ---------------------------------------------------------------------- command line
def _export_pretrained(args: argparse.Namespace) -> int:
    print(export_run(args.run_dir, stages=args.stages))
    return 0


def add_export_parser(subparsers: argparse._SubParsersAction) -> None:
    """The command ``export-pretrained``."""
    export = subparsers.add_parser("export-pretrained",
                                 help="copy a finished run's policies into the package (hrl_highway/pretrained)")
    export.add_argument("--run-dir", type=Path, default=Path("runs"), help="the finished run (default: runs)")
    export.add_argument("--stages", nargs="+", choices=list(STAGES), default=None, metavar="STAGE",
                        help="export only these finished stages, keeping the shipped others (default: every stage)")
    export.set_defaults(func=_export_pretrained)
