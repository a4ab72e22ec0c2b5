"""The training pipeline: every stage of the paper, resumable, one folder per stage.

``train_all`` trains, in order, driving in lane (left and right lane networks), the right and
the left lane change (handing over to the trained driving-in-lane networks), the master over the
frozen maneuvers, and the flat baseline; each stage then gets a short evaluation. A stage writes
``<run_dir>/<stage>/``:

- ``config.yaml`` (the stage's resolved settings and the profile), ``command.txt``, ``git_revision.txt``;
- ``tensorboard/`` (the learners' losses, entropies, returns and the env's episode statistics);
- ``checkpoints/step_<n>/`` every ``checkpoint_freq`` env steps (each written under a temporary
  name and renamed when complete);
- the final models — ``lateral.zip`` and ``longitudinal.zip`` (plain SB3 ``A2C``) with ``.npz``
  exports for torch-free inference, or ``master.zip`` — and ``evaluation.json``;
- ``done.json``, written last: a stage with it is finished and skipped unless forced.

A stage interrupted (Ctrl-C, ``kill -9``) resumes from its last complete checkpoint; Ctrl-C also
writes one on the way out. A forced stage moves the previous folder aside, never deletes it.
"""

from __future__ import annotations

import json
import os
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import yaml
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from tqdm.auto import tqdm

from hrl_highway.config import STAGES, PipelineConfig, StageConfig
from hrl_highway.evaluation import masked_model_actor, policy_actor, run_episodes, summarize

DONE = "done.json"
ROLES = ("lateral", "longitudinal")


class StageError(RuntimeError):
    """A stage cannot run (a prerequisite is missing, a folder is unusable)."""


# ---------------------------------------------------------------------- files
def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file renamed over it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    with open(tmp, "rb+") as f:
        os.fsync(f.fileno())
    os.replace(tmp, path)


def git_revision() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10, cwd=Path(__file__).parent
        )
        dirty = subprocess.run(
            ["git", "status", "--porcelain"], capture_output=True, text=True, timeout=10, cwd=Path(__file__).parent
        )
        return out.stdout.strip() + (" (with uncommitted changes)" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def is_done(run_dir: Path, stage: str) -> bool:
    return (run_dir / stage / DONE).is_file()


def check_prerequisites(run_dir: Path, stage: StageConfig) -> None:
    """Fail at once, naming the missing stage and the command that makes it."""
    for needed in stage.prerequisites:
        if not is_done(run_dir, needed):
            raise StageError(
                f"stage {stage.name!r} needs the finished stage {needed!r} ({run_dir / needed / DONE} is missing); "
                f"make it with: hrl-highway train {needed} --run-dir {run_dir}"
            )


# ---------------------------------------------------------------------- callbacks
class StageProgress(BaseCallback):
    """A progress bar with the stage's name, steps, steps/s and time left."""

    def __init__(self, name: str, total: int, start: int = 0) -> None:
        super().__init__()
        self.name, self.total, self.start = name, total, start
        self.bar: tqdm | None = None

    def _on_training_start(self) -> None:
        self.bar = tqdm(total=self.total, initial=self.start, desc=self.name, unit="step", unit_scale=True,
                        dynamic_ncols=True, file=sys.stderr)

    def _on_step(self) -> bool:
        self.bar.update(self.model.num_timesteps - self.bar.n)
        return True

    def _on_training_end(self) -> None:
        if self.bar is not None:
            self.bar.update(self.model.num_timesteps - self.bar.n)
            self.bar.close()


class PeriodicCallback(BaseCallback):
    """Calls :meth:`fire` every ``every`` env steps (counted from the start of ``learn``, resumes included).

    :param every: env steps between two calls
    """

    def __init__(self, every: int) -> None:
        super().__init__()
        self.every = every
        self._last = 0

    def _on_training_start(self) -> None:
        self._last = self.model.num_timesteps

    def _on_step(self) -> bool:
        if self.model.num_timesteps - self._last >= self.every:
            self._last = self.model.num_timesteps
            self.fire()
        return True

    def fire(self) -> Any:
        raise NotImplementedError


class AtomicCheckpoint(PeriodicCallback):
    """Save the model every ``every`` env steps into ``folder/step_<n>`` (renamed when complete).

    :param folder: the stage's checkpoint folder
    :param every: env steps between checkpoints
    :param keep: checkpoints kept (older ones are removed)
    """

    def __init__(self, folder: Path, every: int, keep: int = 2) -> None:
        super().__init__(every)
        self.folder, self.keep = folder, keep

    def fire(self) -> Path:
        return save_checkpoint(self.model, self.folder, self.keep)



class BestModelSelection(PeriodicCallback):
    """Model selection: every ``every`` env steps, drive ``episodes`` deterministic episodes of the stage's env
    on fixed seeds and keep the model with the highest mean return in ``folder`` (as rl-baselines3-zoo's
    ``EvalCallback`` keeps ``best_model.zip``); ``folder/selection.json`` records every evaluation.

    A2C with a constant learning rate does not converge to a fixed policy: the deterministic policy of a
    maneuver can be clean at one million steps and depart from its lane a few hundred thousand steps
    later (measured on driving in lane, see the default profile). The selection seeds (``20000 + seed``
    onwards) differ from the training envs' and from the final evaluation's (``10000 + seed``), so the
    final evaluation of the selected model is not the one that selected it.

    :param stage: the stage's settings
    :param run_dir: the run folder (earlier stages' networks for the stage's env)
    :param folder: where the best model and ``selection.json`` go
    :param every: env steps between evaluations
    :param episodes: episodes per evaluation
    :param seed: the profile's seed
    """

    def __init__(self, stage: StageConfig, run_dir: Path, folder: Path, every: int, episodes: int, seed: int) -> None:
        super().__init__(every)
        self.stage, self.run_dir, self.folder = stage, run_dir, folder
        self.episodes, self.seed = episodes, seed
        self.history: list[dict[str, Any]] = []
        self.best: dict[str, Any] | None = None
        record = folder / "selection.json"
        if record.is_file():  # a resumed stage keeps its best so far
            data = json.loads(record.read_text())
            self.history, self.best = data["history"], data["best"]

    def fire(self) -> dict[str, Any]:
        """Evaluate the current model; keep it if it is the best so far. Returns the evaluation's record."""
        from hrl_highway.agents import ManeuverA2C, NumpyPolicy
        from hrl_highway.envs.maneuver_selection import ManeuverNetworks

        if any(entry["step"] == self.model.num_timesteps for entry in self.history):
            return next(entry for entry in self.history if entry["step"] == self.model.num_timesteps)
        if isinstance(self.model, ManeuverA2C):
            actor = policy_actor(ManeuverNetworks(*(NumpyPolicy.from_model(self.model.learners[r]) for r in ROLES)))
        else:
            actor = masked_model_actor(NumpyPolicy.from_model(self.model))
        records = run_episodes(self.stage.env_id, stage_env_config(self.stage, self.run_dir), actor, self.episodes,
                               seed=20_000 + self.seed)
        entry = {"step": int(self.model.num_timesteps), **summarize(records)}
        self.history.append(entry)
        if self.best is None or entry["mean_return"] > self.best["mean_return"]:
            self.best = entry
            tmp = self.folder / f".tmp_best_{os.getpid()}"
            shutil.rmtree(tmp, ignore_errors=True)
            save_model(self.model, tmp)
            shutil.rmtree(self.folder / "best", ignore_errors=True)
            os.replace(tmp, self.folder / "best")
        write_atomic(self.folder / "selection.json",
                     json.dumps({"history": self.history, "best": self.best}, indent=2) + "\n")
        if self.logger is not None:
            self.logger.record("selection/mean_return", entry["mean_return"])
        return entry


def save_checkpoint(model, folder: Path, keep: int = 2) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    final = folder / f"step_{model.num_timesteps}"
    tmp = folder / f".tmp_step_{model.num_timesteps}_{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    save_model(model, tmp)
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    for old in sorted(checkpoints(folder), key=lambda p: int(p.name.split("_")[1]))[:-keep]:
        shutil.rmtree(old, ignore_errors=True)
    return final


def checkpoints(folder: Path) -> list[Path]:
    """Complete checkpoints, oldest first."""
    if not folder.is_dir():
        return []
    found = [p for p in folder.glob("step_*") if p.is_dir() and p.name.split("_")[1].isdigit()]
    return sorted(found, key=lambda p: int(p.name.split("_")[1]))


# ---------------------------------------------------------------------- models
def save_model(model, folder: Path) -> None:
    """Save a stage's model into ``folder``: the pair (plus ``.npz`` exports) or ``master.zip``."""
    from hrl_highway.agents import ManeuverA2C, NumpyPolicy

    folder.mkdir(parents=True, exist_ok=True)
    if isinstance(model, ManeuverA2C):
        model.save(folder)
        for role in ROLES:
            npz = folder / f"{role}.npz"
            tmp = folder / f".{role}.{os.getpid()}.npz"
            NumpyPolicy.from_model(model.learners[role]).save_npz(tmp)
            os.replace(tmp, npz)
    else:
        tmp = folder / f".master.{os.getpid()}.zip"
        model.save(tmp)
        os.replace(tmp, folder / "master.zip")


def stage_env_config(stage: StageConfig, run_dir: Path) -> dict[str, Any]:
    """The env config of a stage, with the trained networks its env needs from earlier stages."""
    config = dict(stage.env_config)
    if stage.name.startswith("lane_change_"):
        config["handover_policy"] = str(run_dir)  # the run's lane_keeping_<lane> networks
    if stage.name == "master":
        config["maneuver_policies"] = str(run_dir)
        config.setdefault("gamma", stage.hyperparams.get("gamma", 0.99))
    return config


def build_model(stage: StageConfig, run_dir: Path, seed: int, resume_from: Path | None = None):
    """The stage's learner on its vectorised env, new or loaded from a checkpoint."""
    from hrl_highway.agents.maneuver_a2c import ManeuverA2C, paper_policy_kwargs
    from hrl_highway.agents.vec_env import make_maneuver_vec_env

    tensorboard = str(run_dir / stage.name / "tensorboard")
    env_kwargs = {"config": stage_env_config(stage, run_dir)}
    if stage.learner == "maneuver_a2c":
        common = dict(n_envs=stage.n_envs, vec_env=stage.vec_env, env_kwargs=env_kwargs)
        if resume_from is not None:
            return ManeuverA2C.load(resume_from, env=stage.env_id, tensorboard_log=tensorboard, **common)
        return ManeuverA2C(stage.env_id, tensorboard_log=tensorboard, seed=seed, **common, **stage.hyperparams)
    venv = make_maneuver_vec_env(stage.env_id, n_envs=stage.n_envs, vec_env=stage.vec_env, env_kwargs=env_kwargs,
                                 seed=seed)
    learner_class = master_class(stage.learner)
    if resume_from is not None:
        return learner_class.load(resume_from / "master.zip", env=venv, tensorboard_log=tensorboard)
    hyperparams = dict(stage.hyperparams)
    hyperparams.setdefault("policy_kwargs", paper_policy_kwargs())
    return learner_class("MlpPolicy", venv, tensorboard_log=tensorboard, seed=seed, **hyperparams)


def master_class(learner: str):
    """The class of the master learner named in a profile."""
    if learner == "maskable_ppo":
        from sb3_contrib import MaskablePPO

        return MaskablePPO
    from hrl_highway.agents.semi_mdp import SemiMDPMaskableA2C

    return SemiMDPMaskableA2C


def master_learner(folder: Path) -> str:
    """The master learner recorded in a stage folder's ``config.yaml`` (default ``maskable_a2c``)."""
    config = folder / "config.yaml"
    if not config.is_file():
        return "maskable_a2c"
    return yaml.safe_load(config.read_text()).get("stage", {}).get("learner", "maskable_a2c")


def load_stage_policy(run_dir: Path, stage: str):
    """The finished stage's deterministic policy: ``ManeuverNetworks`` or the master model."""
    from hrl_highway.agents import NumpyPolicy
    from hrl_highway.envs.maneuver_selection import ManeuverNetworks

    folder = run_dir / stage
    if stage == "master":
        return master_class(master_learner(folder)).load(folder / "master.zip", device="cpu")
    return ManeuverNetworks(*(NumpyPolicy.load_npz(folder / f"{role}.npz") for role in ROLES))


def evaluate_stage(stage: StageConfig, run_dir: Path, seed: int) -> dict[str, float]:
    """The stage's short evaluation on its own env (seeds apart from training's)."""
    policy = load_stage_policy(run_dir, stage.name)
    config = stage_env_config(stage, run_dir)
    actor = masked_model_actor(policy) if stage.name == "master" else policy_actor(policy)
    records = run_episodes(stage.env_id, config, actor, stage.eval_episodes, seed=10_000 + seed)
    return summarize(records)


# ---------------------------------------------------------------------- stages
def train_stage(stage: StageConfig, pipeline: PipelineConfig, run_dir: Path, force: bool = False,
                progress: bool = True, command: str | None = None) -> dict[str, Any]:
    """Train (or resume, or skip) one stage and evaluate it; return its ``done.json`` content.

    :param stage: the stage's settings
    :param pipeline: the whole profile (written beside the stage for the record)
    :param run_dir: the run folder
    :param force: retrain a finished stage (its old folder is moved aside)
    :param progress: show a progress bar
    :param command: the command line to record
    """
    folder = run_dir / stage.name
    if is_done(run_dir, stage.name):
        if not force:
            return json.loads((folder / DONE).read_text())
        aside = folder.with_name(f"{stage.name}.replaced-{time.strftime('%Y%m%d-%H%M%S')}")
        os.replace(folder, aside)
    check_prerequisites(run_dir, stage)
    folder.mkdir(parents=True, exist_ok=True)
    write_atomic(folder / "config.yaml", yaml.safe_dump(
        {"profile": pipeline.profile, "source": pipeline.source, "seed": pipeline.seed,
         "stage": {k: v for k, v in stage.__dict__.items()}}, sort_keys=False))
    write_atomic(folder / "command.txt", (command or shlex.join(sys.argv)) + "\n")
    write_atomic(folder / "git_revision.txt", git_revision() + "\n")
    found = checkpoints(folder / "checkpoints")
    resume_from = found[-1] if found else None
    started = time.time()
    model = build_model(stage, run_dir, pipeline.seed, resume_from)
    done_steps = model.num_timesteps
    remaining = max(stage.total_timesteps - done_steps, 0)
    checkpoint = AtomicCheckpoint(folder / "checkpoints", stage.checkpoint_freq)
    callbacks: list[BaseCallback] = [checkpoint]
    selection = None
    if stage.select_freq:
        selection = BestModelSelection(stage, run_dir, folder, stage.select_freq, stage.select_episodes, pipeline.seed)
        callbacks.append(selection)
    if progress:
        callbacks.append(StageProgress(stage.name, stage.total_timesteps, done_steps))
    try:
        if remaining:
            model.learn(remaining, callback=CallbackList(callbacks), reset_num_timesteps=False,
                        tb_log_name=stage.name, log_interval=stage.log_interval)
    except KeyboardInterrupt:
        checkpoint.fire()
        model.get_env().close()
        raise
    if selection is None:
        save_model(model, folder)
    else:  # the last model stays in checkpoints/, the selected one becomes the stage's model
        save_checkpoint(model, folder / "checkpoints")
        selection.init_callback(model)
        selection.fire()
        for path in (folder / "best").iterdir():
            shutil.copy2(path, folder / f".{path.name}.{os.getpid()}.tmp")
            os.replace(folder / f".{path.name}.{os.getpid()}.tmp", folder / path.name)
    model.get_env().close()
    trained = time.time() - started
    evaluation = evaluate_stage(stage, run_dir, pipeline.seed)
    write_atomic(folder / "evaluation.json", json.dumps(evaluation, indent=2) + "\n")
    record = {
        "stage": stage.name,
        "timesteps": int(model.num_timesteps),
        "resumed_from": str(resume_from) if resume_from else None,
        "selected_step": selection.best["step"] if selection else int(model.num_timesteps),
        "train_seconds": round(trained, 1),
        "evaluation": evaluation,
    }
    write_atomic(folder / DONE, json.dumps(record, indent=2) + "\n")
    return record


def train_all(pipeline: PipelineConfig, run_dir: Path, force: bool = False, progress: bool = True,
              stages: list[str] | None = None, command: str | None = None) -> dict[str, dict[str, Any]]:
    """Train every stage in order (skipping finished ones) and print the summary table."""
    results = {}
    for name in stages or list(STAGES):
        results[name] = train_stage(pipeline.stages[name], pipeline, run_dir, force=force, progress=progress,
                                    command=command)
    print(summary_table(results))
    return results


SUMMARY_COLUMNS = (
    ("steps", lambda r: f"{r['timesteps']:,}"),
    ("train s", lambda r: f"{r['train_seconds']:.0f}"),
    ("episodes", lambda r: f"{r['evaluation'].get('episodes', 0):.0f}"),
    ("return", lambda r: f"{r['evaluation'].get('mean_return', float('nan')):.1f}"),
    ("crash", lambda r: _rate(r, "crashed_rate")),
    ("departure", lambda r: _rate(r, "lane_departure_rate")),
    ("success", lambda r: _rate(r, "success_rate")),
    ("reached", lambda r: _rate(r, "reached_destination_rate")),
    ("km/h", lambda r: f"{r['evaluation'].get('mean_speed_kmh', float('nan')):.1f}"),
    ("drive s", lambda r: f"{r['evaluation'].get('mean_duration_s', float('nan')):.1f}"),
)


def _rate(record: dict[str, Any], key: str) -> str:
    value = record["evaluation"].get(key)
    return "-" if value is None else f"{100 * value:.0f}%"


def summary_table(results: dict[str, dict[str, Any]]) -> str:
    """A fixed-width table of every stage's training and evaluation figures."""
    header = ["stage"] + [name for name, _ in SUMMARY_COLUMNS]
    rows = [[stage] + [fmt(record) for _, fmt in SUMMARY_COLUMNS] for stage, record in results.items()]
    widths = [max(len(str(row[i])) for row in [header] + rows) for i in range(len(header))]
    lines = ["  ".join(str(cell).rjust(w) if i else str(cell).ljust(w) for i, (cell, w) in enumerate(zip(row, widths, strict=True)))
             for row in [header] + rows]
    return "\n".join(lines)
