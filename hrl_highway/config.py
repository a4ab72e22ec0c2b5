"""Typed training configuration: YAML profiles keyed by stage, checked at load.

A profile (``configs/<name>.yaml``) holds a ``seed``, optionally a ``base`` profile it extends
(deep-merged, the profile's values win), and one section per stage under ``stages``::

    stages:
      lane_keeping_left:
        total_timesteps: 2000000   # [env steps, all envs together]
        n_envs: 32
        env_config: {lane: left, noise_scale: 1.0}
        hyperparams: {learning_rate: 1.0e-4, n_steps: 10}

Everything is checked when the file is loaded, before anything is trained or written: unknown keys,
keys given twice, wrong types and out-of-range values (NaN and infinities included) raise ``ValueError``
naming the file, the key path and what is allowed; env configs are checked against the env's own rules;
hyperparameters against the learner's constructor and :data:`HYPERPARAM_RULES`.

A loaded profile can be changed for one run without a file (``hrl-highway train-all --seed 3 --set
master.total_timesteps=1000``): ``seed`` replaces the profile's seed, and each override ``STAGE.KEY=VALUE``
(:func:`parse_override`; ``KEY`` a dotted path such as ``env_config.mask`` or ``hyperparams.gamma``, ``VALUE``
read as YAML) replaces the value at ``stages.STAGE.KEY`` after the ``base`` profiles are merged and before
anything is checked, so an overridden value passes the same checks, with the same messages, as one written in
the file. A mapping value replaces the whole mapping; a longer key sets one entry of it.
"""

from __future__ import annotations

import copy
import inspect
import shlex
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import gymnasium as gym
import yaml

import hrl_highway.envs  # noqa: F401  (registration)
from hrl_highway.envs import registry
from hrl_highway.envs import validation as check
from hrl_highway.run_folder import display_path

#: The stages of ``train-all``, in training order, with what each needs first (:mod:`hrl_highway.envs.registry`'s).
STAGES: Mapping[str, tuple[str, ...]] = registry.Derived(
    lambda: {name: stage.prerequisites for name, stage in registry.STAGES.items()})
MASTER_LEARNERS = registry.MASTER_LEARNERS
LEARNERS = registry.LEARNERS
VEC_ENVS = ("multi", "batched", "subproc", "dummy")
#: Stage keys with their rules; ``env_config`` and ``hyperparams`` are checked separately.
STAGE_RULES: dict[str, check.Rule] = {
    "total_timesteps": check.integer(1),
    "max_timesteps": check.optional(check.integer(1), "total_timesteps, never more"),
    "n_envs": check.integer(1),
    "vec_env": check.choice(*VEC_ENVS),
    "learner": check.choice(*LEARNERS),
    "checkpoint_freq": check.integer(1),
    "eval_episodes": check.integer(1),
    "select_freq": check.integer(0),
    "select_episodes": check.integer(1),
    "select_max_offset": check.optional(check.number(0, strict_minimum=True), "by mean return alone"),
    "select_min_speed": check.optional(check.number(0, strict_minimum=True), "at any speed"),
    "select_max_over_limit": check.optional(check.number(0.0, 1.0), "however long over the limit"),
    "select_max_speed_up": check.optional(check.number(0.0), "however far over the limit"),
    "gap_input_saturation": check.optional(check.number(0, strict_minimum=True), "gap inputs as they are"),
    "log_interval": check.integer(1),
    "env_config": check.optional(check.mapping("a mapping of the env's config keys"), "the env's defaults"),
    "eval_env_config": check.optional(check.mapping("a mapping of the env's config keys"), "env_config as it is"),
    "hyperparams": check.optional(check.mapping("a mapping of the learner's arguments"), "the learner's defaults"),
}
#: the bounds of model selection (``StageConfig``'s ``select_max_offset`` and the like)
SELECTION_BOUNDS = ("select_max_offset", "select_min_speed", "select_max_over_limit", "select_max_speed_up")
TOP_RULES: dict[str, check.Rule] = {"seed": check.integer(0), "base": check.anything(), "stages": check.anything()}

_POSITIVE = check.number(0, strict_minimum=True)
#: a learning rate written ``lin_<rate>`` decays linearly from ``<rate>`` to 0 over the stage's budget
#: (:class:`~hrl_highway.agents.schedules.LinearToZero`), as rl-baselines3-zoo writes it
LINEAR_SCHEDULE_PREFIX = "lin_"


def linear_schedule_start(value: Any) -> float | None:
    """The start of a ``lin_<rate>`` schedule, or ``None`` for anything else (a constant rate)."""
    if not isinstance(value, str) or not value.startswith(LINEAR_SCHEDULE_PREFIX):
        return None
    try:
        start = float(value[len(LINEAR_SCHEDULE_PREFIX):])
    except ValueError:
        return None
    return start if check.is_finite_number(start) and start > 0 else None


def _rate(key: str, value: Any) -> None:
    if isinstance(value, str):
        if linear_schedule_start(value) is None:
            raise check.RuleError(key, value, f"a finite number > 0, or '{LINEAR_SCHEDULE_PREFIX}<rate>' with a "
                                              f"rate > 0 (decayed linearly to 0 over the stage), e.g. lin_3.0e-4")
        return
    _POSITIVE(key, value)


def _entropy_weight(key: str, value: Any) -> None:
    if isinstance(value, str):
        if linear_schedule_start(value) is None:
            raise check.RuleError(key, value, f"a finite number >= 0, or '{LINEAR_SCHEDULE_PREFIX}<weight>' with a "
                                              f"weight > 0 (decayed linearly to 0 over the stage), e.g. lin_0.05")
        return
    check.number(0)(key, value)


#: The learners whose entropy weight may be a ``lin_<weight>`` schedule (SB3's ``A2C`` and ``PPO`` take a float;
#: :class:`~hrl_highway.agents.maneuver_a2c.ManeuverA2C` sets its learners' weight before each update)
ENTROPY_SCHEDULE_LEARNERS = ("maneuver_a2c",)


#: Rules of the learners' constructor arguments, by name: one table for every stage and learner
#: (``ManeuverA2C``, ``SemiMDPMaskableA2C``, ``MaskablePPO``, and the ``A2C`` arguments of ``lateral_kwargs`` /
#: ``longitudinal_kwargs``). Schedules and classes cannot be written in YAML, so only plain values are allowed.
#: A constructor argument missing here is checked against the type of its default (see :func:`_like_default`).
HYPERPARAM_RULES: dict[str, check.Rule] = {
    "learning_rate": _rate,
    "n_steps": check.integer(1),
    "batch_size": check.integer(1),  # MaskablePPO's minibatch
    "n_epochs": check.integer(1),
    "gamma": check.number(0, 1),
    "gae_lambda": check.number(0, 1),
    "ent_coef": _entropy_weight,  # a schedule only for ENTROPY_SCHEDULE_LEARNERS (checked in _check_arguments)
    "vf_coef": check.number(0),
    "max_grad_norm": check.number(0, strict_minimum=True, allow_inf=True),  # .inf: no gradient clipping (torch)
    "rms_prop_eps": _POSITIVE,
    "clip_range": _POSITIVE,
    "clip_range_vf": check.optional(_POSITIVE, "no value clipping"),
    "target_kl": check.optional(_POSITIVE, "no early stopping"),
    "use_rms_prop": check.boolean(),
    "normalize_advantage": check.boolean(),
    "monitor_wrapper": check.boolean(),
    "stats_window_size": check.integer(1),
    "n_workers": check.optional(check.integer(1), "one worker per usable core"),
    "torch_threads": check.optional(check.integer(1), "torch's default"),
    "option_steps_key": check.text(),
    "policy_kwargs": check.optional(check.mapping("a mapping of policy arguments"), "the default policy"),
    "rollout_buffer_class": check.none_only("a class cannot be written in a profile"),
    "rollout_buffer_kwargs": check.optional(check.mapping("a mapping of rollout buffer arguments"), "none"),
    # ManeuverA2C: one learner's A2C arguments, each checked with this table (see PER_LEARNER_KWARGS)
    "lateral_kwargs": check.optional(check.mapping("a mapping of A2C arguments"), "no overrides"),
    "longitudinal_kwargs": check.optional(check.mapping("a mapping of A2C arguments"), "no overrides"),
}
#: ``ManeuverA2C`` arguments that hold ``A2C`` arguments of one learner.
PER_LEARNER_KWARGS = ("lateral_kwargs", "longitudinal_kwargs")
#: Constructor arguments a profile cannot set: the pipeline passes them (or they are not settings).
_NOT_HYPERPARAMS = frozenset({"self", "env", "policy", "n_envs", "vec_env", "env_kwargs", "seed", "tensorboard_log",
                              "verbose", "_init_setup_model", "device"})
#: ``A2C`` arguments not allowed in ``lateral_kwargs`` / ``longitudinal_kwargs`` besides those: gSDE is for
#: continuous actions (the maneuvers' are discrete); the shared ones are ``ManeuverA2C.common_learner_args``.
_NOT_PER_LEARNER = frozenset({"use_sde", "sde_sample_freq"})


@dataclass(frozen=True)
class StageConfig:
    """One stage's resolved settings.

    :param name: stage name (a key of :data:`STAGES`)
    :param env_id: gymnasium id of the stage's env
    :param learner: ``"maneuver_a2c"`` for maneuvers and the flat baseline as a network pair, ``"ppo"`` for the
        flat baseline as one network (SB3's ``PPO``); for the master ``"maskable_a2c"`` (semi-MDP
        :class:`~hrl_highway.agents.semi_mdp.SemiMDPMaskableA2C`) or ``"maskable_ppo"`` (sb3-contrib's
        ``MaskablePPO``, which discounts per decision)
    :param total_timesteps: training budget [env steps, all envs together; master steps for the master]
    :param max_timesteps: train on past ``total_timesteps``, ``select_freq`` env steps at a time, while no
        selection evaluation has met the stage's bounds (``select_max_offset``, ``select_min_speed``,
        ``select_max_over_limit``, ``select_max_speed_up``), up to this many env steps (docs/decisions.md#d29); ``None``: never past
        ``total_timesteps``
    :param n_envs: parallel envs (the paper's parallel learners)
    :param vec_env: vector-env layout
    :param checkpoint_freq: env steps between checkpoints
    :param eval_episodes: episodes of the stage's short evaluation
    :param select_freq: env steps between evaluations for model selection (0: the final model is the last one)
    :param select_episodes: deterministic episodes of each selection evaluation
    :param select_max_offset: model selection prefers evaluations whose mean absolute offset from the lane centre
        is at most this [m] (driving in lane, whose evaluations measure it): the best return among them, the best
        return of all while there is none; ``None``: the best return
    :param select_min_speed: model selection prefers, as with ``select_max_offset``, evaluations whose mean speed
        is at least this [km/h] (a driving-in-lane network that stops keeps to the lane centre); ``None``: any
    :param select_max_over_limit: model selection prefers, as with ``select_max_offset``, evaluations that drove
        above the upper speed limit of the car's lane for at most this share of their steps [-]; ``None``: any
    :param select_max_speed_up: model selection prefers, as with ``select_max_offset``, evaluations none of whose
        episodes drove faster than both the upper speed limit of the car's lane and the episode's start speed by more
        than this [km/h] (``max_speed_up_over_limit_kmh``: an excess of the car's own doing, however short;
        docs/decisions.md#d30); ``None``: any
    :param gap_input_saturation: the networks' gap inputs (``D_xy / 10`` m) enter as ``b tanh(x / b)`` with this
        ``b`` (:class:`~hrl_highway.agents.saturated_inputs.SaturatedInputs`; a network pair learner only);
        ``None``: as they are
    :param log_interval: learner iterations (updates) between two log dumps to TensorBoard
    :param env_config: config of the env
    :param hyperparams: learner constructor arguments
    :param eval_env_config: env config keys over ``env_config`` for every evaluation of the stage (model
        selection, its short evaluation, ``hrl-highway eval``, videos): what rl-baselines3-zoo's ``eval_env_kwargs``
        are to its ``env_kwargs``; training uses ``env_config`` alone
    """

    name: str
    env_id: str
    learner: str
    total_timesteps: int
    max_timesteps: int | None = None
    n_envs: int = 32
    vec_env: str = "multi"
    checkpoint_freq: int = 500_000
    eval_episodes: int = 20
    select_freq: int = 0
    select_episodes: int = 5
    select_max_offset: float | None = None
    select_min_speed: float | None = None
    select_max_over_limit: float | None = None
    select_max_speed_up: float | None = None
    gap_input_saturation: float | None = None
    log_interval: int = 10
    env_config: dict[str, Any] = field(default_factory=dict)
    hyperparams: dict[str, Any] = field(default_factory=dict)
    eval_env_config: dict[str, Any] = field(default_factory=dict)

    @property
    def prerequisites(self) -> tuple[str, ...]:
        return self.entry.prerequisites

    @property
    def entry(self) -> registry.Stage:
        """The stage's entry in :mod:`hrl_highway.envs.registry`."""
        return registry.STAGES[self.name]


@dataclass(frozen=True)
class PipelineConfig:
    """A whole profile: seed and stages in training order.

    :param profile: the profile's name (its file's stem)
    :param source: how run folders record the profile's file (:func:`_source`)
    :param seed: the seed of every stage (the profile's, or ``--seed``)
    :param stages: the resolved stages, in training order
    :param overrides: the ``STAGE.KEY=VALUE`` overrides applied on top of the profile, as given
    """

    profile: str
    source: str
    seed: int
    stages: dict[str, StageConfig]
    overrides: tuple[str, ...] = ()


def profiles_dir() -> Path:
    """The folder of the shipped profiles: ``configs/`` of the repository, which a wheel installs inside the
    package as ``hrl_highway/configs`` (``pyproject.toml``). An installed wheel reads that copy; a checkout (an
    editable install, ``pip install -e .``, or the tests run in it) reads the repository's ``configs/``, next to
    the ``hrl_highway/`` folder, so an edited profile counts without reinstalling.

    The package's copy is looked for first: next to an installed package is ``site-packages``, where another
    distribution may have put a ``configs/`` folder of its own.
    """
    installed = Path(str(resources.files("hrl_highway") / "configs"))
    if installed.is_dir():
        return installed
    return Path(__file__).resolve().parent.parent / "configs"


def available_profiles() -> list[str]:
    """The names of the shipped profiles (the ``*.yaml`` files of :func:`profiles_dir`), sorted."""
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


class DuplicateKeyError(yaml.YAMLError):
    """A mapping of a YAML document holds the same key twice.

    :param key_path: dotted path of the repeated key (``stages.flat.hyperparams.n_steps``)
    :param line: line of the repetition (1-based)
    :param first_line: line of the first occurrence (1-based)
    """

    def __init__(self, key_path: str, line: int, first_line: int) -> None:
        super().__init__(key_path, line, first_line)
        self.key_path, self.line, self.first_line = key_path, line, first_line

    def __str__(self) -> str:
        return f"duplicate key {self.key_path!r} at line {self.line} (first at line {self.first_line})"


class UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that raises :class:`DuplicateKeyError` for a key given twice in one mapping, at any
    depth (plain YAML keeps the last value silently). Keys brought in by a merge (``<<: *anchor``) may be
    overridden, as YAML intends. Use ``yaml.load(text, Loader=UniqueKeyLoader)``; ``yaml.safe_load`` is unchanged.
    """

    def construct_document(self, node: yaml.Node) -> Any:
        self._check_unique_keys(node, "", set())
        return super().construct_document(node)

    def _check_unique_keys(self, node: yaml.Node, path: str, visited: set[int]) -> None:
        if id(node) in visited:  # an alias: checked where it is anchored (and aliases may be recursive)
            return
        visited.add(id(node))
        if isinstance(node, yaml.SequenceNode):
            for index, item in enumerate(node.value):
                self._check_unique_keys(item, f"{path}[{index}]", visited)
        elif isinstance(node, yaml.MappingNode):
            first_lines: dict[Any, int] = {}
            for key_node, value_node in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    self._check_unique_keys(value_node, path, visited)
                    continue
                key = self.construct_object(key_node, deep=True)
                key_path = f"{path}.{key}" if path else str(key)
                try:
                    known = key in first_lines
                except TypeError:  # an unhashable key: the constructor reports it
                    continue
                if known:
                    raise DuplicateKeyError(key_path, key_node.start_mark.line + 1, first_lines[key])
                first_lines[key] = key_node.start_mark.line + 1
                self._check_unique_keys(value_node, key_path, visited)


def _read(path: Path, seen: tuple[Path, ...] = ()) -> dict:
    if path in seen:
        raise ValueError(f"config {path}: 'base' profiles form a cycle: {[str(p) for p in seen + (path,)]}")
    try:
        with path.open("rb") as stream:  # binary: YAML reports bad encodings; its marks name the file
            data = yaml.load(stream, Loader=UniqueKeyLoader) or {}
    except DuplicateKeyError as error:
        raise ValueError(
            f"config {path}: {error.key_path}: given again at line {error.line} (first at line {error.first_line}), "
            "allowed: each key once per mapping"
        ) from None
    except yaml.YAMLError as error:
        one_line = " ".join(line.strip() for line in str(error).splitlines() if line.strip())
        raise ValueError(f"config {path}: not valid YAML: {one_line}") from None
    except OSError as error:
        raise ValueError(f"config {path}: cannot be read: {error}") from None
    if not isinstance(data, dict):
        raise ValueError(f"config {path}: got {_short(data)}, allowed: a mapping at the top level")
    base = data.pop("base", None)
    if base is None:
        return data
    if not isinstance(base, str):
        raise ValueError(f"config {path}: key 'base': got {base!r}, allowed: the name of a profile")
    try:
        base_path = _resolve_path(base)
    except FileNotFoundError as error:
        raise FileNotFoundError(f"config {path}: key 'base': {error}") from None
    except ValueError as error:
        raise ValueError(f"config {path}: key 'base': {error}") from None
    return _deep_merge(_read(base_path, seen + (path,)), data)


def _short(value: Any, limit: int = 80) -> str:
    """``repr(value)``, cut to ``limit`` characters (a message stays one short line)."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def learner_class(learner: str) -> type:
    """The class of a learner key (:data:`LEARNERS`)."""
    # deferred: torch and SB3 only when a profile's hyperparameters are checked, not on import (curves, the report)
    from hrl_highway.agents import ManeuverA2C
    from hrl_highway.agents.semi_mdp import SemiMDPMaskableA2C

    if learner == "maneuver_a2c":
        return ManeuverA2C
    if learner == "maskable_a2c":
        return SemiMDPMaskableA2C
    if learner == "ppo":
        from stable_baselines3 import PPO

        return PPO
    from sb3_contrib import MaskablePPO

    return MaskablePPO


def _constructor_parameters(cls: type, excluded: frozenset[str] = _NOT_HYPERPARAMS) -> dict[str, inspect.Parameter]:
    return {k: p for k, p in inspect.signature(cls.__init__).parameters.items() if k not in excluded}


def _learner_parameters(learner: str) -> dict[str, inspect.Parameter]:
    """The constructor arguments a profile may set for ``learner`` (a stage's in :mod:`hrl_highway.envs.registry`)."""
    return _constructor_parameters(learner_class(learner))


def _per_learner_parameters() -> dict[str, inspect.Parameter]:
    """The ``A2C`` arguments allowed in ``lateral_kwargs`` / ``longitudinal_kwargs`` of ``ManeuverA2C``."""
    from stable_baselines3 import A2C

    from hrl_highway.agents import ManeuverA2C  # deferred as in learner_class

    return _constructor_parameters(A2C, _NOT_HYPERPARAMS | _NOT_PER_LEARNER | set(ManeuverA2C.common_learner_args))


def _like_default(default: Any) -> check.Rule:
    """The rule of an argument without an entry in :data:`HYPERPARAM_RULES`: a value of the default's type."""
    if isinstance(default, bool):
        return check.boolean()
    if check.is_number(default):
        allowed = f"a finite number like the default {default!r}"

        def rule(key: str, value: Any) -> None:
            if not check.is_finite_number(value):
                raise check.RuleError(key, value, allowed)

        return rule
    return check.anything()


def _yaml_hint(value: Any) -> str:
    """A hint for numbers YAML 1.1 reads as strings (``1e-4`` needs a dot: ``1.0e-4``)."""
    if not isinstance(value, str) or not any(c.isdigit() for c in value):
        return ""
    try:
        float(value)
    except ValueError:
        return ""
    return f" (YAML reads {value} as a string: write a number with a dot, e.g. 1.0e-4)"


@contextmanager
def _reworded(label: str, keys: str, note: str = "") -> Iterator[None]:
    """Re-raise the ``ValueError`` of the checks in the block with the file and the key path in front:
    ``config <file>: <keys>.<key>: got ..., allowed: ...`` for a rule's (:class:`~hrl_highway.envs.validation.RuleError`).

    :param label: ``config <file>``
    :param keys: dotted key path of the checked mapping (``stages.flat.hyperparams``), or ``""`` at the top
    :param note: appended to the message
    """
    try:
        yield
    except check.RuleError as error:
        key_path = f"{keys}.{error.key}" if keys else error.key
        raise ValueError(
            f"{label}: {key_path}: got {_short(error.value)}, allowed: {error.allowed}{_yaml_hint(error.value)}{note}"
        ) from None
    except ValueError as error:
        raise ValueError((f"{label}: {keys}: {error}" if keys else f"{label}: {error}") + note) from None


def _check_arguments(label: str, keys: str, owner: str, allowed: dict[str, inspect.Parameter],
                     arguments: Mapping[str, Any], entropy_schedule: bool = False) -> None:
    """Check constructor arguments against ``allowed`` and :data:`HYPERPARAM_RULES` (nested per-learner ones too).

    :param label: ``config <file>``
    :param keys: key path of ``arguments`` (``stages.flat.hyperparams``)
    :param owner: the learner, for the messages
    :param allowed: the parameters of the constructor
    :param arguments: the arguments to check
    :param entropy_schedule: the learner takes a ``lin_<weight>`` entropy weight (:data:`ENTROPY_SCHEDULE_LEARNERS`)
    """
    for key, value in arguments.items():
        if key not in allowed:
            raise ValueError(f"{label}: {keys}: unknown key {key!r} for {owner}; allowed: {sorted(allowed)}")
        rule = HYPERPARAM_RULES.get(key) or _like_default(allowed[key].default)
        with _reworded(label, keys):
            rule(key, value)
        if key == "ent_coef" and isinstance(value, str) and not entropy_schedule:
            raise ValueError(f"{label}: {keys}.ent_coef: got {value!r}, allowed for {owner}: a finite number >= 0 "
                             f"(an entropy schedule only for {', '.join(ENTROPY_SCHEDULE_LEARNERS)})")
        if key in PER_LEARNER_KWARGS and value is not None:
            _check_arguments(label, f"{keys}.{key}", f"the {key.removesuffix('_kwargs')} A2C of {owner}",
                             _per_learner_parameters(), value, entropy_schedule)


def learner_defaults(learner: str) -> dict[str, Any]:
    """The default of every constructor argument a profile may set for ``learner`` (``hyperparams`` keys).

    :param learner: ``"maneuver_a2c"``, ``"maskable_a2c"`` or ``"maskable_ppo"``
    :return: argument name -> the constructor's default
    """
    return {name: parameter.default for name, parameter in _learner_parameters(learner).items()}


def _check_hyperparams(label: str, keys: str, learner: str, hyperparams: Mapping[str, Any]) -> None:
    _check_arguments(label, f"{keys}.hyperparams", learner, _learner_parameters(learner), hyperparams,
                     entropy_schedule=learner in ENTROPY_SCHEDULE_LEARNERS)


def _env_class(env_id: str) -> type:
    module, name = gym.spec(env_id).entry_point.split(":")
    return getattr(__import__(module, fromlist=[name]), name)


def _check_env_config(label: str, keys: str, env_id: str, env_config: Mapping[str, Any],
                      section: str = "env_config") -> None:
    env_class = _env_class(env_id)
    merged = env_class.default_config()
    merged.update(env_config)
    with _reworded(label, f"{keys}.{section}"):
        check.validate(merged, env_class.config_rules(), env_class.__name__)


def _mapping_or_empty(section: dict, key: str) -> dict[str, Any]:
    """A stage's ``env_config`` / ``hyperparams`` (already checked to be ``None`` or a mapping), as a dict."""
    value = section.get(key)
    return {} if value is None else dict(value)


def parse_override(text: str) -> tuple[str, tuple[str, ...], Any]:
    """Split an override ``STAGE.KEY=VALUE`` (``hrl-highway train --set``) and read its value as YAML.

    :param text: e.g. ``master.total_timesteps=1000``, ``master.env_config.mask=lanes``,
        ``flat.hyperparams.gamma=0.995``, ``master.env_config.destination_distance=[150.0, 200.0]``
    :return: the stage, the key path below it (``("env_config", "mask")``) and the value (``yaml.safe_load``'s,
        duplicate keys rejected as in profiles)
    :raises ValueError: naming the override, for a missing ``=``, a key that is not ``STAGE.KEY``, a stage that is
        not one of :data:`STAGES` or a value that is not valid YAML
    """
    name, equals, raw = text.partition("=")
    example = "allowed: STAGE.KEY=VALUE, e.g. master.total_timesteps=1000 or flat.hyperparams.gamma=0.995"
    if not equals:
        raise ValueError(f"--set {text!r}: no '=' in it; {example}")
    path = tuple(part.strip() for part in name.split("."))
    if len(path) < 2 or not all(path):
        raise ValueError(f"--set {text!r}: {name.strip()!r} is not STAGE.KEY; {example}")
    if path[0] not in STAGES:
        raise ValueError(f"--set {text!r}: unknown stage {path[0]!r}; allowed: {list(STAGES)}")
    try:
        value = yaml.load(raw, Loader=UniqueKeyLoader)
    except yaml.YAMLError as error:
        one_line = " ".join(line.strip() for line in str(error).splitlines() if line.strip())
        raise ValueError(f"--set {text!r}: the value {raw!r} is not valid YAML: {one_line}") from None
    return path[0], path[1:], value


def _apply_override(label: str, stages_data: dict, text: str) -> None:
    """Put an override's value at its key path in the profile's ``stages`` (mappings made where missing)."""
    stage, keys, value = parse_override(text)
    node, where = stages_data, "stages"
    for key in (stage, *keys[:-1]):
        where = f"{where}.{key}"
        if node.get(key) is None:
            node[key] = {}
        elif not isinstance(node[key], dict):
            raise ValueError(f"{label}: {where}: got {_short(node[key])}, allowed: a mapping "
                             f"(--set {text!r} sets a key inside it)")
        node = node[key]
    node[keys[-1]] = value


def load_config(profile: str | Path, overrides: Sequence[str] = (), seed: int | None = None) -> PipelineConfig:
    """Load and check a profile (a name in ``configs/`` or a path to a YAML file), with overrides on top.

    :param profile: profile name (``"default"``, ``"paper"``, ``"smoke"``) or path
    :param overrides: ``STAGE.KEY=VALUE`` overrides (:func:`parse_override`), applied in order after the
        ``base`` profiles are merged, then checked with the rest of the profile
    :param seed: replaces the profile's ``seed`` (``None``: the profile's)
    :return: the resolved configuration
    :raises ValueError: naming the file (and the overrides) and key path of any unknown or repeated key, wrong
        type or bad value (NaN and infinities included), for a file that is not readable YAML, and for an
        override that is not ``STAGE.KEY=VALUE`` with a known stage and a YAML value
    :raises FileNotFoundError: for a missing profile file or ``base`` file, naming it
    """
    if isinstance(overrides, str):
        raise TypeError(f"overrides: got the string {overrides!r}, allowed: a sequence of STAGE.KEY=VALUE strings")
    overrides = tuple(overrides)
    path = _resolve_path(profile)
    data = _read(path)
    where = str(path)
    flags = (["--seed", str(seed)] if seed is not None else []) + [f for text in overrides for f in ("--set", text)]
    label = f"config {where}" + (f" with {shlex.join(flags)}" if flags else "")
    if seed is not None:
        data["seed"] = seed
    with _reworded(label, ""):
        check.validate(data, TOP_RULES, "a profile")
    stages_data = data.get("stages") or {}
    if not isinstance(stages_data, dict):
        raise ValueError(f"{label}: stages: got {_short(stages_data)}, allowed: a mapping keyed by stage")
    for text in overrides:
        _apply_override(label, stages_data, text)
    unknown = sorted(set(stages_data) - set(STAGES), key=str)
    if unknown:
        raise ValueError(f"{label}: unknown stage(s) {unknown}; allowed: {list(STAGES)}")
    missing = [name for name in STAGES if name not in stages_data]
    if missing:
        raise ValueError(f"{label}: stage(s) {missing} missing; every stage needs at least total_timesteps")
    stages = {}
    for name in STAGES:
        section = stages_data[name]
        keys = f"stages.{name}"
        key_path = f"{label}: {keys}"
        if not isinstance(section, dict):
            raise ValueError(f"{key_path}: got {_short(section)}, allowed: a mapping")
        with _reworded(label, keys):
            check.validate(section, STAGE_RULES, "a stage")
        if "total_timesteps" not in section:
            raise ValueError(f"{key_path}: key 'total_timesteps' is required")
        entry = registry.STAGES[name]
        env_id, learner = entry.env_id, entry.learner
        if "learner" in section:
            if section["learner"] not in entry.learners:
                raise ValueError(f"{key_path}.learner: got {section['learner']!r}, allowed for this stage: "
                                 f"{' | '.join(map(repr, entry.learners))}")
            learner = section["learner"]
        if section.get("select_max_offset") is not None and not hasattr(_env_class(env_id), "lane_index"):
            raise ValueError(f"{key_path}.select_max_offset: got {section['select_max_offset']!r}, allowed: null "
                             f"(only a stage driving in a lane measures its offset from the lane centre)")
        if section.get("max_timesteps") is not None:
            _check_extension(key_path, section)
        if section.get("gap_input_saturation") is not None and learner not in ENTROPY_SCHEDULE_LEARNERS:
            raise ValueError(f"{key_path}.gap_input_saturation: got {section['gap_input_saturation']!r}, allowed for "
                             f"{learner}: null (only a network pair learner, maneuver_a2c, bounds its gap inputs)")
        env_config = _mapping_or_empty(section, "env_config")
        for key, fixed in entry.fixed_env_config(learner).items():
            if env_config.setdefault(key, fixed) != fixed:
                raise ValueError(f"{key_path}.env_config.{key}: got {env_config[key]!r}, allowed: {fixed!r}")
        hyperparams = _mapping_or_empty(section, "hyperparams")
        _check_hyperparams(label, keys, learner, hyperparams)
        _check_env_config(label, keys, env_id, env_config)
        eval_env_config = _mapping_or_empty(section, "eval_env_config")
        _check_env_config(label, keys, env_id, {**env_config, **eval_env_config}, "eval_env_config")
        if entry.option_policy and "gamma" not in env_config and "gamma" in hyperparams:
            # the pipeline gives the options env the learner's gamma (pipeline.stage_env_config)
            with _reworded(label, f"{keys}.hyperparams.gamma", " (the pipeline gives the options env this gamma)"):
                _env_class(env_id).config_rules()["gamma"]("gamma", hyperparams["gamma"])
        stages[name] = StageConfig(
            name=name,
            env_id=env_id,
            learner=learner,
            env_config=env_config,
            hyperparams=hyperparams,
            eval_env_config=eval_env_config,
            **{k: section[k] for k in ("total_timesteps", "max_timesteps", "n_envs", "vec_env", "checkpoint_freq", "eval_episodes",
                                  "select_freq", "select_episodes", "select_max_offset", "select_min_speed",
                                  "select_max_over_limit", "select_max_speed_up", "gap_input_saturation",
                                  "log_interval")
               if k in section},
        )
    return PipelineConfig(profile=path.stem, source=_source(path), seed=data.get("seed", 0), stages=stages,
                          overrides=overrides)


def _check_extension(key_path: str, section: Mapping[str, Any]) -> None:
    """``max_timesteps`` needs a model selection with a bound to decide on, at least ``total_timesteps``, and
    constant rates: a ``lin_`` schedule decays to 0 over the budget of each ``learn`` call, so it would start over
    with every extension."""
    maximum, total = section["max_timesteps"], section["total_timesteps"]
    if maximum < total:
        raise ValueError(f"{key_path}.max_timesteps: got {maximum!r}, allowed: null or at least total_timesteps "
                         f"({total!r})")
    if not section.get("select_freq") or all(section.get(k) is None for k in SELECTION_BOUNDS):
        raise ValueError(f"{key_path}.max_timesteps: got {maximum!r}, allowed: null (training past total_timesteps "
                         f"waits for an evaluation within the selection's bounds: it needs select_freq > 0 and one of "
                         f"{', '.join(SELECTION_BOUNDS)})")
    for key, value in _flat_items(section.get("hyperparams") or {}):
        if linear_schedule_start(value) is not None:
            raise ValueError(f"{key_path}.max_timesteps: got {maximum!r}, allowed: null while hyperparams.{key} is a "
                             f"schedule ({value!r}: it would start over with every extension)")


def _flat_items(mapping: Mapping[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    """The leaves of nested mappings as (``dotted.key``, value)."""
    items: list[tuple[str, Any]] = []
    for key, value in mapping.items():
        if isinstance(value, Mapping):
            items += _flat_items(value, f"{prefix}{key}.")
        else:
            items.append((f"{prefix}{key}", value))
    return items


def _source(path: Path) -> str:
    """How run folders record a profile's file: ``configs/<name>.yaml`` for a shipped profile, otherwise the path
    relative to the working folder when inside it (no record carries a path of the machine it was made on)."""
    if path.resolve().parent == profiles_dir().resolve():
        return f"configs/{path.name}"
    return display_path(path)
