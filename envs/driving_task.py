"""The driving task at the actuator level, for the non-hierarchical baseline.

The ego car starts in a random lane (config ``start_lane``) at a random speed within that
lane's limits; the destination is ``destination_distance`` ahead on ``destination_lane``.
Task reward (SPEC section 4): +1 per step in the high-speed (left) lane, +0.5 in the low-speed
(right) lane, +200 when the car's centre passes the destination in the destination lane; 0 and
terminal when it passes the destination in the other lane, collides or leaves the road.

Both networks observe all 26 indicators and both learn from the task reward, so
``info["rewards"] = {"lateral": r, "longitudinal": r}``; the scalar reward is the task reward
``r`` itself (the one exception to "the scalar is the sum of the parts", which would count
the task reward twice).
"""

from __future__ import annotations

from hrl_highway.envs.highway import TwoLaneHighwayEnv
from hrl_highway.envs.road import LEFT


class DrivingTaskEnv(TwoLaneHighwayEnv):
    """``hrl_highway/DrivingTask-v0``: reach the destination fast and safely."""

    NETWORKS = ("master", "master")
    DESTINATION_PASSED_BOUND = -5.0  # [m] the episode ends within one step (about 1 m) past the destination

    def _outcome(self) -> tuple[bool, bool]:
        """``(passed, reached)``: whether the destination was passed, and in the right lane."""
        passed = self.vehicle.x >= self.destination_x
        return passed, passed and self.current_lane() == self.destination_lane

    def task_reward(self) -> float:
        passed, reached = self._outcome()
        if reached:
            return 200.0
        if passed or self.vehicle.crashed or self.off_road():
            return 0.0
        return 1.0 if self.current_lane() == LEFT else 0.5

    def _rewards(self, action) -> dict[str, float]:
        r = self.task_reward()
        return {"lateral": r, "longitudinal": r}

    def _reward(self, action) -> float:
        return self.task_reward()

    def _is_terminated(self) -> bool:
        passed, _ = self._outcome()
        return passed or self.vehicle.crashed or self.off_road()

    def _info(self, obs, action=None) -> dict:
        info = super()._info(obs, action)
        info["reached_destination"] = self._outcome()[1]
        return info
