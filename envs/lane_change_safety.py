"""How safe a lane change is for the cars around it: the gap-acceptance test and the measured courtesy.

Two things, both read off the world (:class:`~hrl_highway.envs.highway.TwoLaneHighwayEnv`), noise-free:

- :func:`gap_acceptable`, the safety test of the master's ``mask: safe`` (beyond the paper, which masks
  only unavailable maneuvers). It is MOBIL's safety criterion (Kesting, Treiber & Helbing 2007, as
  highway-env's ``IDMVehicle.mobil`` applies it): after the change, the new follower, driving highway-env's
  IDM with the ego car as its leader, must not have to brake harder than
  ``LANE_CHANGE_MAX_BRAKING_IMPOSED`` (2 m/s^2). We apply the same bound to the ego car behind its new
  leader (IDM at the ego car's speed, wanting the target lane's upper limit), so that a change never cuts
  in behind a much slower car either, and require both bumper-to-bumper gaps to be positive. MOBIL rather
  than a time-to-collision rule: it judges a change by the deceleration it imposes, which is what a
  courteous driver (and our courtesy measure below) looks at, and highway-env users know its constants.
- :class:`LaneChangeCourtesy`, what a lane change actually did to the cars around it, measured at every
  40 Hz step from its start to the end of its hand-over while the ego car touches the target lane: the
  new follower's strongest deceleration and the smallest time gaps behind (gap / follower's speed) and
  ahead (gap / ego car's speed). A change is *courteous* if it never forced the new follower to brake
  harder than 2 m/s^2 and never left a time gap under 0.5 s.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from highway_env.vehicle.behavior import IDMVehicle

from hrl_highway.envs.road import KMH
from hrl_highway.envs.traffic import CAR_LENGTH, idm_acceleration

#: [m/s^2] the strongest braking a lane change may impose (highway-env's MOBIL constant)
MAX_BRAKING_IMPOSED = IDMVehicle.LANE_CHANGE_MAX_BRAKING_IMPOSED
#: [s] the smallest time gap a courteous lane change leaves behind and ahead of the ego car
MIN_TIME_GAP = 0.5
FREE = float("inf")


def _neighbour_gaps(world, lane: int) -> tuple[int, int, float, float]:
    """The car ahead and behind the ego car in ``lane`` and their bumper-to-bumper gaps [m] (inf if none)."""
    ego, traffic = world.vehicle, world.traffic
    front, back = traffic.neighbours(lane, ego.x)
    half = 0.5 * (ego.LENGTH + CAR_LENGTH)
    gap_ahead = float(traffic.x[front] - ego.x) - half if front >= 0 else FREE
    gap_behind = float(ego.x - traffic.x[back]) - half if back >= 0 else FREE
    return front, back, gap_ahead, gap_behind


def imposed_decelerations(world, lane: int) -> tuple[float, float]:
    """IDM's predicted decelerations [m/s^2, positive = braking] if the ego car were in ``lane`` now: of the
    new follower behind the ego car, and of the ego car behind the new leader (0 without that car)."""
    ego, traffic = world.vehicle, world.traffic
    front, back, gap_ahead, gap_behind = _neighbour_gaps(world, lane)
    follower = ego_braking = 0.0
    if back >= 0:
        a = idm_acceleration(np.array([traffic.v[back]]), np.array([traffic.v_des[back]]),
                             np.array([max(gap_behind, 0.0)]), np.array([ego.u - traffic.v[back]]), np.zeros(1))
        follower = max(0.0, -float(a[0]))
    if front >= 0:
        upper = world.lane_limits_kmh[lane][1] * KMH
        a = idm_acceleration(np.array([ego.u]), np.array([upper]), np.array([max(gap_ahead, 0.0)]),
                             np.array([traffic.v[front] - ego.u]), np.zeros(1))
        ego_braking = max(0.0, -float(a[0]))
    return follower, ego_braking


def gap_acceptable(world, lane: int) -> bool:
    """MOBIL's safety criterion for a change into ``lane`` (module docstring), for the new follower and the
    ego car; both gaps must also be positive."""
    _, _, gap_ahead, gap_behind = _neighbour_gaps(world, lane)
    if gap_ahead <= 0.0 or gap_behind <= 0.0:
        return False
    follower, ego_braking = imposed_decelerations(world, lane)
    return follower <= MAX_BRAKING_IMPOSED and ego_braking <= MAX_BRAKING_IMPOSED


@dataclass
class LaneChangeCourtesy:
    """What one lane change into ``target`` did to its new neighbours (module docstring).

    Call :meth:`update` after every 40 Hz step of the change and its hand-over.

    :param target: the target lane
    """

    target: int
    follower_max_braking: float = 0.0  # [m/s^2] the new follower's strongest deceleration
    min_time_gap_behind: float = FREE  # [s]
    min_time_gap_ahead: float = FREE  # [s]
    steps: int = field(default=0)  # steps in which the ego car touched the target lane

    def update(self, world) -> None:
        ego, traffic = world.vehicle, world.traffic
        reach = 0.5 * (world.road.lane_width + ego.WIDTH)
        if abs(ego.y - world.road.lane_center(self.target)) >= reach:
            return
        self.steps += 1
        front, back, gap_ahead, gap_behind = _neighbour_gaps(world, self.target)
        if back >= 0:
            self.follower_max_braking = max(self.follower_max_braking, -float(traffic.a[back]))
            self.min_time_gap_behind = min(self.min_time_gap_behind,
                                           max(gap_behind, 0.0) / max(float(traffic.v[back]), 0.1))
        if front >= 0:
            self.min_time_gap_ahead = min(self.min_time_gap_ahead, max(gap_ahead, 0.0) / max(ego.u, 0.1))

    @property
    def courteous(self) -> bool:
        return (self.follower_max_braking <= MAX_BRAKING_IMPOSED and self.min_time_gap_behind >= MIN_TIME_GAP
                and self.min_time_gap_ahead >= MIN_TIME_GAP)

    def as_info(self) -> dict[str, Any]:
        """The measures as info keys (``inf`` where the lane had no such neighbour)."""
        return {"follower_max_braking": self.follower_max_braking, "min_time_gap_behind_s": self.min_time_gap_behind,
                "min_time_gap_ahead_s": self.min_time_gap_ahead, "courteous": self.courteous}
