"""Model selection's rule (:class:`hrl_highway.pipeline.BestModelSelection`): the best mean return (the later on a tie), and with
``select_max_offset`` the best among the evaluations that kept to the lane centre; the offset it measures."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import hrl_highway.envs  # noqa: F401
from hrl_highway.config import StageConfig
from hrl_highway.envs.controllers import LaneKeepingController
from hrl_highway.episodes import maneuver_episode, policy_actor, run_episodes, summarize
from hrl_highway.pipeline import BestModelSelection


def selection(tmp_path, bound, slowest=None):
    stage = StageConfig(name="lane_keeping_left", env_id="hrl_highway/LaneKeeping-v0", learner="maneuver_a2c",
                        total_timesteps=10, select_max_offset=bound, select_min_speed=slowest)
    return BestModelSelection(stage, tmp_path, tmp_path, every=5, episodes=1, seed=0)


def entry(step, mean_return, offset, crash_rate=0.0, lane_departure_rate=0.0):
    return {"step": step, "mean_return": mean_return, "mean_abs_offset_m": offset, "crash_rate": crash_rate,
            "lane_departure_rate": lane_departure_rate}


def bounded_selection(tmp_path, lane="left", **bounds):
    """A driving-in-lane stage's selection with ``bounds`` (``select_max_over_limit=0.01`` and the like)."""
    stage = StageConfig(name=f"lane_keeping_{lane}", env_id="hrl_highway/LaneKeeping-v0", learner="maneuver_a2c",
                        total_timesteps=10, **bounds)
    return BestModelSelection(stage, tmp_path, tmp_path, every=5, episodes=1, seed=0)


def keep_best(chooser, runs, statistic):
    """Offer ``(step, mean return, value of statistic)`` evaluations (clean, 0.1 m off the centre) in order; the
    step kept."""
    for step, mean_return, value in runs:
        record = {**entry(step, mean_return, 0.1), statistic: value}
        if chooser.better(record):
            chooser.best = record
    return chooser.best["step"]


@pytest.mark.parametrize(("bound", "kept"), [(None, 2), (0.3, 3), (0.05, 2)])
def test_the_best_return_among_the_evaluations_within_the_offset_bound(tmp_path, bound, kept):
    """Evaluations 1-4: a centred one, a better-paid one 0.6 m off, a centred one paid less than that, a worse
    centred one. Without a bound the best return wins; with 0.3 m the best centred one; when none is within the
    bound (0.05 m), the best return of all."""
    chooser = selection(tmp_path, bound)
    for step, mean_return, offset in ((1, 100.0, 0.1), (2, 300.0, 0.6), (3, 200.0, 0.2), (4, 150.0, 0.25)):
        if chooser.better(entry(step, mean_return, offset)):
            chooser.best = entry(step, mean_return, offset)
    assert chooser.best["step"] == kept


def test_a_tie_keeps_the_later_evaluation_and_a_worse_one_does_not_replace_it(tmp_path):
    """A master's selection tasks often end alike for networks trained longer (seed 0's master tied at six of eight
    evaluations): the later of equal returns is kept, a lower one never is, and an inadmissible one never beats an
    admissible one, however it is paid."""
    chooser = selection(tmp_path, 0.3)
    for step, mean_return, offset in ((1, 100.0, 0.1), (2, 100.0, 0.2), (3, 99.9, 0.1), (4, 100.0, 0.5)):
        if chooser.better(entry(step, mean_return, offset)):
            chooser.best = entry(step, mean_return, offset)
    assert chooser.best["step"] == 2


def test_a_network_that_stops_in_its_lane_is_not_kept_over_one_that_drives(tmp_path):
    """Seed 0's right driving in lane once stopped (4.5 km/h) 0.26 m off the centre at the only evaluation within
    0.3 m; with ``select_min_speed`` an evaluation must also drive at least that fast to be preferred, even when it
    is paid less."""
    runs = ((1, 12363.5, 0.56, 65.7), (2, 731.2, 0.26, 4.5), (3, 700.0, 0.29, 64.1))
    for slowest, kept in ((None, 2), (60.0, 3)):
        chooser = selection(tmp_path, 0.3, slowest)
        for step, mean_return, offset, speed in runs:
            record = {**entry(step, mean_return, offset), "mean_speed_kmh": speed}
            if chooser.better(record):
                chooser.best = record
        assert chooser.best["step"] == kept


def test_a_network_that_speeds_is_not_kept_over_one_within_the_limit(tmp_path):
    """With ``select_max_over_limit`` an evaluation that drove over the lane's speed limit for more than that share
    of its steps is preferred only while no clean one keeps within it; without the bound the return decides."""
    runs = ((1, 9000.0, 0.12), (2, 8800.0, 0.004), (3, 9100.0, 0.05))
    for speeding, kept in ((None, 3), (0.01, 2)):
        assert keep_best(bounded_selection(tmp_path, select_max_over_limit=speeding), runs,
                         "over_speed_limit_share") == kept


def test_a_network_that_crashes_is_not_kept_over_a_clean_one_for_keeping_to_the_centre(tmp_path):
    """Seed 1's right driving in lane on the machine of 2026-12-19 (step, mean return, offset, speed, crash rate of
    the selection's 5 episodes): the evaluations within 0.3 m and at 60 km/h or more crashed in 4 or 5 of 5, and the
    offset bound alone kept 750080, which rear-ended in 16 of 20 of the stage's evaluation episodes. A clean
    evaluation outranks every crashing one; among clean ones the bounds still rank first (the centred one of step
    5 below), and without any bound the return alone decides, crashes or not."""
    history = ((150080, 7983.0, 0.36, 51.6, 0.0), (300160, 3760.3, 0.28, 80.7, 1.0), (450240, 2034.8, 0.34, 90.4, 1.0),
               (600000, 11144.2, 1.17, 65.2, 0.0), (750080, 4715.5, 0.13, 84.5, 0.8), (900160, 7646.0, 0.18, 55.9, 0.0),
               (1050240, 11547.4, 0.48, 61.6, 0.0), (1200000, 10579.3, 0.42, 73.9, 0.2))

    def kept(chooser, runs):
        for step, mean_return, offset, speed, crashes in runs:
            record = {**entry(step, mean_return, offset, crashes), "mean_speed_kmh": speed}
            if chooser.better(record):
                chooser.best = record
        return chooser.best["step"]

    assert kept(selection(tmp_path, 0.3, 60.0), history) == 1050240
    assert kept(selection(tmp_path, 0.3, 60.0), (*history, (5, 9000.0, 0.2, 70.0, 0.0))) == 5
    assert kept(selection(tmp_path, None), history) == 1050240
    assert kept(selection(tmp_path, None), (*history, (6, 12000.0, 0.2, 70.0, 0.2))) == 6
    departed = {**entry(7, 20000.0, 0.1, 0.0, 0.2), "mean_speed_kmh": 70.0}
    chooser = selection(tmp_path, 0.3, 60.0)
    kept(chooser, history)
    assert not chooser.better(departed)


def test_an_evaluation_without_an_offset_is_not_within_a_bound(tmp_path):
    chooser = selection(tmp_path, 0.3)
    chooser.best = entry(1, 100.0, 0.2)
    assert not chooser.better({"step": 2, "mean_return": 500.0})
    assert selection(tmp_path, None).admissible({"step": 2, "mean_return": 500.0})


def test_selection_episodes_measure_the_offset_as_the_maneuver_evaluation_does():
    """The rule-based controller drives two episodes of driving in lane: run_episodes' offset (model selection)
    is the maneuver evaluation's mean_abs_offset_m; lane changes report none."""
    config = {"lane": "left", "duration": 300}
    controller = LaneKeepingController("left")
    records = run_episodes("hrl_highway/LaneKeeping-v0", config, policy_actor(controller), 2, seed=5)
    env = gym.make("hrl_highway/LaneKeeping-v0", config=config)
    rows = [maneuver_episode(env, controller, "lane_keeping_left", i, 5 + i, 1.0) for i in range(2)]
    assert [r["mean_abs_offset_m"] for r in records] == pytest.approx([r["mean_abs_offset_m"] for r in rows])
    assert all(r["mean_abs_offset_m"] > 0 for r in records)
    assert summarize(records)["mean_abs_offset_m"] == pytest.approx(np.mean([r["mean_abs_offset_m"] for r in rows]))
    keep_going = policy_actor(lambda obs: np.array([4, 4]))  # no change of steering or acceleration
    changes = run_episodes("hrl_highway/LaneChangeLeft-v0", {"duration": 40}, keep_going, 1, seed=5)
    assert "mean_abs_offset_m" not in changes[0] and "mean_abs_offset_m" not in summarize(changes)


def test_a_network_that_speeds_up_over_the_limit_in_one_episode_is_not_kept_over_one_that_never_does(tmp_path):
    """The shipped right driving in lane (D25) sped up from 87 to 117 km/h behind a far leader in 7 of 100 episodes
    and kept within its 100 km/h otherwise: its share of steps over the limit was 1 %, which ``select_max_over_limit``
    does not tell from braking after a fast start. With ``select_max_speed_up`` an evaluation whose worst episode sped
    up over the limit by more than that [km/h] is preferred only while no clean one keeps within it; without the
    bound the return decides. The bound also counts for training on past the budget (``within_bounds``)."""
    runs = ((1, 9000.0, 17.3), (2, 8800.0, 0.4), (3, 9100.0, 5.0))
    for speeding, kept, done in ((None, 3, True), (2.0, 2, True), (0.1, 3, False)):
        chooser = bounded_selection(tmp_path, "right", select_max_offset=0.3, select_max_speed_up=speeding)
        assert keep_best(chooser, runs, "max_speed_up_over_limit_kmh") == kept
        assert chooser.within_bounds() is done
    # an evaluation recorded before the statistic existed meets no such bound
    assert not bounded_selection(tmp_path, "right", select_max_speed_up=2.0).admissible(entry(1, 1.0, 0.1))
