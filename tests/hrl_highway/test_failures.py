"""The failure taxonomy: one class per failed task or episode, counted in the summaries."""

from __future__ import annotations

import numpy as np
import pytest

from hrl_highway.evaluation import summarize_maneuvers, summarize_tasks
from hrl_highway.failures import FAILURES, OUTCOME_WORDS, classify_failure, episode_outcome, failure_counts


@pytest.mark.parametrize(("info", "maneuver", "succeeded", "truncated", "expected"), [
    ({"crashed": True, "collision_kind": "rear_end"}, "lane_keeping_right", False, False, "rear_end"),
    ({"crashed": True, "collision_kind": "hit_from_behind"}, "lane_change_left", False, False, "hit_from_behind"),
    ({"crashed": True, "collision_kind": "side"}, "lane_change_left", False, False, "side_lane_change"),
    ({"crashed": True, "collision_kind": "side"}, "lane_keeping_left", False, False, "side_in_lane"),
    ({"crashed": True, "collision_kind": "side"}, "flat", False, False, "side_lane_change"),
    ({"crashed": False, "lane_departure": True}, "lane_keeping_left", False, False, "line_crossing"),
    ({"crashed": False, "lane_departure": False}, "lane_change_right", False, True, "timeout"),
    ({"crashed": False, "lane_departure": False}, "lane_keeping_right", False, False, "wrong_lane"),
    ({"crashed": False, "lane_departure": False}, "lane_keeping_right", True, True, ""),
])
def test_every_failure_gets_one_class(info, maneuver, succeeded, truncated, expected):
    assert classify_failure(info, maneuver, succeeded, truncated) == expected
    assert expected == "" or expected in FAILURES


_TASK = {"reached_destination": False, "crashed": False, "lane_departure": False}


@pytest.mark.parametrize(("info", "terminated", "truncated", "expected"), [
    ({**_TASK, "reached_destination": True}, True, False, "reached"),
    ({**_TASK, "crashed": True}, True, False, "collision"),
    ({**_TASK, "lane_departure": True}, True, False, "off_road"),
    (_TASK, True, False, "wrong_lane"),
    (_TASK, False, True, "time_limit"),
    (_TASK, False, False, "stopped"),
    # the options env's info also carries its last maneuver's keys: a task is judged as a task
    ({**_TASK, "success": True}, True, False, "wrong_lane"),
    ({"crashed": False, "lane_departure": False, "success": True}, True, False, "lane_change_succeeded"),
    ({"crashed": False, "lane_departure": False, "success": False}, False, True, "lane_change_failed"),
    ({"crashed": True, "success": False}, True, False, "collision"),
    ({"crashed": False, "lane_departure": False}, False, True, "time_limit"),
    ({"crashed": False, "lane_departure": False}, True, False, "terminated"),
])
def test_every_episode_gets_one_outcome_with_words(info, terminated, truncated, expected):
    outcome = episode_outcome(info, terminated, truncated)
    assert outcome == expected
    assert OUTCOME_WORDS[outcome]


def test_summaries_count_failures_per_class_and_the_courteous_changes():
    base = {"policy": "hrl", "mask": "safe", "protocol": "paper", "reached_destination": False, "collision": True,
            "driving_time_s": 10.0, "mean_speed_kmh": 80.0, "total_reward": 1.0, "lane_changes": 1,
            "high_speed_lane_share": 0.5, "lane_change_attempts": 2, "lane_change_timeouts": 0,
            "lane_change_failures": 1, "discourteous_lane_changes": 1}
    rows = [{**base, "failure": "rear_end"}, {**base, "failure": "side_lane_change"}, {**base, "failure": "rear_end"},
            {**base, "failure": "", "reached_destination": True, "discourteous_lane_changes": 0}]
    summary = summarize_tasks(rows)[0]
    assert summary["mask"] == "safe"
    assert summary["failures"] == {**dict.fromkeys(FAILURES, 0), "rear_end": 2, "side_lane_change": 1}
    assert summary["courteous_lane_change_rate"] == pytest.approx(1 - 3 / 8)
    episodes = [{"stage": "lane_change_left", "steps": 10, "collision": c, "lane_departure": False, "clean": not c,
                 "success": s, "courteous_success": cs, "failure": f, "lane_change_duration_s": "",
                 "mean_speed_kmh": 80.0}
                for c, s, cs, f in ((False, True, True, ""), (False, True, False, ""), (True, False, False, "side_lane_change"))]
    summary = summarize_maneuvers(episodes)[0]
    assert summary["success_rate"] == pytest.approx(2 / 3) and summary["courteous_success_rate"] == pytest.approx(1 / 3)
    assert failure_counts(episodes)["side_lane_change"] == 1 == summary["failures"]["side_lane_change"]


def test_summaries_keep_the_most_over_the_speed_limit_and_read_rows_without_it():
    """``max_over_speed_limit_kmh``: the worst episode's, from CSV strings too; rows of older evaluations (without
    the column, or empty) give no figure."""
    episode = {"stage": "lane_keeping_left", "steps": 10, "collision": False, "lane_departure": False, "clean": True,
               "success": "", "courteous_success": "", "failure": "", "lane_change_duration_s": "",
               "mean_speed_kmh": 110.0, "mean_abs_offset_m": 0.1}
    rows = [{**episode, "max_over_speed_limit_kmh": value} for value in (0.0, "7.5", 2.0, "")]
    assert summarize_maneuvers(rows)[0]["max_over_speed_limit_kmh"] == 7.5
    assert np.isnan(summarize_maneuvers([episode])[0]["max_over_speed_limit_kmh"])
    rows = [{**episode, "max_speed_up_over_limit_kmh": value} for value in (0.0, "3.5", 1.0, "")]
    assert summarize_maneuvers(rows)[0]["max_speed_up_over_limit_kmh"] == 3.5
    assert np.isnan(summarize_maneuvers([episode])[0]["max_speed_up_over_limit_kmh"])
