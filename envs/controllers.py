r"""The hand-written policies that stand in for trained ones: the maneuvers' controllers and a master.

Tests, videos and the ``rule`` evaluation policy drive the scenarios with them before (or without) any
training: :class:`LaneKeepingController` and :class:`LaneChangeController` answer a maneuver's observation
like its pair of networks, :func:`stand_in_policies` gives the four of them as the options env's config
``maneuver_policies``, and :class:`RuleBasedMaster` is an actor that chooses the options env's maneuvers.

Driving in lane (:class:`LaneKeepingController`) reads only the driving-in-lane observation of its lane (the
``lk_<lane>_sp`` and ``lk_<lane>_ap`` subsets, turned back into the paper's units) and answers an action of
``MultiDiscrete([9, 9])``, so it is a policy like any other and can be handed to the lane-change envs as
``handover_policy``.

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
from typing import TYPE_CHECKING

import numpy as np

from hrl_highway.envs import registry
from hrl_highway.envs.ego import (
    ACCELERATION_INCREMENTS,
    NO_CHANGE,
    STEERING_INCREMENTS_DEG,
    BicycleParameters,
)
from hrl_highway.envs.indicators import NAMES, SUBSETS, from_network_input
from hrl_highway.envs.road import LANE_NAMES, LEFT

if TYPE_CHECKING:
    import gymnasium as gym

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
        self._lateral_index, self._longitudinal_index = (
            SUBSETS[subset] for subset in registry.STAGES[registry.lane_keeping_stage(lane)].networks)

    def __call__(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        lat = from_network_input(observation["lateral"], self._lateral_index)
        lon = from_network_input(observation["longitudinal"], self._longitudinal_index)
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



class LaneChangeController:
    r"""Lane-change stand-in policy: from the other lane into the ``direction`` lane.

    It reads only the lane-change observation (the 17 indicators of the ``lane_change_<direction>``
    subset, in the order of the state table; the SP-Net and AP-Net of a lane change share it, so
    ``observation["lateral"]`` and ``observation["longitudinal"]`` are the same vector) and answers
    an action of ``MultiDiscrete([9, 9])``, so it can stand in for trained lane-change networks.

    Lateral: the speed-scheduled PD law of :class:`LaneKeepingController`, steering towards the
    centre of the target lane; the lateral error is clipped to ``max_offset`` so that the start of
    the change asks for at most :math:`\omega^2 \cdot` ``max_offset`` of lateral acceleration.

    Gap acceptance (all gaps bumper to bumper, so a car alongside, at a negative gap, is never
    accepted): the car moves over when the car behind in the target lane, closing in at
    :math:`\Delta V_b`, can match the ego car's speed after ``reaction_time`` at ``deceleration``,
    :math:`g_b \ge g_0 + \Delta V_b \tau + \Delta V_b^2 / (2 b)`, and the car ahead in it leaves
    the ego car the time gap ``lead_time_gap`` plus what the ego car needs to brake to its speed,
    :math:`g_f \ge g_0 + t_f V + \Delta V_f \tau + \Delta V_f^2 / (2 b)`. Until then the reference
    stays at the source lane centre; once the car's centre is ``commit_offset`` off that centre it no
    longer waits.

    Longitudinal: while waiting, hold the speed (to pass, or be passed by, the target lane's cars)
    behind the car ahead in the source lane at the time gap ``time_gap``; once moving over, towards a
    target speed inside the target lane's limits, at ``time_gap`` behind the car ahead in the target
    lane and at the short ``lead_time_gap`` behind the source lane's (which it is leaving). Each
    demand is turned into the nearest allowed increment. It is no optimal policy, only a plausible,
    deterministic one.

    :param direction: the target lane, ``"left"`` (from the right lane) or ``"right"`` (from the left lane)
    :param lane_width: lane width [m]
    :param natural_frequency: omega of the lateral error dynamics [rad/s]
    :param damping: zeta of the lateral error dynamics
    :param max_offset: bound of the lateral error fed to the steering law [m]
    :param target_fraction: target speed as a fraction of the way from the target lane's lower to its upper limit
    :param time_gap: time gap kept to the car ahead [s]
    :param min_gap: standstill gap ``g_0`` kept to the car ahead, and added to every accepted gap [m]
    :param lead_time_gap: time gap ``t_f`` to the car ahead in the target lane needed to move over [s]
    :param reaction_time: ``tau``, delay before a closing car brakes [s]
    :param deceleration: ``b``, braking assumed to close a speed difference [m/s^2]
    :param commit_offset: lateral progress after which the change no longer waits for a gap [m]
    """

    def __init__(
        self,
        direction: str,
        lane_width: float = 3.75,
        natural_frequency: float = 0.8,
        damping: float = 1.0,
        max_offset: float = 3.0,
        target_fraction: float = 0.6,
        time_gap: float = 1.5,
        min_gap: float = 5.0,
        lead_time_gap: float = 0.5,
        reaction_time: float = 1.0,
        deceleration: float = 3.0,
        commit_offset: float = 0.75,
    ) -> None:
        if direction not in LANE_NAMES:
            raise ValueError(f"direction must be one of {LANE_NAMES}, got {direction!r}")
        self.direction = direction
        self.lane_width = lane_width
        self.natural_frequency = natural_frequency
        self.damping = damping
        self.max_offset = max_offset
        self.target_fraction = target_fraction
        self.time_gap = time_gap
        self.min_gap = min_gap
        self.lead_time_gap = lead_time_gap
        self.reaction_time = reaction_time
        self.deceleration = deceleration
        self.commit_offset = commit_offset
        #: -1 for a change to the left (towards -y), +1 to the right
        self.side = -1.0 if direction == "left" else 1.0
        self._subset = SUBSETS[registry.STAGES[registry.lane_change_stage(direction)].networks[0]]
        names = [NAMES[i] for i in self._subset]
        target, source = ("L", "R") if direction == "left" else ("R", "L")
        self._index = {
            key: names.index(name)
            for key, name in {
                "delta": "delta", "V": "V", "A": "A", "phi": "phi", "D_M": "D_M",
                "upper": f"V_{target}U", "lower": f"V_{target}L",
                "gap_target_front": f"D_{target}F", "v_target_front": f"V_{target}F",
                "gap_target_back": f"D_{target}B", "v_target_back": f"V_{target}B",
                "gap_source_front": f"D_{source}F", "v_source_front": f"V_{source}F",
            }.items()
        }

    def _closing_gap(self, closing_speed_kmh: float) -> float:
        """Distance covered while closing ``closing_speed_kmh`` (reaction, then braking) [m]."""
        dv = max(closing_speed_kmh, 0.0) / 3.6
        return dv * self.reaction_time + dv * dv / (2.0 * self.deceleration)

    def __call__(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        obs = from_network_input(observation["lateral"], self._subset)
        x = {key: float(obs[i]) for key, i in self._index.items()}
        v = x["V"]
        half = 0.5 * self.lane_width
        # lateral progress from the source lane centre (D_M = -side * w/2) towards the target lane
        progress = self.side * x["D_M"] + half
        lead_ok = x["gap_target_front"] >= (
            self.min_gap + self.lead_time_gap * v / 3.6 + self._closing_gap(v - x["v_target_front"])
        )
        lag_ok = x["gap_target_back"] >= self.min_gap + self._closing_gap(x["v_target_back"] - v)
        go = (lead_ok and lag_ok) or progress >= self.commit_offset
        reference = self.side * half if go else -self.side * half  # D_M of the lane centre to steer to
        offset = float(np.clip(x["D_M"] - reference, -self.max_offset, self.max_offset))
        u = max(v / 3.6, 5.0)
        k_e = self.natural_frequency**2 * _WHEELBASE / u**2
        k_phi = 2.0 * self.damping * self.natural_frequency * _WHEELBASE / u
        delta_star = -math.degrees(k_e * offset + k_phi * math.radians(x["phi"]))
        steer = int(np.clip(round((delta_star - x["delta"]) / _STEP_DEG), -NO_CHANGE, NO_CHANGE)) + NO_CHANGE
        # longitudinal
        if go:
            target = x["lower"] + self.target_fraction * (x["upper"] - x["lower"])
            leaders = [(x["gap_target_front"], x["v_target_front"], self.time_gap),
                       (x["gap_source_front"], x["v_source_front"], self.lead_time_gap)]
        else:
            target = v
            leaders = [(x["gap_source_front"], x["v_source_front"], self.time_gap)]
        demand = float(np.clip(0.3 * (target - v) / 3.6, -3.0, 1.5))
        for gap, v_front, time_gap in leaders:
            if gap > 0.0:  # a car alongside (negative gap) is no leader
                wanted_gap = self.min_gap + time_gap * v / 3.6
                demand = min(demand, 0.15 * (gap - wanted_gap) + 0.6 * (v_front - v) / 3.6)
        demand = float(np.clip(demand, -6.0, 2.0))
        accel = int(np.clip(round((demand - x["A"]) / _STEP_ACC), -NO_CHANGE, NO_CHANGE)) + NO_CHANGE
        return np.array([steer, accel], dtype=np.int64)


def stand_in_policies(lane_width: float = 3.75) -> dict[str, LaneKeepingController | LaneChangeController]:
    """Hand-written stand-ins for the four stages' networks (for tests and before training).

    :param lane_width: lane width [m] of the road they drive on
    :return: stage -> :class:`LaneKeepingController` (driving in lane) or
        :class:`LaneChangeController` (lane changes)
    """
    return {
        **{registry.lane_keeping_stage(lane): LaneKeepingController(lane, lane_width=lane_width) for lane in LANE_NAMES},
        **{registry.lane_change_stage(lane): LaneChangeController(lane, lane_width=lane_width) for lane in LANE_NAMES},
    }


class RuleBasedMaster:
    """A hand-written master: for videos and tests without training, and the reference of what the maneuvers
    allow (``hrl-highway eval --policies rule``).

    From the master's (noisy) observation, the 26 indicators: within ``approach`` metres of the destination
    (``D_D``) it wants the destination lane (``L_D``); farther away the high-speed left lane (the task pays
    more there), but from the right lane only while more than ``approach + margin`` metres remain. In the lane
    it wants it drives in lane; in the other it chooses the lane change towards it if the action mask allows
    it and, with ``gap``, if the target lane has room: at least ``gap`` metres to the car ahead and behind
    there, plus 2 s of the speed at which the faster of the two closes in (the car behind when changing left,
    the ego car on the one ahead when changing right). Without ``gap``, gap acceptance is the lane-change
    policy's (the stand-in waits for a gap); a change that times out comes back to this rule.

    :param approach: distance to the destination below which the destination lane is wanted [m]
    :param gap: minimal gaps in the target lane [m], ``None`` for no check
    :param margin: distance beyond ``approach`` needed to change to the left lane [m]
    """

    def __init__(self, approach: float = 300.0, gap: float | None = None, margin: float = 0.0) -> None:
        self.approach, self.gap, self.margin = approach, gap, margin
        self._names = [NAMES[i] for i in SUBSETS["master"]]
        #: its actions, the options env's: driving in lane, and the lane change into lane index i at [i]
        self._driving_in_lane = registry.MANEUVERS.index("driving_in_lane")
        self._lane_change = [registry.STAGES[registry.lane_change_stage(lane)].maneuver for lane in LANE_NAMES]

    def _room(self, ind: dict[str, float], target: int) -> bool:
        if self.gap is None:
            return True
        closing = 2.0 / 3.6  # [s * m/s per km/h] 2 s of the closing speed
        if target == LEFT:
            return ind["D_LF"] > self.gap and ind["D_LB"] > self.gap + closing * max(0.0, ind["V_LB"] - ind["V"])
        return ind["D_RF"] > self.gap + closing * max(0.0, ind["V"] - ind["V_RF"]) and ind["D_RB"] > self.gap

    def __call__(self, observation: np.ndarray, env: gym.Env) -> int:
        ind = dict(zip(self._names, from_network_input(np.reshape(observation, -1), SUBSETS["master"]), strict=True))
        lane = int(round(ind["L_C"]))
        if ind["D_D"] < self.approach:
            wanted = int(round(ind["L_D"]))
        elif lane == LEFT or ind["D_D"] > self.approach + self.margin:
            wanted = LEFT
        else:
            wanted = lane
        if wanted != lane:
            action = self._lane_change[wanted]
            if env.unwrapped.action_masks()[action] and self._room(ind, wanted):
                return action
        return self._driving_in_lane
