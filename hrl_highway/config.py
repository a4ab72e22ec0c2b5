"""Typed training configuration: YAML profiles keyed by stage, checked at load.

A profile (``configs/<name>.yaml``) holds a ``seed``, optionally a ``base`` profile it extends
(deep-merged, the profile's values win), and one section per stage under ``stages``::

    stages:
      lane_keeping_left:
        total_timesteps: 2000000   # [env steps, all envs together]
        n_envs: 32
        env_config: {lane: left, noise_scale: 1.0}
        hyperparams: {learning_rate: 1.0e-4, n_steps: 10}

Everything is checked when the file is loaded: unknown keys, wrong types and out-of-range values
raise ``ValueError`` naming the file, the key path and what is allowed; env configs are checked
against the env's own rules; hyperparameters against the learner's constructor.
"""

from __future__ import annotations

import copy
import inspect
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from hrl_highway.envs import validation as check

#: The stages of ``train-all``, in training order, with what each needs first.
STAGES: dict[str, tuple[str, ...]] = {
    "lane_keeping_left": (),
    "lane_keeping_right": (),
    "lane_change_right": ("lane_keeping_right",),
    "lane_change_left": ("lane_keeping_left",),
    "master": ("lane_keeping_left", "lane_keeping_right", "lane_change_left", "lane_change_right"),
    "flat": (),
}
#: The env and the learner of each stage (facts of the method, not settings).
STAGE_ENVS = {
    "lane_keeping_left": ("hrl_highway/LaneKeeping-v0", "maneuver_a2c"),
    "lane_keeping_right": ("hrl_highway/LaneKeeping-v0", "maneuver_a2c"),
    "lane_change_right": ("hrl_highway/LaneChangeRight-v0", "maneuver_a2c"),
    "lane_change_left": ("hrl_highway/LaneChangeLeft-v0", "maneuver_a2c"),
    "master": ("hrl_highway/ManeuverSelection-v0", "maskable_a2c"),
    "flat": ("hrl_highway/DrivingTask-v0", "maneuver_a2c"),
}
MASTER_LEARNERS = ("maskable_a2c", "maskable_ppo")
VEC_ENVS = ("multi", "subproc", "dummy")
#: Stage keys with their rules; ``env_config`` and ``hyperparams`` are checked separately.
STAGE_RULES: dict[str, check.Rule] = {
    "total_timesteps": check.integer(1),
    "n_envs": check.integer(1),
    "vec_env": check.choice(*VEC_ENVS),
    "learner": check.choice(*MASTER_LEARNERS),
    "checkpoint_freq": check.integer(1),
    "eval_episodes": check.integer(1),
    "select_freq": check.integer(0),
    "select_episodes": check.integer(1),
    "log_interval": check.integer(1),
    "env_config": check.anything(),
    "hyperparams": check.anything(),
}
TOP_RULES: dict[str, check.Rule] = {"seed": check.integer(0), "base": check.anything(), "stages": check.anything()}


@dataclass(frozen=True)
class StageConfig:
    """One stage's resolved settings.

    :param name: stage name (a key of :data:`STAGES`)
    :param env_id: gymnasium id of the stage's env
    :param learner: ``"maneuver_a2c"`` for maneuvers and the flat baseline; for the master
        ``"maskable_a2c"`` (semi-MDP :class:`~hrl_highway.agents.semi_mdp.SemiMDPMaskableA2C`) or
        ``"maskable_ppo"`` (sb3-contrib's ``MaskablePPO``, which discounts per decision)
    :param total_timesteps: training budget [env steps, all envs together; master steps for the master]
    :param n_envs: parallel envs (the paper's parallel learners)
    :param vec_env: vector-env layout
    :param checkpoint_freq: env steps between checkpoints
    :param eval_episodes: episodes of the stage's short evaluation
    :param select_freq: env steps between evaluations for model selection (0: the final model is the last one)
    :param select_episodes: deterministic episodes of each selection evaluation
    :param log_interval: learner iterations (updates) between two log dumps to TensorBoard
    :param env_config: config of the env
    :param hyperparams: learner constructor arguments
    """

    name: str
    env_id: str
    learner: str
    total_timesteps: int
    n_envs: int = 32
    vec_env: str = "multi"
    checkpoint_freq: int = 500_000
    eval_episodes: int = 20
    select_freq: int = 0
    select_episodes: int = 5
    log_interval: int = 10
    env_config: dict[str, Any] = field(default_factory=dict)
    hyperparams: dict[str, Any] = field(default_factory=dict)

    @property
    def prerequisites(self) -> tuple[str, ...]:
        return STAGES[self.name]


@dataclass(frozen=True)
class PipelineConfig:
    """A whole profile: seed and stages in training order."""

    profile: str
    source: str
    seed: int
    stages: dict[str, StageConfig]

    def as_dict(self) -> dict[str, Any]:
        """Plain data for writing the resolved config next to a run."""
        return {
            "profile": self.profile,
            "source": self.source,
            "seed": self.seed,
            "stages": {
                name: {k: v for k, v in stage.__dict__.items() if k != "name"} for name, stage in self.stages.items()
            },
        }


def profiles_dir() -> Path:
    """The folder of the shipped profiles (``configs/`` of the repository)."""
    repo = Path(__file__).resolve().parent.parent / "configs"
    if repo.is_dir():
        return repo
    return Path(str(resources.files("hrl_highway") / "configs"))


def available_profiles() -> list[str]:
    return sorted(p.stem for p in profiles_dir().glob("*.yaml"))


def _resolve_path(profile: str | Path) -> Path:
    path = Path(profile)
    if path.suffix in (".yaml", ".yml"):
        if not path.is_file():
            raise FileNotFoundError(f"config file {path} does not exist")
        return path
    candidate = profiles_dir() / f"{profile}.yaml"
    if not candidate.is_file():
        raise ValueError(f"unknown profile {str(profile)!r}; available: {available_profiles()} (or a path to a .yaml)")
    return candidate


def _deep_merge(base: dict, override: dict) -> dict:
    out = copy.deepcopy(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def _read(path: Path, seen: tuple[Path, ...] = ()) -> dict:
    if path in seen:
        raise ValueError(f"config {path}: 'base' profiles form a cycle: {[str(p) for p in seen + (path,)]}")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as error:
        raise ValueError(f"config {path}: not valid YAML: {error}") from None
    if not isinstance(data, dict):
        raise ValueError(f"config {path}: the top level must be a mapping")
    base = data.pop("base", None)
    if base is None:
        return data
    if not isinstance(base, str):
        raise ValueError(f"config {path}: key 'base': got {base!r}, allowed: the name of a profile")
    return _deep_merge(_read(_resolve_path(base), seen + (path,)), data)


def _learner_parameters(learner: str) -> dict[str, inspect.Parameter]:
    from hrl_highway.agents import ManeuverA2C
    from hrl_highway.agents.semi_mdp import SemiMDPMaskableA2C

    if learner == "maneuver_a2c":
        cls = ManeuverA2C
    elif learner == "maskable_a2c":
        cls = SemiMDPMaskableA2C
    else:
        from sb3_contrib import MaskablePPO

        cls = MaskablePPO
    excluded = {"self", "env", "policy", "n_envs", "vec_env", "env_kwargs", "seed", "tensorboard_log",
                "verbose", "_init_setup_model", "device"}
    return {k: p for k, p in inspect.signature(cls.__init__).parameters.items() if k not in excluded}


def _check_hyperparams(where: str, learner: str, hyperparams: Any) -> None:
    if not isinstance(hyperparams, dict):
        raise ValueError(f"{where}.hyperparams: got {hyperparams!r}, allowed: a mapping of {learner} arguments")
    allowed = _learner_parameters(learner)
    for key, value in hyperparams.items():
        if key not in allowed:
            raise ValueError(f"{where}.hyperparams: unknown key {key!r} for {learner}; allowed: {sorted(allowed)}")
        default = allowed[key].default
        if isinstance(default, bool):
            ok = isinstance(value, bool)
        elif isinstance(default, (int, float)) and default is not None:
            ok = check.is_number(value)
        else:
            ok = True
        if not ok:
            raise ValueError(f"{where}.hyperparams.{key}: got {value!r}, allowed: a value like the default {default!r}")


def _check_env_config(where: str, env_id: str, env_config: Any) -> None:
    import gymnasium as gym

    import hrl_highway.envs  # noqa: F401  (registration)

    if not isinstance(env_config, dict):
        raise ValueError(f"{where}.env_config: got {env_config!r}, allowed: a mapping of {env_id} config keys")
    entry_point = gym.spec(env_id).entry_point
    module, name = entry_point.split(":")
    env_class = getattr(__import__(module, fromlist=[name]), name)
    merged = env_class.default_config()
    merged.update(env_config)
    try:
        check.validate(merged, env_class.config_rules(), env_class.__name__)
    except ValueError as error:
        raise ValueError(f"{where}.env_config: {error}") from None


def load_config(profile: str | Path) -> PipelineConfig:
    """Load and check a profile (a name in ``configs/`` or a path to a YAML file).

    :param profile: profile name (``"default"``, ``"paper"``, ``"smoke"``) or path
    :return: the resolved configuration
    :raises ValueError: naming the file and key of any unknown key, wrong type or bad value
    """
    path = _resolve_path(profile)
    data = _read(path)
    where = str(path)
    try:
        check.validate(data, TOP_RULES, f"config {where}")
    except ValueError as error:
        raise ValueError(f"config {where}: {error}") from None
    stages_data = data.get("stages") or {}
    if not isinstance(stages_data, dict):
        raise ValueError(f"config {where}: key 'stages': allowed: a mapping keyed by stage")
    unknown = sorted(set(stages_data) - set(STAGES))
    if unknown:
        raise ValueError(f"config {where}: unknown stage(s) {unknown}; allowed: {list(STAGES)}")
    missing = [name for name in STAGES if name not in stages_data]
    if missing:
        raise ValueError(f"config {where}: stage(s) {missing} missing; every stage needs at least total_timesteps")
    stages = {}
    for name in STAGES:
        section = stages_data[name]
        key_path = f"config {where}: stages.{name}"
        if not isinstance(section, dict):
            raise ValueError(f"{key_path}: got {section!r}, allowed: a mapping")
        try:
            check.validate(section, STAGE_RULES, key_path)
        except ValueError as error:
            raise ValueError(f"{key_path}: {error}") from None
        if "total_timesteps" not in section:
            raise ValueError(f"{key_path}: key 'total_timesteps' is required")
        env_id, learner = STAGE_ENVS[name]
        if "learner" in section:
            if name != "master":
                raise ValueError(f"{key_path}.learner: only the master's learner is selectable")
            learner = section["learner"]
        env_config = dict(section.get("env_config") or {})
        if name.startswith("lane_keeping_"):
            lane = name.removeprefix("lane_keeping_")
            if env_config.setdefault("lane", lane) != lane:
                raise ValueError(f"{key_path}.env_config.lane: got {env_config['lane']!r}, allowed: {lane!r}")
        _check_env_config(key_path, env_id, env_config)
        hyperparams = dict(section.get("hyperparams") or {})
        _check_hyperparams(key_path, learner, hyperparams)
        stages[name] = StageConfig(
            name=name,
            env_id=env_id,
            learner=learner,
            env_config=env_config,
            hyperparams=hyperparams,
            **{k: section[k] for k in ("total_timesteps", "n_envs", "vec_env", "checkpoint_freq", "eval_episodes",
                                  "select_freq", "select_episodes", "log_interval")
               if k in section},
        )
    return PipelineConfig(profile=path.stem, source=str(path), seed=data.get("seed", 0), stages=stages)
