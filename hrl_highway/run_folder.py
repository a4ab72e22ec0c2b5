"""Run-folder I/O: atomic files and folders, one writer per run folder, stale temporary files.

Everything a stage writes goes through these functions, so that a kill at any point (``kill -9``
included) leaves either the old or the new version of a file or folder under its final name, and
temporary names that the next writer recognises and removes:

- a temporary file or folder is named ``.tmp_*`` (or, for files written by the learners' own
  ``save``, ``.*.tmp``); a folder moved aside before its removal is named ``.old_*``;
- :class:`RunFolderLock` is an OS-level lock (``fcntl.flock``) on ``<run folder>/.lock``, released
  by the kernel when its process dies; a second writer refuses at once, naming the holder. Readers
  (``eval``, ``report``) take no lock.

It also holds what a run folder records about its origin (:func:`git_revision`), for training and evaluation alike,
and everything about a stage's folder: ``done.json`` (:func:`is_done`), the checkpoints (:func:`checkpoints`), the
models (:func:`save_model`; one loader per artifact: :func:`load_pair` for a pair of networks, :func:`load_single`
for one network deciding both increments, :func:`load_master` for ``master.zip``, :func:`load_stage_policy` for the
stage's), the recorded env config (:func:`recorded_env_config`)
and what a stage's folder must hold (:func:`missing_stages`).
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import subprocess
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import yaml

from hrl_highway.agents.numpy_policy import NumpyPolicy
from hrl_highway.agents.policy_store import SINGLE_NETWORK, load_single_network, load_stage_networks
from hrl_highway.envs import registry
from hrl_highway.envs.indicators import SUBSETS

LOCK_FILE = ".lock"


class RunFolderError(RuntimeError):
    """A run folder cannot be used (not a folder, locked by another writer, a record unreadable)."""


# ---------------------------------------------------------------------- files
def temporary_name(path: Path, suffix: str = "") -> Path:
    """A temporary sibling of ``path``, unique to this process, that :func:`remove_stale_temporaries` knows.

    :param path: the final name
    :param suffix: appended last (for writers that add their own suffix unless given one, as ``np.savez``)
    """
    return path.with_name(f".tmp_{path.name}_{os.getpid()}{suffix}")


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file renamed over it (fsynced first)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_name(path)
    tmp.write_text(text)
    with open(tmp, "rb+") as f:
        os.fsync(f.fileno())
    os.replace(tmp, path)


def write_json(path: Path, data: Any) -> None:
    """Write ``data`` as indented JSON, atomically."""
    write_atomic(path, json.dumps(data, indent=2) + "\n")


def read_json(path: Path) -> Any:
    """Read a JSON record of a run folder.

    :raises FileNotFoundError: if ``path`` is missing
    :raises RunFolderError: naming the file if it is not valid JSON (truncated, edited by hand)
    """
    try:
        return json.loads(Path(path).read_text())
    except json.JSONDecodeError as error:
        raise RunFolderError(f"{path} is not valid JSON ({error}); remove or repair it") from None


def replace_folder(new: Path, final: Path, crash_label: str | None = None) -> None:
    """Install the complete folder ``new`` under the name ``final``.

    The old ``final`` (if any) is renamed aside first and removed after ``new`` is renamed in, so a kill
    leaves the old or the new folder under ``final``, or none of them (never a half-written one); the
    aside copy is a ``.old_*`` name that the next writer removes.

    :param new: the complete new folder (a temporary name beside ``final``)
    :param final: the folder's name
    :param crash_label: the label of this swap's kill point (default: ``final``'s name), see :func:`crash_point`
    """
    aside = final.with_name(f".old_{final.name}_{os.getpid()}")
    if aside.exists():
        shutil.rmtree(aside)
    if final.exists():
        os.replace(final, aside)
    crash_point("folder_swap", crash_label or final.name)
    os.replace(new, final)
    shutil.rmtree(aside, ignore_errors=True)


def copy_folder(source: Path, final: Path) -> None:
    """Copy the folder ``source`` to ``final`` through a temporary copy and :func:`replace_folder`."""
    tmp = temporary_name(final)
    shutil.rmtree(tmp, ignore_errors=True)
    shutil.copytree(source, tmp)
    replace_folder(tmp, final)


def is_temporary(name: str) -> bool:
    """Whether ``name`` is a temporary or aside name of this module or of the learners' ``save``."""
    return name.startswith((".tmp_", ".old_")) or (name.startswith(".") and name.endswith(".tmp"))


def remove_stale_temporaries(run_dir: Path) -> list[Path]:
    """Remove every temporary file or folder under ``run_dir`` (call it holding the run folder's lock:
    then no live process owns one), except inside nested run folders (with a lock file of their own, such as
    ``runs/curves``), which another process may be writing. Returns what was removed."""
    removed = []
    for root, dirs, files in os.walk(run_dir):
        for name in list(dirs):
            if (Path(root) / name / LOCK_FILE).exists():
                dirs.remove(name)
            elif is_temporary(name):
                shutil.rmtree(Path(root) / name, ignore_errors=True)
                dirs.remove(name)
                removed.append(Path(root) / name)
        for name in files:
            if is_temporary(name):
                with contextlib.suppress(FileNotFoundError):
                    os.remove(Path(root) / name)
                removed.append(Path(root) / name)
    return removed


# ---------------------------------------------------------------------- the writer's lock
class RunFolderLock:
    """One writer per run folder: an exclusive ``flock`` on ``<run_dir>/.lock``, held while in use.

    Re-entrant within a process (``train-all`` holds it and each stage takes it again). On entry,
    temporary files left by dead writers are removed.

    :param run_dir: the run folder (created if missing)
    :param command: what the holder is doing, written into the lock file for the refusal message
    """

    _held: dict[Path, tuple[int, int]] = {}  # resolved folder -> (file descriptor, depth)

    def __init__(self, run_dir: Path, command: str = "") -> None:
        self.run_dir = Path(run_dir)
        self.command = command

    def __enter__(self) -> RunFolderLock:
        check_run_dir(self.run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        key = self.run_dir.resolve()
        if key in self._held:
            fd, depth = self._held[key]
            self._held[key] = (fd, depth + 1)
            return self
        path = self.run_dir / LOCK_FILE
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 4096, 0).decode(errors="replace").strip() or "another process"
            os.close(fd)
            raise RunFolderError(
                f"run folder {self.run_dir} is locked by {holder}; wait for it to finish or use another --run-dir"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"process {os.getpid()} ({self.command or 'hrl-highway'})\n".encode(), 0)
        self._held[key] = (fd, 1)
        remove_stale_temporaries(self.run_dir)
        return self

    def __exit__(self, *exc: object) -> None:
        key = self.run_dir.resolve()
        fd, depth = self._held[key]
        if depth > 1:
            self._held[key] = (fd, depth - 1)
            return
        del self._held[key]
        os.ftruncate(fd, 0)
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)


def check_run_dir(run_dir: Path) -> None:
    """Fail naming ``run_dir`` if it exists and is not a folder."""
    if Path(run_dir).exists() and not Path(run_dir).is_dir():
        raise RunFolderError(f"--run-dir {run_dir} is a file, not a folder; give a folder (created if missing)")


# ---------------------------------------------------------------------- kill points for tests
KILL_VARIABLE = "HRL_HIGHWAY_KILL_AT"


def crash_point(event: str, label: object) -> None:
    """Test hook: ``SIGKILL`` this process when ``HRL_HIGHWAY_KILL_AT`` names ``event:label``.

    The variable holds comma-separated ``event:label`` items, e.g. ``evaluation:480`` (right after the
    selection evaluation at step 480 is recorded), ``checkpoint:400`` (right after checkpoint 400 is
    complete) or ``folder_swap:best`` (inside the swap of ``best/``, with the old folder moved aside and
    the new one not yet in). Kill points let the resume tests kill at chosen points, never by timing.
    """
    wanted = os.environ.get(KILL_VARIABLE)
    if wanted and f"{event}:{label}" in wanted.split(","):
        os.kill(os.getpid(), 9)


def display_path(path: str | os.PathLike) -> str:
    """``path`` as a record written into a file shows it: relative to the working folder (the repository, for
    ``make``) when it lies inside it, so no record carries a path of the machine it was made on."""
    path = Path(path)
    if path.is_absolute():
        with contextlib.suppress(ValueError):
            return str(path.resolve().relative_to(Path.cwd().resolve()))
    return str(path)


def git_revision() -> str:
    """The checkout's commit (``git rev-parse HEAD``), noting uncommitted changes; ``"unknown"`` outside git."""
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


# ---------------------------------------------------------------------- stage folders
# A finished stage's folder holds its models (``lateral.zip``/``.npz`` and ``longitudinal.zip``/``.npz``, or
# ``policy.zip``/``.npz`` for one network, or ``master.zip``), ``config.yaml`` (its resolved settings) and, written last, ``done.json``; its checkpoints are
# ``checkpoints/step_<n>``. These are the only readers and the one writer of those files.
DONE = "done.json"


def is_done(run_dir: Path, stage: str) -> bool:
    return (run_dir / stage / DONE).is_file()


def checkpoint_record(checkpoint: Path) -> dict[str, Any]:
    """``checkpoint.json`` of a checkpoint folder (``{}`` for a checkpoint written before it existed)."""
    record = checkpoint / "checkpoint.json"
    return read_json(record) if record.is_file() else {}


def checkpoints(folder: Path) -> list[Path]:
    """Complete checkpoints, oldest first."""
    if not folder.is_dir():
        return []
    found = [p for p in folder.glob("step_*") if p.is_dir() and p.name.split("_")[1].isdigit()]
    return sorted(found, key=lambda p: int(p.name.split("_")[1]))


def save_model(model, folder: Path) -> None:
    """Save a stage's model into ``folder``: the pair (plus ``.npz`` exports), ``master.zip`` for a model choosing
    maneuvers (a ``Discrete`` action), or ``policy.zip`` (plus ``policy.npz``) for one network deciding both
    increments (a ``MultiDiscrete`` action)."""
    folder.mkdir(parents=True, exist_ok=True)
    if hasattr(model, "learners"):  # a ManeuverA2C pair (duck-typed: this module imports no learner)
        model.save(folder)
        for role in registry.ROLES:
            tmp = temporary_name(folder / role, ".npz")
            NumpyPolicy.from_model(model.learners[role]).save_npz(tmp)
            os.replace(tmp, folder / f"{role}.npz")
        return
    single = len(getattr(model.action_space, "nvec", ())) == len(registry.ROLES)
    name = SINGLE_NETWORK if single else MASTER_FILE.removesuffix(".zip")
    tmp = temporary_name(folder / name, ".zip")
    model.save(tmp)
    os.replace(tmp, folder / f"{name}.zip")
    if single:
        tmp = temporary_name(folder / name, ".npz")
        NumpyPolicy.from_model(model).save_npz(tmp)
        os.replace(tmp, folder / f"{name}.npz")


#: the file of a model choosing maneuvers (the master)
MASTER_FILE = "master.zip"


def model_file(stage: registry.Stage) -> str:
    """The SB3 file a stage's single model is saved in and resumed from: ``master.zip`` for the options policy,
    ``policy.zip`` for one network deciding both increments (a pair is two files: ``ManeuverA2C.load``'s folder)."""
    return MASTER_FILE if stage.option_policy else f"{SINGLE_NETWORK}.zip"


def recorded_seed(run_dir: Path) -> int | None:
    """The training seed of a run folder's stages: its master's ``config.yaml``, else the first stage's with one (a
    folder holding only some stages), ``None`` without any."""
    stages = [registry.option_stage().name, *(name for name in registry.STAGES if not registry.STAGES[name].option_policy)]
    for stage in stages:
        path = Path(run_dir) / stage / "config.yaml"
        if path.is_file():
            return (yaml.safe_load(path.read_text()) or {}).get("seed")
    return None


def recorded_env_config(run_dir: Path, stage: str) -> dict[str, Any]:
    """The env config a stage is evaluated with (its ``config.yaml``: ``env_config`` updated by
    ``eval_env_config``), or ``{}`` without one."""
    path = Path(run_dir) / stage / "config.yaml"
    if not path.is_file():
        return {}
    section = (yaml.safe_load(path.read_text()) or {}).get("stage") or {}
    return {**(section.get("env_config") or {}), **(section.get("eval_env_config") or {})}


def stage_files(stage: str, learner: str | None = None) -> tuple[tuple[str, ...], ...]:
    """Alternatives of files each model of a stage needs (any one of a tuple will do).

    :param learner: the learner that trained it (``None``: the registry's default for the stage)
    """
    entry = registry.STAGES[stage]
    if entry.option_policy:
        return ((MASTER_FILE,),)
    if (learner or entry.learner) == registry.SINGLE_NETWORK_LEARNER:
        return ((f"{SINGLE_NETWORK}.npz", f"{SINGLE_NETWORK}.zip"),)
    return tuple((f"{role}.npz", f"{role}.zip") for role in registry.ROLES)


def missing_stages(run_dir: Path, stages: Iterable[str]) -> list[tuple[str, str]]:
    """``(stage, what is missing)`` for every stage of ``stages`` whose models ``run_dir`` lacks."""
    missing = []
    for stage in stages:
        if not (run_dir / stage).is_dir():
            missing.append((stage, f"the folder {run_dir / stage}"))
            continue
        for alternatives in stage_files(stage, stage_learner(run_dir, stage)):
            if not any((run_dir / stage / name).is_file() for name in alternatives):
                missing.append((stage, " or ".join(str(run_dir / stage / name) for name in alternatives)))
                break
    return missing


def stage_learner(run_dir: Path, stage: str) -> str:
    """The learner recorded in a stage folder's ``config.yaml``; without one, or for a folder written before the
    record had it, the registry's default for the stage (``maskable_a2c`` for the master: its only learner then)."""
    config = Path(run_dir) / stage / "config.yaml"
    default = registry.STAGES[stage].learner
    if not config.is_file():
        return default
    return ((yaml.safe_load(config.read_text()) or {}).get("stage") or {}).get("learner", default)


def load_pair(run_dir: Path, stage: str):
    """A stage's two networks (a maneuver's or the flat baseline's) as a
    :class:`~hrl_highway.agents.policy_store.ManeuverNetworks`, by
    :func:`~hrl_highway.agents.policy_store.load_stage_networks` (spaces checked against the stage's env)."""
    return load_stage_networks(run_dir, stage)


def load_master(run_dir: Path):
    """The master's policy network as a :class:`~hrl_highway.agents.numpy_policy.NumpyPolicy` (masked argmax =
    ``predict(deterministic=True, action_masks=...)`` of the saved model), checked against the options env (``ValueError`` naming the file otherwise, as :func:`load_network`)."""
    master = registry.option_stage()
    path = run_dir / master.name / MASTER_FILE
    policy = NumpyPolicy.from_zip(path)
    size, actions = len(SUBSETS[master.networks[0]]), len(registry.MANEUVERS)
    if tuple(policy.obs_shape) != (size,) or list(policy.nvec) != [actions]:
        raise ValueError(f"{path}: observation shape {tuple(policy.obs_shape)} and actions {list(policy.nvec)}, "
                              f"but {master.env_id.split('/')[-1]} has Box({size}) and Discrete({actions})")
    return policy


def load_single(run_dir: Path, stage: str):
    """A stage's one network deciding both increments (``policy.npz`` / ``.zip``) as a
    :class:`~hrl_highway.agents.numpy_policy.NumpyPolicy`, observation -> ``[steer, accel]``, by
    :func:`~hrl_highway.agents.policy_store.load_single_network` (spaces checked against the stage's env)."""
    return load_single_network(run_dir, stage)[0]


def load_stage_policy(run_dir: Path, stage: str):
    """A finished stage's deterministic policy, as evaluation drives it: the master's network
    (:func:`load_master`), the stage's one network (:func:`load_single`, when :func:`stage_learner` learned one) or
    its two networks (:func:`load_pair`)."""
    if registry.STAGES[stage].option_policy:
        return load_master(run_dir)
    if stage_learner(run_dir, stage) == registry.SINGLE_NETWORK_LEARNER:
        return load_single(run_dir, stage)
    return load_pair(run_dir, stage)
