"""The two-lane highway of the paper, built from highway-env's road classes.

Geometry (highway-env coordinates: x along the road, y towards the right-hand side of the
driving direction, so lane 0 is drawn on top):

- lane 0 = left (inner, high-speed) lane, centre line at ``y = 0``;
- lane 1 = right (outer, low-speed) lane, centre line at ``y = lane_width``;
- left edge line at ``y = -lane_width / 2``, middle line at ``y = lane_width / 2``,
  right edge line at ``y = 3 * lane_width / 2``.

Each lane carries its speed limits (lower and upper, km/h) as attributes, so every env and
every car on the road can read them: ``lane.speed_limit`` is highway-env's upper limit in m/s,
``lane.speed_limits_kmh`` our ``(lower, upper)`` pair in km/h.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from highway_env.road.lane import LineType, StraightLane
from highway_env.road.road import Road, RoadNetwork

from hrl_highway.envs.registry import LANES

if TYPE_CHECKING:
    from hrl_highway.envs.traffic import TrafficFlow

LEFT, RIGHT = 0, 1
LANE_NAMES = LANES  # the registry's lanes, left (index LEFT) first
KMH = 1.0 / 3.6  # m/s per km/h


class TwoLaneHighway(Road):
    """A straight two-lane highway whose lanes know their lower and upper speed limits.

    The road's ``vehicles`` list is derived state: the traffic is simulated as arrays by
    :class:`~hrl_highway.envs.traffic.TrafficFlow`, and highway-env ``Vehicle`` objects (for its
    renderer and for any code that reads ``road.vehicles``) are refreshed from those arrays
    when the list is read.

    :param lane_width: width of each lane [m]
    :param speed_limits_kmh: ``((left_lower, left_upper), (right_lower, right_upper))`` [km/h]
    :param length: length of the road [m]
    :param start: x coordinate where the road starts [m]
    :param np_random: the random generator of the env
    """

    def __init__(
        self,
        lane_width: float = 3.75,
        speed_limits_kmh: tuple[tuple[float, float], tuple[float, float]] = ((100.0, 120.0), (60.0, 100.0)),
        length: float = 20_000.0,
        start: float = -1_000.0,
        np_random: np.random.Generator | None = None,
    ) -> None:
        network = RoadNetwork()
        line_types = (
            (LineType.CONTINUOUS_LINE, LineType.STRIPED),
            (LineType.NONE, LineType.CONTINUOUS_LINE),
        )
        for index, (limits, lines) in enumerate(zip(speed_limits_kmh, line_types, strict=True)):
            lane = StraightLane(
                [start, index * lane_width],
                [start + length, index * lane_width],
                width=lane_width,
                line_types=lines,
                speed_limit=limits[1] * KMH,
            )
            lane.speed_limits_kmh = (float(limits[0]), float(limits[1]))
            network.add_lane("a", "b", lane)
        self.traffic: TrafficFlow | None = None
        self._vehicles: list = []
        super().__init__(network=network, vehicles=None, np_random=np_random, record_history=False)
        self.lane_width = float(lane_width)
        self.speed_limits_kmh = tuple(tuple(float(v) for v in limits) for limits in speed_limits_kmh)
        self.lanes = [network.get_lane(("a", "b", i)) for i in range(2)]
        #: lateral positions of the left edge, middle and right edge lines [m]
        self.line_y = (-0.5 * lane_width, 0.5 * lane_width, 1.5 * lane_width)
        self.ego = None

    @property
    def vehicles(self) -> list:
        """The ego car followed by highway-env vehicles mirroring the simulated traffic."""
        traffic = self.traffic.vehicles() if self.traffic is not None else []
        ego = [self.ego] if self.ego is not None else []
        return ego + traffic + self._vehicles

    @vehicles.setter
    def vehicles(self, vehicles: list | None) -> None:
        self._vehicles = list(vehicles or [])

    def lane_center(self, lane: int) -> float:
        """Lateral position of the centre line of ``lane`` (0 = left, 1 = right) [m]."""
        return lane * self.lane_width

    def lane_of(self, y: float) -> int:
        """Lane that contains the lateral position ``y`` (split at the middle line)."""
        return LEFT if y < self.line_y[1] else RIGHT
