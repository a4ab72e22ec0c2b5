"""Driving in lane: the ego car keeps its lane (left or right) in traffic for t_max steps.

Rewards (SPEC section 4): lateral 1 per step in the lane, 0 and terminal when the car's centre
crosses one of the lane's lines; longitudinal by speed against the lane's limits (see
:meth:`~hrl_highway.envs.highway.TwoLaneHighwayEnv.longitudinal_speed_reward`), 0 and terminal
on a collision. The lateral network observes ``lk_<lane>_sp``, the longitudinal ``lk_<lane>_ap``.
"""

from __future__ import annotations

from hrl_highway.envs import validation as check
from hrl_highway.envs.highway import TwoLaneHighwayEnv
from hrl_highway.envs.road import LANE_NAMES


class LaneKeepingEnv(TwoLaneHighwayEnv):
    """``hrl_highway/LaneKeeping-v0``: the driving-in-lane maneuver on the configured lane."""

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        config.update({"lane": "right"})  # "left" | "right": the lane to keep, and to start in
        return config

    @classmethod
    def config_rules(cls) -> dict[str, check.Rule]:
        rules = super().config_rules()
        rules["lane"] = check.choice(*LANE_NAMES)
        return rules

    @property
    def NETWORKS(self) -> tuple[str, str]:
        lane = self.config["lane"]
        return f"lk_{lane}_sp", f"lk_{lane}_ap"

    @property
    def lane_index(self) -> int:
        return LANE_NAMES.index(self.config["lane"])

    def _start_lane(self) -> int:
        return self.lane_index

    def lane_departure(self) -> bool:
        return self.crossed_lane_lines(self.lane_index)

    def _rewards(self, action) -> dict[str, float]:
        lateral = 0.0 if self.lane_departure() else 1.0
        longitudinal = 0.0 if self.vehicle.crashed else self.longitudinal_speed_reward(self.lane_index)
        return {"lateral": lateral, "longitudinal": longitudinal}

    def _is_terminated(self) -> bool:
        return self.vehicle.crashed or self.lane_departure()
