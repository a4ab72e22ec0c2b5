"""Schedules a profile can name (``learning_rate: lin_3.0e-4``, a maneuver learner's ``ent_coef: lin_0.05``), as
rl-baselines3-zoo's.

SB3 calls a schedule with ``progress_remaining``, 1 at the start of ``learn`` and 0 at the end of the budget
(``total_timesteps`` of a stage, also when the stage resumes from a checkpoint: ``learn(..., reset_num_timesteps=
False)`` counts the steps already done). A schedule is saved inside the model's zip, so it is a plain class
(picklable by reference), not a closure.
"""

from __future__ import annotations


class LinearToZero:
    """``start * progress_remaining``: from ``start`` at the first update linearly to 0 at the end of the budget
    (a learning rate, or an entropy weight of :class:`~hrl_highway.agents.maneuver_a2c.ManeuverA2C`)
    (rl-baselines3-zoo's ``linear_schedule``; SB3's ``LinearSchedule(start, 0.0, 1.0)`` is the same line, rounded
    otherwise in the last bits).

    :param start: the value at the start
    """

    def __init__(self, start: float) -> None:
        self.start = float(start)

    def __call__(self, progress_remaining: float) -> float:
        return self.start * progress_remaining

    def __repr__(self) -> str:
        return f"LinearToZero({self.start})"
