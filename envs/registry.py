"""The registry: the one place that declares the lanes, the master's maneuvers and the training stages.

Every other module iterates over :data:`STAGES` or asks an entry (:class:`Stage`) what it needs to know: its env
id and fixed env config, the indicator subsets its networks observe, its prerequisites, its learner, the files
its models live in, what a lane change hands over to, how it is evaluated. No module outside this one branches
on a stage's name (``tests/hrl_highway/test_layers.py`` checks it from the sources).

Plain data: no project imports, no torch, no SB3 (installed as ``hrl_highway.envs.registry``, in the world layer,
so that the scenarios may read it too).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

#: the lanes, left (fast) first; a lane's index is its position here
LANES: tuple[str, ...] = ("left", "right")
#: the master's actions (``Discrete(len(MANEUVERS))``), the paper's maneuvers
MANEUVERS: tuple[str, ...] = ("driving_in_lane", "left_lane_change", "right_lane_change")
#: what figures and videos call each maneuver
MANEUVER_LABELS: tuple[str, ...] = ("driving in lane", "left lane change", "right lane change")
#: the networks a pair-trained stage saves, in the order of its action ``[steer, accel]``
ROLES: tuple[str, ...] = ("lateral", "longitudinal")
#: the learner keys (:func:`hrl_highway.config` maps them to classes) and the master's selectable ones
MANEUVER_LEARNER = "maneuver_a2c"
MASTER_LEARNERS: tuple[str, ...] = ("maskable_a2c", "maskable_ppo")
#: a learner of one network that decides both increments (SB3's ``PPO`` on ``MultiDiscrete([9, 9])``), the flat
#: baseline's alternative to a network pair; its stage's env observes one ``Box`` (:data:`SINGLE_NETWORK_ENV_CONFIG`)
SINGLE_NETWORK_LEARNER = "ppo"
#: every learner key
LEARNERS: tuple[str, ...] = (MANEUVER_LEARNER, SINGLE_NETWORK_LEARNER, *MASTER_LEARNERS)
#: the env config a stage learned by :data:`SINGLE_NETWORK_LEARNER` fixes (``DrivingTask-v0``'s one-``Box`` input)
SINGLE_NETWORK_ENV_CONFIG: Mapping[str, Any] = MappingProxyType({"observation": "single"})
#: how a stage is evaluated: episodes of its own env (``maneuvers.csv``) or driving tasks (``tasks.csv``)
MANEUVER_EVALUATION, TASK_EVALUATION = "maneuver", "task"


def _frozen(mapping: Mapping[str, Any] | None = None) -> Mapping[str, Any]:
    return MappingProxyType(dict(mapping or {}))


@dataclass(frozen=True)
class Stage:
    """One training stage of ``train-all`` (``<run_dir>/<name>/``) and what the rest of the project needs of it.

    :param name: the stage's folder, profile key and CLI name
    :param env_id: the gymnasium id it trains on
    :param networks: the indicator subsets (:data:`hrl_highway.envs.indicators.SUBSETS` keys) its lateral and its
        longitudinal network observe; the master's observation subset twice
    :param prerequisites: the stages it needs trained first (their networks drive its env)
    :param learners: the learner keys a profile may choose, the default first (more than one: selectable)
    :param env_config: env config the stage fixes (a profile may repeat it, not change it)
    :param option_policy: one masked model ``master.zip`` choosing maneuvers (an options policy), not a network
        pair ``lateral`` / ``longitudinal``
    :param evaluation: :data:`MANEUVER_EVALUATION` or :data:`TASK_EVALUATION`
    :param lane: the lane it drives in, or the target lane of a lane change; ``None`` for the driving tasks
    :param handover: the stage that drives on in the target lane after a lane change completes (its env config key
        ``handover_policy``); ``None`` for a stage that does not hand over
    :param maneuver: the index into :data:`MANEUVERS` of the master's action it drives, or ``None``
    :param kind: the family of stages it belongs to (a key of per-family tables, e.g. curves' time estimates)
    :param label: its name in figures
    :param task_policy: the driving-task policy (:data:`TASK_POLICIES` key) whose recorded env config it gives
    """

    name: str
    env_id: str
    networks: tuple[str, str]
    prerequisites: tuple[str, ...] = ()
    learners: tuple[str, ...] = (MANEUVER_LEARNER,)
    env_config: Mapping[str, Any] = field(default_factory=_frozen)
    option_policy: bool = False
    evaluation: str = MANEUVER_EVALUATION
    lane: str | None = None
    handover: str | None = None
    maneuver: int | None = None
    kind: str = ""
    label: str = ""

    @property
    def learner(self) -> str:
        """The default learner key."""
        return self.learners[0]

    @property
    def learner_selectable(self) -> bool:
        """Whether a profile may choose the learner (key ``learner``)."""
        return len(self.learners) > 1

    def fixed_env_config(self, learner: str) -> Mapping[str, Any]:
        """The env config the stage fixes when ``learner`` learns it (:attr:`env_config`, and a single network's
        one-``Box`` input)."""
        if learner == SINGLE_NETWORK_LEARNER:
            return _frozen({**self.env_config, **SINGLE_NETWORK_ENV_CONFIG})
        return self.env_config

    @property
    def changes_lane(self) -> bool:
        """Whether it is a lane change (into :attr:`lane`, then handing over to :attr:`handover`)."""
        return self.handover is not None

    @property
    def keeps_lane(self) -> bool:
        """Whether it is a maneuver in one lane, :attr:`lane` (a line crossing is a departure, not a change)."""
        return self.evaluation == MANEUVER_EVALUATION and not self.changes_lane


def lane_keeping_stage(lane: str) -> str:
    """The stage that drives in ``lane`` (a :data:`LANES` name)."""
    return f"lane_keeping_{lane}"


def lane_change_stage(target: str) -> str:
    """The stage that changes into lane ``target`` (a :data:`LANES` name)."""
    return f"lane_change_{target}"


def _lane_keeping(lane: str) -> Stage:
    return Stage(lane_keeping_stage(lane), "hrl_highway/LaneKeeping-v0", (f"lk_{lane}_sp", f"lk_{lane}_ap"),
                 env_config=_frozen({"lane": lane}), lane=lane, maneuver=MANEUVERS.index("driving_in_lane"),
                 kind="lane_keeping", label=f"{MANEUVER_LABELS[0]} ({lane})")


def _lane_change(target: str) -> Stage:
    name = lane_change_stage(target)
    return Stage(name, f"hrl_highway/LaneChange{target.capitalize()}-v0", (name, name),
                 prerequisites=(lane_keeping_stage(target),), lane=target, handover=lane_keeping_stage(target),
                 maneuver=MANEUVERS.index(f"{target}_lane_change"), kind="lane_change",
                 label=MANEUVER_LABELS[MANEUVERS.index(f"{target}_lane_change")])


def _stages(*stages: Stage) -> dict[str, Stage]:
    return {stage.name: stage for stage in stages}


#: the maneuver stages, in the order evaluation lists them: driving in each lane, the change into each lane
MANEUVER_STAGES: tuple[str, ...] = (*map(lane_keeping_stage, LANES), *map(lane_change_stage, LANES))

#: every stage, in ``train-all``'s training order
STAGES: dict[str, Stage] = _stages(
    _lane_keeping("left"),
    _lane_keeping("right"),
    _lane_change("right"),
    _lane_change("left"),
    Stage("master", "hrl_highway/ManeuverSelection-v0", ("master", "master"), prerequisites=MANEUVER_STAGES,
          learners=MASTER_LEARNERS, option_policy=True, evaluation=TASK_EVALUATION, kind="master",
          label="H-RL (master)"),
    Stage("flat", "hrl_highway/DrivingTask-v0", ("master", "master"), learners=(MANEUVER_LEARNER, SINGLE_NETWORK_LEARNER),
          evaluation=TASK_EVALUATION, kind="flat", label="flat"),
)


@dataclass(frozen=True)
class TaskPolicy:
    """A policy that drives the driving tasks (``hrl-highway eval``'s ``tasks.csv`` column ``policy``).

    :param name: its name in ``tasks.csv``, the CLI and the report
    :param stage: the stage whose recorded env config the tasks run with
    :param stages: the stages whose models it needs
    :param master: ``"network"``: the trained master over the maneuvers; ``"rule"``: a hand-written master over
        them; ``None``: the stage's network pair drives directly
    """

    name: str
    stage: str
    stages: tuple[str, ...]
    master: str | None = None

    @property
    def env_id(self) -> str:
        return STAGES[self.stage].env_id


def _option_stage() -> str:
    return next(stage.name for stage in STAGES.values() if stage.option_policy)


#: the two policies the paper compares on the driving tasks: the hierarchy and the flat baseline
HIERARCHY_POLICY, BASELINE_POLICY = "hrl", "flat"
#: the driving-task policies: the hierarchy, the flat baseline, and the maneuvers under a rule-based master
TASK_POLICIES: dict[str, TaskPolicy] = {
    policy.name: policy
    for policy in (
        TaskPolicy(HIERARCHY_POLICY, _option_stage(), (*MANEUVER_STAGES, _option_stage()), master="network"),
        TaskPolicy(BASELINE_POLICY, "flat", ("flat",)),
        TaskPolicy("rule", _option_stage(), MANEUVER_STAGES, master="rule"),
    )
}


class Derived(Mapping):
    """A read-only table derived from the registry, rebuilt at each use: an entry added to :data:`STAGES` (a
    test's toy maneuver) shows in every table derived from it.

    :param build: makes the table from the registry as it is
    """

    def __init__(self, build: Callable[[], Mapping[str, Any]]) -> None:
        self._build = build

    def __getitem__(self, key: str) -> Any:
        return self._build()[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._build())

    def __len__(self) -> int:
        return len(self._build())

    def __repr__(self) -> str:
        return repr(dict(self._build()))


def option_stage() -> Stage:
    """The stage of the options policy (the master)."""
    return STAGES[_option_stage()]


def maneuver_stages() -> tuple[Stage, ...]:
    """The stages evaluated as maneuvers, in :data:`MANEUVER_STAGES` order, then any others."""
    listed = [STAGES[name] for name in MANEUVER_STAGES if name in STAGES]
    others = [s for s in STAGES.values() if s.evaluation == MANEUVER_EVALUATION and s.name not in MANEUVER_STAGES]
    return (*listed, *others)
