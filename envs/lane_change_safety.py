"""How safe a lane change is for the cars around it: the gap-acceptance test and the measured courtesy.

Two things, both read off the world (:class:`~hrl_highway.envs.highway.TwoLaneHighwayEnv`), noise-free:

- :func:`gap_acceptable`, the safety test of the master's ``mask: safe`` (beyond the paper, which masks
  only unavailable maneuvers). It is MOBIL's safety criterion (Kesting, Treiber & Helbing 2007, as
  highway-env's ``IDMVehicle.mobil`` applies it): after the change, the new follower, with the ego car as
  its leader, must not have to brake harder than ``LANE_CHANGE_MAX_BRAKING_IMPOSED`` (2 m/s^2). The
  prediction uses the traffic's own car-following model (so it predicts what the follower will do; highway-env
  predicts with its IDM, which is what its traffic drives). We apply the same bound to the ego car behind
  its new leader (at the ego car's speed, wanting the target lane's upper limit), so that a change never
  cuts in behind a much slower car either, and require time gaps of at least :data:`MASK_TIME_GAP` (1 s)
  behind and ahead, since the gaps shrink while the car moves over. MOBIL rather than a time-to-collision
  rule: it judges a change by the deceleration it imposes, which is what a courteous driver (and our
  courtesy measure below) looks at, and highway-env users know its constants. The prediction model and the
  1 s time gaps were chosen by measurement (docs/decisions.md#d14).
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
from hrl_highway.envs.traffic import CAR_LENGTH

#: [m/s^2] the strongest braking a lane change may impose (highway-env's MOBIL constant)
MAX_BRAKING_IMPOSED = IDMVehicle.LANE_CHANGE_MAX_BRAKING_IMPOSED
#: [s] the smallest time gap a courteous lane change leaves behind and ahead of the ego car
MIN_TIME_GAP = 0.5
FREE = float("inf")
#: [s] the smallest time gaps behind and ahead that the safety mask accepts at the decision: twice the courteous
#: bound, since the gaps shrink while the car changes lanes
MASK_TIME_GAP = 2 * MIN_TIME_GAP


def _neighbour_gaps(world, lane: int) -> tuple[int, int, float, float]:
    """The car ahead and behind the ego car in ``lane`` and their bumper-to-bumper gaps [m] (inf if none)."""
    ego, traffic = world.vehicle, world.traffic
    front, back = traffic.neighbours(lane, ego.x)
    half = 0.5 * (ego.LENGTH + CAR_LENGTH)
    gap_ahead = float(traffic.x[front] - ego.x) - half if front >= 0 else FREE
    gap_behind = float(ego.x - traffic.x[back]) - half if back >= 0 else FREE
    return front, back, gap_ahead, gap_behind


def imposed_decelerations(world, lane: int, model=None) -> tuple[float, float]:
    """Predicted decelerations [m/s^2, positive = braking] if the ego car were in ``lane`` now: of the new
    follower behind the ego car, and of the ego car behind the new leader (0 without that car).

    :param model: the car-following model that predicts them, ``model(v, v_des, gap, dv, a_lead)``; default:
        the traffic's own (:attr:`~hrl_highway.envs.traffic.TrafficFlow.acceleration_model`), so the prediction
        is what the new follower will do; :func:`~hrl_highway.envs.traffic.idm_acceleration` for highway-env's
    """
    ego, traffic = world.vehicle, world.traffic
    model = model or traffic.acceleration_model
    front, back, gap_ahead, gap_behind = _neighbour_gaps(world, lane)
    follower = ego_braking = 0.0
    if back >= 0:
        a = model(np.array([traffic.v[back]]), np.array([traffic.v_des[back]]), np.array([max(gap_behind, 0.0)]),
                  np.array([ego.u - traffic.v[back]]), np.array([ego.acceleration]))
        follower = max(0.0, -float(a[0]))
    if front >= 0:
        upper = world.lane_limits_kmh[lane][1] * KMH
        a = model(np.array([ego.u]), np.array([upper]), np.array([max(gap_ahead, 0.0)]),
                  np.array([traffic.v[front] - ego.u]), np.array([traffic.a[front]]))
        ego_braking = max(0.0, -float(a[0]))
    return follower, ego_braking


def gap_acceptable(world, lane: int, min_time_gap: float | None = None,
                   ego_braking_bound: float = MAX_BRAKING_IMPOSED, opening_time_gap: float | None = None) -> bool:
    """MOBIL's safety criterion for a change into ``lane`` (module docstring), for the new follower and the
    ego car; both time gaps must also be at least ``min_time_gap`` (default :data:`MASK_TIME_GAP`), or
    ``opening_time_gap`` where the gap opens: behind a new follower slower than the ego car, the target lane's upper limit
    and the new leader (the speeds the ego car comes down to there), ahead of a new leader faster than it.

    :param ego_braking_bound: [m/s^2] the strongest braking the ego car may need behind its new leader (the
        new follower's bound is always :data:`MAX_BRAKING_IMPOSED`)
    :param opening_time_gap: [s] the smallest time gap accepted where the gap opens; default: ``min_time_gap``
        (the 1 s margin is for gaps that shrink while the car moves over; an opening gap needs no more than the
        courteous :data:`MIN_TIME_GAP`, docs/decisions.md#d35)
    """
    ego, traffic = world.vehicle, world.traffic
    front, back, gap_ahead, gap_behind = _neighbour_gaps(world, lane)
    min_time_gap = MASK_TIME_GAP if min_time_gap is None else min_time_gap
    opening_time_gap = min_time_gap if opening_time_gap is None else opening_time_gap
    if back >= 0:
        # the gap behind opens only while the ego car stays faster than its follower: in the target lane it drives at
        # most that lane's upper limit (a car back from the faster lane slows down to it) and, in the end, no faster
        # than its new leader
        ego_speed = min(ego.u, world.lane_limits_kmh[lane][1] * KMH, float(traffic.v[front]) if front >= 0 else FREE)
        need = opening_time_gap if traffic.v[back] < ego_speed else min_time_gap
        if gap_behind < need * max(float(traffic.v[back]), 0.1):
            return False
    if front >= 0:
        need = opening_time_gap if traffic.v[front] > ego.u else min_time_gap
        if gap_ahead < need * max(ego.u, 0.1):
            return False
    follower, ego_braking = imposed_decelerations(world, lane)
    return follower <= MAX_BRAKING_IMPOSED and ego_braking <= ego_braking_bound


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
