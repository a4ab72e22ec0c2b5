"""What every training stage logs to TensorBoard, and the one name of each evaluated statistic.

The pipeline's learners log to ``<run>/<stage>/tensorboard/<stage>_0/`` (a resumed stage continues it; ``make
tensorboard``). Keys per stage:

- every stage: SB3's ``time/`` keys, ``rollout/ep_rew_mean`` and ``rollout/ep_len_mean`` (the env's scalar
  return and length per episode; for the master per task, the return of its decisions: scaled, and discounted
  within each option), and ``hparams`` (TensorBoard's HParams tab: :class:`StageHyperparameters`);
- the maneuvers and a flat baseline learned as a pair (:class:`~hrl_highway.agents.maneuver_a2c.ManeuverA2C`): per network
  role ``lateral/train/<key>`` and ``longitudinal/train/<key>`` (each A2C's losses, entropy, explained variance
  and learning rate) and ``<role>/ep_rew_mean``; the driving statistics of
  :class:`~hrl_highway.agents.maneuver_a2c.ManeuverEpisodeStatistics`: ``rollout/crash_rate``,
  ``rollout/lane_departure_rate``, ``rollout/collision_<kind>_rate`` (``rear_end``, ``hit_from_behind``,
  ``side``), ``rollout/mean_speed_kmh`` and, for the lane changes, ``rollout/lane_change_success_rate`` and
  ``rollout/courteous_lane_change_success_rate``;
- the master, and a flat baseline learned as one network (``PPO``): its learner's SB3 ``train/`` keys
  (``policy_loss``, ``value_loss``, ``entropy_loss``, ``explained_variance``, ``learning_rate``; PPO adds
  ``approx_kl``, ``clip_fraction``, ...) and the
  same driving statistics, from the options env's infos by :class:`TaskStatisticsCallback`
  (``mean_speed_kmh`` from the speed at the end of each decision, weighted by its 40 Hz steps);
- the driving tasks, master and flat (:data:`TASK_STAGES`): the task statistics of :class:`TaskStatistics`,
  ``rollout/reached_destination_rate``, ``rollout/lane_changes_per_task``, ``rollout/high_speed_lane_share``
  and ``rollout/failure_<class>_rate`` for every class of the failure taxonomy
  (:data:`~hrl_highway.failures.FAILURES`);
- with model selection (``select_freq``): ``eval/<statistic>`` for every statistic of each selection
  evaluation (``mean_return``, ``mean_length``, ``mean_duration_s``, ``mean_speed_kmh``, ``crash_rate``,
  ``lane_departure_rate`` and, where the env reports them, ``success_rate``, ``reached_destination_rate``),
  as SB3's ``EvalCallback`` logs ``eval/``, at the step whose weights were evaluated.

A statistic has one name everywhere: in TensorBoard, ``selection.json``, ``evaluation.json`` and ``done.json``
(:func:`canonical_statistics`; files written before the renaming keep the old names, which readers map).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import fields
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import HParam, Logger

from hrl_highway.agents.maneuver_a2c import ManeuverA2C, ManeuverEpisodeStatistics
from hrl_highway.config import StageConfig
from hrl_highway.envs import registry
from hrl_highway.envs.road import LANE_NAMES, LEFT, RIGHT
from hrl_highway.failures import FAILURES, classify_failure

#: the stages that drive the whole task (their infos carry ``reached_destination``)
TASK_STAGES: Mapping[str, registry.Stage] = registry.Derived(
    lambda: {name: s for name, s in registry.STAGES.items() if s.evaluation == registry.TASK_EVALUATION})
#: old name -> the one name of an evaluated statistic (``episodes.summarize`` still says ``crashed_rate``)
RENAMED_STATISTICS: dict[str, str] = {"crashed_rate": "crash_rate"}
#: what no TensorBoard format but TensorBoard's can show
HPARAM_EXCLUDED = ("stdout", "log", "json", "csv")


def canonical_statistics(summary: Mapping[str, Any]) -> dict[str, Any]:
    """``summary`` with every statistic under its one name (:data:`RENAMED_STATISTICS`), for writing and reading.

    :param summary: an evaluation's statistics (``selection.json`` entries, ``evaluation.json``, ``done.json``'s
        ``evaluation``), of now or of files written before the renaming
    :return: a new dict, in the same order
    """
    return {RENAMED_STATISTICS.get(name, name): value for name, value in summary.items()}


# ---------------------------------------------------------------------- the driving task's statistics
def lane_segments(info: Mapping[str, Any], previous_lane: int | None) -> list[tuple[int, int]]:
    """The lanes one env step drove in, in order, with the 40 Hz steps it spent in each.

    A step of the driving task (the flat baseline's) is one 40 Hz step, spent in the lane at its end
    (``info["lane"]``). A decision of the options env (``info["option_steps"]`` = k steps) starts in its
    maneuver's lane (``info["maneuver"]``: ``lane_keeping_<lane>`` in that lane, ``lane_change_<target>`` in the
    other one); a lane change that completed spends its ``handover_steps`` in the target lane; a decision that
    ends in another lane than that (a lane left) spends its last step there.

    :param info: the info of the step
    :param previous_lane: the lane at the end of the previous step of the episode (``None`` at its first)
    :return: ``[(lane, steps), ...]``, the steps summing to the step's 40 Hz steps
    """
    end = int(info["lane"])
    steps = int(info.get("option_steps", 1))
    entry = registry.STAGES.get(str(info.get("maneuver", "")))
    if entry is not None and entry.changes_lane:
        target = LANE_NAMES.index(entry.lane)
        handover = int(info.get("handover_steps", 0))
        segments = [(RIGHT if target == LEFT else LEFT, steps - handover)]
        if handover > 0 or info.get("option_end") == "completed":
            segments.append((target, handover))
    elif entry is not None and entry.keeps_lane:
        segments = [(LANE_NAMES.index(entry.lane), steps)]
    else:
        segments = [(end if previous_lane is None else previous_lane, steps)]
    lane, last = segments[-1]
    if lane != end:
        segments[-1] = (lane, last - 1)
        segments.append((end, 1))
    return segments


class TaskStatistics:
    """Statistics of the driving tasks among the training episodes, from the env's infos, logged under ``rollout/``
    as means over the last ``window`` finished tasks (the definitions of the evaluation's ``tasks.csv``):

    * ``rollout/reached_destination_rate``: tasks that ended with ``info["reached_destination"]``;
    * ``rollout/lane_changes_per_task``: changes of lane from the task's start to its end;
    * ``rollout/high_speed_lane_share``: the share of each task's 40 Hz steps spent in the high-speed (left) lane
      (:func:`lane_segments`);
    * ``rollout/failure_<class>_rate`` for every class of :data:`~hrl_highway.failures.FAILURES`: tasks whose
      failure (:func:`~hrl_highway.failures.classify_failure`, a truncated task failing by ``timeout``) was of
      that class; a reached task has none.

    The driving task's and the options env's infos both qualify (``lane``, ``reached_destination``, ``crashed``,
    ``collision_kind``, ``lane_departure`` at every step; ``option_steps``, ``maneuver``, ``handover_steps`` and
    ``option_end`` of the options env). Nothing is logged before a task has finished.

    :param n_envs: envs of the vectorised env
    :param window: finished tasks the means are over
    """

    #: info keys every step must report
    REQUIRED_KEYS = ("lane", "reached_destination")

    def __init__(self, n_envs: int, window: int = 100) -> None:
        self.window = window
        self.reached: deque[bool] = deque(maxlen=window)
        self.lane_changes: deque[int] = deque(maxlen=window)
        self.high_speed_lane_shares: deque[float] = deque(maxlen=window)
        self.failures: deque[str] = deque(maxlen=window)
        self.reset_envs(n_envs)

    def reset_envs(self, n_envs: int) -> None:
        """Forget the tasks in progress (when the vectorised env is reset).

        :param n_envs: envs of the vectorised env
        """
        self._lane: list[int | None] = [None] * n_envs
        self._lane_changes = [0] * n_envs
        self._steps = [0] * n_envs
        self._left_steps = [0] * n_envs

    def update(self, infos: Sequence[Mapping[str, Any]], dones: np.ndarray) -> None:
        """
        :param infos: the infos of one ``VecEnv.step``
        :param dones: the dones of the same step
        :raises KeyError: for an info without the keys of :data:`REQUIRED_KEYS` (not a driving task's)
        """
        for idx, info in enumerate(infos):
            missing = [key for key in self.REQUIRED_KEYS if key not in info]
            if missing:
                raise KeyError(f"TaskStatistics needs the driving task's info keys {list(self.REQUIRED_KEYS)}; "
                               f"env {idx} reported none of {missing} (its keys: {sorted(info)})")
            segments = lane_segments(info, self._lane[idx])
            lanes = ([] if self._lane[idx] is None else [self._lane[idx]]) + [lane for lane, _ in segments]
            self._lane_changes[idx] += sum(a != b for a, b in zip(lanes[:-1], lanes[1:], strict=True))
            self._steps[idx] += sum(steps for _, steps in segments)
            self._left_steps[idx] += sum(steps for lane, steps in segments if lane == LEFT)
            self._lane[idx] = int(info["lane"])
            if dones[idx]:
                reached = bool(info["reached_destination"])
                self.reached.append(reached)
                self.lane_changes.append(self._lane_changes[idx])
                self.high_speed_lane_shares.append(self._left_steps[idx] / max(self._steps[idx], 1))
                driver = info.get("maneuver", registry.TASK_POLICIES[registry.BASELINE_POLICY].stage)
                self.failures.append(classify_failure(dict(info), str(driver), reached,
                                                      bool(info.get("TimeLimit.truncated", False))))
                self._lane[idx] = None
                self._lane_changes[idx] = self._steps[idx] = self._left_steps[idx] = 0

    def record(self, logger: Logger) -> None:
        """Record the statistics (nothing before a task has finished).

        :param logger: the logger to record into
        """
        if not self.reached:
            return
        logger.record("rollout/reached_destination_rate", float(np.mean(self.reached)))
        logger.record("rollout/lane_changes_per_task", float(np.mean(self.lane_changes)))
        logger.record("rollout/high_speed_lane_share", float(np.mean(self.high_speed_lane_shares)))
        for name in FAILURES:
            logger.record(f"rollout/failure_{name}_rate", sum(f == name for f in self.failures) / len(self.failures))


class TaskStatisticsCallback(BaseCallback):
    """Logs the driving task's statistics of the training episodes (:class:`TaskStatistics`), read from
    ``self.locals["infos"]`` and ``["dones"]`` at every step and recorded at every rollout's end (before SB3 dumps
    the logs). For a learner that does not log the driving statistics itself (any but ``ManeuverA2C``: the
    master's), it also logs those of :class:`~hrl_highway.agents.maneuver_a2c.ManeuverEpisodeStatistics`.

    :param window: finished tasks the means are over (``None``: the learner's ``stats_window_size``, the window
        of SB3's ``rollout/`` keys)
    """

    def __init__(self, window: int | None = None) -> None:
        super().__init__()
        self.window = window
        self.task: TaskStatistics | None = None
        self.driving: ManeuverEpisodeStatistics | None = None

    def _on_training_start(self) -> None:
        n_envs = self.training_env.num_envs
        window = self.window if self.window is not None else self.model._stats_window_size
        self.task = TaskStatistics(n_envs, window)
        self.driving = None if isinstance(self.model, ManeuverA2C) else ManeuverEpisodeStatistics(n_envs, window)

    def _on_step(self) -> bool:
        infos, dones = self.locals["infos"], self.locals["dones"]
        self.task.update(infos, dones)
        if self.driving is not None:
            self.driving.update(infos, dones)
        return True

    def _on_rollout_end(self) -> None:
        self.task.record(self.logger)
        if self.driving is not None:
            self.driving.record(self.logger)


# ---------------------------------------------------------------------- hyperparameters
def hparam_value(value: Any) -> bool | int | float | str:
    """A setting as TensorBoard's HParams tab takes it: numbers, booleans and text as they are, a class or function
    by its name, anything else (``None``, lists) as its ``repr``."""
    if isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, type) or callable(value):
        return getattr(value, "__name__", repr(value))
    return repr(value)


def flat_hparams(prefix: str, values: Mapping[str, Any]) -> dict[str, bool | int | float | str]:
    """Nested settings as one level of dotted keys (``hyperparams.policy_kwargs.net_arch.pi``).

    :param prefix: the key of ``values``
    :param values: the settings
    """
    flat: dict[str, bool | int | float | str] = {}
    for key, value in values.items():
        name = f"{prefix}.{key}"
        if isinstance(value, Mapping) and value:
            flat.update(flat_hparams(name, value))
        else:
            flat[name] = hparam_value(value)
    return flat


def stage_hparams(stage: StageConfig, profile: str, seed: int, learner_arguments: Mapping[str, Any]
                  ) -> dict[str, bool | int | float | str]:
    """The settings of a stage for the HParams tab: the profile and seed, the stage's resolved settings (what its
    ``config.yaml`` records), and every constructor argument of its learner (``hyperparams.<name>``).

    :param stage: the stage's settings
    :param profile: the profile's name
    :param seed: the run's seed
    :param learner_arguments: every argument a profile may set for the stage's learner, the profile's value or
        the default
    """
    hparams: dict[str, bool | int | float | str] = {"profile": profile, "seed": seed, "stage": stage.name}
    for field in fields(StageConfig):
        if field.name not in ("name", "env_config", "hyperparams"):
            hparams[field.name] = hparam_value(getattr(stage, field.name))
    hparams.update(flat_hparams("env_config", stage.env_config))
    hparams.update(flat_hparams("hyperparams", learner_arguments))
    return hparams


def stage_metrics(stage: StageConfig) -> tuple[str, ...]:
    """The scalar keys the HParams tab shows beside a stage's settings (every one of them logged by the stage)."""
    metrics = ["rollout/ep_rew_mean", "rollout/crash_rate"]
    if stage.name in TASK_STAGES:
        metrics.append("rollout/reached_destination_rate")
    if stage.entry.changes_lane:
        metrics.append("rollout/lane_change_success_rate")
    if stage.select_freq:
        metrics.append("eval/mean_return")
    return tuple(metrics)


class StageHyperparameters(BaseCallback):
    """Records a stage's settings as SB3's ``HParam`` at the start of training (TensorBoard only; the HParams tab
    shows them beside the last values of ``metrics``).

    :param hparams: setting name -> value (:func:`stage_hparams`)
    :param metrics: scalar keys the stage logs (:func:`stage_metrics`)
    """

    def __init__(self, hparams: Mapping[str, bool | int | float | str], metrics: Sequence[str]) -> None:
        super().__init__()
        self.hparams, self.metrics = dict(hparams), tuple(metrics)

    def _on_training_start(self) -> None:
        self.logger.record("hparams", HParam(self.hparams, dict.fromkeys(self.metrics, 0.0)), exclude=HPARAM_EXCLUDED)

    def _on_step(self) -> bool:
        return True
