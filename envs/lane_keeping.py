"""Driving in lane: the ego car keeps its lane (left or right) in traffic for t_max steps.

Rewards (SPEC section 4): lateral 1 per step in the lane, 0 and terminal when the car's centre
crosses one of the lane's lines (beyond the paper, config ``centring``: the in-lane reward is
``1 - centring * (offset / half lane width)^2``, so that keeping the centre pays; the paper's reward pays
the same anywhere in the lane, and its networks drove up to 0.8 m off the centre, see the default
profile); longitudinal by speed against the lane's limits (see
:meth:`~hrl_highway.envs.highway.TwoLaneHighwayEnv.longitudinal_speed_reward`; beyond the paper, config
``speed_lookahead``: of the speed a positive acceleration reaches that many seconds later), 0 and terminal
on a collision. The lateral network observes ``lk_<lane>_sp``, the longitudinal ``lk_<lane>_ap``.
"""

from __future__ import annotations

from hrl_highway.envs import registry
from hrl_highway.envs import validation as check
from hrl_highway.envs.highway import TwoLaneHighwayEnv
from hrl_highway.envs.road import KMH, LANE_NAMES


def _density_range(key: str, value) -> None:
    """A pair ``[lower, upper]`` of densities within ``traffic_density``'s bounds, 0 to 60 cars/km/lane."""
    allowed = "a pair [lower, upper] of finite numbers with 0 <= lower <= upper <= 60"
    try:
        check.interval(minimum=0.0)(key, value)
    except check.RuleError:
        raise check.RuleError(key, value, allowed) from None
    if value[1] > 60.0:
        raise check.RuleError(key, value, allowed)


class LaneKeepingEnv(TwoLaneHighwayEnv):
    """``hrl_highway/LaneKeeping-v0``: the driving-in-lane maneuver on the configured lane."""

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        config.update({
            "lane": "right",  # "left" | "right": the lane to keep, and to start in
            "centring": 0.0,  # [-] weight of the lateral reward's centring term (0: the paper's reward)
            # [km/h] range of the random start speed; None: the lane's limits. Beyond the paper: in a driving task
            # a lane change hands the car over at the source lane's speed (up to 120 km/h into the right lane)
            "start_speed": None,
            # [cars/km/lane] range of each episode's random traffic density; None: traffic_density (beyond the
            # paper; tried against the networks' overshoot of the speed limit, not in the profile: docs/decisions.md#d27)
            "traffic_density_range": None,
            # [s] beyond the paper: the longitudinal reward judges the speed reached after this long at a positive
            # acceleration (0: the current speed, the paper's); tried against the overshoot of the upper limit, not in
            # the profile (docs/decisions.md#d27)
            "speed_lookahead": 0.0,
            # [m/s^2] range of the random acceleration state at the start; None: 0 (the paper's). Beyond the paper: a
            # lane change hands the car over with the acceleration state it ended with, the right change near the
            # -6 m/s^2 limit (docs/decisions.md#d32, #d34)
            "start_acceleration": None,
        })
        return config

    @classmethod
    def config_rules(cls) -> dict[str, check.Rule]:
        rules = super().config_rules()
        rules["lane"] = check.choice(*LANE_NAMES)
        rules["centring"] = check.number(0.0, 1.0)
        rules["start_speed"] = check.optional(check.interval(minimum=0.0), "the lane's limits")
        rules["traffic_density_range"] = check.optional(_density_range, "traffic_density")
        rules["speed_lookahead"] = check.number(0.0, 10.0)
        rules["start_acceleration"] = check.optional(check.interval(), "0, the paper's start")
        return rules

    def configure(self, config: dict | None) -> None:
        super().configure(config)  # checks each key on its own
        start, limits = self.config["start_acceleration"], self.config["acceleration_limits"]
        if start is not None and not limits[0] <= start[0] <= start[1] <= limits[1]:
            raise ValueError(f"config key 'start_acceleration': got {start!r}, allowed: None or a pair within "
                             f"acceleration_limits {limits!r}")

    def _reset(self) -> None:
        super()._reset()
        if self.config["start_acceleration"] is not None:  # drawn only then: the scenes without it stay as before
            lo, hi = self.config["start_acceleration"]
            self.vehicle.acceleration = float(self.np_random.uniform(lo, hi))
            self.refresh()

    @property
    def networks(self) -> tuple[str, str]:
        return registry.STAGES[registry.lane_keeping_stage(self.config["lane"])].networks

    @property
    def lane_index(self) -> int:
        return LANE_NAMES.index(self.config["lane"])

    def _start_lane(self) -> int:
        return self.lane_index

    def _start_speed(self, lane: int) -> float:
        """Random start speed [m/s] within config ``start_speed``, else within the lane's limits."""
        if self.config["start_speed"] is None:
            return super()._start_speed(lane)
        lo, hi = self.config["start_speed"]
        return float(self.np_random.uniform(lo, hi)) * KMH

    def _traffic_density(self) -> float:
        """Random traffic density within config ``traffic_density_range``, else ``traffic_density``."""
        if self.config["traffic_density_range"] is None:
            return super()._traffic_density()
        lo, hi = self.config["traffic_density_range"]
        return float(self.np_random.uniform(lo, hi))

    def lane_departure(self) -> bool:
        return self.crossed_lane_lines(self.lane_index)

    def _rewards(self, action) -> dict[str, float]:
        if self.lane_departure():
            lateral = 0.0
        else:
            offset = (self.vehicle.y - self.road.lane_center(self.lane_index)) / (0.5 * self.road.lane_width)
            lateral = 1.0 - self.config["centring"] * offset * offset
        longitudinal = 0.0 if self.vehicle.crashed else self.longitudinal_speed_reward(
            self.lane_index, self.config["speed_lookahead"])
        return {"lateral": lateral, "longitudinal": longitudinal}

    def _is_terminated(self) -> bool:
        return self.vehicle.crashed or self.lane_departure()
