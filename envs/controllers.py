r"""A simple driving-in-lane controller that stands in for trained driving-in-lane networks.

It reads only the driving-in-lane observation of its lane (the ``lk_<lane>_sp`` and
``lk_<lane>_ap`` subsets) and answers an action of ``MultiDiscrete([9, 9])``, so it is a
policy like any other and can be handed to the lane-change envs as ``handover_policy``.

Lateral: a speed-scheduled PD law on the lateral offset :math:`e` from the lane centre and the
heading :math:`\phi`, :math:`\delta^* = -(k_e e + k_\phi \phi)` with
:math:`k_e = \omega^2 L / u^2`, :math:`k_\phi = 2 \zeta \omega L / u` (:math:`L = l_f + l_r`),
which makes the kinematic lateral error dynamics a second-order system of natural frequency
:math:`\omega` and damping :math:`\zeta`. Longitudinal: towards a target speed inside the
lane's limits, never closer to the car ahead than a time gap (a basic adaptive cruise control).
Each demand is turned into the nearest allowed increment.
"""

from __future__ import annotations

import math

import numpy as np

from hrl_highway.envs.ego import (
    ACCELERATION_INCREMENTS,
    NO_CHANGE,
    STEERING_INCREMENTS_DEG,
    BicycleParameters,
)
from hrl_highway.envs.road import LANE_NAMES

_STEP_DEG = float(STEERING_INCREMENTS_DEG[1] - STEERING_INCREMENTS_DEG[0])
_STEP_ACC = float(ACCELERATION_INCREMENTS[1] - ACCELERATION_INCREMENTS[0])
_WHEELBASE = BicycleParameters().front_axle_to_cg + BicycleParameters().rear_axle_to_cg


class LaneKeepingController:
    """Driving-in-lane stand-in policy for ``lane`` (``"left"`` or ``"right"``).

    :param lane: the lane it drives in
    :param lane_width: lane width [m]
    :param natural_frequency: omega of the lateral error dynamics [rad/s]
    :param damping: zeta of the lateral error dynamics
    :param target_fraction: target speed as a fraction of the way from the lower to the upper limit
    :param time_gap: time gap kept to the car ahead [s]
    :param min_gap: standstill gap kept to the car ahead [m]
    """

    def __init__(
        self,
        lane: str,
        lane_width: float = 3.75,
        natural_frequency: float = 0.8,
        damping: float = 1.0,
        target_fraction: float = 0.7,
        time_gap: float = 1.8,
        min_gap: float = 10.0,
    ) -> None:
        if lane not in LANE_NAMES:
            raise ValueError(f"lane must be one of {LANE_NAMES}, got {lane!r}")
        self.lane = lane
        self.lane_width = lane_width
        self.natural_frequency = natural_frequency
        self.damping = damping
        self.target_fraction = target_fraction
        self.time_gap = time_gap
        self.min_gap = min_gap

    def __call__(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        lat = observation["lateral"]
        lon = observation["longitudinal"]
        # lateral: delta, V, A, phi, then (D_L, D_M) on the left lane or (D_M, D_R) on the right
        delta_deg, speed_kmh, phi_deg, first_distance = float(lat[0]), float(lat[1]), float(lat[3]), float(lat[4])
        offset = first_distance - 0.5 * self.lane_width  # positive: right of the lane centre
        u = max(speed_kmh / 3.6, 5.0)
        k_e = self.natural_frequency**2 * _WHEELBASE / u**2
        k_phi = 2.0 * self.damping * self.natural_frequency * _WHEELBASE / u
        delta_star = -math.degrees(k_e * offset + k_phi * math.radians(phi_deg))
        steer = int(np.clip(round((delta_star - delta_deg) / _STEP_DEG), -NO_CHANGE, NO_CHANGE)) + NO_CHANGE
        # longitudinal: V, A, upper limit, lower limit, gap, speed and acceleration of the car ahead
        v, acc, upper, lower, gap, v_front = (float(lon[i]) for i in range(6))
        target = lower + self.target_fraction * (upper - lower)
        demand = float(np.clip(0.3 * (target - v) / 3.6, -3.0, 1.5))
        wanted_gap = self.min_gap + self.time_gap * v / 3.6
        demand = min(demand, 0.15 * (gap - wanted_gap) + 0.6 * (v_front - v) / 3.6)
        demand = float(np.clip(demand, -6.0, 2.0))
        accel = int(np.clip(round((demand - acc) / _STEP_ACC), -NO_CHANGE, NO_CHANGE)) + NO_CHANGE
        return np.array([steer, accel], dtype=np.int64)
