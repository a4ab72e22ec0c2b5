"""How episodes ended: the one outcome classifier, and the failure taxonomy of every failed task and maneuver.

Every episode gets an *outcome* (:func:`episode_outcome`; ``outcome`` in ``tasks.csv``, the words of a video's
title line from :data:`OUTCOME_WORDS`): ``reached``, ``collision``, ``off_road``, ``wrong_lane``, ``time_limit``
for a driving task, ``lane_change_succeeded`` / ``lane_change_failed`` for a lane change, and ``terminated`` or
``stopped`` for an episode that ended otherwise.

Every failed driving task or maneuver episode gets exactly one class (``failure`` in ``tasks.csv`` and
``maneuvers.csv``; empty for a success):

- ``rear_end``: the ego car ran into the car ahead in its own lane (the ego car caused it);
- ``hit_from_behind``: the car behind in the ego car's lane ran into it;
- ``side_lane_change``: the ego car's body reached a car of the other lane during a lane change or its
  hand-over (for the flat baseline, which has no maneuvers: whenever it happens);
- ``side_in_lane``: the same while driving in lane (the car drifted into the other lane);
- ``line_crossing``: the ego car crossed a line it must not (lane departure, off the road);
- ``timeout``: the episode's time ran out (a task's ``duration``, a lane change's time limit);
- ``wrong_lane``: a task that passed its destination in the other lane.

The collision classes come from the world (``info["collision_kind"]``, see
:meth:`~hrl_highway.envs.highway.TwoLaneHighwayEnv._collision_kind`), the lane-change context from the
maneuver that was driving. Lane changes are also judged by what they did to their new neighbours
(:mod:`hrl_highway.envs.lane_change_safety`): a *courteous* change never forced the new follower to brake
harder than 2 m/s^2 and never left a time gap under 0.5 s.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from typing import Any

from hrl_highway.envs import registry

#: the failure classes, in the order of the tables
FAILURES = ("rear_end", "hit_from_behind", "side_lane_change", "side_in_lane", "line_crossing", "timeout",
            "wrong_lane")
#: the per-change courtesy measures a lane-change info carries
COURTESY_KEYS = ("follower_max_braking", "min_time_gap_behind_s", "min_time_gap_ahead_s")


#: the words a video prints for each outcome of :func:`episode_outcome`
OUTCOME_WORDS = {
    "reached": "reached the destination",
    "collision": "collision",
    "off_road": "lane departure",
    "wrong_lane": "passed the destination in the wrong lane",
    "time_limit": "time limit",
    "lane_change_succeeded": "lane change succeeded",
    "lane_change_failed": "lane change failed",
    "terminated": "terminated",
    "stopped": "stopped",
}


def episode_outcome(info: dict[str, Any], terminated: bool, truncated: bool) -> str:
    """How an episode that ended with ``info`` ended (a key of :data:`OUTCOME_WORDS`).

    A driving task (its info carries ``reached_destination``) that neither reached its destination, collided
    nor left the road ended by its time limit or by passing its destination in the other lane; a lane change
    (its info carries ``success``) succeeded or failed.

    :param info: the env's info at the episode's last step
    :param terminated: whether the episode's last step was terminal
    :param truncated: whether it ended by its time limit
    """
    if info.get("reached_destination"):
        return "reached"
    if info.get("crashed"):
        return "collision"
    if info.get("lane_departure"):
        return "off_road"
    if "reached_destination" in info:
        if truncated:
            return "time_limit"
        return "wrong_lane" if terminated else "stopped"
    if "success" in info:
        return "lane_change_succeeded" if info["success"] else "lane_change_failed"
    if truncated:
        return "time_limit"
    return "terminated" if terminated else "stopped"


def classify_failure(info: dict[str, Any], maneuver: str, succeeded: bool, truncated: bool) -> str:
    """The failure class of an episode that ended with ``info`` (``""`` if it succeeded).

    :param info: the env's info at the episode's last step
    :param maneuver: the stage that drove the last step (``lane_change_*``, ``lane_keeping_*`` or ``flat``)
    :param succeeded: whether the episode counts as a success (reached, clean, changed lanes)
    :param truncated: whether it ended by its time limit
    """
    if succeeded:
        return ""
    if info.get("crashed"):
        kind = info.get("collision_kind") or "rear_end"
        if kind == "side":
            entry = registry.STAGES.get(maneuver)
            return "side_in_lane" if entry is not None and entry.keeps_lane else "side_lane_change"
        return kind
    if info.get("lane_departure"):
        return "line_crossing"
    if truncated:
        return "timeout"
    return "wrong_lane"


def failure_counts(rows: Iterable[dict[str, Any]]) -> dict[str, int]:
    """Failures per class over ``rows`` (every class present, 0 where none)."""
    counts = Counter(row["failure"] for row in rows if row.get("failure"))
    return {name: int(counts.get(name, 0)) for name in FAILURES}


def failure_table_rows(summary: Iterable[dict[str, Any]], keys: tuple[str, ...]) -> list[dict[str, Any]]:
    """Rows for a printed failure table: the ``keys`` columns of each summary row, then one count per class."""
    return [{**{k: row[k] for k in keys}, **row["failures"]} for row in summary]
